#include "graspmap/pipeline/hull.h"

#include <cstdio>
#include <limits>

extern "C" {
#include <libqhull_r/qhull_ra.h>
}

namespace graspmap::pipeline {

std::string_view HullStatusName(HullStatus status) {
  switch (status) {
    case HullStatus::kOk: return "ok";
    case HullStatus::kOriginOutside: return "origin outside the hull";
    case HullStatus::kDegenerate: return "degenerate wrench set";
  }
  return "?";
}

// Qhull options: the defaults for 6-D ('C-0 Qx', merged facets, so one hyperplane per
// true facet) without output. Errors go to /dev/null; the exit code says what happened.
namespace {
char kQhullCommand[] = "qhull";
}

struct HullScratch::Impl {
  qhT qh;
  FILE* devnull = nullptr;
  std::vector<coordT> coords;
  Impl() { devnull = std::fopen("/dev/null", "w"); }
  ~Impl() {
    if (devnull) std::fclose(devnull);
  }
  // Runs Qhull; returns true when a hull was built (the caller must call Free()).
  bool Run(std::span<const Wrench> w) {
    coords.resize(w.size() * 6);
    for (std::size_t k = 0; k < w.size(); ++k)
      for (int r = 0; r < 6; ++r) coords[k * 6 + static_cast<std::size_t>(r)] = w[k](r);
    qh_zero(&qh, devnull);
    const int rc = qh_new_qhull(&qh, 6, static_cast<int>(w.size()), coords.data(), False, kQhullCommand, nullptr,
                                devnull);
    if (rc != 0) {
      Free();
      return false;
    }
    return true;
  }
  void Free() {
    int curlong = 0, totlong = 0;
    qh_freeqhull(&qh, !qh_ALL);
    qh_memfreeshort(&qh, &curlong, &totlong);
  }
};

HullScratch::HullScratch() : impl_(std::make_unique<Impl>()) {}
HullScratch::~HullScratch() = default;
HullScratch::HullScratch(HullScratch&&) noexcept = default;
HullScratch& HullScratch::operator=(HullScratch&&) noexcept = default;

void ComputeHull(std::span<const Wrench> w, std::span<const int> owner, HullScratch& scratch, WrenchHull& out) {
  out.status = HullStatus::kDegenerate;
  out.epsilon = 0.0;
  out.facets.clear();
  out.vertices = 0;
  out.facet_vertex_begin.clear();
  out.facet_vertices.clear();
  if (w.size() < 7) return;
  auto& im = scratch.impl();
  if (!im.Run(w)) return;  // flat initial simplex (rank < 6) and friends
  qhT* qh = &im.qh;
  double min_offset = std::numeric_limits<double>::infinity();
  facetT* facet;
  vertexT *vertex, **vertexp;
  FORALLfacets {
    out.facet_vertex_begin.push_back(static_cast<int>(out.facet_vertices.size()));
    HullFacet f;
    for (int r = 0; r < 6; ++r) f.normal(r) = facet->normal[r];
    f.offset = -facet->offset;  // Qhull: normal . x + offset = 0
    FOREACHvertex_(facet->vertices) {
      const int id = qh_pointid(qh, vertex->point);
      out.facet_vertices.push_back(id);
      if (!owner.empty() && id >= 0 && id < static_cast<int>(owner.size()))
        f.contacts |= std::uint64_t{1} << owner[static_cast<std::size_t>(id)];
    }
    min_offset = std::min(min_offset, f.offset);
    out.facets.push_back(f);
  }
  out.facet_vertex_begin.push_back(static_cast<int>(out.facet_vertices.size()));
  out.vertices = qh->num_vertices;
  im.Free();
  if (min_offset > kHullEpsilonTolerance) {
    out.status = HullStatus::kOk;
    out.epsilon = min_offset;
  } else {
    out.status = HullStatus::kOriginOutside;
  }
}

int RawQhullFacetCount(std::span<const Wrench> w, HullScratch& scratch) {
  auto& im = scratch.impl();
  if (w.size() < 7 || !im.Run(w)) return 0;
  const int n = im.qh.num_facets;
  im.Free();
  return n;
}

}  // namespace graspmap::pipeline
