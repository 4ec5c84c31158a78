#include "graspmap/pipeline/icr.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>

#include <fmt/format.h>

#include <Eigen/Geometry>

#include "graspmap/core/error.h"
#include "graspmap/objects/object_model.h"

namespace graspmap::pipeline {

std::string_view InclusionTestName(InclusionTest test) {
  switch (test) {
    case InclusionTest::kThesis: return "thesis";
    case InclusionTest::kStrict: return "strict";
    case InclusionTest::kSearchZone: return "search-zone";
  }
  return "?";
}
InclusionTest ParseInclusionTest(std::string_view name, std::string_view where) {
  for (const InclusionTest t : {InclusionTest::kThesis, InclusionTest::kSearchZone, InclusionTest::kStrict})
    if (name == InclusionTestName(t)) return t;
  throw Error(fmt::format("inclusion = {} in {}; need thesis, search-zone or strict", name, where));
}
std::string_view RegionGrowthName(RegionGrowth growth) {
  return growth == RegionGrowth::kBreadthFirst ? "bfs" : "all";
}

void Validate(const IcrParams& p, std::string_view where) {
  Require(std::isfinite(p.alpha) && p.alpha >= 0.0 && p.alpha <= 1.0, "alpha = {} in {}; need 0 <= alpha <= 1",
          p.alpha, where);
  Require(p.inclusion == InclusionTest::kThesis || p.inclusion == InclusionTest::kStrict ||
              p.inclusion == InclusionTest::kSearchZone,
          "inclusion = {} in {}; need thesis, search-zone or strict", static_cast<int>(p.inclusion), where);
}

ContactPoints PointsOf(const objects::PointShell& shell) {
  return ContactPoints{shell.p_O, shell.n_O, shell.s_O, shell.t_O, shell.neighbor_begin, shell.neighbors};
}

namespace {

using Plane = IcrScratch::Plane;
using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

// Largest a . w_j over the point's primitive wrenches for one plane, where
// a . w_j = x + mu (cos th_j y + sin th_j z) (+ gamma |q| for the soft finger's +- moment)
// with g = a_f + a_t x r: x = g.n, y = g.s, z = g.t, q = a_t.n / rho.
struct PlaneProjection {
  double x, y, z, q;
};

inline PlaneProjection Project(const Plane& pl, const Contact& c, const Eigen::Vector3d& r, double inv_rho) {
  const Eigen::Vector3d g = pl.a_f + pl.a_t.cross(r);
  return {g.dot(c.n_O), g.dot(c.s_O), g.dot(c.t_O), pl.a_t.dot(c.n_O) * inv_rho};
}

// cos and sin of the edge angles 2 pi j / m (eq. 3.3), per thread, rebuilt when m changes.
struct EdgeTable {
  int m = 0;
  std::array<double, kMaxConeEdges> c{}, s{};
};
inline const EdgeTable& Edges(int m) {
  thread_local EdgeTable table;
  if (table.m != m) {
    for (int j = 0; j < m; ++j) {
      table.c[static_cast<std::size_t>(j)] = std::cos(2.0 * std::numbers::pi * j / m);
      table.s[static_cast<std::size_t>(j)] = std::sin(2.0 * std::numbers::pi * j / m);
    }
    table.m = m;
  }
  return table;
}

// Alg. 2 for one plane: some primitive wrench reaches a . w >= eps_min. The best edge is
// within mu |(y, z)| cos(pi/m) and mu |(y, z)| of x, so squares decide almost every case
// without a square root; only the band between needs the edges.
inline bool PlaneHasWrenchBeyond(const PlaneProjection& v, double eps_min, const GraspParams& gp, double cos2_half_step) {
  if (gp.contact_model == ContactModel::kFrictionless) return v.x >= eps_min;
  const double base = v.x + (gp.contact_model == ContactModel::kSoftFinger ? gp.torsion_coefficient * std::abs(v.q) : 0.0);
  const double need = eps_min - base;  // what friction must add
  if (need <= 0.0) return true;
  const double reach2 = gp.mu * gp.mu * (v.y * v.y + v.z * v.z);
  const double need2 = need * need;
  if (reach2 * cos2_half_step >= need2) return true;  // every direction has an edge this close
  if (reach2 < need2) return false;                   // not even the circular cone reaches
  // In the band: the edges themselves (cheaper than the nearest edge's angle by atan2).
  const EdgeTable& edges = Edges(gp.cone_edges);
  double best = -std::numeric_limits<double>::infinity();
  for (int j = 0; j < gp.cone_edges; ++j) best = std::max(best, edges.c[static_cast<std::size_t>(j)] * v.y + edges.s[static_cast<std::size_t>(j)] * v.z);
  return gp.mu * best >= need;
}

bool ThesisTest(const Contact& c, std::span<const Plane> planes, double eps_min, const GraspParams& gp,
                int* first_plane) {
  const Eigen::Vector3d r = (c.p_O - gp.torque_reference_O) / gp.torque_scale;
  const double inv_rho = 1.0 / gp.torque_scale;
  const double chs = std::cos(std::numbers::pi / gp.cone_edges) * std::cos(std::numbers::pi / gp.cone_edges);
  const int k0 = first_plane ? *first_plane : 0;
  const int n = static_cast<int>(planes.size());
  // Start at the plane that rejected the last point: neighbours tend to fail on it too.
  for (int step = 0; step < n; ++step) {
    const int k = k0 + step < n ? k0 + step : k0 + step - n;
    if (!PlaneHasWrenchBeyond(Project(planes[static_cast<std::size_t>(k)], c, r, inv_rho), eps_min, gp, chs)) {
      if (first_plane) *first_plane = k;
      return false;
    }
  }
  return true;
}

// The float screens' view of a point: the wrenches of its n, s and t directions,
// [d; r x d] (a . w = a_f . d + a_t . (r x d)), its normal for the soft finger's moment,
// and the largest of their norms, which scales the screens' rounding bounds.
struct FloatRows {
  float n[6], s[6], t[6], normal[3];
  double max_norm;
  FloatRows(const Contact& c, const Eigen::Vector3d& r) {
    const Eigen::Vector3d* d[3] = {&c.n_O, &c.s_O, &c.t_O};
    float* out[3] = {n, s, t};
    max_norm = 0.0;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d m = r.cross(*d[k]);
      for (int i = 0; i < 3; ++i) {
        out[k][i] = static_cast<float>((*d[k])(i));
        out[k][3 + i] = static_cast<float>(m(i));
      }
      max_norm = std::max(max_norm, std::sqrt(1.0 + m.squaredNorm()));
    }
    for (int i = 0; i < 3; ++i) normal[i] = n[i];
  }
};

// For planes [0, count): flags (and counts) the planes not certain to pass Alg. 2, i.e.
// where the cone's inscribed circle (radius mu cos(pi/m)) may not reach eps_min. This
// screen runs in float, 8 lanes with AVX2, and is made conservative by `slack`, an upper
// bound of its rounding error (see ThesisTestBlocked): a plane it clears passes in exact
// arithmetic too. Flagged planes are decided in double. Branch-free so that it
// vectorises; cloned for AVX2 where the CPU has it.
__attribute__((target_clones("avx2", "default"))) int FlagUnsurePlanes(
    const float* __restrict a0, const float* __restrict a1, const float* __restrict a2, const float* __restrict a3,
    const float* __restrict a4, const float* __restrict a5, int count, const float* wn, const float* ws,
    const float* wt, const float* n, float eps_min_plus_slack, float gamma, float mu2, float c2,
    std::int32_t* __restrict flags) {
  std::int32_t unsure = 0;  // an integer sum vectorises without reassociating FP
  for (int k = 0; k < count; ++k) {
    const float x = a0[k] * wn[0] + a1[k] * wn[1] + a2[k] * wn[2] + a3[k] * wn[3] + a4[k] * wn[4] + a5[k] * wn[5];
    const float y = a0[k] * ws[0] + a1[k] * ws[1] + a2[k] * ws[2] + a3[k] * ws[3] + a4[k] * ws[4] + a5[k] * ws[5];
    const float z = a0[k] * wt[0] + a1[k] * wt[1] + a2[k] * wt[2] + a3[k] * wt[3] + a4[k] * wt[4] + a5[k] * wt[5];
    const float q = a3[k] * n[0] + a4[k] * n[1] + a5[k] * n[2];
    const float need = eps_min_plus_slack - x - gamma * std::fabs(q);
    const float reach2 = mu2 * (y * y + z * z);
    const auto flag = static_cast<std::int32_t>((need > 0.0f) & (reach2 * c2 < need * need));
    flags[k] = flag;
    unsure += flag;
  }
  return unsure;
}

// Alg. 2 over all planes for the growth loop: the plane that rejected the previous point
// first, then every plane in blocks through the float screen above, with the planes
// stored one array per normal component; flagged planes get the exact double test, so
// the decisions are those of ThesisTest (a test checks this on every point).
bool ThesisTestBlocked(const Contact& c, std::span<const Plane> planes, const std::array<std::vector<float>, 6>& cols,
                       double eps_min, const GraspParams& gp, double c2, int& first_plane) {
  const Eigen::Vector3d r = (c.p_O - gp.torque_reference_O) / gp.torque_scale;
  const double inv_rho = 1.0 / gp.torque_scale;
  const int n = static_cast<int>(planes.size());
  if (n == 0) return true;
  if (first_plane >= n) first_plane = 0;
  if (!PlaneHasWrenchBeyond(Project(planes[static_cast<std::size_t>(first_plane)], c, r, inv_rho), eps_min, gp, c2))
    return false;
  const FloatRows w(c, r);
  const float *wn = w.n, *ws = w.s, *wt = w.t, *nf = w.normal;
  const bool soft = gp.contact_model == ContactModel::kSoftFinger;
  const double mu = gp.contact_model == ContactModel::kFrictionless ? 0.0 : gp.mu;
  const double gamma = soft ? gp.torsion_coefficient * inv_rho : 0.0;
  // Rounding bound: each float dot product of a unit normal with w is off by less than
  // 1e-6 |w| (6 terms, 2^-24 each, inputs rounded too); slack covers x, mu |(y, z)| and
  // gamma |q| with a 10x margin.
  const double slack = 1e-5 * w.max_norm * (1.0 + 1.5 * mu + gamma);
  const float* a0 = cols[0].data();
  const float* a1 = cols[1].data();
  const float* a2 = cols[2].data();
  const float* a3 = cols[3].data();
  const float* a4 = cols[4].data();
  const float* a5 = cols[5].data();
  constexpr int kBlock = 16;
  for (int k0 = 0; k0 < n; k0 += kBlock) {
    const int k1 = std::min(n, k0 + kBlock);
    std::int32_t flags[kBlock];
    if (FlagUnsurePlanes(a0 + k0, a1 + k0, a2 + k0, a3 + k0, a4 + k0, a5 + k0, k1 - k0, wn, ws, wt, nf,
                         static_cast<float>(eps_min + slack), static_cast<float>(gamma), static_cast<float>(mu * mu),
                         static_cast<float>(c2), flags) == 0)
      continue;  // every plane of the block passes
    // The flagged planes fail, or lie in the band where the nearest edge decides: check
    // them exactly, and remember a failing plane for the next point.
    for (int k = k0; k < k1; ++k)
      if (flags[k - k0] && !PlaneHasWrenchBeyond(Project(planes[static_cast<std::size_t>(k)], c, r, inv_rho), eps_min, gp, c2)) {
        first_plane = k;
        return false;
      }
  }
  return true;
}

bool StrictTest(const Contact& c, std::span<const Plane> planes, double eps_min, const GraspParams& gp) {
  const Eigen::Vector3d r = (c.p_O - gp.torque_reference_O) / gp.torque_scale;
  const double inv_rho = 1.0 / gp.torque_scale;
  const int m = gp.contact_model == ContactModel::kFrictionless ? 1 : gp.cone_edges;
  const int signs = gp.contact_model == ContactModel::kSoftFinger ? 2 : 1;
  const double mu = gp.contact_model == ContactModel::kFrictionless ? 0.0 : gp.mu;
  for (int j = 0; j < m; ++j) {
    const double a = 2.0 * std::numbers::pi * j / m;
    const double cj = mu * std::cos(a), sj = mu * std::sin(a);
    for (int sg = 0; sg < signs; ++sg) {
      const double torsion = signs == 2 ? (sg == 0 ? 1.0 : -1.0) * gp.torsion_coefficient : 0.0;
      bool all = true;
      for (const auto& pl : planes) {
        const PlaneProjection v = Project(pl, c, r, inv_rho);
        if (v.x + cj * v.y + sj * v.z + torsion * v.q < eps_min) {
          all = false;
          break;
        }
      }
      if (all) return true;
    }
  }
  return false;
}


struct WrenchMask {
  std::uint64_t lo = 0, hi = 0;  // bit j: primitive wrench j is beyond the plane
};

// The primitive wrenches of a point beyond one shifted plane (a . w_j >= eps_min), as a
// mask: bit j for edge j, bit m + j for edge j with the negative torsion moment (soft
// finger). Bounds first: x -+ mu |(y, z)| brackets every edge's value.
inline WrenchMask PlaneMask(const PlaneProjection& v, double eps_min, const GraspParams& gp) {
  WrenchMask out;
  if (gp.contact_model == ContactModel::kFrictionless) {
    out.lo = v.x >= eps_min ? 1u : 0u;
    return out;
  }
  const int m = gp.cone_edges;
  const bool soft = gp.contact_model == ContactModel::kSoftFinger;
  const double reach = gp.mu * std::sqrt(v.y * v.y + v.z * v.z);
  const double torsion = soft ? gp.torsion_coefficient * std::abs(v.q) : 0.0;
  if (v.x + reach + torsion < eps_min) return out;  // no wrench gets there
  const EdgeTable& edges = Edges(m);
  auto set = [&](int bit) {
    if (bit < 64) out.lo |= std::uint64_t{1} << bit;
    else out.hi |= std::uint64_t{1} << (bit - 64);
  };
  const bool all_plain = v.x - reach - torsion >= eps_min;
  for (int j = 0; j < m; ++j) {
    const double e = all_plain ? 0.0
                               : v.x + gp.mu * (edges.c[static_cast<std::size_t>(j)] * v.y +
                                                edges.s[static_cast<std::size_t>(j)] * v.z);
    if (!soft) {
      if (all_plain || e >= eps_min) set(j);
    } else {
      const double t = gp.torsion_coefficient * v.q;
      if (all_plain || e + t >= eps_min) set(j);
      if (all_plain || e - t >= eps_min) set(m + j);
    }
  }
  return out;
}

// The hull's facets at each vertex, as CSR over the wrenches (counting sort; once per
// hull): vertex_facets[vertex_facet_begin[v] .. vertex_facet_begin[v + 1]).
void BuildVertexFacets(const WrenchHull& hull, int num_wrenches, IcrScratch& sc) {
  auto& begin = sc.vertex_facet_begin;
  begin.assign(static_cast<std::size_t>(num_wrenches) + 1, 0);
  for (const int v : hull.facet_vertices)
    if (v >= 0 && v < num_wrenches) ++begin[static_cast<std::size_t>(v) + 1];
  for (int v = 0; v < num_wrenches; ++v) begin[static_cast<std::size_t>(v) + 1] += begin[static_cast<std::size_t>(v)];
  sc.vertex_facets.resize(static_cast<std::size_t>(begin.back()));
  sc.zone_count.assign(begin.begin(), begin.end() - 1);  // write positions
  for (std::size_t f = 0; f + 1 < hull.facet_vertex_begin.size(); ++f)
    for (int e = hull.facet_vertex_begin[f]; e < hull.facet_vertex_begin[f + 1]; ++e) {
      const int v = hull.facet_vertices[static_cast<std::size_t>(e)];
      if (v >= 0 && v < num_wrenches) sc.vertex_facets[static_cast<std::size_t>(sc.zone_count[static_cast<std::size_t>(v)]++)] = static_cast<int>(f);
    }
}

// Zones of finger i: one per primitive wrench of g_i (wrenches [i k, (i + 1) k)) that is
// a hull vertex, holding the planes of the facets at that vertex as indices into K_i
// (local_of_facet maps a hull facet to its K_i index); then the float columns of the
// screen below.
void BuildZones(int finger, int wrenches_per_contact, IcrScratch& sc) {
  sc.zone_begin.clear();
  sc.zone_planes.clear();
  for (int v = finger * wrenches_per_contact; v < (finger + 1) * wrenches_per_contact; ++v) {
    const int b = sc.vertex_facet_begin[static_cast<std::size_t>(v)], e = sc.vertex_facet_begin[static_cast<std::size_t>(v) + 1];
    if (b == e) continue;
    sc.zone_begin.push_back(static_cast<int>(sc.zone_planes.size()));
    for (int k = b; k < e; ++k)
      sc.zone_planes.push_back(sc.local_of_facet[static_cast<std::size_t>(sc.vertex_facets[static_cast<std::size_t>(k)])]);
  }
  sc.zone_begin.push_back(static_cast<int>(sc.zone_planes.size()));

  const int zones = static_cast<int>(sc.zone_begin.size()) - 1;
  sc.zone_column_begin.assign(1, 0);
  for (int z = 0; z < zones; ++z) {
    const int size = sc.zone_begin[static_cast<std::size_t>(z) + 1] - sc.zone_begin[static_cast<std::size_t>(z)];
    sc.zone_column_begin.push_back(sc.zone_column_begin.back() + (size + 7) / 8 * 8);
  }
  for (int r = 0; r < 6; ++r) {
    auto& col = sc.zone_columns[static_cast<std::size_t>(r)];
    col.resize(static_cast<std::size_t>(sc.zone_column_begin.back()));
    for (int z = 0; z < zones; ++z) {
      const int b = sc.zone_begin[static_cast<std::size_t>(z)], e = sc.zone_begin[static_cast<std::size_t>(z) + 1];
      for (int k = sc.zone_column_begin[static_cast<std::size_t>(z)], j = b; k < sc.zone_column_begin[static_cast<std::size_t>(z) + 1]; ++k) {
        const Plane& pl = sc.planes[static_cast<std::size_t>(sc.zone_planes[static_cast<std::size_t>(std::min(j, e - 1))])];
        col[static_cast<std::size_t>(k)] = static_cast<float>(r < 3 ? pl.a_f(r) : pl.a_t(r - 3));
        ++j;
      }
    }
  }
  sc.zone_values.resize(4 * static_cast<std::size_t>(std::max(8, sc.zone_column_begin.back())));
}

// 8 floats, GCC's vector extension; used only inside ZoneBest (its clones pick the ISA),
// so no V8 crosses a function boundary.
using V8 = float __attribute__((vector_size(32)));
#define GRASPMAP_LOAD8(dst, p) std::memcpy(&(dst), (p), sizeof(V8))

// The float screen of one zone (count entries, a multiple of 8): max over the point's
// primitive wrenches of their smallest a . w over the zone's planes, stopping early once
// it reaches `enough`. Edge j's wrench has a . w = x + cj y + sj z (+- gamma q), with
// cj, sj = mu cos, mu sin of its angle. Cloned for AVX2 where the CPU has it.
__attribute__((target_clones("avx2", "default"))) float ZoneBest(
    const float* __restrict a0, const float* __restrict a1, const float* __restrict a2, const float* __restrict a3,
    const float* __restrict a4, const float* __restrict a5, int count, const float* wn, const float* ws,
    const float* wt, const float* n, const float* cj, const float* sj, int edges, float gamma, bool soft,
    float enough, float* __restrict values) {
  float* X = values;
  float* Y = values + count;
  float* Z = values + 2 * count;
  float* Q = values + 3 * count;
  for (int k = 0; k < count; k += 8) {
    V8 b0, b1, b2, b3, b4, b5;
    GRASPMAP_LOAD8(b0, a0 + k);
    GRASPMAP_LOAD8(b1, a1 + k);
    GRASPMAP_LOAD8(b2, a2 + k);
    GRASPMAP_LOAD8(b3, a3 + k);
    GRASPMAP_LOAD8(b4, a4 + k);
    GRASPMAP_LOAD8(b5, a5 + k);
    const V8 x = b0 * wn[0] + b1 * wn[1] + b2 * wn[2] + b3 * wn[3] + b4 * wn[4] + b5 * wn[5];
    const V8 y = b0 * ws[0] + b1 * ws[1] + b2 * ws[2] + b3 * ws[3] + b4 * ws[4] + b5 * ws[5];
    const V8 z = b0 * wt[0] + b1 * wt[1] + b2 * wt[2] + b3 * wt[3] + b4 * wt[4] + b5 * wt[5];
    std::memcpy(X + k, &x, sizeof x);
    std::memcpy(Y + k, &y, sizeof y);
    std::memcpy(Z + k, &z, sizeof z);
    if (soft) {
      const V8 q = (b3 * n[0] + b4 * n[1] + b5 * n[2]) * gamma;
      std::memcpy(Q + k, &q, sizeof q);
    }
  }
  float best = -std::numeric_limits<float>::infinity();
  const float big = std::numeric_limits<float>::infinity();
  for (int j = 0; j < edges; ++j) {
    const float c = cj[j], s = sj[j];
    V8 lo = {big, big, big, big, big, big, big, big}, lo_minus = lo;
    for (int k = 0; k < count; k += 8) {
      V8 vx, vy, vz;
      GRASPMAP_LOAD8(vx, X + k);
      GRASPMAP_LOAD8(vy, Y + k);
      GRASPMAP_LOAD8(vz, Z + k);
      const V8 v = vx + c * vy + s * vz;
      if (soft) {
        V8 q;
        GRASPMAP_LOAD8(q, Q + k);
        const V8 plus = v + q, minus = v - q;
        lo = plus < lo ? plus : lo;
        lo_minus = minus < lo_minus ? minus : lo_minus;
      } else {
        lo = v < lo ? v : lo;
      }
    }
    float m = lo[0], m_minus = lo_minus[0];
    for (int l = 1; l < 8; ++l) {
      m = std::min(m, lo[l]);
      m_minus = std::min(m_minus, lo_minus[l]);
    }
    best = std::max(best, soft ? std::max(m, m_minus) : m);
    if (best >= enough) return best;
  }
  return best;
}
#undef GRASPMAP_LOAD8

// One zone in double (the screen's band): some primitive wrench beyond all its planes.
bool ZonePassesExactly(const Contact& c, std::span<const Plane> planes, std::span<const int> zone_begin,
                       std::span<const int> zone_planes, int z, double eps_min, const GraspParams& gp) {
  const Eigen::Vector3d r = (c.p_O - gp.torque_reference_O) / gp.torque_scale;
  const double inv_rho = 1.0 / gp.torque_scale;
  WrenchMask acc{~std::uint64_t{0}, ~std::uint64_t{0}};
  for (int e = zone_begin[static_cast<std::size_t>(z)]; e < zone_begin[static_cast<std::size_t>(z) + 1]; ++e) {
    const WrenchMask m = PlaneMask(
        Project(planes[static_cast<std::size_t>(zone_planes[static_cast<std::size_t>(e)])], c, r, inv_rho), eps_min, gp);
    acc.lo &= m.lo;
    acc.hi &= m.hi;
    if ((acc.lo | acc.hi) == 0) return false;
  }
  return true;
}

// The search-zone test for the growth loop: each zone through the float screen, the zone
// that rejected the previous point first; a zone in the screen's band is decided in
// double, so the decisions are those of ZonePassesExactly on every zone (a test checks
// this against a plain statement of the condition).
bool SearchZoneTestBlocked(const Contact& c, const IcrScratch& sc, std::span<float> values, double eps_min,
                           const GraspParams& gp, int& first_zone) {
  const int zones = static_cast<int>(sc.zone_begin.size()) - 1;
  if (zones <= 0) return true;
  if (first_zone >= zones) first_zone = 0;
  const Eigen::Vector3d r = (c.p_O - gp.torque_reference_O) / gp.torque_scale;
  const double inv_rho = 1.0 / gp.torque_scale;
  const FloatRows w(c, r);
  const float *wn = w.n, *ws = w.s, *wt = w.t, *nf = w.normal;
  const bool frictionless = gp.contact_model == ContactModel::kFrictionless;
  const bool soft = gp.contact_model == ContactModel::kSoftFinger;
  const double mu = frictionless ? 0.0 : gp.mu;
  const double gamma = soft ? gp.torsion_coefficient * inv_rho : 0.0;
  const int edges = frictionless ? 1 : gp.cone_edges;
  float cj[kMaxConeEdges], sj[kMaxConeEdges];
  const EdgeTable& table = Edges(gp.cone_edges);
  for (int j = 0; j < edges; ++j) {
    cj[j] = static_cast<float>(mu * table.c[static_cast<std::size_t>(j)]);
    sj[j] = static_cast<float>(mu * table.s[static_cast<std::size_t>(j)]);
  }
  // Rounding bound as in ThesisTestBlocked, with |cj|, |sj| <= mu each.
  const double slack = 1e-5 * w.max_norm * (1.0 + 2.0 * mu + gamma);
  const float hi = static_cast<float>(eps_min + slack), lo = static_cast<float>(eps_min - slack);
  for (int step = 0; step < zones; ++step) {
    const int z = first_zone + step < zones ? first_zone + step : first_zone + step - zones;
    const int b = sc.zone_column_begin[static_cast<std::size_t>(z)];
    const int count = sc.zone_column_begin[static_cast<std::size_t>(z) + 1] - b;
    const auto col = [&](int r_) { return sc.zone_columns[static_cast<std::size_t>(r_)].data() + b; };
    const float best = ZoneBest(col(0), col(1), col(2), col(3), col(4), col(5), count, wn, ws, wt, nf, cj, sj, edges,
                                static_cast<float>(gamma), soft, hi, values.data());
    if (best >= hi) continue;
    if (best < lo || !ZonePassesExactly(c, sc.planes, sc.zone_begin, sc.zone_planes, z, eps_min, gp)) {
      first_zone = z;
      return false;
    }
  }
  return true;
}
}  // namespace

bool PassesSearchZoneTest(const Contact& contact, std::span<const Plane> planes, std::span<const int> zone_begin,
                          std::span<const int> zone_planes, double epsilon_min, const GraspParams& grasp) {
  for (int z = 0; z + 1 < static_cast<int>(zone_begin.size()); ++z)
    if (!ZonePassesExactly(contact, planes, zone_begin, zone_planes, z, epsilon_min, grasp)) return false;
  return true;
}

bool PassesInclusionTest(const Contact& contact, std::span<const Plane> planes, double epsilon_min,
                         const GraspParams& grasp, InclusionTest test) {
  Require(test != InclusionTest::kSearchZone, "PassesInclusionTest: the search-zone test needs zones");
  return test == InclusionTest::kThesis ? ThesisTest(contact, planes, epsilon_min, grasp, nullptr)
                                        : StrictTest(contact, planes, epsilon_min, grasp);
}

void ComputeIcr(const ContactPoints& pts, std::span<const int> initial, const GraspParams& gp, const IcrParams& params,
                IcrScratch& sc, IcrResult& out, std::span<const std::span<const std::uint8_t>> allowed,
                std::span<const Contact> fixed) {
  const int n = static_cast<int>(initial.size());
  const int nfix = static_cast<int>(fixed.size());
  const int num_points = static_cast<int>(pts.size());
  Require(n + nfix >= 1 && n + nfix <= kMaxContacts, "{} initial and {} fixed contacts; need 1..{} in all", n, nfix,
          kMaxContacts);
  Require(allowed.empty() || static_cast<int>(allowed.size()) == n, "{} reachability masks for {} fingers",
          allowed.size(), n);
  for (int i = 0; i < n; ++i) {
    const int g = initial[static_cast<std::size_t>(i)];
    Require(g >= 0 && g < num_points, "initial contact {} = {} is out of range 0..{}", i, g, num_points - 1);
    Require(allowed.empty() || allowed[static_cast<std::size_t>(i)][static_cast<std::size_t>(g)] != 0,
            "initial contact {} = {} is not in finger {}'s allowed set", i, g, i);
  }
  out.regions.resize(static_cast<std::size_t>(n));
  for (auto& r : out.regions) r.clear();
  out.epsilon = out.epsilon_min = 0.0;
  out.facets = 0;
  out.tested_points = 0;
  out.hull_seconds = out.setup_seconds = out.growth_seconds = 0.0;

  // Alg. 1 lines 1-2: W_init and its hull.
  const auto t0 = Clock::now();
  const int k = PrimitiveWrenchCount(gp);
  sc.wrenches.resize(static_cast<std::size_t>((n + nfix) * k));
  sc.owner.resize(sc.wrenches.size());
  for (int i = 0; i < n + nfix; ++i) {
    PrimitiveWrenches(i < n ? pts.contact(initial[static_cast<std::size_t>(i)]) : fixed[static_cast<std::size_t>(i - n)], gp,
                      std::span<Wrench>(sc.wrenches).subspan(static_cast<std::size_t>(i * k), static_cast<std::size_t>(k)));
    for (int j = 0; j < k; ++j) sc.owner[static_cast<std::size_t>(i * k + j)] = i;
  }
  ComputeHull(sc.wrenches, sc.owner, sc.hull_scratch, sc.hull);
  const auto t1 = Clock::now();
  out.hull_seconds = Seconds(t0, t1);
  out.facets = static_cast<int>(sc.hull.facets.size());
  if (sc.hull.status != HullStatus::kOk) {
    out.status = IcrStatus::kNotForceClosure;
    return;
  }
  out.status = IcrStatus::kOk;
  out.epsilon = sc.hull.epsilon;
  out.epsilon_min = params.alpha * sc.hull.epsilon;
  const double threshold = std::max(out.epsilon_min, kInclusionFloor);  // alpha = 0: strictly beyond
  if (sc.mark.size() != static_cast<std::size_t>(num_points)) {
    sc.mark.assign(static_cast<std::size_t>(num_points), 0);
    sc.stamp = 0;
  }

  if (n == 0) return;
  if (params.inclusion == InclusionTest::kSearchZone) {
    const auto tv = Clock::now();
    BuildVertexFacets(sc.hull, (n + nfix) * k, sc);
    out.setup_seconds += Seconds(tv, Clock::now());
  }
  for (int i = 0; i < n; ++i) {
    // Alg. 1 lines 4-5: K_i, then shifted to be tangent to the eps_min ball (the offset
    // becomes eps_min; the normal is unchanged).
    const auto ts = Clock::now();
    sc.planes.clear();
    const std::uint64_t bit = std::uint64_t{1} << i;
    sc.local_of_facet.resize(sc.hull.facets.size());
    for (std::size_t fi = 0; fi < sc.hull.facets.size(); ++fi) {
      const auto& f = sc.hull.facets[fi];
      sc.local_of_facet[fi] = (f.contacts & bit) ? static_cast<int>(sc.planes.size()) : -1;
      if (f.contacts & bit) sc.planes.push_back(Plane{f.normal.head<3>(), f.normal.tail<3>()});
    }
    for (int r = 0; r < 6 && params.inclusion == InclusionTest::kThesis; ++r) {
      auto& col = sc.plane_columns[static_cast<std::size_t>(r)];
      col.resize(sc.planes.size());
      for (std::size_t k = 0; k < sc.planes.size(); ++k)
        col[k] = static_cast<float>(r < 3 ? sc.planes[k].a_f(r) : sc.planes[k].a_t(r - 3));
    }
    if (params.inclusion == InclusionTest::kSearchZone) BuildZones(i, k, sc);
    const auto tg = Clock::now();
    out.setup_seconds += Seconds(ts, tg);

    if (++sc.stamp == 0) {  // wrapped: clear the marks once
      std::fill(sc.mark.begin(), sc.mark.end(), 0u);
      sc.stamp = 1;
    }
    const std::uint32_t stamp = sc.stamp;
    auto& region = out.regions[static_cast<std::size_t>(i)];
    const std::uint8_t* mask = allowed.empty() ? nullptr : allowed[static_cast<std::size_t>(i)].data();
    const int g = initial[static_cast<std::size_t>(i)];
    int first_plane = 0;
    const double cos2_half_step = std::cos(std::numbers::pi / gp.cone_edges) * std::cos(std::numbers::pi / gp.cone_edges);
    auto test = [&](int p) {
      ++out.tested_points;
      switch (params.inclusion) {
        case InclusionTest::kThesis:
          return ThesisTestBlocked(pts.contact(p), sc.planes, sc.plane_columns, threshold, gp, cos2_half_step,
                                   first_plane);
        case InclusionTest::kSearchZone:
          return SearchZoneTestBlocked(pts.contact(p), sc, sc.zone_values, threshold, gp, first_plane);
        case InclusionTest::kStrict: break;
      }
      return StrictTest(pts.contact(p), sc.planes, threshold, gp);
    };
    // g_i belongs to ICR_i by construction (its wrenches span the planes of K_i).
    region.push_back(g);
    sc.mark[static_cast<std::size_t>(g)] = stamp;
    if (params.growth == RegionGrowth::kAll) {
      for (int p = 0; p < num_points; ++p)
        if (p != g && (!mask || mask[p]) && test(p)) region.push_back(p);
    } else {
      // Alg. 1 lines 6-16: breadth-first growth; a point is marked when enqueued.
      sc.queue.clear();
      sc.queue.push_back(g);
      for (std::size_t head = 0; head < sc.queue.size(); ++head) {
        const int pt = sc.queue[head];
        if (pt != g) {
          if (!test(pt)) continue;
          region.push_back(pt);
        }
        for (int e = pts.neighbor_begin[static_cast<std::size_t>(pt)]; e < pts.neighbor_begin[static_cast<std::size_t>(pt) + 1]; ++e) {
          const int v = pts.neighbors[static_cast<std::size_t>(e)];
          if (sc.mark[static_cast<std::size_t>(v)] == stamp || (mask && !mask[v])) continue;
          sc.mark[static_cast<std::size_t>(v)] = stamp;
          sc.queue.push_back(v);
        }
      }
    }
    out.growth_seconds += Seconds(tg, Clock::now());
  }
}

}  // namespace graspmap::pipeline
