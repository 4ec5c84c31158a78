#pragma once
// Independent Contact Regions (thesis 3.3, Alg. 1). From an initial force-closure grasp,
// each finger's region grows over the point set's neighbour graph; a point joins region
// i when it passes an inclusion test against the hyperplanes K_i of CH(W_init) that hold
// a primitive wrench of g_i, shifted to be tangent to the ball of radius
// eps_min = alpha * eps. Three tests (pipeline/README.md, "ICR inclusion"): the thesis's
// Alg. 2, the search-zone test of Roa and Suarez (2009), and a strict one. Growth can be
// restricted to a mask per finger, which the single-pose planner uses for reachable ICRs
// (Alg. 4).
#include <array>
#include <cstdint>
#include <span>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "graspmap/pipeline/grasp.h"
#include "graspmap/pipeline/hull.h"

namespace graspmap::objects {
struct PointShell;
}

namespace graspmap::pipeline {

enum class InclusionTest {
  kThesis,  // Alg. 2: for every shifted hyperplane some primitive wrench is on its far side
  kStrict,  // one primitive wrench is on the far side of all shifted hyperplanes at once
  // Roa and Suarez (2009): for every primitive wrench of g_i that is a vertex of the
  // hull, one primitive wrench of the point is on the far side of all shifted facets at
  // that vertex (its search zone). Every pick of one point per region is then force
  // closure with epsilon >= eps_min (in exact arithmetic; README gives the proof).
  kSearchZone,
};
enum class RegionGrowth {
  kBreadthFirst,  // Alg. 1: breadth-first from g_i over the neighbour graph
  kAll,           // test every (allowed) point, connected or not
};
// "thesis", "strict", "search-zone".
std::string_view InclusionTestName(InclusionTest test);
// The inverse; throws Error "inclusion = X in WHERE; need thesis, search-zone or strict".
InclusionTest ParseInclusionTest(std::string_view name, std::string_view where);
std::string_view RegionGrowthName(RegionGrowth growth);

struct IcrParams {
  // eps_min = alpha * eps, 0 <= alpha <= 1. alpha = 0 asks for force closure only: the
  // shifted planes then pass through the origin and a wrench must lie strictly beyond
  // them (by kInclusionFloor), so a pick's hull still holds the origin in its interior.
  double alpha = 0.5;
  // The default is chosen by bench/measure_icr_soundness (pipeline/README.md).
  InclusionTest inclusion = InclusionTest::kSearchZone;
  RegionGrowth growth = RegionGrowth::kBreadthFirst;
};
void Validate(const IcrParams& params, std::string_view where = "ICR parameters");

// Candidate contact points: positions, inward unit normals and tangents (n = s x t), and
// a symmetric neighbour graph in CSR form. Views only; the owner keeps the data.
// The smallest margin a primitive wrench must have beyond a shifted plane: twice the
// hull's force-closure tolerance, so that alpha = 0 regions still give force closure.
inline constexpr double kInclusionFloor = 2.0 * kHullEpsilonTolerance;

struct ContactPoints {
  std::span<const Eigen::Vector3d> p_O, n_O, s_O, t_O;
  std::span<const int> neighbor_begin;  // size() + 1 entries
  std::span<const int> neighbors;
  std::size_t size() const { return p_O.size(); }
  Contact contact(int i) const {
    const auto k = static_cast<std::size_t>(i);
    return Contact{p_O[k], n_O[k], s_O[k], t_O[k]};
  }
};
ContactPoints PointsOf(const objects::PointShell& shell);

enum class IcrStatus {
  kOk,
  kNotForceClosure,  // the initial grasp is not force closure
};

struct IcrResult {
  IcrStatus status = IcrStatus::kNotForceClosure;
  double epsilon = 0.0;
  double epsilon_min = 0.0;
  int facets = 0;
  std::vector<std::vector<int>> regions;  // per finger, point indices; the initial point first
  // Wall time of the three phases (s).
  double hull_seconds = 0.0;
  double setup_seconds = 0.0;
  double growth_seconds = 0.0;
  int tested_points = 0;  // inclusion tests run, all fingers
};

// Per-thread buffers; reused across calls without allocating once warm.
struct IcrScratch {
  HullScratch hull_scratch;
  WrenchHull hull;
  std::vector<Wrench> wrenches;
  std::vector<int> owner;
  struct Plane {
    Eigen::Vector3d a_f;  // force part of the facet normal
    Eigen::Vector3d a_t;  // torque part
  };
  std::vector<Plane> planes;  // K_i of the finger being grown
  std::array<std::vector<float>, 6> plane_columns;  // the same normals, one float array per component
  // Search zones of the finger being grown: zone z holds the planes (indices into
  // planes) zone_planes[zone_begin[z] .. zone_begin[z + 1]).
  std::vector<int> zone_begin;
  std::vector<int> zone_planes;
  std::vector<int> vertex_facet_begin, vertex_facets;  // hull facets at each wrench (CSR)
  std::vector<int> local_of_facet;  // hull facet -> index in planes, or -1
  std::vector<int> zone_count;      // counting-sort positions
  // The zones' planes again as float columns, zone by zone, each zone padded to a multiple
  // of 8 entries by repeating its last plane (which leaves a minimum unchanged): zone z is
  // entries [zone_column_begin[z], zone_column_begin[z + 1]).
  std::array<std::vector<float>, 6> zone_columns;
  std::vector<int> zone_column_begin;
  std::vector<float> zone_values;  // per point: x, y, z, q of one zone's entries
  std::vector<std::uint32_t> mark;
  std::uint32_t stamp = 0;
  std::vector<int> queue;
};

// allowed: empty (every point may join), or one mask per finger over the points, nonzero
// for candidates. initial[i] must be allowed for finger i. fixed: further contacts of the
// grasp that are not points of the set (those of closing fingers, closing.h): they enter
// W_init and its hull, and their regions are themselves, so regions holds one region per
// initial contact only. With no initial contact, only the hull and epsilon are computed.
void ComputeIcr(const ContactPoints& points, std::span<const int> initial, const GraspParams& grasp,
                const IcrParams& params, IcrScratch& scratch, IcrResult& out,
                std::span<const std::span<const std::uint8_t>> allowed = {}, std::span<const Contact> fixed = {});

// The inclusion test of one point against a hyperplane set, exposed for tests: true when
// the point's primitive wrenches pass (Alg. 2, or the strict variant).
// kThesis and kStrict only (the search-zone test needs the zones: see below).
bool PassesInclusionTest(const Contact& contact, std::span<const IcrScratch::Plane> planes, double epsilon_min,
                         const GraspParams& grasp, InclusionTest test);
// The search-zone test of one point, exposed for tests: zone z is the plane set
// zone_planes[zone_begin[z] .. zone_begin[z + 1]) (indices into planes).
bool PassesSearchZoneTest(const Contact& contact, std::span<const IcrScratch::Plane> planes,
                          std::span<const int> zone_begin, std::span<const int> zone_planes, double epsilon_min,
                          const GraspParams& grasp);

}  // namespace graspmap::pipeline
