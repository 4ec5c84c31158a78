#include "graspmap/pipeline/hull.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

extern "C" {
#include <libqhull_r/qhull_ra.h>
}

namespace graspmap::pipeline {

// Qhull options. Fast path 'Q0': no merging, so a true facet comes out as several
// simplicial pieces with equal normals, regrouped below; about half the time of the 6-D
// defaults ('C-0 Qx', merged facets), which are the fallback when Q0 reports a precision
// error. Errors go to /dev/null; the exit code says what happened.
namespace {
char kQhullFast[] = "qhull Q0";
char kQhullDefault[] = "qhull";

// Pieces of one facet: adjacent, normals within kHullRegroupTolerance, offsets within
// it relative to max(1, |offset|). The merged facets' normals agree with the regrouped
// ones to about 1e-9 (a test checks facets, vertices and epsilon against the defaults).
constexpr double kHullRegroupTolerance = 1e-9;
}

struct HullScratch::Impl {
  qhT qh;
  FILE* devnull = nullptr;
  std::vector<coordT> coords;
  // Regrouping of Q0's pieces: dense index per Qhull facet id, union-find parent, group
  // per piece, pieces sorted by group, and a per-wrench stamp for the vertex union.
  std::vector<int> dense, parent, group, order, group_begin;
  std::vector<std::uint32_t> vertex_stamp;
  std::vector<facetT*> pieces;
  int Find(int a) {
    while (parent[static_cast<std::size_t>(a)] != a) a = parent[static_cast<std::size_t>(a)] = parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(a)])];
    return a;
  }
  Impl() { devnull = std::fopen("/dev/null", "w"); }
  ~Impl() {
    if (devnull) std::fclose(devnull);
  }
  // Runs Qhull; returns true when a hull was built (the caller must call Free()).
  bool Run(std::span<const Wrench> w, char* command = kQhullDefault) {
    coords.resize(w.size() * 6);
    for (std::size_t k = 0; k < w.size(); ++k)
      for (int r = 0; r < 6; ++r) coords[k * 6 + static_cast<std::size_t>(r)] = w[k](r);
    qh_zero(&qh, devnull);
    const int rc = qh_new_qhull(&qh, 6, static_cast<int>(w.size()), coords.data(), False, command, nullptr, devnull);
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

void ComputeHull(std::span<const Wrench> w, std::span<const int> owner, HullScratch& scratch, WrenchHull& out,
                 HullMethod method) {
  out.status = HullStatus::kDegenerate;
  out.epsilon = 0.0;
  out.facets.clear();
  out.vertices = 0;
  out.facet_vertex_begin.clear();
  out.facet_vertices.clear();
  if (w.size() < 7) return;
  auto& im = scratch.impl();
  const bool fast = method == HullMethod::kFast && im.Run(w, kQhullFast);
  if (!fast && !im.Run(w, kQhullDefault)) return;  // flat initial simplex (rank < 6) and friends
  qhT* qh = &im.qh;
  facetT *facet, *neighbor, **neighborp;
  vertexT *vertex, **vertexp;
  // Pieces: every facet (Q0) or every merged facet (defaults); groups by union-find over
  // adjacent pieces of one hyperplane (each facet its own group under the defaults).
  im.pieces.clear();
  im.dense.assign(qh->facet_id + 1, -1);
  FORALLfacets {
    im.dense[facet->id] = static_cast<int>(im.pieces.size());
    im.pieces.push_back(facet);
  }
  const int np = static_cast<int>(im.pieces.size());
  im.parent.resize(static_cast<std::size_t>(np));
  for (int k = 0; k < np; ++k) im.parent[static_cast<std::size_t>(k)] = k;
  if (fast) {
    for (int k = 0; k < np; ++k) {
      facet = im.pieces[static_cast<std::size_t>(k)];
      FOREACHneighbor_(facet) {
        const int j = neighbor->id < im.dense.size() ? im.dense[neighbor->id] : -1;
        if (j <= k) continue;
        double d2 = 0.0;
        for (int r = 0; r < 6; ++r) d2 += (facet->normal[r] - neighbor->normal[r]) * (facet->normal[r] - neighbor->normal[r]);
        const double tol_off = kHullRegroupTolerance * std::max(1.0, std::abs(facet->offset));
        if (d2 < kHullRegroupTolerance * kHullRegroupTolerance && std::abs(facet->offset - neighbor->offset) < tol_off) {
          const int a = im.Find(k), b = im.Find(j);
          if (a != b) im.parent[static_cast<std::size_t>(std::max(a, b))] = std::min(a, b);
        }
      }
    }
  }
  // Groups in order of their first piece; pieces sorted by group (counting sort).
  im.group.assign(static_cast<std::size_t>(np), -1);
  int groups = 0;
  for (int k = 0; k < np; ++k) {
    const int root = im.Find(k);
    if (im.group[static_cast<std::size_t>(root)] < 0) im.group[static_cast<std::size_t>(root)] = groups++;
    im.group[static_cast<std::size_t>(k)] = im.group[static_cast<std::size_t>(root)];
  }
  im.group_begin.assign(static_cast<std::size_t>(groups) + 1, 0);
  for (int k = 0; k < np; ++k) ++im.group_begin[static_cast<std::size_t>(im.group[static_cast<std::size_t>(k)]) + 1];
  for (int g = 0; g < groups; ++g) im.group_begin[static_cast<std::size_t>(g) + 1] += im.group_begin[static_cast<std::size_t>(g)];
  im.order.resize(static_cast<std::size_t>(np));
  {
    std::vector<int>& pos = im.parent;  // reused as write positions
    for (int g = 0; g < groups; ++g) pos[static_cast<std::size_t>(g)] = im.group_begin[static_cast<std::size_t>(g)];
    for (int k = 0; k < np; ++k) im.order[static_cast<std::size_t>(pos[static_cast<std::size_t>(im.group[static_cast<std::size_t>(k)])]++)] = k;
  }
  // One facet per group: the first piece's normal, the smallest offset, the union of the
  // pieces' vertices (each once, by a stamp per wrench).
  im.vertex_stamp.resize(w.size());
  std::fill(im.vertex_stamp.begin(), im.vertex_stamp.end(), 0u);
  double min_offset = std::numeric_limits<double>::infinity();
  out.facets.resize(static_cast<std::size_t>(groups));
  for (int g = 0; g < groups; ++g) {
    HullFacet& f = out.facets[static_cast<std::size_t>(g)];
    f = HullFacet{};
    out.facet_vertex_begin.push_back(static_cast<int>(out.facet_vertices.size()));
    const facetT* first = im.pieces[static_cast<std::size_t>(im.order[static_cast<std::size_t>(im.group_begin[static_cast<std::size_t>(g)])])];
    for (int r = 0; r < 6; ++r) f.normal(r) = first->normal[r];
    f.offset = std::numeric_limits<double>::infinity();
    for (int e = im.group_begin[static_cast<std::size_t>(g)]; e < im.group_begin[static_cast<std::size_t>(g) + 1]; ++e) {
      facet = im.pieces[static_cast<std::size_t>(im.order[static_cast<std::size_t>(e)])];
      f.offset = std::min(f.offset, -facet->offset);  // Qhull: normal . x + offset = 0
      FOREACHvertex_(facet->vertices) {
        const int id = qh_pointid(qh, vertex->point);
        if (id < 0 || id >= static_cast<int>(w.size()) || im.vertex_stamp[static_cast<std::size_t>(id)] == static_cast<std::uint32_t>(g) + 1) continue;
        im.vertex_stamp[static_cast<std::size_t>(id)] = static_cast<std::uint32_t>(g) + 1;
        out.facet_vertices.push_back(id);
        if (!owner.empty() && id < static_cast<int>(owner.size()))
          f.contacts |= std::uint64_t{1} << owner[static_cast<std::size_t>(id)];
      }
    }
    min_offset = std::min(min_offset, f.offset);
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
