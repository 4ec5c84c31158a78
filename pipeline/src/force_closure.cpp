#include "graspmap/pipeline/force_closure.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <glpk.h>

#include "graspmap/core/error.h"
#include "glpk_util.h"

namespace graspmap::pipeline {

std::string_view ForceClosureName(ForceClosure result) {
  switch (result) {
    case ForceClosure::kForceClosure: return "force closure";
    case ForceClosure::kNotForceClosure: return "not force closure";
    case ForceClosure::kRankDeficient: return "not force closure (wrenches span fewer than 6 dimensions)";
  }
  return "?";
}

// Alternating-projection rounds tried before the LP (measured on random 5-contact grasps:
// 20 rounds accept 58 % of the force-closure ones, 40 rounds 67 %; the LP costs about
// 100 rounds; the benchmark median went from 23 us (LP only) to 13 us).
constexpr int kProjectionRounds = 40;

struct ForceClosureScratch::Impl {
  std::vector<double> lambda;
  std::vector<int> index;
  std::vector<double> value;
};

ForceClosureScratch::ForceClosureScratch() : impl_(std::make_unique<Impl>()) {}
ForceClosureScratch::~ForceClosureScratch() = default;
ForceClosureScratch::ForceClosureScratch(ForceClosureScratch&&) noexcept = default;
ForceClosureScratch& ForceClosureScratch::operator=(ForceClosureScratch&&) noexcept = default;

namespace {

// Wolfe's min-norm-point algorithm (P. Wolfe, "Finding the nearest point in a
// polytope", Math. Programming 11, 1976) on CH(W): an active-set method over corrals of
// at most 7 affinely independent wrenches, exact up to rounding and finite. Its answer is
// only used as a certificate, each checked on its own:
// - a nonzero min-norm point x has w_k . x >= |x|^2 > 0 for every k, a separating
//   direction (checked by the margin test of Separates): not force closure;
// - the origin as a combination of 7 affinely independent wrenches, every weight at least
//   kInteriorWeight and the corral well conditioned: the origin is inside that 6-simplex,
//   so inside CH(W): force closure.
// Anything else (the origin on a lower-dimensional face, a degenerate corral, the
// iteration cap) is left to the projection rounds and the LP. Most of the random picks
// of Alg. 10 end here in a few iterations, where the LP costs 10-50 us each.
enum class MinNormOutcome { kSeparated, kInterior, kUndecided };
constexpr int kWolfeMajorRounds = 64;
constexpr double kInteriorWeight = 1e-6;  // smallest simplex weight accepted (weights sum to 1)
constexpr double kCorralRcond = 1e-9;     // LDLT reciprocal condition estimate of a corral's Gram matrix

MinNormOutcome WolfeMinNormPoint(std::span<const Wrench> w, Wrench& x) {
  constexpr int kMaxCorral = 7;
  using CorralMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxCorral, kMaxCorral>;
  using CorralVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxCorral, 1>;
  std::array<std::size_t, kMaxCorral> corral{};
  CorralVector lambda(1);
  int m = 1;
  double scale2 = 0.0;
  std::size_t start = 0;
  for (std::size_t k = 0; k < w.size(); ++k) {
    const double n2 = w[k].squaredNorm();
    scale2 = std::max(scale2, n2);
    if (n2 < w[start].squaredNorm()) start = k;
  }
  if (!(scale2 > 0.0) || !std::isfinite(scale2)) return MinNormOutcome::kUndecided;
  corral[0] = start;
  lambda(0) = 1.0;
  x = w[start];
  CorralMatrix G;
  CorralVector alpha;
  for (int major = 0; major < kWolfeMajorRounds; ++major) {
    const double xx = x.squaredNorm();
    if (xx <= 1e-24 * scale2) break;  // the origin is in the corral's hull
    // Support point: the wrench least along x (Gilbert's step).
    const double x_norm = std::sqrt(xx);
    std::size_t best = 0;
    double lowest = std::numeric_limits<double>::infinity();
    bool all_beyond = true;
    for (std::size_t k = 0; k < w.size(); ++k) {
      const double d = w[k].dot(x);
      all_beyond = all_beyond && d > kSeparationMargin * std::sqrt(w[k].squaredNorm()) * x_norm;
      if (d < lowest) lowest = d, best = k;
    }
    if (all_beyond) return MinNormOutcome::kSeparated;
    if (xx - lowest <= 1e-14 * scale2) return MinNormOutcome::kUndecided;  // optimal, no certificate
    if (m == kMaxCorral || std::find(corral.begin(), corral.begin() + m, best) != corral.begin() + m)
      return MinNormOutcome::kUndecided;  // only rounding gets here
    corral[static_cast<std::size_t>(m)] = best;
    lambda.conservativeResize(m + 1);
    lambda(m) = 0.0;
    ++m;
    // Minor cycle: the affine min-norm point of the corral, argmin |sum a_i w_i| over
    // sum a_i = 1, is a = G^-1 1 / (1^T G^-1 1) with G the Gram matrix plus 1 1^T (which
    // leaves the constrained minimum alone and is nonsingular for affinely independent
    // points). Weights that would go negative move lambda to the corral's boundary and
    // drop the wrench that reaches zero.
    for (int minor = 0; minor <= kMaxCorral; ++minor) {
      G.resize(m, m);
      for (int i = 0; i < m; ++i)
        for (int j = 0; j <= i; ++j) G(i, j) = G(j, i) = w[corral[static_cast<std::size_t>(i)]].dot(w[corral[static_cast<std::size_t>(j)]]) + 1.0;
      const Eigen::LDLT<CorralMatrix> ldlt(G);
      if (ldlt.info() != Eigen::Success || !(ldlt.rcond() > kCorralRcond)) return MinNormOutcome::kUndecided;
      alpha = ldlt.solve(CorralVector::Ones(m));
      const double total = alpha.sum();
      if (!(std::abs(total) > 0.0)) return MinNormOutcome::kUndecided;
      alpha /= total;
      if ((alpha.array() > 0.0).all()) {
        lambda = alpha;
        break;
      }
      double theta = 1.0;
      for (int i = 0; i < m; ++i)
        if (alpha(i) <= 0.0) theta = std::min(theta, lambda(i) / (lambda(i) - alpha(i)));
      lambda += theta * (alpha - lambda);
      int kept = 0;
      for (int i = 0; i < m; ++i) {
        if (lambda(i) > 1e-15) {
          corral[static_cast<std::size_t>(kept)] = corral[static_cast<std::size_t>(i)];
          lambda(kept++) = lambda(i);
        }
      }
      if (kept == m) return MinNormOutcome::kUndecided;  // rounding
      m = kept;
      lambda.conservativeResize(m);
      lambda /= lambda.sum();
    }
    x.setZero();
    for (int i = 0; i < m; ++i) x += lambda(i) * w[corral[static_cast<std::size_t>(i)]];
  }
  if (x.squaredNorm() > 1e-24 * scale2) return MinNormOutcome::kUndecided;
  // Interior certificate: 7 corral wrenches, well conditioned, all weights clear of zero,
  // and their combination (recomputed) is the origin to rounding.
  if (m != kMaxCorral || !(lambda.minCoeff() >= kInteriorWeight)) return MinNormOutcome::kUndecided;
  G.resize(m, m);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j <= i; ++j) G(i, j) = G(j, i) = w[corral[static_cast<std::size_t>(i)]].dot(w[corral[static_cast<std::size_t>(j)]]) + 1.0;
  const Eigen::LDLT<CorralMatrix> ldlt(G);
  if (ldlt.info() != Eigen::Success || !(ldlt.rcond() > kCorralRcond)) return MinNormOutcome::kUndecided;
  return MinNormOutcome::kInterior;
}

}  // namespace

bool Separates(std::span<const Wrench> w, const Wrench& v) {
  const double v_norm = v.norm();
  if (!(v_norm > 0.0)) return false;
  for (const auto& x : w)
    if (!(x.dot(v) > kSeparationMargin * x.norm() * v_norm)) return false;
  return true;
}

ForceClosure TestForceClosure(std::span<const Wrench> w, ForceClosureScratch& scratch, double* strictness,
                              Wrench* separation) {
  if (strictness) *strictness = 0.0;
  if (separation) separation->setZero();
  const int n = static_cast<int>(w.size());
  if (n < 7) return ForceClosure::kRankDeficient;  // 6-D positive spanning needs >= 7 vectors
  // Rank: eigenvalues of the 6 x 6 scatter matrix, lower triangle (the sums of
  // rankUpdate, unrolled: M(r, c) += x_c x_r in wrench order).
  Eigen::Matrix<double, 6, 6> M = Eigen::Matrix<double, 6, 6>::Zero();
  Wrench sum = Wrench::Zero();
  for (const auto& x : w) {
    for (int c = 0; c < 6; ++c)
      for (int r = c; r < 6; ++r) M(r, c) += x(c) * x(r);
    sum += x;
  }
  // The decomposition decides only near the tolerance: ev(5) <= trace M and ev(0) >=
  // 1 / |M^-1|_F, so a ratio of those bounds kRankScreen times above the tolerance passes
  // without it (most grasps; the bounds' rounding is far inside that factor).
  constexpr double kRankScreen = 1e3;
  bool full_rank = false;
  const Eigen::LLT<Eigen::Matrix<double, 6, 6>, Eigen::Lower> llt(M);
  if (llt.info() == Eigen::Success) {
    const double inverse_norm = llt.solve(Eigen::Matrix<double, 6, 6>::Identity()).norm();
    full_rank = std::isfinite(inverse_norm) && 1.0 > kRankScreen * kRankTolerance * M.trace() * inverse_norm;
  }
  if (!full_rank) {
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(M.selfadjointView<Eigen::Lower>(),
                                                                        Eigen::EigenvaluesOnly);
    const auto ev = eig.eigenvalues();
    if (!(ev(5) > 0.0) || ev(0) <= kRankTolerance * ev(5)) return ForceClosure::kRankDeficient;
  }

  // Exact shortcuts before the LP (each is a certificate, not a guess):
  // - every w_k on the positive side of sum_k w_k: a separating plane, not force closure;
  // - a strictly positive vector in the null space of W: force closure. We look for one
  //   by alternating projections between the null space (lambda - W^T M^-1 W lambda) and
  //   {lambda >= 1}, from lambda = 1; a few rounds settle about 60 % of force-closure
  //   grasps at a fraction of the LP's cost.
  // The LP runs when neither decides, or when the caller asks for the strictness.
  bool separated = sum.squaredNorm() > 0.0;
  for (const auto& x : w) separated = separated && x.dot(sum) > 0.0;
  if (separated) {
    if (separation) *separation = sum;
    return ForceClosure::kNotForceClosure;
  }
  Wrench v;
  const MinNormOutcome min_norm = WolfeMinNormPoint(w, v);
  if (min_norm == MinNormOutcome::kSeparated) {
    if (separation) *separation = v;
    return ForceClosure::kNotForceClosure;
  }
  if (min_norm == MinNormOutcome::kInterior && !strictness) return ForceClosure::kForceClosure;
  auto& im = *scratch.impl_;
  if (!strictness) {
    const auto ldlt = M.selfadjointView<Eigen::Lower>().ldlt();
    im.lambda.assign(static_cast<std::size_t>(n), 1.0);
    Wrench Wl = sum;
    for (int round = 0; round < kProjectionRounds; ++round) {
      const Wrench y = ldlt.solve(Wl);
      double lo = std::numeric_limits<double>::infinity(), hi = 0.0;
      Wl.setZero();
      for (int k = 0; k < n; ++k) {
        const auto kk = static_cast<std::size_t>(k);
        const double p = im.lambda[kk] - w[kk].dot(y);
        lo = std::min(lo, p);
        hi = std::max(hi, p);
        im.lambda[kk] = std::max(p, 1.0);
        Wl += im.lambda[kk] * w[kk];
      }
      if (lo > kStrictnessTolerance * hi) return ForceClosure::kForceClosure;
    }
  }

  // lambda_k = s + mu_k, mu_k >= 0: rows s sum_k w_k + sum_k mu_k w_k = 0 and
  // N s + sum mu_k = 1; 7 rows, N + 1 columns; maximise s.
  // GLPK keeps its memory per thread and must free a problem in the thread that made it,
  // so the problem is thread-local, not in the scratch (oneTBB destroys per-thread
  // scratch from another thread).
  thread_local GlpkProblem glpk;
  glp_prob* lp = glpk.Reset(7, n + 1);
  glp_set_obj_dir(lp, GLP_MAX);
  for (int r = 1; r <= 6; ++r) glp_set_row_bnds(lp, r, GLP_FX, 0.0, 0.0);
  glp_set_row_bnds(lp, 7, GLP_FX, 1.0, 1.0);
  im.index.assign(8, 0);
  im.value.assign(8, 0.0);
  for (int r = 1; r <= 7; ++r) im.index[static_cast<std::size_t>(r)] = r;
  auto set_col = [&](int col, const Wrench& x, double last) {
    for (int r = 0; r < 6; ++r) im.value[static_cast<std::size_t>(r + 1)] = x(r);
    im.value[7] = last;
    glp_set_mat_col(lp, col, 7, im.index.data(), im.value.data());
  };
  glp_set_col_bnds(lp, 1, GLP_DB, 0.0, 1.0 / n);
  glp_set_obj_coef(lp, 1, 1.0);
  set_col(1, sum, n);
  for (int k = 0; k < n; ++k) {
    glp_set_col_bnds(lp, k + 2, GLP_LO, 0.0, 0.0);
    set_col(k + 2, w[static_cast<std::size_t>(k)], 1.0);
  }
  const double s = glpk.SolveSimplex();
  // Infeasible: the origin is outside CH(W). A solver failure (NaN) is reported as not
  // force closure, the conservative answer.
  if (!(s >= 0.0)) return ForceClosure::kNotForceClosure;
  if (strictness) *strictness = s * n;
  return s * n > kStrictnessTolerance ? ForceClosure::kForceClosure : ForceClosure::kNotForceClosure;
}

double L1RayDistance(std::span<const Wrench> w, const Wrench& u, ForceClosureScratch&) {
  const int n = static_cast<int>(w.size());
  if (n == 0) return 0.0;
  thread_local GlpkProblem im;  // see TestForceClosure
  glp_prob* lp = im.Reset(7, n + 1);
  glp_set_obj_dir(lp, GLP_MAX);
  for (int r = 1; r <= 6; ++r) glp_set_row_bnds(lp, r, GLP_FX, 0.0, 0.0);
  glp_set_row_bnds(lp, 7, GLP_FX, 1.0, 1.0);
  int index[8];
  double value[8];
  for (int r = 1; r <= 7; ++r) index[r] = r;
  // Column 1: t, entering as -t u; columns 2..: lambda_k with sum 1.
  for (int r = 0; r < 6; ++r) value[r + 1] = -u(r);
  glp_set_col_bnds(lp, 1, GLP_LO, 0.0, 0.0);
  glp_set_obj_coef(lp, 1, 1.0);
  glp_set_mat_col(lp, 1, 6, index, value);
  for (int k = 0; k < n; ++k) {
    for (int r = 0; r < 6; ++r) value[r + 1] = w[static_cast<std::size_t>(k)](r);
    value[7] = 1.0;
    glp_set_col_bnds(lp, k + 2, GLP_LO, 0.0, 0.0);
    glp_set_obj_coef(lp, k + 2, 0.0);
    glp_set_mat_col(lp, k + 2, 7, index, value);
  }
  const double t = im.SolveSimplex();
  if (t == GlpkProblem::kInfeasible) return 0.0;
  return t;
}

}  // namespace graspmap::pipeline
