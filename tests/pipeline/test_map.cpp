// Graspability map (issue 5): sampling (Alg. 8, eq. 4.2-4.6), the map computation
// (Alg. 9), culling, determinism across thread counts, and the exact nearest valid voxel.
#include <gtest/gtest.h>

#include <algorithm>
#include <numbers>
#include <random>

#include "hand_cases.h"
#include "graspmap/core/error.h"
#include "graspmap/pipeline/map.h"

namespace graspmap::pipeline {
namespace {

// Table 4.1: the thesis cylinder (bbox 0.05 x 0.05 x 0.1245) gives n_c = 132,055, 18,125
// and 5,491 voxels at r = 0.01, 0.02, 0.03. Those three counts pin the DLR-HIT Hand II's
// l_hand to (0.205, 0.20775] m; 0.206 is inside.
TEST(MapGrid, ReproducesTable41VoxelCounts) {
  const Eigen::AlignedBox3d bbox(Eigen::Vector3d(-0.025, -0.025, -0.06225), Eigen::Vector3d(0.025, 0.025, 0.06225));
  const Eigen::Vector3d cm = Eigen::Vector3d::Zero();
  EXPECT_EQ(MakeMapGrid(bbox, cm, 0.206, 0.01).num_voxels(), 132055);
  EXPECT_EQ(MakeMapGrid(bbox, cm, 0.206, 0.02).num_voxels(), 18125);
  EXPECT_EQ(MakeMapGrid(bbox, cm, 0.206, 0.03).num_voxels(), 5491);
  EXPECT_EQ(MakeMapGrid(bbox, cm, 0.206, 0.02).n, Eigen::Vector3i(25, 25, 29));
}

TEST(MapGrid, CmAtTheMiddleVoxelAndRowMajorIndex) {
  const Eigen::AlignedBox3d bbox(Eigen::Vector3d(-0.01, 0.02, 0.0), Eigen::Vector3d(0.05, 0.07, 0.2));
  const Eigen::Vector3d cm(0.013, 0.041, 0.09);
  const MapGrid g = MakeMapGrid(bbox, cm, 0.15, 0.017);
  for (int a = 0; a < 3; ++a) EXPECT_EQ(g.n(a) % 2, 1);
  const Eigen::Vector3i mid = (g.n.array() - 1) / 2;
  EXPECT_LT((g.Center(g.Index(mid)) - cm).norm(), 1e-12);
  // Eq. 4.5: v = v0 n1 n2 + v1 n2 + v2; eq. 4.6 is its inverse.
  EXPECT_EQ(g.Index(Eigen::Vector3i(1, 2, 3)), (1 * g.n.y() + 2) * g.n.z() + 3);
  std::mt19937_64 rng(3);
  for (int k = 0; k < 1000; ++k) {
    const std::int64_t v = static_cast<std::int64_t>(rng() % static_cast<std::uint64_t>(g.num_voxels()));
    EXPECT_EQ(g.Index(g.Cell(v)), v);
    EXPECT_EQ(g.Find(g.Center(v)), v);
  }
  EXPECT_EQ(g.Find(g.p_min - Eigen::Vector3d::Constant(1e-6)), -1);
  // The box covers the object grown by l_hand on every side (eq. 4.2).
  EXPECT_LE(g.p_min.x(), bbox.min().x() - 0.15 + 1e-12);
  EXPECT_GE(g.p_min.z() + g.n.z() * g.resolution, bbox.max().z() + 0.15 - 1e-12);
}

TEST(MapOrientations, LatitudeLongitudeGridWithPolesAndRolls) {
  const Eigen::Vector3d approach(0.0, 0.0, 1.0);
  const auto R = MapOrientations(approach, 122, 12);
  ASSERT_EQ(R.size(), 122u * 12u);
  constexpr double kTol = 1e-12;
  constexpr double kRollAngle = 1e-9;  // rad: AngleAxis of a product of rotations (acos near 0 and pi)
  for (const auto& r : R) {
    EXPECT_LT((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), kTol);
    EXPECT_NEAR(r.determinant(), 1.0, kTol);
  }
  // Direction d = R approach: the north pole first, the south pole last, 10 rings of 12.
  EXPECT_LT((R.front() * approach - Eigen::Vector3d::UnitZ()).norm(), kTol);
  EXPECT_LT((R.back() * approach + Eigen::Vector3d::UnitZ()).norm(), kTol);
  const Eigen::Vector3d d13 = R[13 * 12] * approach;  // ring 2 (theta = 2 pi / 11), longitude 0
  EXPECT_NEAR(std::acos(d13.z()), 2.0 * std::numbers::pi / 11.0, kTol);
  EXPECT_NEAR(d13.y(), 0.0, kTol);
  // The rolls of one direction share it and turn about it by 2 pi / k_xy.
  for (int k = 1; k < 12; ++k) {
    EXPECT_LT((R[static_cast<std::size_t>(40 * 12 + k)] * approach - R[40 * 12] * approach).norm(), kTol);
    const Eigen::Matrix3d rel = R[40 * 12].transpose() * R[static_cast<std::size_t>(40 * 12 + k)];
    EXPECT_NEAR(Eigen::AngleAxisd(rel).angle(), std::min(2 * std::numbers::pi * k / 12, 2 * std::numbers::pi - 2 * std::numbers::pi * k / 12), kRollAngle);
  }
  // 62 = 5 x 12 + 2; a hand whose approach axis is x is turned the same way.
  EXPECT_EQ(MapOrientations(approach, 62, 6).size(), 62u * 6u);
  const auto Rx = MapOrientations(Eigen::Vector3d::UnitX(), 62, 1);
  EXPECT_LT((Rx[0] * Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitZ()).norm(), kTol);
  EXPECT_THROW(MapOrientations(approach, 60, 12), Error);
}

// The premise of `tools/table41.py --causes` (docs/RESULTS.md, Table 4.1): the 122 x 6
// orientations are the even rolls of the 122 x 12 ones, but of the 62 directions only the
// two poles are among the 122; every other longitude of the 122's rings gives a nested set
// of 62 directions.
TEST(MapOrientations, HalvedRollsAreNestedHalvedDirectionsAreNot) {
  constexpr double kSame = 1e-12;
  const Eigen::Vector3d approach(0.0, 0.0, 1.0);
  const auto R12 = MapOrientations(approach, 122, 12), R6 = MapOrientations(approach, 122, 6);
  for (std::size_t o = 0; o < R6.size(); ++o) EXPECT_LT((R6[o] - R12[(o / 6) * 12 + 2 * (o % 6)]).norm(), kSame) << o;
  const auto D122 = MapOrientations(approach, 122, 1), D62 = MapOrientations(approach, 62, 1);
  auto among = [&](const Eigen::Matrix3d& r, const std::vector<Eigen::Matrix3d>& set) {
    return std::any_of(set.begin(), set.end(), [&](const Eigen::Matrix3d& q) { return ((q - r) * approach).norm() < kSame; });
  };
  int shared = 0;
  for (const auto& r : D62) shared += among(r, D122);
  EXPECT_EQ(shared, 2);
  std::vector<Eigen::Matrix3d> nested;
  for (std::size_t d = 0; d < D122.size(); ++d)
    if (d == 0 || d == 121 || (d - 1) % 12 % 2 == 0) nested.push_back(D122[d]);
  EXPECT_EQ(nested.size(), 62u);
  for (std::size_t a = 0; a < nested.size(); ++a)
    for (std::size_t b = a + 1; b < nested.size(); ++b) EXPECT_GT(((nested[a] - nested[b]) * approach).norm(), 0.1);
}

TEST(MapOrientations, BadCountsAreNamed) {
  MapParams p;
  p.k_z = 61;
  try {
    Validate(p, "job.toml [map]");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "k_z = 61 in job.toml [map]; need 12 * rings + 2 (14, 26, ..., 62, ..., 122)");
  }
}

// The separable transform against brute force, on random sparse grids: the returned
// voxel is valid and as near as the nearest valid voxel.
TEST(NearestValidVoxels, ExactAgainstBruteForce) {
  std::mt19937_64 rng(17);
  for (const double density : {0.0, 0.0005, 0.01, 0.1, 0.5}) {
    const Eigen::Vector3i n(7 + static_cast<int>(rng() % 9), 5 + static_cast<int>(rng() % 9), 9 + static_cast<int>(rng() % 9));
    const std::int64_t total = static_cast<std::int64_t>(n.prod());
    std::vector<std::uint16_t> valid(static_cast<std::size_t>(total), 0);
    std::vector<Eigen::Vector3i> sites;
    std::uniform_real_distribution<double> u01(0.0, 1.0);
    MapGrid g;
    g.n = n;
    for (std::int64_t v = 0; v < total; ++v)
      if (u01(rng) < density) {
        valid[static_cast<std::size_t>(v)] = 1;
        sites.push_back(g.Cell(v));
      }
    const auto nearest = NearestValidVoxels(n, valid);
    for (std::int64_t v = 0; v < total; ++v) {
      const auto got = nearest[static_cast<std::size_t>(v)];
      if (sites.empty()) {
        EXPECT_EQ(got, -1);
        continue;
      }
      ASSERT_GE(got, 0);
      EXPECT_EQ(valid[static_cast<std::size_t>(got)], 1);
      const Eigen::Vector3i c = g.Cell(v);
      long best = std::numeric_limits<long>::max();
      for (const auto& s : sites) best = std::min(best, static_cast<long>((s - c).squaredNorm()));
      EXPECT_EQ(static_cast<long>((g.Cell(got) - c).squaredNorm()), best) << "voxel " << v << " density " << density;
      if (valid[static_cast<std::size_t>(v)]) {
        EXPECT_EQ(got, v);
      }
    }
  }
}

// A small map: dlr_hit2_like (2 mm workspaces) around the thesis cylinder at r = 4 cm,
// 14 directions x 4 rolls.
MapParams SmallMap() {
  MapParams p;
  p.resolution = 0.04;
  p.k_z = 14;
  p.k_xy = 4;
  p.seed = 5;
  return p;
}

const objects::ObjectModel& Cylinder() {
  static const objects::ObjectModel m = objects::LoadObject(objects::ParseObjectSpec("cylinder"));
  return m;
}

void ExpectSameMap(const GraspMap& a, const GraspMap& b) {
  EXPECT_EQ(a.stats, b.stats);
  ASSERT_EQ(a.poses.size(), b.poses.size());
  for (std::size_t i = 0; i < a.poses.size(); ++i) {
    const auto& x = a.poses[i];
    const auto& y = b.poses[i];
    EXPECT_EQ(x.voxel, y.voxel);
    EXPECT_EQ(x.orientation, y.orientation);
    EXPECT_EQ(x.epsilon, y.epsilon);
    EXPECT_EQ(x.max_weight, y.max_weight);
    EXPECT_EQ(x.finger_mask, y.finger_mask);
    EXPECT_EQ(x.region_size, y.region_size);
    EXPECT_EQ(x.q_goal, y.q_goal);
  }
  EXPECT_EQ(a.nearest_valid, b.nearest_valid);
}

TEST(GraspMap, CullingAndThreadCountChangeNothing) {
  const auto& hand = testing::DlrHand();
  const auto& ws = testing::DlrWorkspace();
  MapParams p = SmallMap();
  MapBuildOptions one, two;
  one.threads = 1;
  two.threads = 2;
  const GraspMap a = BuildGraspMap(hand, ws, Cylinder(), p, one);
  const GraspMap b = BuildGraspMap(hand, ws, Cylinder(), p, two);
  p.cull = false;
  const GraspMap c = BuildGraspMap(hand, ws, Cylinder(), p, two);
  const auto& s = a.stats;
  std::printf("small map: %lld potential, %lld collision, %lld unreachable, %lld one finger, %lld no FC, %lld valid\n",
              static_cast<long long>(s.potential), static_cast<long long>(s.collision), static_cast<long long>(s.unreachable),
              static_cast<long long>(s.one_finger), static_cast<long long>(s.no_fc), static_cast<long long>(s.valid));
  EXPECT_EQ(s.potential, a.grid.num_voxels() * 14 * 4);
  EXPECT_EQ(s.collision + s.unreachable + s.one_finger + s.no_fc + s.goal_collision + s.valid, s.potential);
  EXPECT_EQ(s.valid, static_cast<long long>(a.poses.size()));
  EXPECT_GT(s.valid, 0);
  EXPECT_GT(s.collision, 0);
  ExpectSameMap(a, b);
  ExpectSameMap(a, c);
}

// Chunks (as checkpoints and shards compute them) assemble, in any order, into the map
// computed in one go; gaps and overlaps are refused.
TEST(GraspMap, ChunksAssembleIntoTheSameMap) {
  const auto& hand = testing::DlrHand();
  const auto& ws = testing::DlrWorkspace();
  const MapComputation computation(hand, ws, Cylinder(), SmallMap());
  const std::int64_t n_c = computation.grid().num_voxels();
  std::vector<MapChunk> whole;
  whole.push_back(computation.Compute(0, n_c));
  const GraspMap a = computation.Assemble(std::move(whole));
  std::vector<MapChunk> parts;
  parts.push_back(computation.Compute(2 * n_c / 3, n_c));
  parts.push_back(computation.Compute(0, n_c / 3));
  parts.push_back(computation.Compute(n_c / 3, 2 * n_c / 3));
  ExpectSameMap(a, computation.Assemble(parts));
  parts.pop_back();
  try {
    computation.Assemble(parts);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("uncovered or covered twice"), std::string::npos) << e.what();
  }
}

// Every stored pose replays: the planner at that pose with its seed gives the same grasp,
// and the CSR index and nearest-valid table agree with the poses.
TEST(GraspMap, PosesReplayAndIndexIsConsistent) {
  const auto& hand = testing::DlrHand();
  const auto& ws = testing::DlrWorkspace();
  const MapParams p = SmallMap();
  const GraspMap map = BuildGraspMap(hand, ws, Cylinder(), p);
  ASSERT_FALSE(map.poses.empty());
  const auto R = MapOrientations(hand.approach_axis_P(), p.k_z, p.k_xy);
  const ReachabilityIndex index = BuildReachabilityIndex(hand, ws, Cylinder());
  PlannerParams pp = p.planner;
  pp.suggest = false;
  PlannerScratch sc;
  PlanResult res;
  const std::int64_t n_o = p.k_z * p.k_xy;
  for (std::size_t i = 0; i < map.poses.size(); i += std::max<std::size_t>(1, map.poses.size() / 10)) {
    const auto& mp = map.poses[i];
    Eigen::Isometry3d X_OP = Eigen::Isometry3d::Identity();
    X_OP.linear() = R[mp.orientation];
    X_OP.translation() = map.grid.Center(mp.voxel);
    PlanPose(hand, ws, Cylinder(), index, X_OP, pp, PoseSeed(p.seed, static_cast<std::uint64_t>(mp.voxel * n_o + mp.orientation)), sc, res);
    ASSERT_EQ(res.status, PlanStatus::kOk);
    EXPECT_EQ(static_cast<float>(res.icr.epsilon), mp.epsilon);
    EXPECT_EQ(static_cast<float>(res.weight_torque_limited), mp.max_weight);
    EXPECT_EQ(static_cast<float>(res.weight_safe), mp.safe_weight);
    for (std::size_t k = 0; k < res.fingers.size(); ++k) {
      const auto f = static_cast<std::size_t>(res.fingers[k]);
      EXPECT_EQ(mp.region_size[f], res.icr.regions[k].size());
      EXPECT_EQ(mp.contact_p[f][0], static_cast<float>(res.goal[k].p_O.x()));
    }
  }
  std::size_t total = 0;
  for (std::int64_t v = 0; v < map.grid.num_voxels(); ++v) {
    const auto b = map.first_pose[static_cast<std::size_t>(v)], e = map.first_pose[static_cast<std::size_t>(v) + 1];
    EXPECT_EQ(e - b, map.valid_count[static_cast<std::size_t>(v)]);
    for (auto k = b; k < e; ++k) EXPECT_EQ(map.poses[k].voxel, v);
    total += e - b;
    const auto nv = map.nearest_valid[static_cast<std::size_t>(v)];
    ASSERT_GE(nv, 0);
    EXPECT_GT(map.valid_count[static_cast<std::size_t>(nv)], 0);
  }
  EXPECT_EQ(total, map.poses.size());
}

}  // namespace
}  // namespace graspmap::pipeline
