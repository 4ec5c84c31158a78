// Scene-aware queries (issue 21): the engine's sphere-cover test against FCL on the hand's
// full collision geometry (never a pose FCL finds in an obstacle), a table under the
// object, and the scene's validation. Builds a small map of the bundled hand.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>

#include <fcl/fcl.h>

#include "graspmap/core/hand_tree.h"
#include "graspmap/core/segment_box.h"
#include "graspmap/hands/kinematics.h"
#include "graspmap/jobs/job.h"
#include "graspmap/server/engine.h"
#include "graspmap/server/fixture_sim.h"
#include "graspmap/store/map_file.h"
#include "test_support.h"

namespace graspmap::server {
namespace {

using testing::HasSubstr;

constexpr double kApproach = 0.1;  // m, the scene's approach distance in these tests
constexpr int kApproachSteps = 8;  // FCL checks along the approach

struct Fixture {
  std::filesystem::path dir;
  store::MapData data;
  hands::HandModel hand;
};

const Fixture& Built() {
  static const Fixture f = [] {
    Fixture x;
    // A directory per test process: ctest runs the tests of this file in parallel.
    x.dir = test::FreshDir(std::string("scene_map_") + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    jobs::JobSpec j;
    j.hand = "dlr_hit2_like";
    j.object = "cylinder";
    j.output = x.dir / "map.h5";
    j.workspace.resolution = 0.002;
    j.workspace.fixed_samples = 1u << 18;
    j.map.resolution = 0.03;
    j.map.k_z = 26;
    j.map.k_xy = 6;
    j.map.seed = 3;
    jobs::RunOptions o;
    o.cache_dir = x.dir / "cache";
    std::filesystem::create_directories(o.cache_dir);
    jobs::RunJob(j, o);
    x.data = store::ReadMap(j.output);
    x.hand = hands::LoadHand(hands::ResolveHandPath("dlr_hit2_like"));
    return x;
  }();
  return f;
}

// FCL on the full geometry: whether any link meets `obstacle` (object frame), the hand
// open at the steps of its approach to row's pose, or closed at q_goal.
bool FclCollides(const Fixture& f, const ServedMap& map, std::uint32_t row, const fcl::CollisionObjectd& obstacle) {
  const auto& d = f.data;
  Eigen::Isometry3d X_OP = Eigen::Isometry3d::Identity();
  X_OP.linear() = map.R_OP(d.orientation[row]).toRotationMatrix();
  X_OP.translation() = map.VoxelCenter(d.voxel[row]);
  const Eigen::Vector3d a_O = X_OP.linear() * f.hand.approach_axis_P().normalized();
  auto meets = [&](const Eigen::VectorXd& q, const Eigen::Vector3d& shift) {
    hands::HandData hd;
    hands::ForwardKinematics(f.hand, q, hd);
    for (std::size_t l = 0; l < f.hand.links().size(); ++l)
      for (const auto& shape : f.hand.links()[l].collisions) {
        Eigen::Isometry3d X = X_OP * hd.X_PL[l] * shape.X_LG;
        X.translation() += shift;
        fcl::CollisionObjectd link(shape.fcl_geometry, fcl::Transform3d(X.matrix()));
        fcl::CollisionRequestd req;
        fcl::CollisionResultd res;
        if (fcl::collide(&link, &obstacle, req, res) > 0) return true;
      }
    return false;
  };
  for (int s = 0; s <= kApproachSteps; ++s)
    if (meets(f.hand.q_open(), -kApproach * s / kApproachSteps * a_O)) return true;
  Eigen::VectorXd q(d.num_joints);
  for (int k = 0; k < d.num_joints; ++k) q[k] = d.q_goal[static_cast<std::size_t>(row) * d.num_joints + k];
  return meets(q, Eigen::Vector3d::Zero());
}

// A box turned about a random axis, its centre within +-spread of the origin, each half
// extent min_half + up to spread * half_scale.
ObstacleBox RandomBox(std::mt19937_64& rng, double spread, double min_half, double half_scale) {
  std::normal_distribution<double> gauss;
  std::uniform_real_distribution<double> u(-spread, spread);
  ObstacleBox b;
  b.X_WB.linear() = Eigen::AngleAxisd(u(rng) * 20, Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)).normalized()).toRotationMatrix();
  b.X_WB.translation() = Eigen::Vector3d(u(rng), u(rng), u(rng));
  for (int i = 0; i < 3; ++i) b.half_extents[i] = min_half + half_scale * std::abs(u(rng));
  return b;
}

TEST(Scene, SphereCoverNeverMissesWhatFclFinds) {
  const Fixture& f = Built();
  const ServedMap map("m", f.dir / "map.h5", f.data);
  ASSERT_TRUE(map.has_hand());
  ASSERT_GT(f.data.num_poses(), 20u);
  std::mt19937_64 rng(21);
  std::normal_distribution<double> gauss;
  std::uniform_real_distribution<double> u(-0.12, 0.12);
  WeightScratch sc;
  int fcl_hits = 0, cover_hits = 0, checked = 0;
  for (int trial = 0; trial < 40; ++trial) {
    Scene scene;
    scene.approach_distance = kApproach;
    std::shared_ptr<fcl::CollisionGeometryd> geometry;
    if (trial % 2 == 0) {
      SupportPlane p;
      p.n_W = Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)).normalized();
      p.offset = p.n_W.dot(Eigen::Vector3d(u(rng), u(rng), u(rng)));
      scene.planes.push_back(p);
      geometry = std::make_shared<fcl::Halfspaced>(p.n_W, p.offset);
    } else {
      const ObstacleBox b = RandomBox(rng, 0.12, 0.01, 0.05 / 0.12);
      scene.boxes.push_back(b);
      geometry = std::make_shared<fcl::Boxd>(2.0 * b.half_extents);
    }
    const Eigen::Isometry3d X_WB = scene.boxes.empty() ? Eigen::Isometry3d::Identity() : scene.boxes[0].X_WB;
    const fcl::CollisionObjectd obstacle(geometry, fcl::Transform3d(X_WB.matrix()));
    const LocalScene local = ToObjectFrame(scene, Eigen::Isometry3d::Identity());
    for (std::uint32_t row = static_cast<std::uint32_t>(trial % 3); row < f.data.num_poses(); row += 3) {
      const bool fcl = FclCollides(f, map, row, obstacle);
      const bool cover = map.CollidesWithScene(row, local, sc);
      ASSERT_TRUE(cover || !fcl) << "row " << row << " trial " << trial << ": FCL finds the hand in the obstacle, the cover does not";
      fcl_hits += fcl;
      cover_hits += cover;
      ++checked;
    }
  }
  // Both outcomes occur, and false alarms stay a minority of the cover's hits.
  EXPECT_GT(fcl_hits, checked / 10);
  EXPECT_LT(fcl_hits, checked);
  EXPECT_LE(cover_hits - fcl_hits, std::max(3, cover_hits / 4));
  std::printf("%d checks: FCL %d in collision, the cover %d\n", checked, fcl_hits, cover_hits);
}

// The engine's hierarchy (hand, link and cluster bounds, tests in each link's frame)
// against every sphere of the cover tested on its own in the object frame: the same
// answer for every pose and scene, but where a sphere's margin is within kTieMargin of 0
// (rounding may decide those either way).
TEST(Scene, HierarchyAnswersAsEverySphereOnItsOwn) {
  constexpr double kTieMargin = 1e-9;  // m
  const Fixture& f = Built();
  const ServedMap map("m", f.dir / "map.h5", f.data);
  const auto& h = *f.data.hand;
  const HandTree tree = hands::KinematicTree(f.hand);
  const auto Q = static_cast<std::size_t>(f.data.num_joints);
  // The least margin (distance - radius) of any sphere against any obstacle.
  auto brute = [&](std::uint32_t row, const LocalScene& scene) {
    Eigen::Isometry3d X_OP = Eigen::Isometry3d::Identity();
    X_OP.linear() = map.R_OP(f.data.orientation[row]).toRotationMatrix();
    X_OP.translation() = map.VoxelCenter(f.data.voxel[row]);
    const Eigen::Vector3d sweep = -scene.approach_distance * (X_OP.linear() * map.approach_axis_P());
    double margin = std::numeric_limits<double>::infinity();
    auto spheres = [&](const Eigen::VectorXd& q, const Eigen::Vector3d& s) {
      std::vector<Eigen::Isometry3d> X_PL(tree.links.size());
      ForwardKinematics(tree, q, X_PL);
      for (std::size_t i = 0; i < h.sphere_radius.size(); ++i) {
        const Eigen::Vector3d c_L(h.sphere_center[3 * i], h.sphere_center[3 * i + 1], h.sphere_center[3 * i + 2]);
        const Eigen::Vector3d c = X_OP * X_PL[static_cast<std::size_t>(h.sphere_link[i])] * c_L;
        const double r = h.sphere_radius[i];
        for (const auto& p : scene.planes)
          margin = std::min(margin, std::min(p.n_W.dot(c + s), p.n_W.dot(c)) - p.offset - r);
        for (std::size_t k = 0; k < scene.X_BO.size(); ++k)
          margin = std::min(margin, std::sqrt(SegmentBoxSquaredDistance(scene.X_BO[k] * (c + s), scene.X_BO[k] * c,
                                                                        scene.half_extents[k])) - r);
      }
    };
    spheres(Eigen::Map<const Eigen::VectorXd>(h.q_open.data(), static_cast<Eigen::Index>(Q)), sweep);
    Eigen::VectorXd q(static_cast<Eigen::Index>(Q));
    for (std::size_t k = 0; k < Q; ++k) q[static_cast<Eigen::Index>(k)] = f.data.q_goal[row * Q + k];
    spheres(q, Eigen::Vector3d::Zero());
    return margin;
  };
  std::mt19937_64 rng(23);
  std::normal_distribution<double> gauss;
  WeightScratch sc;
  int hits = 0, clear = 0, ties = 0;
  for (int trial = 0; trial < 6; ++trial) {
    Scene scene;
    scene.approach_distance = 0.05 + 0.02 * trial;
    scene.planes.push_back({Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)).normalized(), -0.08});
    for (int b = 0; b < 5; ++b) scene.boxes.push_back(RandomBox(rng, 0.15, 0.0, 0.2));
    const LocalScene local = ToObjectFrame(scene, Eigen::Isometry3d::Identity());
    for (std::uint32_t row = static_cast<std::uint32_t>(trial); row < f.data.num_poses(); row += 4) {
      const double margin = brute(row, local);
      if (std::abs(margin) < kTieMargin) {
        ++ties;
        continue;
      }
      const bool hit = margin <= 0.0;
      ASSERT_EQ(map.CollidesWithScene(row, local, sc), hit) << "row " << row << " trial " << trial << " margin " << margin;
      hits += hit;
      clear += !hit;
    }
  }
  EXPECT_GT(hits, 20);
  EXPECT_GT(clear, 20);
  EXPECT_LE(ties, 2);
}

// The object standing on a table (the plane through the bottom of its box): no pose the
// engine offers has its hand through the table (FCL on the full geometry), and the
// approaches from below are skipped and counted.
TEST(Scene, NoOfferedPoseGoesThroughTheTable) {
  const Fixture& f = Built();
  const ServedMap map("m", f.dir / "map.h5", f.data);
  const double bottom = f.data.object->bbox_min[2];
  Scene scene;
  scene.approach_distance = kApproach;
  scene.planes.push_back({Eigen::Vector3d::UnitZ(), bottom});
  const fcl::CollisionObjectd table(std::make_shared<fcl::Halfspaced>(Eigen::Vector3d::UnitZ(), bottom), fcl::Transform3d::Identity());
  RateScratch scratch;
  std::size_t offered = 0, skipped = 0;
  for (std::int64_t v = 0; v < f.data.num_voxels(); ++v) {
    if (f.data.valid_count[static_cast<std::size_t>(v)] == 0) continue;
    RateRequest r;
    r.X_WE.translation() = map.VoxelCenter(v);
    r.scene = scene;
    const NearResult near = GraspsNear(map, r, scratch);
    skipped += near.scene_skipped;
    for (const auto& rp : near.ranked) {
      ++offered;
      EXPECT_FALSE(FclCollides(f, map, rp.row, table)) << "row " << rp.row;
    }
    EXPECT_EQ(near.ranked.size() + near.scene_skipped, f.data.valid_count[static_cast<std::size_t>(v)]);
  }
  EXPECT_GT(offered, 0u);
  EXPECT_GT(skipped, 0u);
  std::printf("table at z = %.3f: %zu poses offered, %zu skipped\n", bottom, offered, skipped);
  // RateTargetPose: the target is clear of the table too, and the count is reported.
  RateRequest r;
  r.X_WE.translation() = Eigen::Vector3d(0.0, 0.0, bottom - 0.2);
  r.v_user_W = Eigen::Vector3d(0.0, 0.0, 0.1);
  r.scene = scene;
  r.max_candidates = 5;
  const RateResult res = RateTargetPose(map, r, scratch);
  if (res.reason == RateReason::kTargetFound) {
    for (const auto& rp : res.ranked) EXPECT_FALSE(FclCollides(f, map, rp.row, table)) << "row " << rp.row;
  } else {
    EXPECT_GT(res.scene_skipped, 0u);
  }
}

TEST(Scene, BadScenesAndMapsWithoutHandAreNamed) {
  const Fixture& f = Built();
  const ServedMap map("m", f.dir / "map.h5", f.data);
  RateScratch scratch;
  auto error = [&](const std::function<void(Scene&)>& edit) {
    RateRequest r;
    r.scene = Scene{};
    r.scene->planes.push_back({Eigen::Vector3d::UnitZ(), 0.0});
    r.scene->boxes.push_back({Eigen::Isometry3d::Identity(), Eigen::Vector3d(0.1, 0.1, 0.1)});
    edit(*r.scene);
    return test::ErrorOf([&] { RateTargetPose(map, r, scratch); });
  };
  EXPECT_THAT(error([](Scene& s) { s.planes[0].n_W = Eigen::Vector3d(0, 0, 2); }),
              HasSubstr("scene.planes[0].n_W = (0, 0, 2) has norm 2; need a unit normal"));
  EXPECT_THAT(error([](Scene& s) { s.boxes[0].half_extents.y() = -0.1; }),
              HasSubstr("scene.boxes[0].half_extents = (0.1, -0.1, 0.1); need >= 0"));
  EXPECT_THAT(error([](Scene& s) { s.planes[0].offset = NAN; }), HasSubstr("scene.planes[0].offset = nan; need a finite number"));
  EXPECT_THAT(error([](Scene& s) { s.approach_distance = -1.0; }), HasSubstr("scene.approach_distance = -1; need 0..2 m"));
  store::MapData old = f.data;
  old.hand.reset();
  const ServedMap without("old", "old.h5", old);
  RateRequest r;
  r.X_WE.translation() = without.VoxelCenter(old.voxel[0]);
  r.scene = Scene{};
  r.scene->planes.push_back({Eigen::Vector3d::UnitZ(), -1.0});
  try {
    GraspsNear(without, r, scratch);
    FAIL() << "no MapPreconditionError";
  } catch (const MapPreconditionError& e) {
    EXPECT_THAT(e.what(), HasSubstr("old.h5: the map has no /hand group (written before schema 5), so its hand cannot be placed "
                                    "in a scene; rebuild it with graspmap build"));
  }
}

// GraspsNear's filters: every pose it gives holds at least min_weight along the request's
// gravity, approaches within the cone and uses the required fingers; without filters it
// gives every pose of the voxel; bad filters are named.
TEST(Scene, GraspsNearFilters) {
  const Fixture& f = Built();
  const ServedMap map("m", f.dir / "map.h5", f.data);
  RateScratch scratch;
  std::size_t all = 0, heavy = 0, coned = 0, fingered = 0;
  const Eigen::Vector3d down(0.0, 0.0, -1.0);
  std::vector<float> weights = f.data.max_weight;
  std::nth_element(weights.begin(), weights.begin() + static_cast<std::ptrdiff_t>(weights.size() / 2), weights.end());
  const double median = weights[weights.size() / 2];
  for (std::int64_t v = 0; v < f.data.num_voxels(); ++v) {
    if (f.data.valid_count[static_cast<std::size_t>(v)] == 0) continue;
    RateRequest r;
    r.X_WE.translation() = map.VoxelCenter(v);
    all += GraspsNear(map, r, scratch).ranked.size();
    r.min_weight = median;
    for (const auto& rp : GraspsNear(map, r, scratch).ranked) {
      EXPECT_GE(rp.weight, median);
      ++heavy;
    }
    r.min_weight = 0.0;
    r.approach_cone_W = std::pair{down, 60.0 * std::numbers::pi / 180.0};
    for (const auto& rp : GraspsNear(map, r, scratch).ranked) {
      EXPECT_GE((map.R_OP(f.data.orientation[rp.row]) * map.approach_axis_P()).dot(down), std::cos(std::numbers::pi / 3) - 1e-12);
      ++coned;
    }
    r.approach_cone_W.reset();
    r.required_fingers = 0b11;  // thumb and index
    for (const auto& rp : GraspsNear(map, r, scratch).ranked) {
      EXPECT_EQ(f.data.finger_mask[rp.row] & 0b11u, 0b11u);
      ++fingered;
    }
  }
  EXPECT_EQ(all, f.data.num_poses());
  for (const std::size_t n : {heavy, coned, fingered}) {
    EXPECT_GT(n, 0u);
    EXPECT_LT(n, all);
  }
  std::printf("GraspsNear over every voxel: %zu poses; >= the median weight %zu, approach within 60 deg of down %zu, thumb and index %zu\n",
              all, heavy, coned, fingered);
  RateRequest bad;
  bad.min_weight = -1.0;
  EXPECT_THAT(test::ErrorOf([&] { GraspsNear(map, bad, scratch); }), HasSubstr("min_weight_N = -1; need 0.."));
  bad.min_weight = 0.0;
  bad.approach_cone_W = std::pair{Eigen::Vector3d::Zero(), 0.5};
  EXPECT_THAT(test::ErrorOf([&] { GraspsNear(map, bad, scratch); }), HasSubstr("approach_cone.axis_W = (0, 0, 0); need a non-zero vector"));
}

// The small map served in process, and a rater over it, for the Study 3 tests.
struct StudyCase {
  ServedMap map{"m", Built().dir / "map.h5", Built().data};
  RateScratch scratch;
  Rater rate = [this](const RateRequest& q) { return RateTargetPose(map, q, scratch); };
};

// Study 3 on a table (fixture-sim --table): no successful trial ends at a pose whose hand
// goes through the table, and a study without the table on the same map is unchanged by it.
TEST(Scene, StudyOnATableNeverGraspsThroughIt) {
  StudyCase c;
  StudyParams sp;
  sp.repetitions = 1;
  const StudyResult plain = RunStudy(c.map, c.rate, sp);
  sp.table = true;
  const StudyResult table = RunStudy(c.map, c.rate, sp);
  EXPECT_EQ(plain.through_table, 0);
  EXPECT_EQ(table.through_table, 0);
  ASSERT_EQ(plain.trials.size(), table.trials.size());
  int successes = 0;
  for (const auto& t : table.trials) successes += t.success;
  EXPECT_GT(successes, 0);
  std::printf("Study 3 on the small map: %d of %zu trials grasp on the table\n", successes, table.trials.size());
}

// A study of some conditions runs the same trials as the full study (each trial is seeded
// by its place in it), so a calibration on manual trials sees the full study's.
TEST(Scene, AStudyOfOneConditionRunsTheFullStudysTrials) {
  StudyCase c;
  StudyParams sp;
  sp.repetitions = 1;
  const StudyResult full = RunStudy(c.map, c.rate, sp);
  sp.conditions = {Condition::kTriggerFar};
  const StudyResult far = RunStudy(c.map, c.rate, sp);
  std::vector<TrialResult> expected;
  for (const auto& t : full.trials)
    if (t.condition == Condition::kTriggerFar) expected.push_back(t);
  ASSERT_EQ(far.trials.size(), expected.size());
  for (std::size_t i = 0; i < expected.size(); ++i) {
    EXPECT_EQ(far.trials[i].outcome, expected[i].outcome) << i;
    EXPECT_EQ(far.trials[i].time, expected[i].time) << i;
    EXPECT_EQ(far.trials[i].path, expected[i].path) << i;
  }
  ASSERT_EQ(far.summary.size(), 2u);  // undistorted, distorted
  sp.conditions.clear();
  EXPECT_THAT(test::ErrorOf([&] { RunStudy(c.map, c.rate, sp); }), HasSubstr("at least one condition"));
}

// The calibration's errors are the stated sum over its grid's own manual results, and it
// keeps the grid point with the least; targets set to one point's results pick that point.
TEST(Scene, CalibrationPicksTheGridPointNearestTheTargets) {
  constexpr double kExact = 1e-12;
  const Fixture& f = Built();
  const ServedMap map("m", f.dir / "map.h5", f.data);
  StudyParams sp;
  sp.repetitions = 1;
  sp.grasp_angle_deg = 90.0;  // the small map (26 x 6 orientations) has few side grasps near 30 degrees
  CalibrationParams cp;
  cp.position_noise = {0.0, 0.03};
  cp.speed = {0.08, 0.15};
  const Calibration c = CalibrateOperator(map, sp, cp);
  ASSERT_EQ(c.grid.size(), 4u);
  auto term = [&](const ConditionSummary& s, double success, double time) {
    const double share = static_cast<double>(s.successes) / s.trials;
    const double t = s.successes ? s.mean_time : sp.time_limit;
    return std::pow((share - success) / cp.success_scale, 2) + std::pow((t - time) / cp.time_scale, 2);
  };
  for (const auto& p : c.grid) {
    EXPECT_EQ(p.undistorted.trials, 3);
    EXPECT_EQ(p.distorted.trials, 3);
    EXPECT_NEAR(p.error, term(p.undistorted, cp.success_undistorted, cp.time_undistorted) + term(p.distorted, cp.success_distorted, cp.time_distorted), kExact);
    EXPECT_LE(c.grid[c.best].error, p.error);
  }
  EXPECT_EQ(c.op.position_noise, c.grid[c.best].position_noise);
  EXPECT_EQ(c.op.speed, c.grid[c.best].speed);
  // The slower operator takes longer (same noise): the grid really varies the speed.
  EXPECT_GT(c.grid[0].undistorted.mean_time, c.grid[1].undistorted.mean_time);
  // Targets equal to the second point's results (no noise, the faster speed): it alone
  // has error 0.
  const CalibrationPoint& second = c.grid[1];
  ASSERT_GT(second.undistorted.successes, 0);
  ASSERT_GT(second.distorted.successes, 0);
  CalibrationParams to_second = cp;
  to_second.success_undistorted = static_cast<double>(second.undistorted.successes) / second.undistorted.trials;
  to_second.time_undistorted = second.undistorted.mean_time;
  to_second.success_distorted = static_cast<double>(second.distorted.successes) / second.distorted.trials;
  to_second.time_distorted = second.distorted.mean_time;
  const Calibration d = CalibrateOperator(map, sp, to_second);
  EXPECT_EQ(d.best, 1u);
  EXPECT_NEAR(d.grid[1].error, 0.0, kExact);
  CalibrationParams bad = cp;
  bad.speed.clear();
  EXPECT_THAT(test::ErrorOf([&] { CalibrateOperator(map, sp, bad); }), HasSubstr("2 position noises x 0 speeds; need at least one of each"));
  bad = cp;
  bad.position_noise = {-0.01};
  EXPECT_THAT(test::ErrorOf([&] { CalibrateOperator(map, sp, bad); }), HasSubstr("calibration position noise = -0.01; need 0..0.5 m"));
  bad = cp;
  bad.speed = {3.0};
  EXPECT_THAT(test::ErrorOf([&] { CalibrateOperator(map, sp, bad); }), HasSubstr("operator speed = 3; need 0..2 m/s"));
}

}  // namespace
}  // namespace graspmap::server
