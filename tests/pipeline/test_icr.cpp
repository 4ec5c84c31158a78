// Independent contact regions (issue 3, item 4; issue 19): soundness by the hull, the
// three inclusion tests (thesis, search-zone, strict), breadth-first vs all, masks.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>

#include <fmt/format.h>

#include "graspmap/objects/object_model.h"
#include "graspmap/pipeline/force_closure.h"
#include "graspmap/pipeline/icr.h"
#include "object_cases.h"
#include "test_support.h"

namespace graspmap::pipeline {
namespace {

using testing::Cylinder;
using testing::Nearest;

// A four-finger grasp on the thesis cylinder (r 0.025, h 0.1245): three around the side
// at different heights and one on the top cap.
std::vector<int> FourFingerGrasp() {
  const auto& shell = Cylinder().shell();
  const double r = 0.025;
  return {Nearest(shell, {r, 0, 0.02}), Nearest(shell, {r * std::cos(2.1), r * std::sin(2.1), -0.02}),
          Nearest(shell, {r * std::cos(4.2), r * std::sin(4.2), 0.0}), Nearest(shell, {0.005, 0.0, 0.06225})};
}

GraspParams CylinderGrasp(ContactModel model = ContactModel::kPointWithFriction) {
  GraspParams p;
  p.mu = 0.5;
  p.cone_edges = 7;
  p.contact_model = model;
  p.torque_reference_O = Cylinder().mass().com_O;
  return p;
}

// Regions grown over every point (RegionGrowth::kAll), for comparison with a plain test.
void GrowEveryPoint(const ContactPoints& pts, const std::vector<int>& init, const GraspParams& gp, InclusionTest test,
                    IcrScratch& sc, IcrResult& out) {
  IcrParams ip;
  ip.inclusion = test;
  ip.growth = RegionGrowth::kAll;
  ComputeIcr(pts, init, gp, ip, sc, out);
  ASSERT_EQ(out.status, IcrStatus::kOk);
}

// Relative slack for "epsilon >= epsilon_min" of a pick: Qhull's facet offsets are
// rounded (merged facets), so a pick exactly on a shifted plane may come out a hair below.
constexpr double kEpsMinRelTolerance = 1e-9;

struct PickStats {
  int force_closure = 0;
  int above_eps_min = 0;
  int picks = 0;
};

// Random picks of one point per region, each rechecked by the hull.
PickStats PickAndCheck(const ContactPoints& pts, const IcrResult& icr, const GraspParams& gp, int picks,
                       std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  HullScratch hs;
  WrenchHull hull;
  std::vector<Wrench> w;
  std::vector<int> owner;
  PickStats s;
  std::vector<Contact> grasp(icr.regions.size());
  for (int k = 0; k < picks; ++k) {
    for (std::size_t i = 0; i < icr.regions.size(); ++i)
      grasp[i] = pts.contact(icr.regions[i][rng() % icr.regions[i].size()]);
    L1WrenchSet(grasp, gp, w, owner);
    ComputeHull(w, owner, hs, hull);
    s.force_closure += hull.status == HullStatus::kOk;
    s.above_eps_min += hull.status == HullStatus::kOk && hull.epsilon >= icr.epsilon_min * (1.0 - kEpsMinRelTolerance);
    ++s.picks;
  }
  return s;
}

TEST(Icr, EveryPickFromTheRegionsIsForceClosure) {
  const ContactPoints pts = PointsOf(Cylinder().shell());
  const auto init = FourFingerGrasp();
  const GraspParams gp = CylinderGrasp();
  IcrScratch sc;
  IcrResult thesis, strict, zone;
  IcrParams ip;
  EXPECT_EQ(ip.inclusion, InclusionTest::kSearchZone);  // the default (pipeline/README.md)
  ComputeIcr(pts, init, gp, ip, sc, zone);
  ASSERT_EQ(zone.status, IcrStatus::kOk);
  ip.inclusion = InclusionTest::kThesis;
  ComputeIcr(pts, init, gp, ip, sc, thesis);
  ASSERT_EQ(thesis.status, IcrStatus::kOk);
  ip.inclusion = InclusionTest::kStrict;
  ComputeIcr(pts, init, gp, ip, sc, strict);
  ASSERT_EQ(strict.status, IcrStatus::kOk);
  EXPECT_DOUBLE_EQ(thesis.epsilon, strict.epsilon);
  EXPECT_DOUBLE_EQ(thesis.epsilon_min, 0.5 * thesis.epsilon);
  std::string sizes;
  std::size_t zone_points = 0;
  for (int i = 0; i < 4; ++i) {
    const auto& a = thesis.regions[static_cast<std::size_t>(i)];
    const auto& b = strict.regions[static_cast<std::size_t>(i)];
    const auto& z = zone.regions[static_cast<std::size_t>(i)];
    EXPECT_EQ(a.front(), init[static_cast<std::size_t>(i)]);
    EXPECT_EQ(z.front(), init[static_cast<std::size_t>(i)]);
    EXPECT_GT(a.size(), 5u) << "finger " << i;
    // strict => search-zone => thesis: one wrench beyond all planes of K_i is beyond every
    // zone's planes, and every plane of K_i lies in some zone.
    std::vector<int> sa(a), sb(b), sz(z);
    std::sort(sa.begin(), sa.end());
    std::sort(sb.begin(), sb.end());
    std::sort(sz.begin(), sz.end());
    EXPECT_TRUE(std::includes(sa.begin(), sa.end(), sz.begin(), sz.end())) << "finger " << i;
    EXPECT_TRUE(std::includes(sz.begin(), sz.end(), sb.begin(), sb.end())) << "finger " << i;
    sizes += std::to_string(a.size()) + "/" + std::to_string(z.size()) + "/" + std::to_string(b.size()) + " ";
    zone_points += z.size();
  }
  // Measured 21/17/1 15/1/1 17/12/1 14/11/1 (thesis/search-zone/strict): the search zone
  // keeps most of the thesis's regions where strict keeps only the initial points.
  EXPECT_GT(zone_points, 30u);
  const PickStats st = PickAndCheck(pts, thesis, gp, 2000, 1);
  const PickStats ss = PickAndCheck(pts, strict, gp, 2000, 2);
  const PickStats sz = PickAndCheck(pts, zone, gp, 2000, 3);
  EXPECT_EQ(st.force_closure, st.picks);
  EXPECT_EQ(ss.force_closure, ss.picks);
  // The search-zone test guarantees epsilon >= eps_min for every pick (README's proof).
  EXPECT_EQ(sz.force_closure, sz.picks);
  EXPECT_EQ(sz.above_eps_min, sz.picks);
  // Reported, not asserted for the thesis test (a wrench may satisfy each plane alone).
  RecordProperty("region_sizes_thesis_strict", sizes);
  RecordProperty("share_eps_min_thesis", std::to_string(100.0 * st.above_eps_min / st.picks));
  RecordProperty("share_eps_min_strict", std::to_string(100.0 * ss.above_eps_min / ss.picks));
  std::printf("region sizes thesis/search-zone/strict: %s; picks with eps >= eps_min: thesis %.2f %%, search-zone "
              "%.2f %%, strict %.2f %%\n",
              sizes.c_str(), 100.0 * st.above_eps_min / st.picks, 100.0 * sz.above_eps_min / sz.picks,
              100.0 * ss.above_eps_min / ss.picks);
}

// A planar case worked by hand. Contact at (-1, 0, 0) with n = +x, s = +y, t = +z, mu 0.5,
// m = 4, torque about the origin (rho 1): the wrenches are
//   w0 = (1,  .5, 0, 0,  0, -.5)   w1 = (1, 0,  .5, 0,  .5, 0)
//   w2 = (1, -.5, 0, 0,  0,  .5)   w3 = (1, 0, -.5, 0, -.5, 0).
// Planes (unit normals a, planar components only): A = +f_y, B = -f_y, C = (.6 f_x, .8 f_y),
// D = +tau_z. So a . w is A: (.5, 0, -.5, 0), B: (-.5, 0, .5, 0), C: (1, .6, .2, .6),
// D: (-.5, 0, .5, 0) for w0..w3.
TEST(Icr, SearchZoneConditionOnAHandComputedPlanarCase) {
  GraspParams gp;
  gp.mu = 0.5;
  gp.cone_edges = 4;
  const Contact c{Eigen::Vector3d(-1, 0, 0), Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(),
                  Eigen::Vector3d::UnitZ()};
  using P = IcrScratch::Plane;
  const std::vector<P> planes = {P{{0, 1, 0}, {0, 0, 0}}, P{{0, -1, 0}, {0, 0, 0}}, P{{0.6, 0.8, 0}, {0, 0, 0}},
                                 P{{0, 0, 0}, {0, 0, 1}}};
  enum { A, B, C, D };
  auto zone = [&](std::vector<std::vector<int>> zones, double eps_min) {
    std::vector<int> begin{0}, list;
    for (const auto& z : zones) {
      list.insert(list.end(), z.begin(), z.end());
      begin.push_back(static_cast<int>(list.size()));
    }
    return PassesSearchZoneTest(c, planes, begin, list, eps_min, gp);
  };
  auto thesis = [&](std::vector<int> ks, double eps_min) {
    std::vector<P> sub;
    for (const int k : ks) sub.push_back(planes[static_cast<std::size_t>(k)]);
    return PassesInclusionTest(c, sub, eps_min, gp, InclusionTest::kThesis);
  };
  // A and B at one vertex: w0 clears A only, w2 clears B only. Alg. 2 accepts (each
  // plane alone has a wrench beyond it); the search zone rejects (no wrench clears both).
  EXPECT_TRUE(thesis({A, B}, 0.25));
  EXPECT_FALSE(zone({{A, B}}, 0.25));
  // The same planes at two different vertices: one wrench per zone is enough.
  EXPECT_TRUE(zone({{A}, {B}}, 0.25));
  // A and C: w0 clears both at 0.25 (.5, 1); at 0.55 no wrench clears A.
  EXPECT_TRUE(zone({{A, C}}, 0.25));
  EXPECT_FALSE(zone({{A, C}}, 0.55));
  EXPECT_FALSE(thesis({A, C}, 0.55));
  // Force and torque planes: w2 clears B and D (.5, .5); nothing clears A and D.
  EXPECT_TRUE(zone({{B, D}}, 0.5));
  EXPECT_FALSE(zone({{B, D}}, 0.5 + 1e-12));
  EXPECT_FALSE(zone({{A, D}}, 0.25));
  EXPECT_TRUE(thesis({A, D}, 0.25));
  // No zones (no vertex of the finger on the hull): nothing to keep.
  EXPECT_TRUE(zone({}, 0.25));
  // The strict test is the search-zone test with a single zone of all the planes.
  std::vector<P> bd = {planes[B], planes[D]};
  EXPECT_TRUE(PassesInclusionTest(c, bd, 0.5, gp, InclusionTest::kStrict));
  EXPECT_EQ(graspmap::test::ErrorOf([&] { PassesInclusionTest(c, bd, 0.5, gp, InclusionTest::kSearchZone); }),
            "PassesInclusionTest: the search-zone test needs zones");
}

// The growth loop's search zones (from Qhull's facet vertices, masks cached per plane)
// against a plain statement of the condition written here from the primitive wrenches.
TEST(Icr, SearchZoneGrowthMatchesAPlainStatementOfTheCondition) {
  const ContactPoints pts = PointsOf(Cylinder().shell());
  const auto init = FourFingerGrasp();
  for (const ContactModel model : {ContactModel::kPointWithFriction, ContactModel::kSoftFinger}) {
    const GraspParams gp = CylinderGrasp(model);
    IcrScratch sc;
    IcrResult all;
    GrowEveryPoint(pts, init, gp, InclusionTest::kSearchZone, sc, all);
    const int k = PrimitiveWrenchCount(gp);
    std::vector<Wrench> w(static_cast<std::size_t>(k));
    for (int i = 0; i < 4; ++i) {
      // Zones: for each wrench of finger i, the facets with it among their vertices.
      std::vector<std::vector<Wrench>> zones;
      for (int v = i * k; v < (i + 1) * k; ++v) {
        std::vector<Wrench> normals;
        for (std::size_t f = 0; f < sc.hull.facets.size(); ++f)
          for (int e = sc.hull.facet_vertex_begin[f]; e < sc.hull.facet_vertex_begin[f + 1]; ++e)
            if (sc.hull.facet_vertices[static_cast<std::size_t>(e)] == v) normals.push_back(sc.hull.facets[f].normal);
        if (!normals.empty()) zones.push_back(normals);
      }
      ASSERT_FALSE(zones.empty());
      std::vector<int> plain;
      for (int p = 0; p < static_cast<int>(pts.size()); ++p) {
        PrimitiveWrenches(pts.contact(p), gp, w);
        bool every_zone = true;
        for (const auto& z : zones) {
          bool some = false;
          for (const Wrench& wj : w) {
            bool all_planes = true;
            for (const Wrench& a : z) all_planes = all_planes && a.dot(wj) >= all.epsilon_min;
            some = some || all_planes;
          }
          every_zone = every_zone && some;
        }
        if (p == init[static_cast<std::size_t>(i)] || every_zone) plain.push_back(p);
      }
      std::vector<int> grown = all.regions[static_cast<std::size_t>(i)];
      std::sort(grown.begin(), grown.end());
      EXPECT_EQ(grown, plain) << "finger " << i << " model " << ContactModelName(model);
    }
  }
}

// alpha = 0 keeps force closure only: regions at least those of alpha 0.5, picks all
// force closure.
TEST(Icr, AlphaZeroRegionsAreForceClosureOnly) {
  const ContactPoints pts = PointsOf(Cylinder().shell());
  const auto init = FourFingerGrasp();
  const GraspParams gp = CylinderGrasp();
  IcrScratch sc;
  IcrResult half, zero;
  IcrParams ip;
  ComputeIcr(pts, init, gp, ip, sc, half);
  ip.alpha = 0.0;
  Validate(ip, "test");
  ComputeIcr(pts, init, gp, ip, sc, zero);
  ASSERT_EQ(zero.status, IcrStatus::kOk);
  EXPECT_EQ(zero.epsilon_min, 0.0);
  for (std::size_t i = 0; i < 4; ++i) {
    std::vector<int> a(zero.regions[i]), b(half.regions[i]);
    std::sort(a.begin(), a.end());
    std::sort(b.begin(), b.end());
    EXPECT_TRUE(std::includes(a.begin(), a.end(), b.begin(), b.end()));
    EXPECT_GT(a.size(), b.size()) << "finger " << i;
  }
  const PickStats s = PickAndCheck(pts, zero, gp, 2000, 4);
  EXPECT_EQ(s.force_closure, s.picks);
}

TEST(Icr, BreadthFirstRegionsAreWithinTestAllAndMasksHold) {
  const ContactPoints pts = PointsOf(Cylinder().shell());
  const auto init = FourFingerGrasp();
  const GraspParams gp = CylinderGrasp();
  IcrScratch sc;
  IcrResult bfs, all, masked;
  IcrParams ip;
  ComputeIcr(pts, init, gp, ip, sc, bfs);
  ip.growth = RegionGrowth::kAll;
  ComputeIcr(pts, init, gp, ip, sc, all);
  for (std::size_t i = 0; i < 4; ++i) {
    std::vector<int> a(all.regions[i]), b(bfs.regions[i]);
    std::sort(a.begin(), a.end());
    std::sort(b.begin(), b.end());
    EXPECT_TRUE(std::includes(a.begin(), a.end(), b.begin(), b.end()));
    EXPECT_GE(all.tested_points, bfs.tested_points);
  }
  // Masks: finger 0 may only use points with z >= its initial point's z.
  const double z0 = pts.p_O[static_cast<std::size_t>(init[0])].z();
  std::vector<std::uint8_t> upper(pts.size()), any(pts.size(), 1);
  for (std::size_t k = 0; k < pts.size(); ++k) upper[k] = pts.p_O[k].z() >= z0;
  const std::vector<std::span<const std::uint8_t>> masks = {upper, any, any, any};
  ip.growth = RegionGrowth::kBreadthFirst;
  ComputeIcr(pts, init, gp, ip, sc, masked, masks);
  ASSERT_EQ(masked.status, IcrStatus::kOk);
  for (const int k : masked.regions[0]) EXPECT_GE(pts.p_O[static_cast<std::size_t>(k)].z(), z0);
  EXPECT_LT(masked.regions[0].size(), bfs.regions[0].size());
  EXPECT_EQ(masked.regions[1], bfs.regions[1]);
}

// The growth loop's vectorised inclusion test against the plain one (PassesInclusionTest)
// on every point of the object, for both contact models with friction.
TEST(Icr, VectorisedInclusionTestMatchesThePlainOne) {
  const ContactPoints pts = PointsOf(Cylinder().shell());
  const auto init = FourFingerGrasp();
  for (const ContactModel model : {ContactModel::kPointWithFriction, ContactModel::kSoftFinger}) {
    const GraspParams gp = CylinderGrasp(model);
    IcrScratch sc;
    IcrResult all;
    GrowEveryPoint(pts, init, gp, InclusionTest::kThesis, sc, all);
    for (std::size_t i = 0; i < 4; ++i) {
      std::vector<IcrScratch::Plane> planes;
      for (const auto& f : sc.hull.facets)
        if (f.contacts & (std::uint64_t{1} << i)) planes.push_back({f.normal.head<3>(), f.normal.tail<3>()});
      std::vector<int> plain;
      for (int k = 0; k < static_cast<int>(pts.size()); ++k)
        if (k == init[i] || PassesInclusionTest(pts.contact(k), planes, all.epsilon_min, gp, InclusionTest::kThesis))
          plain.push_back(k);
      std::vector<int> grown = all.regions[i];
      std::sort(grown.begin(), grown.end());
      EXPECT_EQ(grown, plain) << "finger " << i << " model " << ContactModelName(model);
    }
  }
}

TEST(Icr, AlphaOneKeepsOnlyTheInitialGraspQuality) {
  const ContactPoints pts = PointsOf(Cylinder().shell());
  const auto init = FourFingerGrasp();
  IcrScratch sc;
  IcrResult a05, a09;
  IcrParams ip;
  ComputeIcr(pts, init, CylinderGrasp(), ip, sc, a05);
  ip.alpha = 0.9;
  ComputeIcr(pts, init, CylinderGrasp(), ip, sc, a09);
  for (std::size_t i = 0; i < 4; ++i) EXPECT_LE(a09.regions[i].size(), a05.regions[i].size());
}

TEST(Icr, NotForceClosurePrototypeAndBadIndicesAreReported) {
  const ContactPoints pts = PointsOf(Cylinder().shell());
  const auto& shell = Cylinder().shell();
  IcrScratch sc;
  IcrResult out;
  // Two points next to each other on the side.
  const std::vector<int> bad = {Nearest(shell, {0.025, 0, 0}), Nearest(shell, {0.025, 0, 0.01})};
  ComputeIcr(pts, bad, CylinderGrasp(), {}, sc, out);
  EXPECT_EQ(out.status, IcrStatus::kNotForceClosure);
  const std::vector<int> oob = {0, static_cast<int>(pts.size())};
  EXPECT_EQ(graspmap::test::ErrorOf([&] { ComputeIcr(pts, oob, CylinderGrasp(), {}, sc, out); }),
            fmt::format("initial contact 1 = {} is out of range 0..{}", pts.size(), pts.size() - 1));
  IcrParams ip;
  ip.alpha = -0.1;
  EXPECT_EQ(graspmap::test::ErrorOf([&] { Validate(ip, "--alpha"); }), "alpha = -0.1 in --alpha; need 0 <= alpha <= 1");
  EXPECT_EQ(graspmap::test::ErrorOf([&] { ParseInclusionTest("loose", "job.toml [grasp]"); }),
            "inclusion = loose in job.toml [grasp]; need thesis, search-zone or strict");
}

}  // namespace
}  // namespace graspmap::pipeline
