// The velocity mapping of the virtual fixture (thesis 4.3.2): zone values computed by
// hand, no overshoot, retraction, damped target updates, a full approach that ends at
// the target with its orientation, and no allocation in the step function.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <numbers>

#include "graspmap/server/fixture.h"
#include "test_support.h"

// Counts allocations, to show that the control step makes none. (GCC 12 at -O2 takes the
// malloc/free pair of a replaced operator new/delete for a mismatch once inlined.)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
static std::atomic<long> g_allocations{0};
void* operator new(std::size_t n) {
  ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace graspmap::server {
namespace {

constexpr double kTol = 1e-12;
constexpr double kAlphaDigits = 1e-4;  // alpha = 0.3775 as written, four digits
constexpr double kDrawShare = 0.04;     // 2000 seeded draws: 3.7 sigma of a binomial share near 0.62

FixtureParams Params() {
  FixtureParams p;
  p.d1 = 0.1;
  p.d2 = 0.05;
  p.d3 = 0.2;
  return p;
}

FixtureOutput StepAt(const FixtureParams& p, FixtureState& s, double d, const Eigen::Vector3d& v = {-0.1, 0.0, 0.0}) {
  FixtureInput in;
  in.p_msr_W = Eigen::Vector3d(d, 0.0, 0.0);
  in.v_user_W = v;
  FixtureOutput out;
  FixtureStep(p, in, s, out);
  return out;
}

TEST(Fixture, ZonesAlphaAndInterpolationFraction) {
  const FixtureParams p = Params();
  FixtureState s = StartFixture(p, Eigen::Quaterniond::Identity());
  auto o = StepAt(p, s, 0.40);
  EXPECT_EQ(o.zone, Zone::kOuter);
  EXPECT_EQ(o.alpha, 0.0);
  EXPECT_EQ(o.t, 0.0);
  o = StepAt(p, s, 0.35);  // the outer border: continuous
  EXPECT_EQ(o.zone, Zone::kInterpolation);
  EXPECT_NEAR(o.alpha, 0.0, kTol);
  EXPECT_NEAR(o.t, 0.0, kTol);
  o = StepAt(p, s, 0.25);  // x = 1/2
  EXPECT_NEAR(o.alpha, (std::exp(-0.5) - std::exp(-1.0)) / (1.0 - std::exp(-1.0)), kTol);
  EXPECT_NEAR(o.t, 0.5, kTol);
  o = StepAt(p, s, 0.15);
  EXPECT_EQ(o.zone, Zone::kBuffer);
  EXPECT_EQ(o.alpha, 1.0);
  EXPECT_EQ(o.t, 1.0);
  o = StepAt(p, s, 0.05);
  EXPECT_EQ(o.zone, Zone::kAutonomous);
  EXPECT_EQ(o.alpha, 1.0);
  EXPECT_EQ(o.v_res_W, Eigen::Vector3d(-0.1, 0.0, 0.0));  // no target: the user's command
}

TEST(Fixture, VelocityBlendsTowardsTheTargetWithoutOvershoot) {
  const FixtureParams p = Params();
  FixtureState s = StartFixture(p, Eigen::Quaterniond::Identity());
  FixtureTarget t;
  t.valid = true;
  t.p_W = Eigen::Vector3d(0.08, 0.06, 0.0);
  t.q_W = Eigen::Quaterniond(Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitZ()));
  ASSERT_TRUE(OfferTarget(p, t, -1.0, Eigen::Vector3d(-0.1, 0, 0), s));
  // Interpolation zone at x = 1/2: v_res = (1 - a) v_user + a |v_user| dir (eq. 4.15, 4.16).
  auto o = StepAt(p, s, 0.25);
  const double a = o.alpha;
  const Eigen::Vector3d dir = (t.p_W - Eigen::Vector3d(0.25, 0, 0)).normalized();
  EXPECT_LT((o.v_res_W - ((1 - a) * Eigen::Vector3d(-0.1, 0, 0) + a * 0.1 * dir)).norm(), kTol);
  EXPECT_TRUE(o.q_cmd_W.isApprox(Eigen::Quaterniond::Identity().slerp(0.5, t.q_W), 1e-12));  // eq. 4.19
  // Buffer zone: fully autonomous direction, at the user's speed.
  o = StepAt(p, s, 0.15);
  EXPECT_NEAR(o.v_res_W.norm(), 0.1, kTol);
  EXPECT_NEAR(o.v_res_W.normalized().dot((t.p_W - Eigen::Vector3d(0.15, 0, 0)).normalized()), 1.0, kTol);
  // 2 mm short at 5 m/s with dt = 1 ms: the step lands on the target, not past it.
  FixtureInput in;
  in.p_msr_W = t.p_W + Eigen::Vector3d(0.002, 0, 0);
  in.v_user_W = Eigen::Vector3d(-5.0, 0, 0);
  FixtureStep(p, in, s, o);
  EXPECT_LT((in.p_msr_W + o.v_res_W * p.dt - t.p_W).norm(), kTol);
  in.p_msr_W = t.p_W;
  FixtureStep(p, in, s, o);
  EXPECT_TRUE(o.at_target);
  EXPECT_EQ(o.v_res_W, Eigen::Vector3d::Zero());
  EXPECT_TRUE(o.q_cmd_W.isApprox(t.q_W, 1e-12));
  // Retracting gives the user control, even at the target, and refuses new targets.
  in.v_user_W = Eigen::Vector3d(0.1, 0, 0);
  FixtureStep(p, in, s, o);
  EXPECT_TRUE(o.retracting);
  EXPECT_EQ(o.alpha, 0.0);
  EXPECT_EQ(o.v_res_W, in.v_user_W);
  FixtureTarget other = t;
  other.voxel = 9;
  other.lambda = 1.0;
  EXPECT_FALSE(OfferTarget(p, other, -1.0, in.v_user_W, s));
}

TEST(Fixture, DampedTargetUpdates) {
  const FixtureParams p = Params();
  FixtureState s = StartFixture(p, Eigen::Quaterniond::Identity());
  FixtureTarget a;
  a.valid = true;
  a.voxel = 1;
  a.lambda = 0.5;
  FixtureTarget b = a;
  b.voxel = 2;
  const Eigen::Vector3d v(-0.1, 0, 0);
  StepAt(p, s, 0.4);
  EXPECT_TRUE(OfferTarget(p, a, -1.0, v, s));  // outer zone: any target
  EXPECT_TRUE(OfferTarget(p, b, -1.0, v, s));
  EXPECT_EQ(s.target.voxel, 2u);
  StepAt(p, s, 0.15);  // buffer zone: alpha = 1, so only improvements or turns switch
  b.voxel = 3;
  EXPECT_FALSE(OfferTarget(p, b, -1.0, v, s));
  b.lambda = 0.61;  // > 1.2 * 0.5
  EXPECT_TRUE(OfferTarget(p, b, -1.0, v, s));
  FixtureTarget c = b;
  c.voxel = 4;
  EXPECT_FALSE(OfferTarget(p, c, 0.61, v, s));
  EXPECT_TRUE(OfferTarget(p, c, 0.61, Eigen::Vector3d(-0.05, 0.1, 0), s));  // turned by 63 degrees
  StepAt(p, s, 0.05);  // autonomous: fixed
  c.voxel = 5;
  c.lambda = 1.0;
  EXPECT_FALSE(OfferTarget(p, c, -1.0, v, s));
  // In the interpolation zone, updates happen with probability 1 - alpha (seeded).
  int taken = 0;
  FixtureTarget d = a;
  d.voxel = 7;
  for (int i = 0; i < 2000; ++i) {
    FixtureState t = StartFixture(p, Eigen::Quaterniond::Identity());
    t.rng = static_cast<std::uint64_t>(i);
    OfferTarget(p, a, -1.0, v, t);
    const double alpha = StepAt(p, t, 0.25).alpha;
    taken += OfferTarget(p, d, 0.5, v, t);  // as good as the current one: only the random draw
    EXPECT_NEAR(alpha, 0.3775, kAlphaDigits);
  }
  EXPECT_NEAR(taken / 2000.0, 1.0 - 0.3775, kDrawShare);
}

// The operator pushes straight at the object's centre from 0.5 m away; the fixture bends
// the motion onto the target (off to the side), where the hand stops with the target's
// orientation. The loop makes no allocation.
TEST(Fixture, ApproachEndsAtTheTargetWithoutAllocating) {
  const FixtureParams p = Params();
  FixtureState s = StartFixture(p, Eigen::Quaterniond::Identity());
  FixtureTarget t;
  t.valid = true;
  t.p_W = Eigen::Vector3d(0.03, 0.09, 0.0);
  t.q_W = Eigen::Quaterniond(Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitY()));
  OfferTarget(p, t, -1.0, Eigen::Vector3d(-0.1, 0, 0), s);
  FixtureInput in;
  in.p_msr_W = Eigen::Vector3d(0.5, 0.0, 0.0);
  FixtureOutput out;
  const long before = g_allocations.load();
  int steps = 0;
  for (; steps < 20000 && !out.at_target; ++steps) {
    in.v_user_W = -0.1 * in.p_msr_W.normalized();  // straight at the centre
    FixtureStep(p, in, s, out);
    in.p_msr_W += out.v_res_W * p.dt;
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_TRUE(out.at_target) << steps;
  EXPECT_LT((in.p_msr_W - t.p_W).norm(), p.arrive_tolerance);
  EXPECT_TRUE(out.q_cmd_W.isApprox(t.q_W, 1e-9));
  EXPECT_LT(steps, 10000);  // about 4.5 s at 0.1 m/s
}

TEST(Fixture, ParametersAreValidated) {
  FixtureParams p = Params();
  p.d3 = 0.0;
  EXPECT_EQ(test::ErrorOf([&] { StartFixture(p, Eigen::Quaterniond::Identity()); }),
            "fixture d3 = 0; need > 0 (at least the hand length)");
}

}  // namespace
}  // namespace graspmap::server
