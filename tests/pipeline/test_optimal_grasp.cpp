// Optimal grasp inside contact regions (issue 3, item 7): Alg. 7 against brute force.
#include <gtest/gtest.h>

#include <algorithm>
#include <numbers>
#include <random>

#include <Eigen/Geometry>

#include "graspmap/objects/object_model.h"
#include "graspmap/pipeline/icr.h"
#include "graspmap/pipeline/optimal_grasp.h"
#include "object_cases.h"
#include "test_support.h"

namespace graspmap::pipeline {
namespace {

constexpr double kMeanDeviation = 0.05;
constexpr double kWorstDeviation = 0.25;

using testing::Cylinder;
using testing::Nearest;

// A finger modelled as a 3-axis joint at base b: torques are (p - b) x f, so the lever
// arm, and with it the achievable force, varies smoothly over the region.
FingerContact WithSphericalFinger(const Contact& c, const Eigen::Vector3d& b, double tau) {
  FingerContact f;
  f.contact = c;
  f.J_O.resize(3, 3);
  for (int a = 0; a < 3; ++a) f.J_O.col(a) = Eigen::Vector3d::Unit(a).cross(c.p_O - b);
  f.tau_max = JointTorques::Constant(3, tau);
  return f;
}

struct RegionCase {
  std::vector<std::vector<FingerContact>> regions;
  Wrench d;
};

// ICRs of random four-finger grasps on the cylinder, subsampled to `per_region` points,
// with finger bases 6 cm out along each initial normal.
std::vector<RegionCase> RegionCases(int count, int per_region, std::uint64_t seed) {
  const auto& shell = Cylinder().shell();
  const ContactPoints pts = PointsOf(shell);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  GraspParams gp;
  gp.torque_reference_O = Cylinder().mass().com_O;
  IcrScratch sc;
  IcrResult icr;
  std::vector<RegionCase> out;
  while (static_cast<int>(out.size()) < count) {
    std::vector<int> init;
    const double a0 = 2 * std::numbers::pi * u01(rng);
    for (int i = 0; i < 3; ++i) {
      const double a = a0 + 2.1 * i + 0.3 * (u01(rng) - 0.5);
      init.push_back(Nearest(shell, {0.025 * std::cos(a), 0.025 * std::sin(a), 0.08 * (u01(rng) - 0.5)}));
    }
    init.push_back(Nearest(shell, {0.01 * (u01(rng) - 0.5), 0.01 * (u01(rng) - 0.5), 0.06225}));
    ComputeIcr(pts, init, gp, {}, sc, icr);
    if (icr.status != IcrStatus::kOk) continue;
    RegionCase rc;
    for (std::size_t i = 0; i < 4; ++i) {
      std::vector<int> r = icr.regions[i];
      std::shuffle(r.begin() + 1, r.end(), rng);
      r.resize(std::min<std::size_t>(r.size(), static_cast<std::size_t>(per_region)));
      const Contact c0 = pts.contact(init[i]);
      const Eigen::Vector3d base = c0.p_O - 0.06 * c0.n_O;
      std::vector<FingerContact> region;
      for (const int k : r) region.push_back(WithSphericalFinger(pts.contact(k), base, 1.0));
      rc.regions.push_back(region);
    }
    rc.d = GravityDirection(Eigen::Vector3d(u01(rng) - 0.5, u01(rng) - 0.5, -1.0));
    out.push_back(rc);
  }
  return out;
}

TEST(OptimalGrasp, Alg7AgainstBruteForce) {
  const auto cases = RegionCases(12, 7, 3);
  GraspParams gp;
  gp.torque_reference_O = Cylinder().mass().com_O;
  const RayShootingParams rp;
  OptimalGraspParams op;
  OptimalGraspScratch sc;
  OptimalGraspResult alg7, brute;
  std::vector<double> dev;
  double evaluations = 0, random_dev = 0;
  for (const auto& rc : cases) {
    std::vector<std::span<const FingerContact>> regions(rc.regions.begin(), rc.regions.end());
    FindOptimalGrasp(regions, gp, rc.d, rp, op, sc, alg7);
    FindOptimalGraspBruteForce(regions, gp, rc.d, rp, op, sc, brute);
    ASSERT_EQ(brute.status, RayStatus::kOk);
    ASSERT_EQ(alg7.status, RayStatus::kOk);
    EXPECT_LE(alg7.t, brute.t * (1 + 1e-9));  // brute force is the global optimum
    // The reported choice really gives the reported t.
    std::vector<FingerContact> chosen;
    for (std::size_t i = 0; i < regions.size(); ++i) chosen.push_back(regions[i][static_cast<std::size_t>(alg7.choice[i])]);
    RayShootingScratch rs;
    RayShootingResult again;
    ShootRayTorqueLimited(chosen, gp, rc.d, rp, rs, again);
    EXPECT_DOUBLE_EQ(again.t, alg7.t);
    dev.push_back(1.0 - alg7.t / brute.t);
    // Baseline: the mean of 20 random picks.
    std::mt19937_64 rng(dev.size());
    for (int k = 0; k < 20; ++k) {
      for (std::size_t i = 0; i < regions.size(); ++i) chosen[i] = regions[i][rng() % regions[i].size()];
      ShootRayTorqueLimited(chosen, gp, rc.d, rp, rs, again);
      random_dev += (1.0 - (again.status == RayStatus::kOk ? again.t : 0.0) / brute.t) / 20.0;
    }
    evaluations += alg7.evaluations;
  }
  std::sort(dev.begin(), dev.end());
  double mean = 0;
  for (double x : dev) mean += x;
  mean /= static_cast<double>(dev.size());
  random_dev /= static_cast<double>(dev.size());
  std::printf("Alg. 7 vs brute force over %zu cases: mean deviation %.2f %%, worst %.2f %%, %.1f evaluations; "
              "random picks: mean deviation %.1f %%\n",
              dev.size(), 100 * mean, 100 * dev.back(), evaluations / static_cast<double>(dev.size()), 100 * random_dev);
  EXPECT_LT(mean, random_dev / 3);
  RecordProperty("worst_deviation_percent", std::to_string(100 * dev.back()));
  RecordProperty("mean_deviation_percent", std::to_string(100 * mean));
  // The thesis saw 2.2 %; Alg. 7 is a local search, so the bounds are loose, but the
  // comparison with random picks above catches a search that does not search.
  EXPECT_LE(mean, kMeanDeviation);
  EXPECT_LE(dev.back(), kWorstDeviation);
}

TEST(OptimalGrasp, SeededAndBoundedByItsInputs) {
  const auto cases = RegionCases(1, 6, 4);
  GraspParams gp;
  gp.torque_reference_O = Cylinder().mass().com_O;
  std::vector<std::span<const FingerContact>> regions(cases[0].regions.begin(), cases[0].regions.end());
  OptimalGraspScratch sc;
  OptimalGraspResult a, b;
  FindOptimalGrasp(regions, gp, cases[0].d, {}, {}, sc, a);
  FindOptimalGrasp(regions, gp, cases[0].d, {}, {}, sc, b);
  EXPECT_EQ(a.choice, b.choice);
  EXPECT_EQ(a.t, b.t);
  OptimalGraspParams op;
  op.brute_force_limit = 10;
  EXPECT_EQ(graspmap::test::ErrorOf([&] { FindOptimalGraspBruteForce(regions, gp, cases[0].d, {}, op, sc, a); }),
            "brute force over 432 combinations exceeds brute_force_limit = 10");
  std::vector<std::span<const FingerContact>> empty = {regions[0], {}};
  EXPECT_EQ(graspmap::test::ErrorOf([&] { FindOptimalGrasp(empty, gp, cases[0].d, {}, {}, sc, a); }),
            "region 1 is empty; every finger needs a candidate contact");
}

}  // namespace
}  // namespace graspmap::pipeline
