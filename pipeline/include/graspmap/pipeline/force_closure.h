#pragma once
// Exact force-closure test (thesis 3.2; the LP form of the ray-shooting test of its
// ref. [232]). The origin is strictly inside CH(W) exactly when W spans R^6 and some
// strictly positive combination of all of W is zero (W positively spans R^6). The LP
//   max s  s.t.  sum_k lambda_k w_k = 0,  sum_k lambda_k = 1,  lambda_k >= s
// has s* > 0 exactly then (given rank 6); s* measures how strictly.
#include <memory>
#include <span>

#include "graspmap/pipeline/grasp.h"

namespace graspmap::pipeline {

enum class ForceClosure {
  kForceClosure,
  kNotForceClosure,  // the origin is outside CH(W) or on its boundary
  kRankDeficient,    // W spans fewer than 6 dimensions (coplanar, too few contacts, ...)
};
std::string_view ForceClosureName(ForceClosure result);

// Tolerances, named so that tests and callers agree on them.
inline constexpr double kRankTolerance = 1e-10;  // smallest/largest eigenvalue of sum w w^T
inline constexpr double kStrictnessTolerance = 1e-10;  // s* * N below this is "on the boundary"

// Reusable LP state, one per thread.
class ForceClosureScratch {
 public:
  ForceClosureScratch();
  ~ForceClosureScratch();
  ForceClosureScratch(ForceClosureScratch&&) noexcept;
  ForceClosureScratch& operator=(ForceClosureScratch&&) noexcept;
  struct Impl;

 private:
  friend ForceClosure TestForceClosure(std::span<const Wrench>, ForceClosureScratch&, double*, Wrench*);
  friend double L1RayDistance(std::span<const Wrench>, const Wrench&, ForceClosureScratch&);
  std::unique_ptr<Impl> impl_;
};

// strictness (optional out): N s*, in [0, 1]; 1 means the uniform combination sums to 0.
// separation (optional out): when the answer is not force closure by a separating
// direction v (Separates(wrenches, v)), that v; zero otherwise.
ForceClosure TestForceClosure(std::span<const Wrench> wrenches, ForceClosureScratch& scratch,
                              double* strictness = nullptr, Wrench* separation = nullptr);

// Whether v certifies the origin outside CH(W): w_k . v > kSeparationMargin |w_k| |v| for
// every k (the margin keeps rounding from making a certificate). It then holds for every
// subset of W too, so no grasp drawn from those wrenches is force closure.
inline constexpr double kSeparationMargin = 1e-12;
bool Separates(std::span<const Wrench> wrenches, const Wrench& v);

// Ray shooting on CH(W) by LP (ref. [232]): the largest t with t u in CH(W), u a unit
// 6-D direction; 0 when the origin is outside, NaN if the solver fails. Along the normal
// of the hull facet nearest the origin this equals epsilon, elsewhere it is larger.
double L1RayDistance(std::span<const Wrench> wrenches, const Wrench& u, ForceClosureScratch& scratch);

}  // namespace graspmap::pipeline
