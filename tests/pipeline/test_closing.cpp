// Close-until-contact fingers (issue 37; closing.h): a 1-DoF finger on a plane stops at
// the analytic joint value, a parallel gripper on a box finds the antipodal contacts and
// 2 mu F, closing motions never pass through the object (FCL on the full geometry), the
// swept-time fields stop where plain advancement does, and plans of closing hands are
// frame invariant and their maps independent of the thread count.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include <fcl/fcl.h>
#include <oneapi/tbb/global_control.h>

#include "graspmap/core/error.h"
#include "graspmap/hands/kinematics.h"
#include "graspmap/pipeline/closing.h"
#include "graspmap/pipeline/map.h"
#include "graspmap/pipeline/planner.h"
#include "graspmap/pipeline/ray_shooting_lp.h"
#include "test_support.h"

namespace graspmap::pipeline {
namespace {

constexpr double kStop = ClosingParams{}.stop_distance;
// How far a sample-based distance may read above the true one: a sample next to the
// closest point of a 10 mm sphere, 1 mm lattice (0.6 mm off: 0.6^2 / 20 mm).
constexpr double kSampleSlack = 5e-5;
constexpr double kNormalDeg = 3.0;     // contact normals against the analytic ones
constexpr double kPointTolerance = 1e-3;  // m: a contact point against the analytic one
constexpr double kSinkIn = 5e-4;       // m: the deepest a link vertex may end inside the object

// A palm and one revolute finger about -z whose 1 cm sphere sits 10 cm out along y: the
// sphere's centre moves along (L sin q, L cos q, 0).
hands::HandModel SwingHand(const std::filesystem::path& dir) {
  test::WriteFile(dir / "swing.urdf", R"(<?xml version="1.0"?>
<robot name="swing">
  <link name="palm"><collision><origin xyz="0 0 -0.02"/><geometry><box size="0.04 0.04 0.02"/></geometry></collision></link>
  <link name="arm"><collision><origin xyz="0 0.1 0"/><geometry><sphere radius="0.01"/></geometry></collision></link>
  <joint name="j" type="revolute"><parent link="palm"/><child link="arm"/><axis xyz="0 0 -1"/>
    <limit lower="0" upper="1.5" effort="1" velocity="1"/></joint>
</robot>
)");
  test::WriteFile(dir / "swing.toml",
                  "format = 1\nname = \"swing\"\nurdf = \"swing.urdf\"\npalm_link = \"palm\"\napproach_axis = [1, 0, 0]\n"
                  "[[fingers]]\nname = \"f\"\ntip_link = \"arm\"\nsphere_center = [0, 0.1, 0]\nsphere_radius = 0.01\n"
                  "pad_axis = [1, 0, 0]\npad_half_angle_deg = 60\n");
  return hands::LoadHand(dir / "swing.toml");
}

TEST(Closing, OneDofFingerStopsAtTheAnalyticJointValue) {
  const hands::HandModel hand = SwingHand(test::FreshDir("closing_swing"));
  ASSERT_EQ(hand.fingers()[0].method, hands::GraspMethod::kClose) << hand.fingers()[0].method_reason;
  EXPECT_EQ(hand.fingers()[0].closing, std::vector<int>{1});
  const objects::ObjectModel box = objects::LoadObject(objects::ParseObjectSpec("box:x=0.1,y=0.3,z=0.1"));
  const ClosingHand ch(hand, {});
  const ClosingObject co(box, {});
  ClosingScratch sc;
  constexpr double L = 0.1, r = 0.01;
  for (const double d : {0.03, 0.05, 0.08}) {  // the box face at x = d in the palm frame
    Eigen::Isometry3d X_OP = Eigen::Isometry3d::Identity();
    X_OP.translation() = Eigen::Vector3d(-0.05 - d, 0.0, 0.0);
    FingerClosing out;
    CloseFinger(ch, co, hand, X_OP, 0, 0, sc, out);
    ASSERT_EQ(out.status, ClosingStatus::kContact) << "d = " << d;
    const double q = out.q[0], touch = std::asin((d - r) / L);
    const double gap = d - r - L * std::sin(q);
    EXPECT_GE(gap, -kSampleSlack) << "d = " << d << ": q = " << q << " passed the touch at " << touch;
    EXPECT_LE(gap, kStop + kSampleSlack) << "d = " << d << ": q = " << q << " stopped short of " << touch;
    ASSERT_GE(out.num_contacts, 1);
    const Eigen::Vector3d p_expected = X_OP * Eigen::Vector3d(d, L * std::cos(touch), 0.0);
    EXPECT_LT((out.contacts[0].p_O - p_expected).norm(), kPointTolerance) << "d = " << d;
    EXPECT_GT(out.contacts[0].n_O.dot(Eigen::Vector3d::UnitX()), std::cos(kNormalDeg * std::numbers::pi / 180.0));
    // A sphere touches in one point: no further patch contacts.
    EXPECT_EQ(out.num_contacts, 1);
  }
  // Beyond its reach (L + r < d) the finger closes to its limit untouched.
  Eigen::Isometry3d far = Eigen::Isometry3d::Identity();
  far.translation() = Eigen::Vector3d(-0.05 - 0.12, 0.0, 0.0);
  FingerClosing out;
  CloseFinger(ch, co, hand, far, 0, 0, sc, out);
  EXPECT_EQ(out.status, ClosingStatus::kNoContact);
  EXPECT_DOUBLE_EQ(out.q[0], 1.5);
}

const hands::HandModel& Gripper() {
  static const hands::HandModel h = hands::LoadHand(hands::ResolveHandPath("franka_hand_like"));
  return h;
}

// The gripper from above (approach -z) over a 5 x 6 x 10 cm box, 3 mm off its middle along
// the jaws' axis: the jaws centre it, touch the faces y = +-3 cm and hold 2 mu F (the pads
// centred on the box's CM line, so that the friction needs no moment balance).
TEST(Closing, GripperOnABoxGetsTheAntipodalContactsAndTwoMuF) {
  const hands::HandModel& hand = Gripper();
  ASSERT_EQ(hand.fingers()[0].method, hands::GraspMethod::kClose);
  ASSERT_EQ(hand.fingers()[1].method, hands::GraspMethod::kClose);
  const objects::ObjectModel box = objects::LoadObject(objects::ParseObjectSpec("box:x=0.05,y=0.06,z=0.1"));
  Eigen::Isometry3d X_OP = Eigen::Isometry3d::Identity();
  X_OP.linear() = Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()).toRotationMatrix();
  X_OP.translation() = Eigen::Vector3d(0.0, 0.003, 0.14);
  PlannerParams params;
  PlannerScratch sc;
  PlanResult res;
  hands::HandWorkspace ws;  // closing fingers need none
  ws.fingers.resize(hand.fingers().size());
  ws.tip_fields.resize(hand.fingers().size());
  PlanPose(hand, ws, box, DirectReachabilityIndex(hand), X_OP, params, 1, sc, res);
  ASSERT_EQ(res.status, PlanStatus::kOk) << PlanStatusName(res.status);
  constexpr double kShift = 1e-4;  // m: the centring against the 3 mm offset
  EXPECT_NEAR(std::abs(res.palm_shift_O.y()), 0.003, kShift);
  EXPECT_NEAR(res.palm_shift_O.x(), 0.0, kShift);
  EXPECT_NEAR(res.palm_shift_O.z(), 0.0, kShift);
  ASSERT_EQ(res.goal.size(), 2u);
  std::vector<FingerContact> contacts;
  std::vector<std::span<const int>> dofs;
  for (const auto& g : res.goal) {
    ASSERT_EQ(g.method, hands::GraspMethod::kClose);
    EXPECT_GE(g.num_contacts, 3) << "a flat pad on a flat face touches with a patch";
    for (const auto& c : g.contact_span()) {
      EXPECT_NEAR(std::abs(c.p_O.y()), 0.03, kPointTolerance);
      EXPECT_GT(std::abs(c.n_O.y()), std::cos(kNormalDeg * 2 * std::numbers::pi / 180.0));
      EXPECT_LT(c.p_O.y() * c.n_O.y(), 0.0) << "the normal points into the box";
      FingerContact fc;
      fc.contact = MakeContact(c.p_O, c.n_O);
      fc.J_O = ContactJacobian(Eigen::Vector3d(0.0, c.p_O.y() > 0 ? -1.0 : 1.0, 0.0));
      fc.tau_max = JointTorques::Constant(1, 140.0);
      contacts.push_back(fc);
      dofs.emplace_back(hand.fingers()[static_cast<std::size_t>(g.finger)].dofs);
    }
  }
  // 2 mu F by the exact LP over the same contacts and shared limits (F = 70 N per jaw).
  ShareTorqueLimits(contacts, dofs);
  GraspParams gp;
  gp.torque_reference_O = box.mass().com_O;
  const auto exact = MaxDisturbanceLp(contacts, gp, GravityDirection(Eigen::Vector3d(0, 0, -1)), 64,
                                      ConeLinearization::kInscribed, RayShootingParams{});
  constexpr double kTwoMuF = 2 * 0.5 * 70.0;
  constexpr double kLpEdges = 0.01;  // 64 inscribed edges: within 0.12 % of the circle
  EXPECT_NEAR(exact.t, kTwoMuF, kLpEdges * kTwoMuF);
  // Alg. 6 (rings of cones) stays below it and near it (pipeline/README.md: the ring
  // method's p10 against the exact LP is 0.85).
  constexpr double kRingShare = 0.75;
  EXPECT_LE(res.weight_torque_limited, kTwoMuF * (1 + kLpEdges));
  EXPECT_GE(res.weight_torque_limited, kRingShare * kTwoMuF);
}

const objects::ObjectModel& SoupCan() {
  static const objects::ObjectModel m = objects::LoadObject(objects::ParseObjectSpec("ycb:005_tomato_soup_can"));
  return m;
}

const hands::HandModel& Barrett() {
  static const hands::HandModel h = hands::LoadHand(hands::ResolveHandPath("barrett_bh282"));
  return h;
}

// Palm poses facing the soup can's axis from the side, 8 to 14 cm from it, turned about
// the approach.
std::vector<Eigen::Isometry3d> SidePoses(int count) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Eigen::Isometry3d> out;
  const Eigen::Vector3d c = SoupCan().mass().com_O;
  for (int k = 0; k < count; ++k) {
    const double azimuth = 2 * std::numbers::pi * u(rng), roll = 2 * std::numbers::pi * u(rng);
    const Eigen::Vector3d toward(-std::cos(azimuth), -std::sin(azimuth), 0.0);
    Eigen::Matrix3d R;
    R.col(2) = toward;
    R.col(0) = Eigen::Vector3d::UnitZ();
    R.col(1) = R.col(2).cross(R.col(0));
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    X.linear() = R * Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    X.translation() = c - (0.08 + 0.06 * u(rng)) * toward + Eigen::Vector3d(0, 0, 0.04 * (u(rng) - 0.5));
    out.push_back(X);
  }
  return out;
}

// Every closing motion, sampled finely, against FCL on the links' own meshes: clear while
// any link vertex is still more than 1 mm of motion from where the finger stops, and at
// the stop no vertex deeper than kSinkIn inside the object.
TEST(Closing, ClosingMotionsNeverPassThroughTheObject) {
  const hands::HandModel& hand = Barrett();
  const objects::ObjectModel& can = SoupCan();
  const ClosingHand ch(hand, {});
  const ClosingObject co(can, {});
  ClosingScratch sc;
  fcl::CollisionObjectd object(can.collision_geometry(), fcl::Transform3d::Identity());
  constexpr double kNearStop = 1e-3;
  constexpr int kSteps = 120;
  int contacts = 0;
  for (const auto& X_OP : SidePoses(40)) {
    hands::HandData data;
    if (HandCollides(hand, hand.preshapes()[0].q, can, X_OP, data)) continue;
    for (int f = 0; f < static_cast<int>(hand.fingers().size()); ++f) {
      FingerClosing out;
      CloseFinger(ch, co, hand, X_OP, f, 0, sc, out);
      if (out.status != ClosingStatus::kContact) continue;
      ++contacts;
      const auto& finger = hand.fingers()[static_cast<std::size_t>(f)];
      const hands::FingerQ q0 = hands::FingerJointValues(finger, hand.preshapes()[0].q);
      std::vector<Eigen::Isometry3d> stop(finger.chain.size()), at(finger.chain.size());
      hands::FingerChainPoses(finger, out.q, stop);
      for (int k = 0; k <= kSteps; ++k) {
        const hands::FingerQ q = q0 + (static_cast<double>(k) / kSteps) * (out.q - q0);
        hands::FingerChainPoses(finger, q, at);
        for (std::size_t i = 0; i < finger.chain.size(); ++i) {
          const auto& link = hand.links()[static_cast<std::size_t>(hand.joints()[static_cast<std::size_t>(finger.chain[i].joint)].child_link)];
          for (const auto& shape : link.collisions) {
            if (!shape.mesh) continue;
            double to_stop = 0.0, depth = 0.0;
            for (const auto& v : shape.mesh->vertices) {
              const Eigen::Vector3d p = X_OP * at[i] * shape.X_LG * v;
              to_stop = std::max(to_stop, (p - X_OP * stop[i] * shape.X_LG * v).norm());
              if (can.IsInside(p)) {
                double d = std::numeric_limits<double>::infinity();
                for (const auto& t : can.mesh().triangles)
                  d = std::min(d, (ClosestPointOnTriangle(p, can.mesh().vertices[static_cast<std::size_t>(t[0])],
                                                          can.mesh().vertices[static_cast<std::size_t>(t[1])],
                                                          can.mesh().vertices[static_cast<std::size_t>(t[2])]) - p).norm());
                depth = std::max(depth, d);
              }
            }
            EXPECT_LT(depth, kSinkIn) << "finger " << finger.name << " step " << k << " of " << kSteps;
            if (to_stop <= kNearStop) continue;
            fcl::CollisionObjectd l(shape.fcl_geometry, fcl::Transform3d((X_OP * at[i] * shape.X_LG).matrix()));
            fcl::CollisionRequestd request;
            fcl::CollisionResultd result;
            EXPECT_EQ(fcl::collide(&l, &object, request, result), 0u)
                << "finger " << finger.name << " link " << link.name << " meets the can at step " << k << " of " << kSteps
                << ", " << to_stop * 1e3 << " mm before its stop";
          }
        }
      }
    }
  }
  EXPECT_GE(contacts, 20) << "too few closing contacts to test";
}

// Cross-check of two methods: the first phase by the swept-time fields and by plain
// advancement over the whole sample tree stop at the same joint values.
TEST(Closing, SweptTimesStopWherePlainAdvancementDoes) {
  const hands::HandModel& hand = Barrett();
  const objects::ObjectModel& can = SoupCan();
  ClosingParams plain;
  plain.swept_times = false;
  plain.max_steps = 20000;  // grazing approaches take many plain steps
  const ClosingHand swept_hand(hand, {}), plain_hand(hand, plain);
  const ClosingObject co(can, {});
  ClosingScratch sc;
  constexpr double kSameStop = 2e-3;  // rad: both stop within stop_distance of a sample
  int compared = 0;
  for (const auto& X_OP : SidePoses(60))
    for (int f = 0; f < static_cast<int>(hand.fingers().size()); ++f)
      for (int preshape = 0; preshape < static_cast<int>(hand.preshapes().size()); ++preshape) {
        FingerClosing a, b;
        CloseFinger(swept_hand, co, hand, X_OP, f, preshape, sc, a);
        CloseFinger(plain_hand, co, hand, X_OP, f, preshape, sc, b);
        ASSERT_EQ(a.status, b.status) << "pose " << compared;
        for (int k = 0; k < a.q.size(); ++k) EXPECT_NEAR(a.q[k], b.q[k], kSameStop);
        compared += a.status == ClosingStatus::kContact;
      }
  EXPECT_GE(compared, 30);
}

// Moving the object and the hand by one rigid transform gives the same closing grasp.
TEST(Closing, PlanIsInvariantUnderARigidTransformOfHandAndObject) {
  const hands::HandModel& hand = Gripper();
  const objects::ObjectModel can = objects::LoadObject(objects::ParseObjectSpec("ycb:005_tomato_soup_can"));
  Eigen::Isometry3d X_NO = Eigen::Isometry3d::Identity();
  X_NO.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  X_NO.translation() = Eigen::Vector3d(0.3, -0.2, 0.1);
  const objects::ObjectModel moved = objects::TransformObject(can, X_NO);
  hands::HandWorkspace ws;
  ws.fingers.resize(hand.fingers().size());
  ws.tip_fields.resize(hand.fingers().size());
  PlannerScratch sa, sb;
  PlanResult a, b;
  PlannerParams moved_params;  // gravity turned with the object
  moved_params.gravity_O = X_NO.linear() * PlannerParams{}.gravity_O;
  constexpr double kFrame = 1e-6;   // m: rounding of the moved mesh and samples
  // Advancement stops anywhere within stop_distance of contact, so rounding that changes
  // a swept-time cell or a bound changes the stop a little (seen: 4e-8 m of 2e-4) ...
  constexpr double kStop = 1e-6;    // m
  // ... and a normal taken from the link's distance-field gradient (where the object's
  // face disagrees with the link) turns with it (seen: 6e-5).
  constexpr double kLinkNormal = 1e-3;
  // Relative: Alg. 6's ring support bounds the true one from below, so its result follows
  // the iteration's path (pipeline/README.md, "Frame invariance": up to 0.6 %).
  constexpr double kWeight = 1e-2;
  int ok = 0;
  std::mt19937_64 rng(3);
  for (int k = 0; k < 60 && ok < 5; ++k) {
    Eigen::Isometry3d X_OP = Eigen::Isometry3d::Identity();
    X_OP.linear() = Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()).toRotationMatrix() *
                    Eigen::AngleAxisd(0.1 * k, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    X_OP.translation() = can.mass().com_O + Eigen::Vector3d(0.004 * std::sin(k), 0.004 * std::cos(k), 0.13);
    PlanPose(hand, ws, can, DirectReachabilityIndex(hand), X_OP, {}, 1, sa, a);
    PlanPose(hand, ws, moved, DirectReachabilityIndex(hand), X_NO * X_OP, moved_params, 1, sb, b);
    ASSERT_EQ(a.status, b.status) << "pose " << k;
    if (a.status != PlanStatus::kOk) continue;
    ++ok;
    for (std::size_t f = 0; f < a.closing.size(); ++f) EXPECT_NEAR(a.closing[f].q[0], b.closing[f].q[0], kStop) << "pose " << k;
    ASSERT_EQ(a.goal.size(), b.goal.size());
    for (std::size_t i = 0; i < a.goal.size(); ++i) {
      EXPECT_LT((X_NO * a.goal[i].p_O - b.goal[i].p_O).norm(), kFrame);
      EXPECT_LT((X_NO.linear() * a.goal[i].n_O - b.goal[i].n_O).norm(), kLinkNormal);
    }
    EXPECT_LT((X_NO.linear() * a.palm_shift_O - b.palm_shift_O).norm(), kFrame);
    EXPECT_NEAR(a.weight_torque_limited, b.weight_torque_limited, kWeight * a.weight_torque_limited);

  }
  EXPECT_GE(ok, 3);
}

// A closing hand's map does not depend on the thread count (every pose seeded by its
// index, outputs written by voxel).
TEST(Closing, MapOfAClosingHandIsTheSameOnOneAndTwoThreads) {
  const hands::HandModel& hand = Gripper();
  const objects::ObjectModel box = objects::LoadObject(objects::ParseObjectSpec("box:x=0.05,y=0.06,z=0.1"));
  hands::WorkspaceParams wp;
  wp.resolution = 0.002;
  wp.fixed_samples = 1u << 12;
  const hands::HandWorkspace ws = hands::BuildWorkspace(hand, wp);
  MapParams mp;
  mp.resolution = 0.03;
  mp.k_z = 14;
  mp.k_xy = 4;
  auto build = [&](int threads) {
    MapBuildOptions o;
    o.threads = threads;
    return BuildGraspMap(hand, ws, box, mp, o);
  };
  const GraspMap one = build(1), two = build(2);
  ASSERT_GT(one.poses.size(), 0u);
  ASSERT_EQ(one.poses.size(), two.poses.size());
  for (std::size_t i = 0; i < one.poses.size(); ++i) {
    EXPECT_EQ(one.poses[i].voxel, two.poses[i].voxel);
    EXPECT_EQ(one.poses[i].q_goal, two.poses[i].q_goal);
    EXPECT_EQ(one.poses[i].contact_p, two.poses[i].contact_p);
    EXPECT_EQ(one.poses[i].patch_p, two.poses[i].patch_p);
    EXPECT_EQ(one.poses[i].max_weight, two.poses[i].max_weight);
    EXPECT_EQ(one.poses[i].palm_offset, two.poses[i].palm_offset);
  }
  EXPECT_TRUE(one.stats == two.stats);
}

TEST(Closing, ParametersAreCheckedNamingTheField) {
  ClosingParams p;
  p.stop_distance = 0.0;
  EXPECT_EQ(test::ErrorOf([&] { Validate(p, "job.toml [closing]"); }),
            "stop_distance = 0 in job.toml [closing]; need 1e-06..0.005 m");
  p = {};
  p.max_contacts = 9;
  EXPECT_EQ(test::ErrorOf([&] { Validate(p, "job.toml [closing]"); }), "max_contacts = 9 in job.toml [closing]; need 1..4");
}

}  // namespace
}  // namespace graspmap::pipeline
