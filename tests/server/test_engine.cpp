// The query engine (issue 7) on a small synthetic map whose lambda values are computed by
// hand from eq. 4.8-4.14, plus properties: the rating does not depend on where the object
// stands in the world, and requests are validated with named fields.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <functional>
#include <numbers>
#include <thread>
#include <vector>

#include "graspmap/server/engine.h"
#include "graspmap/store/map_file.h"
#include "synthetic_map.h"
#include "test_support.h"

namespace graspmap::server {
namespace {

using ::testing::HasSubstr;

constexpr double kTol = 1e-9;  // lambda and angles are closed-form here
constexpr double kFloatWeight = 1e-6;      // terms computed from float32 stored weights
constexpr double kCylinderSampling = 0.003;  // m: the 3 mm surface samples of another gravity's cylinder
constexpr double kCylinderRadius = 0.004;    // m: ... and their reach into the radius


ServedMap Map() { return ServedMap("test", "synthetic.h5", SyntheticMap()); }

// The hand 0.5 m out along +y, moving towards the object, starting with orientation 0.
RateRequest Approach() {
  RateRequest r;
  r.X_WE.translation() = Eigen::Vector3d(0.0, 0.5, 0.0);
  r.v_user_W = Eigen::Vector3d(0.0, -0.1, 0.0);
  r.R_init_W = Rx(std::numbers::pi / 2);
  r.max_candidates = 10;
  return r;
}

TEST(Engine, HandComputedLambdasOnTheApproachLine) {
  const ServedMap map = Map();
  RateScratch scratch;
  const RateResult r = RateTargetPose(map, Approach(), scratch);
  ASSERT_EQ(r.reason, RateReason::kTargetFound);
  // p_out on the +y face; p_o on the cylinder's side towards the hand (eq. 4.8).
  EXPECT_LT((r.p_out_W - Eigen::Vector3d(0.0, 0.15, 0.0)).norm(), kTol);
  EXPECT_LT((r.p_o_W - Eigen::Vector3d(0.0, 0.02, 0.0)).norm(), kTol);
  // The line crosses voxels 16 and 13 (empty: its nearest valid voxel is 16): rows 1-3.
  EXPECT_EQ(r.candidate_count, 3u);
  ASSERT_EQ(r.ranked.size(), 3u);
  // max eps 0.2, max region sum 30, max weight 10 (eq. 4.14); w4 = w6 = 2, w5 = 1.
  // Row 1: f2 = 2 pi / 3, f3 = pi; aligned with a = -y, no rotation from R_init.
  const double l1 = std::exp(-(2 * std::numbers::pi / 3 + std::numbers::pi));
  // Row 2: f1 = pi; theta_align = pi / 2, theta_tot = pi / 2 about x, no roll about z.
  const double l2 = std::exp(-(std::numbers::pi + 2 * (std::numbers::pi / 2) + std::numbers::pi / 2));
  // Row 3: as row 1, rolled pi / 2 about the hand axis: theta_tot = theta_roll = pi / 2.
  const double l3 = std::exp(-(2 * std::numbers::pi / 3 + std::numbers::pi + std::numbers::pi / 2 + 2 * (std::numbers::pi / 2)));
  EXPECT_EQ(r.target.row, 1u);
  EXPECT_EQ(r.target.rank, 1);
  EXPECT_NEAR(r.target.lambda, l1, kTol);
  EXPECT_NEAR(r.target.terms.f2, 2 * std::numbers::pi / 3, kTol);
  EXPECT_NEAR(r.target.terms.f3, std::numbers::pi, kFloatWeight);
  EXPECT_EQ(r.ranked[1].row, 2u);  // l2 = e^(-2.5 pi) > l3 = e^(-19 pi / 6)
  EXPECT_EQ(r.ranked[1].rank, 2);
  EXPECT_NEAR(r.ranked[1].lambda, l2, kTol);
  EXPECT_NEAR(r.ranked[1].terms.theta_align, std::numbers::pi / 2, kTol);
  EXPECT_NEAR(r.ranked[1].terms.theta_roll, 0.0, kTol);
  EXPECT_NEAR(r.ranked[1].terms.f1, std::numbers::pi, kFloatWeight);
  EXPECT_EQ(r.ranked[2].row, 3u);
  EXPECT_NEAR(r.ranked[2].lambda, l3, kTol);
  EXPECT_NEAR(r.ranked[2].terms.theta_roll, std::numbers::pi / 2, kTol);
  EXPECT_NEAR(r.ranked[2].terms.theta_tot, std::numbers::pi / 2, kTol);
  // The target pose: voxel 16's centre with orientation 0.
  EXPECT_LT((r.X_WT.translation() - Eigen::Vector3d(0.0, 0.1, 0.0)).norm(), kTol);
  EXPECT_TRUE(r.X_WT.linear().isApprox(Rx(std::numbers::pi / 2).toRotationMatrix(), 1e-6));
}

TEST(Engine, WeightsAndTheCurrentTargetsRank) {
  const ServedMap map = Map();
  RateScratch scratch;
  RateRequest q = Approach();
  q.weights = {0.0, 0.0, 0.0};  // functional terms only: row 2 (f = pi) beats row 1 (5 pi / 3)
  q.current = std::pair<std::uint32_t, std::uint32_t>{16, 0};
  const RateResult r = RateTargetPose(map, q, scratch);
  EXPECT_EQ(r.target.row, 2u);
  EXPECT_NEAR(r.target.lambda, std::exp(-std::numbers::pi), kFloatWeight);
  ASSERT_TRUE(r.current.has_value());
  EXPECT_EQ(r.current->row, 1u);
  EXPECT_EQ(r.current->rank, 2);  // rows 1 and 3 tie (no rotation terms): the lower row ranks first
  q.max_candidates = 0;
  EXPECT_TRUE(RateTargetPose(map, q, scratch).ranked.empty());
}

// f3 and min_weight use safe_weight, the map's liftable promise, by default (issue 39);
// max_weight on request; a map without safe_weight serves max_weight and says so.
TEST(Engine, TheRatingUsesTheSafeWeightAndMinWeight) {
  store::MapData d = SyntheticMap();
  d.attrs.friction_safety = 1.5;
  d.safe_weight.resize(d.num_poses());
  for (std::size_t i = 0; i < d.num_poses(); ++i) d.safe_weight[i] = 0.5f * d.max_weight[i] + static_cast<float>(i);
  const ServedMap map("test", "synthetic.h5", d);
  RateScratch scratch;
  RateRequest q = Approach();
  const RateResult safe = RateTargetPose(map, q, scratch);
  ASSERT_EQ(safe.reason, RateReason::kTargetFound);
  EXPECT_EQ(safe.weight_kind, WeightKind::kSafe);
  double most = 0.0;
  for (const auto& rp : safe.ranked) {
    EXPECT_EQ(rp.weight, static_cast<double>(d.safe_weight[rp.row])) << rp.row;
    most = std::max(most, rp.weight);
  }
  for (const auto& rp : safe.ranked)  // eq. 4.14 over the safe weights
    EXPECT_NEAR(rp.terms.f3, 2.0 * std::numbers::pi * (most - rp.weight) / most, kFloatWeight) << rp.row;
  q.weight_kind = WeightKind::kMax;
  const RateResult max = RateTargetPose(map, q, scratch);
  EXPECT_EQ(max.weight_kind, WeightKind::kMax);
  for (const auto& rp : max.ranked) EXPECT_EQ(rp.weight, static_cast<double>(d.max_weight[rp.row])) << rp.row;
  // min_weight between the candidates' safe weights: only those holding it remain.
  q.weight_kind = WeightKind::kSafe;
  std::vector<double> weights;
  for (const auto& rp : safe.ranked) weights.push_back(rp.weight);
  std::sort(weights.begin(), weights.end());
  ASSERT_GE(weights.size(), 2u);
  ASSERT_LT(weights.front(), weights.back());
  q.min_weight = 0.5 * (weights.front() + weights.back());
  const RateResult some = RateTargetPose(map, q, scratch);
  ASSERT_EQ(some.reason, RateReason::kTargetFound);
  EXPECT_GE(some.target.weight, q.min_weight);
  for (const auto& rp : some.ranked) EXPECT_GE(rp.weight, q.min_weight);
  EXPECT_GE(some.below_min_weight, 1u);
  EXPECT_EQ(some.below_min_weight + some.ranked.size(), safe.ranked.size());
  q.min_weight = weights.back() + 1.0;
  const RateResult none = RateTargetPose(map, q, scratch);
  EXPECT_EQ(none.reason, RateReason::kBelowMinWeight);
  EXPECT_STREQ(ToString(none.reason), "below_min_weight");
  EXPECT_EQ(none.below_min_weight, none.candidate_count);
  // GraspsNear takes the same weight.
  RateRequest near_q = Approach();
  near_q.X_WE.translation() = map.VoxelCenter(d.voxel[1]);
  const NearResult near = GraspsNear(map, near_q, scratch);
  EXPECT_EQ(near.weight_kind, WeightKind::kSafe);
  for (const auto& rp : near.ranked) EXPECT_EQ(rp.weight, static_cast<double>(d.safe_weight[rp.row]));
  // Without safe_weight (maps before schema 6): max_weight, said.
  EXPECT_EQ(RateTargetPose(Map(), Approach(), scratch).weight_kind, WeightKind::kMax);
}

TEST(Engine, ReasonsOutsideTheMap) {
  const ServedMap map = Map();
  RateScratch scratch;
  RateRequest q = Approach();
  q.v_user_W = Eigen::Vector3d(0.0, 0.1, 0.0);  // retracting
  EXPECT_EQ(RateTargetPose(map, q, scratch).reason, RateReason::kOutsideMovingAway);
  q.v_user_W = Eigen::Vector3d(0.1, 0.0, 0.0);  // passing by, missing the box
  EXPECT_EQ(RateTargetPose(map, q, scratch).reason, RateReason::kOutsideMovingAway);
  q.v_user_W.setZero();
  EXPECT_EQ(RateTargetPose(map, q, scratch).reason, RateReason::kOutsideNotMoving);
  // Inside the box the hand position is p_out, whatever the velocity.
  q.X_WE.translation() = Eigen::Vector3d(0.0, 0.12, 0.0);
  const RateResult in = RateTargetPose(map, q, scratch);
  EXPECT_EQ(in.reason, RateReason::kTargetFound);
  EXPECT_LT((in.p_out_W - Eigen::Vector3d(0.0, 0.12, 0.0)).norm(), kTol);
  // From above: p_o is the cylinder's top (eq. 4.8, second case).
  q.X_WE.translation() = Eigen::Vector3d(0.0, 0.0, 0.5);
  q.v_user_W = Eigen::Vector3d(0.0, 0.0, -0.1);
  const RateResult top = RateTargetPose(map, q, scratch);
  EXPECT_LT((top.p_o_W - Eigen::Vector3d(0.0, 0.0, 0.05)).norm(), kTol);
}

// Moving the object in the world, with every request quantity moved alike, changes
// nothing but the frame of the answer.
TEST(Engine, InvariantUnderARigidMotionOfTheScene) {
  const ServedMap map = Map();
  RateScratch scratch;
  const RateRequest q = Approach();
  const RateResult a = RateTargetPose(map, q, scratch);
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  X.translation() = Eigen::Vector3d(1.5, -0.3, 0.8);
  RateRequest m = q;
  m.X_WO = X * q.X_WO;
  m.X_WE = X * q.X_WE;
  m.v_user_W = X.linear() * q.v_user_W;
  m.gravity_W = X.linear() * q.gravity_W;
  m.R_init_W = Eigen::Quaterniond(X.linear()) * q.R_init_W;
  const RateResult b = RateTargetPose(map, m, scratch);
  ASSERT_EQ(b.reason, RateReason::kTargetFound);
  ASSERT_EQ(a.ranked.size(), b.ranked.size());
  for (std::size_t i = 0; i < a.ranked.size(); ++i) {
    EXPECT_EQ(a.ranked[i].row, b.ranked[i].row);
    EXPECT_NEAR(a.ranked[i].lambda, b.ranked[i].lambda, kTol);
  }
  EXPECT_TRUE((X * a.X_WT).isApprox(b.X_WT, 1e-9));
  EXPECT_LT((X * a.p_o_W - b.p_o_W).norm(), 1e-9);
}

TEST(Engine, GraspsNearRatesTheNearestValidVoxel) {
  const ServedMap map = Map();
  RateScratch scratch;
  RateRequest q = Approach();
  q.X_WE.translation() = Eigen::Vector3d(0.01, 0.3, 0.02);  // outside: clamped into voxel 25, nearest valid 16
  const NearResult r = GraspsNear(map, q, scratch);
  EXPECT_EQ(r.voxel, 16);
  EXPECT_NEAR(r.distance, (Eigen::Vector3d(0.01, 0.3, 0.02) - Eigen::Vector3d(0.0, 0.1, 0.0)).norm(), kTol);
  ASSERT_EQ(r.ranked.size(), 3u);
  EXPECT_EQ(r.ranked[0].row, 1u);
}

TEST(Engine, BadRequestsNameTheField) {
  const ServedMap map = Map();
  RateScratch scratch;
  auto error = [&](RateRequest q) { return test::ErrorOf([&] { RateTargetPose(map, q, scratch); }); };
  RateRequest q = Approach();
  q.gravity_W.setZero();
  EXPECT_EQ(error(q), "gravity_W = (0, 0, 0); need a non-zero vector");
  q = Approach();
  q.v_user_W.x() = std::nan("");
  EXPECT_EQ(error(q), "v_user_W = (nan, -0.1, 0); need finite numbers");
  q = Approach();
  q.R_init_W.coeffs() *= 1.01;
  EXPECT_THAT(error(q), HasSubstr("R_init_W has norm 1.01; need a unit quaternion (within 0.001)"));
  q = Approach();
  q.weights.w5 = -1.0;
  EXPECT_EQ(error(q), "w5 = -1; need 0..1000000");
  q = Approach();
  q.X_WE.translation().y() = INFINITY;
  EXPECT_EQ(error(q), "X_WE.p = (0, inf, 0); need finite numbers");
  q = Approach();
  q.X_WE.translation().x() = 1.7e308;  // finite, but every product with it overflows
  EXPECT_EQ(error(q), "X_WE.p = (1.7e+308, 0.5, 0); need coordinates within +-1000000");
}

// A gravity direction other than the map's: the cylinder is recomputed from the stored
// mesh (here a box of 0.1 x 0.1 x 0.2 m), so top and side are told apart along it.
TEST(Engine, CylinderForAnotherGravityFromTheStoredMesh) {
  store::MapData d = SyntheticMap();
  auto& o = *d.object;
  o.vertices.clear();
  o.triangles.clear();
  for (int i = 0; i < 8; ++i)
    o.vertices.insert(o.vertices.end(), {i & 1 ? 0.05f : -0.05f, i & 2 ? 0.05f : -0.05f, i & 4 ? 0.1f : -0.1f});
  for (const auto& t : std::vector<std::array<std::uint32_t, 3>>{{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                                                                 {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}})
    o.triangles.insert(o.triangles.end(), t.begin(), t.end());
  const ServedMap map("box", "box.h5", d);
  EXPECT_NEAR(map.Cylinder(Eigen::Vector3d::UnitZ()).h_t, 0.05, kTol);  // the stored one
  const GravityCylinder x = map.Cylinder(Eigen::Vector3d::UnitX());     // lying on its side
  EXPECT_NEAR(x.h_t, 0.05, kCylinderSampling);
  EXPECT_NEAR(x.h_b, 0.05, kCylinderSampling);
  EXPECT_NEAR(x.r_c, 0.05, kCylinderRadius);
}

// Issue 22 items 11 and 17: a huge gravity vector is its direction; cylinders of other
// directions computed by many threads at once are the ones one thread computes.
TEST(Engine, GravityScaleAndConcurrentCylinders) {
  const ServedMap map = Map();
  RateScratch scratch;
  RateRequest unit = Approach(), huge = Approach();
  unit.gravity_W = Eigen::Vector3d(0.3, 0.0, -1.0).normalized();
  huge.gravity_W = Eigen::Vector3d(0.3e300, 0.0, -1e300);
  const RateResult a = RateTargetPose(map, unit, scratch), b = RateTargetPose(map, huge, scratch);
  EXPECT_EQ(a.target.row, b.target.row);
  EXPECT_EQ(a.target.lambda, b.target.lambda);
  std::vector<Eigen::Vector3d> ups;
  for (int i = 0; i < 40; ++i) ups.push_back(Eigen::Vector3d(std::cos(0.3 * i), std::sin(0.3 * i), 0.2 * (i % 5) - 0.4).normalized());
  const ServedMap fresh = Map();
  std::vector<GravityCylinder> one;
  for (const auto& u : ups) one.push_back(fresh.Cylinder(u));
  const ServedMap shared = Map();
  std::vector<std::vector<GravityCylinder>> many(4, std::vector<GravityCylinder>(ups.size()));
  std::vector<std::thread> threads;
  for (std::size_t t = 0; t < many.size(); ++t)
    threads.emplace_back([&, t] {
      for (int round = 0; round < 3; ++round)
        for (std::size_t i = 0; i < ups.size(); ++i) many[t][(i + 7 * t) % ups.size()] = shared.Cylinder(ups[(i + 7 * t) % ups.size()]);
    });
  for (auto& t : threads) t.join();
  for (const auto& m : many)
    for (std::size_t i = 0; i < ups.size(); ++i) {
      EXPECT_EQ(m[i].r_c, one[i].r_c) << i;
      EXPECT_EQ(m[i].h_t, one[i].h_t) << i;
      EXPECT_EQ(m[i].h_b, one[i].h_b) << i;
    }
}

TEST(Engine, MapsWithoutObjectAreRefusedByName) {
  store::MapData d = SyntheticMap();
  d.object.reset();
  EXPECT_EQ(test::ErrorOf([&] { ServedMap("x", "old.h5", d); }),
            "old.h5: the map has no /object group or approach_axis_P (written by an older graspmap); rebuild it with "
            "graspmap build to serve it");
}

// A map without /hand (schema 1-4) still serves; the weight under another gravity falls
// back to the stored one, and computing it says to rebuild, naming the file.
TEST(Engine, MapsWithoutHandServeTheStoredWeight) {
  const ServedMap map = Map();
  ASSERT_FALSE(map.has_hand());
  WeightScratch sc;
  const Eigen::Vector3d sideways(1.0, 0.0, 0.0);
  EXPECT_EQ(map.WeightAlong(0, sideways, WeightKind::kSafe, sc), static_cast<double>(map.data().max_weight[0]));
  EXPECT_EQ(test::ErrorOf([&] { map.ComputeWeight(0, sideways, WeightKind::kSafe, sc); }),
            "synthetic.h5: the map has no /hand group (written before schema 5); rebuild it with graspmap build for "
            "weights along another gravity");
  RateScratch scratch;
  RateRequest r;
  r.gravity_W = sideways;
  r.X_WE.translation() = map.VoxelCenter(map.data().voxel[0]);
  const auto near = GraspsNear(map, r, scratch);
  ASSERT_FALSE(near.ranked.empty());
  for (const auto& rp : near.ranked) EXPECT_EQ(rp.weight, static_cast<double>(map.data().max_weight[rp.row]));
}


// Issue 43, findings 5 and 6: a map whose digest is valid but whose stored object does
// not fit its grid is refused when served, naming the field and value: a 5e7 m cylinder
// (35 s per rating), a CM or p_min far away, display-mesh vertices scaled x1000 (4.9 GB
// of surface samples), a display mesh of too much surface.
TEST(Engine, CraftedObjectGeometryIsRefusedWhenServed) {
  auto refused = [](const std::function<void(store::MapData&)>& craft) {
    store::MapData d = SyntheticMap();
    craft(d);
    return test::ErrorOf([&] { ServedMap("x", "crafted.h5", d); });
  };
  EXPECT_EQ(refused([](store::MapData& d) { d.object->cylinder.r_c = 5e7; }),
            "crafted.h5: /object cylinder r_c = 50000000 m; need 0..0.5196152422706632 m (the map box's diagonal)");
  EXPECT_EQ(refused([](store::MapData& d) { d.object->cylinder.h_b = 1e300; }),
            "crafted.h5: /object cylinder h_b = 1e+300 m; need 0..0.5196152422706632 m (the map box's diagonal)");
  EXPECT_THAT(refused([](store::MapData& d) { d.attrs.com_O = {1e15, 0.0, 0.0}; }),
              testing::StartsWith("crafted.h5: com_O = (1000000000000000, 0, 0) lies outside the map's box"));
  EXPECT_EQ(refused([](store::MapData& d) { d.p_min = {1e300, 0.0, 0.0}; }),
            "crafted.h5: /grid p_min = (1e+300, 0, 0); need within +-100 m of the object");
  EXPECT_EQ(refused([](store::MapData& d) {
              for (auto& v : d.object->vertices) v *= 1000.0f;
            }),
            "crafted.h5: /object/vertices row 1 = (10, 0, 0) lies outside the map's box");
  EXPECT_THAT(refused([](store::MapData& d) {
                d.p_min = {-5.0, -5.0, -5.0};
                d.resolution = d.attrs.resolution = 10.0 / 3.0;
                d.attrs.com_O = {0.0, 0.0, 0.0};
                d.object->vertices = {-4.9f, -4.9f, 0.0f, 4.9f, -4.9f, 0.0f, 0.0f, 4.9f, 0.0f};
              }),
              testing::HasSubstr("crafted.h5: /object's display mesh has 48 m^2 of surface, 1.07e+07 samples at 0.003 m; need at most 4e+06"));
  EXPECT_NO_THROW(ServedMap("ok", "synthetic.h5", SyntheticMap()));
  // Written to a file (its digest valid), the registry refuses it and names the file.
  const auto dir = test::FreshDir("crafted_object");
  store::MapData d = SyntheticMap();
  d.object->cylinder.r_c = 5e7;
  store::WriteMap(d, dir / "crafted.h5");
  EXPECT_EQ(test::ErrorOf([&] { MapRegistry({{"m", dir / "crafted.h5"}}); }),
            (dir / "crafted.h5").string() + ": /object cylinder r_c = 50000000 m; need 0..0.5196152422706632 m (the map box's diagonal)");
  // The server's check child builds the served map too (finding 6: it only read the file),
  // so the map is refused by its check, in the child.
  MapChecker child;
  child.command = {GRASPMAP_SERVE_EXE, "--check-map"};
  child.timeout_seconds = 60.0;
  EXPECT_THAT(test::ErrorOf([&] { MapRegistry({{"m", dir / "crafted.h5"}}, child); }),
              testing::AllOf(testing::HasSubstr("crafted.h5: refused: its check (`"),
                             testing::HasSubstr("ended with exit code 1: graspmap serve: error: "),
                             testing::HasSubstr("/object cylinder r_c = 50000000 m")));
  store::WriteMap(SyntheticMap(), dir / "sound.h5");
  EXPECT_NO_THROW(MapRegistry({{"m", dir / "sound.h5"}}, child));
}

// Issue 43, finding 5: a rating stops once its deadline has passed (DeadlineError, mapped
// to DEADLINE_EXCEEDED), and one with time left answers as without a deadline.
TEST(Engine, RatingsStopAtTheirDeadline) {
  const ServedMap map = Map();
  RateScratch scratch;
  RateRequest q = Approach();
  q.deadline = std::chrono::steady_clock::now() - std::chrono::milliseconds(1);
  EXPECT_THAT(test::ErrorOf([&] { RateTargetPose(map, q, scratch); }),
              testing::StartsWith("the deadline passed after 0 of 3 candidates rated"));
  EXPECT_THROW(RateTargetPose(map, q, scratch), DeadlineError);
  EXPECT_THROW(GraspsNear(map, q, scratch), DeadlineError);
  q.deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  const RateResult r = RateTargetPose(map, q, scratch);
  EXPECT_EQ(r.reason, RateReason::kTargetFound);
  EXPECT_EQ(r.target.row, RateTargetPose(map, Approach(), scratch).target.row);
}

// A map checker that is a shell script (the map's path is its $0).
MapChecker ShellChecker(const std::string& script, double timeout_seconds) {
  MapChecker checker;
  checker.command = {"/bin/sh", "-c", script};
  checker.timeout_seconds = timeout_seconds;
  return checker;
}

// Issue 22 item 3: a file whose check crashes, hangs or fails in the child is refused with
// what the child said, and the registry keeps serving the maps it had.
TEST(MapRegistry, ChildChecksGuardEveryLoad) {
  const auto dir = test::FreshDir("registry_checks");
  store::WriteMap(SyntheticMap(), dir / "m.h5");
  // The checker: a shell that crashes, hangs or fails when a marker file sits beside the
  // map (the map's path is its $0), and passes otherwise.
  MapChecker checker = ShellChecker(
      "[ -e \"$0.segv\" ] && kill -SEGV $$; [ -e \"$0.hang\" ] && sleep 30; "
      "[ -e \"$0.fail\" ] && { echo 'graspmap: error: it is broken'; exit 3; }; exit 0",
      1.0);
  MapRegistry registry({{"m", dir / "m.h5"}}, checker);
  const auto before = registry.maps();
  ASSERT_EQ(before->size(), 1u);
  const std::string prefix = (dir / "m.h5").string() + ": refused: its check (`/bin/sh -c ";
  test::WriteFile(dir / "m.h5.segv", "");
  EXPECT_THAT(test::ErrorOf([&] { registry.Reload(); }),
              testing::AllOf(testing::StartsWith(prefix), testing::HasSubstr("ended with signal 11 (Segmentation fault)")));
  std::filesystem::remove(dir / "m.h5.segv");
  test::WriteFile(dir / "m.h5.hang", "");
  EXPECT_THAT(test::ErrorOf([&] { registry.Reload(); }), testing::HasSubstr("ended with no answer within 1 s (killed)"));
  std::filesystem::remove(dir / "m.h5.hang");
  test::WriteFile(dir / "m.h5.fail", "");
  EXPECT_THAT(test::ErrorOf([&] { registry.Reload(); }), testing::HasSubstr("ended with exit code 3: graspmap: error: it is broken"));
  EXPECT_EQ(registry.maps(), before);  // still the maps it had
  std::filesystem::remove(dir / "m.h5.fail");
  registry.Reload();
  EXPECT_NE(registry.maps(), before);
  // A checker that cannot be started is an error too, not a crash.
  checker.command = {"/nonexistent/checker"};
  EXPECT_THAT(test::ErrorOf([&] { MapRegistry({{"m", dir / "m.h5"}}, checker); }),
              testing::HasSubstr("/nonexistent/checker: cannot start"));
}

// Issue 43, finding 10: 16 concurrent reloads run one check at a time, and the calls that
// arrive during a reload are all answered by one more (2 runs, not 16); a failed run's
// error reaches every call it answered.
TEST(MapRegistry, ConcurrentReloadsRunOneAtATime) {
  const auto dir = test::FreshDir("registry_concurrent");
  store::WriteMap(SyntheticMap(), dir / "m.h5");
  // The checker notes how many checks run at once (a directory per running check).
  const MapChecker checker = ShellChecker(
      "d=\"$0.running.$$\"; mkdir \"$d\"; n=$(ls -d \"$0\".running.* | wc -l); echo $n >> \"$0.counts\"; "
      "sleep 0.3; rmdir \"$d\"; [ -e \"$0.fail\" ] && { echo broken; exit 3; }; exit 0",
      30.0);
  MapRegistry registry({{"m", dir / "m.h5"}}, checker);
  ASSERT_EQ(registry.reloads_run(), 1u);
  std::filesystem::remove(dir / "m.h5.counts");
  std::atomic<int> failures{0};
  auto reload_all = [&](int n) {
    std::vector<std::thread> threads;
    for (int i = 0; i < n; ++i)
      threads.emplace_back([&] {
        try {
          registry.Reload();
        } catch (const Error&) {
          ++failures;
        }
      });
    for (auto& t : threads) t.join();
  };
  reload_all(16);
  EXPECT_EQ(failures.load(), 0);
  EXPECT_LE(registry.reloads_run(), 3u);  // the constructor's, the first call's, one for the rest
  const std::string counts = test::ReadFile(dir / "m.h5.counts");
  EXPECT_EQ(counts.find_first_not_of("1\n"), std::string::npos) << counts;  // never two checks at once
  test::WriteFile(dir / "m.h5.fail", "");
  const auto before = registry.reloads_run();
  reload_all(8);
  EXPECT_EQ(failures.load(), 8);  // every call hears of the failed run that answered it
  EXPECT_LE(registry.reloads_run() - before, 2u);
}

}  // namespace
}  // namespace graspmap::server
