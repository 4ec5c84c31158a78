#pragma once
// Convex hull of a wrench set (thesis 3.2-3.3, Alg. 1 line 2): its supporting
// hyperplanes, each with the contacts whose wrenches span it, and the epsilon metric,
// the radius of the largest origin-centred ball inside the hull. Uses Qhull (qhull_r),
// unmerged (Q0) with its pieces regrouped per hyperplane; see HullMethod.
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "graspmap/pipeline/grasp.h"

namespace graspmap::pipeline {

enum class HullStatus {
  kOk,               // the origin is strictly inside: force closure, epsilon > 0
  kOriginOutside,    // a hull exists but the origin is outside or on it: not force closure
  kDegenerate,       // fewer than 7 points or they span fewer than 6 dimensions
};

// Hull epsilon at or below this counts as "origin on the boundary".
inline constexpr double kHullEpsilonTolerance = 1e-12;

struct HullFacet {
  Wrench normal = Wrench::Zero();  // unit, outward
  double offset = 0.0;             // normal . x = offset on the facet; > 0 when the origin is inside
  std::uint64_t contacts = 0;      // bit i: a wrench of contact i is a vertex of this facet
};

struct WrenchHull {
  HullStatus status = HullStatus::kDegenerate;
  double epsilon = 0.0;  // min facet offset when kOk, else 0
  std::vector<HullFacet> facets;
  int vertices = 0;
  // Facet k's vertices are input wrenches facet_vertices[facet_vertex_begin[k] ..
  // facet_vertex_begin[k + 1]) (indices into the input span); filled when kOk or
  // kOriginOutside. The search-zone inclusion test groups facets by vertex.
  std::vector<int> facet_vertex_begin;
  std::vector<int> facet_vertices;
};

class HullScratch {
 public:
  HullScratch();
  ~HullScratch();
  HullScratch(HullScratch&&) noexcept;
  HullScratch& operator=(HullScratch&&) noexcept;
  struct Impl;
  Impl& impl() { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

enum class HullMethod {
  // Qhull 'Q0' (no merging), its simplicial pieces regrouped into one facet per
  // hyperplane; falls back to kMerged on a precision error. About half kMerged's time.
  kFast,
  // Qhull's 6-D defaults ('C-0 Qx', merged facets): the reference kFast is tested against.
  kMerged,
};

// owner[k] is the contact of wrench k (0..63), or empty: all bits 0. Both methods give
// the same facets (normals to ~1e-9), vertex sets, contacts and epsilon.
void ComputeHull(std::span<const Wrench> wrenches, std::span<const int> owner, HullScratch& scratch,
                 WrenchHull& out, HullMethod method = HullMethod::kFast);

// A plain Qhull call on the same points with Qhull's default options, for benchmarks that
// compare our hull's time against Qhull's own. Returns the facet count (0 on failure).
int RawQhullFacetCount(std::span<const Wrench> wrenches, HullScratch& scratch);

}  // namespace graspmap::pipeline
