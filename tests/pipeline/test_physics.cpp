// Physics verification (issue 20): an analytic parallel gripper (two prismatic pads with a
// force limit F squeezing a box; friction holds up to 2 mu F), its negative controls
// (no friction, a weight over 2 mu F), and every bundled hand compiled by MuJoCo.
#include <iostream>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <numbers>
#include <random>

#include "graspmap/core/error.h"
#include "graspmap/core/mesh.h"
#include "graspmap/hands/hand_model.h"
#include "graspmap/objects/object_model.h"
#include "graspmap/pipeline/grasp.h"
#include "graspmap/pipeline/physics.h"
#include "test_support.h"

namespace graspmap::pipeline {
namespace {

constexpr double kPadForce = 5.0;  // N, each pad's force limit (prismatic effort)
constexpr double kLoadTolerance = 0.15;  // relative, simulated load against 2 mu F (soft contacts, 5 % load steps)
constexpr double kMeshVolume = 1e-9;  // m^3: a mesh read through assimp in single precision

// Two spherical tips (radius 1 cm) on prismatic joints along +-y, 5 cm from the centre
// when open: the antipodal two-finger grasp of the box of 4 cm, touched at q = 0.02 each.
std::filesystem::path WriteGripper(const std::filesystem::path& dir, double pad_force = kPadForce) {
  test::WriteFile(dir / "gripper.urdf", fmt::format(R"(<?xml version="1.0"?>
<robot name="gripper">
  <link name="palm"><collision><geometry><box size="0.06 0.14 0.02"/></geometry></collision></link>
  <link name="left"><collision><geometry><sphere radius="0.01"/></geometry></collision></link>
  <link name="right"><collision><geometry><sphere radius="0.01"/></geometry></collision></link>
  <joint name="jl" type="prismatic"><parent link="palm"/><child link="left"/><origin xyz="0 -0.05 0.06"/><axis xyz="0 1 0"/><limit lower="0" upper="0.05" effort="{0}" velocity="1"/></joint>
  <joint name="jr" type="prismatic"><parent link="palm"/><child link="right"/><origin xyz="0 0.05 0.06"/><axis xyz="0 -1 0"/><limit lower="0" upper="0.05" effort="{0}" velocity="1"/></joint>
</robot>
)", pad_force));
  test::WriteFile(dir / "gripper.toml",
                  "format = 1\nname = \"gripper\"\nurdf = \"gripper.urdf\"\npalm_link = \"palm\"\napproach_axis = [0, 0, 1]\n"
                  "[[fingers]]\nname = \"left\"\ntip_link = \"left\"\nsphere_center = [0, 0, 0]\nsphere_radius = 0.01\n"
                  "pad_axis = [0, 1, 0]\npad_half_angle_deg = 60\n"
                  "[[fingers]]\nname = \"right\"\ntip_link = \"right\"\nsphere_center = [0, 0, 0]\nsphere_radius = 0.01\n"
                  "pad_axis = [0, 1, 0]\npad_half_angle_deg = 60\n");
  return dir / "gripper.toml";
}

struct GripperCase {
  hands::HandModel hand;
  objects::ObjectModel box;
};

GripperCase Gripper(double mass, double pad_force = kPadForce) {
  const auto dir = test::FreshDir("physics_gripper");
  GripperCase c{hands::LoadHand(WriteGripper(dir, pad_force)), {}};
  objects::ObjectParams op;
  op.mass = mass;
  c.box = objects::LoadObject(objects::ParseObjectSpec("box:x=0.04,y=0.04,z=0.04"), op);
  return c;
}

// The same box as a mesh file: it collides by its hull instead of as MuJoCo's box.
objects::ObjectModel BoxFromMeshFile(double mass) {
  const auto dir = test::FreshDir("physics_box_mesh");
  const TriangleMesh box = BoxMesh(Eigen::Vector3d::Constant(0.04));
  std::string obj;
  for (const auto& v : box.vertices) obj += fmt::format("v {:.17g} {:.17g} {:.17g}\n", v.x(), v.y(), v.z());
  for (const auto& t : box.triangles) obj += fmt::format("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
  test::WriteFile(dir / "box.obj", obj);
  objects::ObjectParams op;
  op.mass = mass;
  return objects::LoadObject(objects::ParseObjectSpec((dir / "box.obj").string()), op);
}

// The gripper at the box's antipodal grasp (jaws at `goal`, touching at 0.02), gravity
// along -z, along the pads: only friction holds the box.
GraspSimResult RunGripper(const GripperCase& c, const PhysicsParams& p, double grasp_mu, double goal, double predicted_N) {
  GraspSim sim(c.hand, c.box, p);
  Eigen::Isometry3d X_OP = Eigen::Isometry3d::Identity();
  X_OP.translation() = Eigen::Vector3d(0.0, 0.0, -0.06);
  const std::vector<SimContact> contacts = {{0, Eigen::Vector3d(0, -0.02, 0), Eigen::Vector3d::UnitY()},
                                            {1, Eigen::Vector3d(0, 0.02, 0), -Eigen::Vector3d::UnitY()}};
  GraspParams grasp;
  grasp.mu = grasp_mu;
  return sim.Run(X_OP, Eigen::Vector2d(0.0, 0.0), Eigen::Vector2d(goal, goal), contacts, grasp, RayShootingParams{},
                 -Eigen::Vector3d::UnitZ(), predicted_N);
}

GraspSimResult Squeeze(const GripperCase& c, double mu, double predicted_N) {
  PhysicsParams p;
  p.mu = mu;
  p.squeeze = 0.0;
  p.press_torque_fraction = 1.0;  // the pads press with their full force limit
  p.press_weight_factor = 0.0;
  p.servo_deflection = 0.002;
  p.load_step_fraction = 0.05;
  // The internal forces need friction cones; the simulation gets mu.
  return RunGripper(c, p, std::max(mu, 0.1), 0.02, predicted_N);
}

TEST(Physics, ParallelGripperHoldsUpToTwoMuF) {
  const GripperCase c = Gripper(0.2);  // 1.96 N < 2 mu F = 5 N
  const GraspSimResult r = Squeeze(c, 0.5, 2.0 * 0.5 * kPadForce);
  ASSERT_EQ(r.outcome, SimOutcome::kHeld) << "moved " << r.translation << " m, turned " << r.rotation_deg << " deg";
  EXPECT_EQ(r.contacts >= 2, true) << r.contacts;
  EXPECT_FALSE(r.load_capped);
  EXPECT_NEAR(r.load_N, 2.0 * 0.5 * kPadForce, kLoadTolerance * 2.0 * 0.5 * kPadForce);
}

// The verify protocol (PhysicsParams defaults) on a strong gripper, 20 x 2 mu F over the
// weight: the load test reaches the prediction when the internal forces grow with the load
// (press_with_load), and stops short when they stay at 2 x the weight, since Alg. 6's
// forces for the load alone lie on the cones' edges.
TEST(Physics, AStrongGripperLiftsItsPredictionWhenThePressGrowsWithTheLoad) {
  constexpr double kStrongPad = 20.0 * kPadForce;
  const GripperCase c = Gripper(0.2, kStrongPad);
  const double predicted = 2.0 * 0.5 * kStrongPad;
  auto run = [&](bool with_load) {
    PhysicsParams p;
    p.press_with_load = with_load;
    return RunGripper(c, p, 0.5, 0.02, predicted);
  };
  const GraspSimResult grows = run(true), fixed = run(false);
  ASSERT_EQ(grows.outcome, SimOutcome::kHeld);
  ASSERT_EQ(fixed.outcome, SimOutcome::kHeld);
  std::cout << "load / prediction: " << grows.load_N / predicted << " growing, " << fixed.load_N / predicted << " fixed\n";
  EXPECT_GE(grows.load_N, (1.0 - kLoadTolerance) * predicted) << grows.load_N;
  EXPECT_LT(fixed.load_N, 0.75 * predicted) << fixed.load_N;  // 0.62 x when written
}

// Two ways to collide the same box, MuJoCo's exact box and the hull of its mesh: the
// same held load within the step, and the primitive's geom in the model.
TEST(Physics, ABoxHoldsTheSameAsItsMesh) {
  GripperCase exact = Gripper(0.2);
  ASSERT_EQ(exact.box.primitive().kind, objects::PrimitiveKind::kBox);
  GripperCase mesh{hands::LoadHand(WriteGripper(test::FreshDir("physics_gripper_mesh"))), BoxFromMeshFile(0.2)};
  ASSERT_EQ(mesh.box.primitive().kind, objects::PrimitiveKind::kNone);
  const GraspSimResult a = Squeeze(exact, 0.5, 2.0 * 0.5 * kPadForce), b = Squeeze(mesh, 0.5, 2.0 * 0.5 * kPadForce);
  ASSERT_EQ(a.outcome, SimOutcome::kHeld);
  ASSERT_EQ(b.outcome, SimOutcome::kHeld);
  constexpr double kOneStep = 0.05 * 2.0 * 0.5 * kPadForce;  // Squeeze's load step
  EXPECT_LE(std::abs(a.load_N - b.load_N), kOneStep + 1e-9) << a.load_N << " against " << b.load_N;
  PhysicsParams p;
  ObjectCollision used;
  const std::string xml = BuildGraspMjcf(exact.hand, exact.box, Eigen::Isometry3d::Identity(), p, &used);
  EXPECT_EQ(Describe(used), "box");
  EXPECT_THAT(xml, testing::HasSubstr("<geom class=\"object\" type=\"box\" size=\"0.02 0.02 0.02\""));
  BuildGraspMjcf(mesh.hand, mesh.box, Eigen::Isometry3d::Identity(), p, &used);
  EXPECT_EQ(Describe(used), "mesh hull");
}

TEST(Physics, NoFrictionOrTooHeavyDrops) {
  const GripperCase light = Gripper(0.2);
  EXPECT_EQ(Squeeze(light, 0.0, 1.0).outcome, SimOutcome::kDropped);
  const GripperCase heavy = Gripper(1.0);  // 9.81 N > 2 mu F = 5 N
  EXPECT_EQ(Squeeze(heavy, 0.5, 5.0).outcome, SimOutcome::kDropped);
}

TEST(Physics, EveryBundledHandCompiles) {
  objects::ObjectParams op;
  const objects::ObjectModel cylinder = objects::LoadObject(objects::ParseObjectSpec("cylinder"), op);
  EXPECT_LT(HullExcess(cylinder), 0.01);
  // A moved primitive collides where its mesh went.
  Eigen::Isometry3d X_NO = Eigen::Isometry3d::Identity();
  X_NO.linear() = Eigen::AngleAxisd(0.5 * std::numbers::pi, Eigen::Vector3d::UnitX()).toRotationMatrix();
  X_NO.translation() = Eigen::Vector3d(0.0, 0.0, 0.25);
  ObjectCollision used;
  const std::string xml =
      BuildGraspMjcf(hands::LoadHand(hands::ResolveHandPath("dlr_hit2_like")), objects::TransformObject(cylinder, X_NO), Eigen::Isometry3d::Identity(), PhysicsParams{}, &used);
  EXPECT_EQ(Describe(used), "cylinder");
  EXPECT_THAT(xml, testing::HasSubstr("type=\"cylinder\" size=\"0.025000000000000001 0.06225\" pos=\"0 0 0.25\""));
  for (const auto& name : hands::BundledHandNames()) {
    const hands::HandModel hand = hands::LoadHand(hands::ResolveHandPath(name));
    PhysicsParams p;
    EXPECT_NO_THROW(GraspSim(hand, cylinder, p)) << name;
  }
}

// An L-shaped prism (a 4 x 4 cm square less a 2 x 2 cm quadrant, 2 cm thick): its hull is
// a third larger than it; the decomposition's pieces cover it within a few percent.
TEST(Physics, DecompositionOfAnLShapeCoversItClosely) {
  constexpr double kMaxExcess = 0.05, kMaxMissing = 0.01;
  constexpr double kHullShare = 0.01;  // of the prism volume: the hull excess against 1/6
  const auto dir = test::FreshDir("physics_l_shape");
  // The L polygon counter-clockwise in xy, extruded along z.
  const std::vector<Eigen::Vector2d> poly = {{0, 0}, {0.04, 0}, {0.04, 0.02}, {0.02, 0.02}, {0.02, 0.04}, {0, 0.04}};
  std::string obj;
  for (const double z : {0.0, 0.02})
    for (const auto& v : poly) obj += fmt::format("v {} {} {}\n", v.x(), v.y(), z);
  // Caps (the L split into the triangles of a fan from vertex 3, the inner corner), sides.
  const std::vector<std::array<int, 3>> cap = {{3, 4, 5}, {3, 5, 0}, {3, 0, 1}, {3, 1, 2}};
  for (const auto& t : cap) {
    obj += fmt::format("f {} {} {}\n", t[0] + 1, t[2] + 1, t[1] + 1);  // bottom, facing -z
    obj += fmt::format("f {} {} {}\n", t[0] + 7, t[1] + 7, t[2] + 7);  // top
  }
  for (int i = 0; i < 6; ++i) {
    const int j = (i + 1) % 6;
    obj += fmt::format("f {} {} {}\nf {} {} {}\n", i + 1, j + 1, j + 7, i + 1, j + 7, i + 7);
  }
  test::WriteFile(dir / "l.obj", obj);
  objects::ObjectParams op;
  const objects::ObjectModel l = objects::LoadObject(objects::ParseObjectSpec((dir / "l.obj").string()), op);
  ASSERT_NEAR(l.mass().volume, 3 * 0.02 * 0.02 * 0.02, kMeshVolume);
  EXPECT_NEAR(HullExcess(l), 1.0 / 6.0, kHullShare);  // the hull cuts the missing quadrant in half
  const ConvexDecomposition d = DecomposeConvex(l);
  EXPECT_GE(d.pieces.size(), 2u);
  EXPECT_LE(d.pieces.size(), 8u);
  EXPECT_LE(d.excess, kMaxExcess);
  EXPECT_LE(d.missing, kMaxMissing);
  // Every piece's vertices lie in the object's box.
  Eigen::AlignedBox3d box = l.bbox_O();
  box.min().array() -= 1e-9;
  box.max().array() += 1e-9;
  for (const auto& piece : d.pieces)
    for (const auto& v : piece) EXPECT_TRUE(box.contains(v));
}

// Internal forces: an antipodal pair presses along its normals, equal and opposite; a
// random force-closure grasp's forces have no net wrench and lie inside their cones; a
// grasp that is not force closure gets none.
constexpr double kForceTolerance = 1e-7;  // N, LP rounding

std::vector<FingerContact> Contacts(const std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>>& pn) {
  std::vector<FingerContact> c(pn.size());
  for (std::size_t i = 0; i < pn.size(); ++i) c[i].contact = MakeContact(pn[i].first, pn[i].second.normalized());
  return c;
}

TEST(Physics, InternalForcesOfAnAntipodalPairAreAlongTheNormals) {
  const auto c = Contacts({{{0, -0.02, 0}, {0, 1, 0}}, {{0, 0.02, 0}, {0, -1, 0}}});
  const auto f = InternalGraspForces(c, GraspParams{});
  ASSERT_EQ(f.size(), 2u);
  EXPECT_NEAR((f[0] - Eigen::Vector3d(0, 0.5, 0)).norm(), 0.0, kForceTolerance);
  EXPECT_NEAR((f[1] - Eigen::Vector3d(0, -0.5, 0)).norm(), 0.0, kForceTolerance);
}

TEST(Physics, InternalForcesBalanceInsideTheirCones) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> gauss;
  GraspParams params;
  int checked = 0;
  for (int trial = 0; trial < 50; ++trial) {
    // Four points on a sphere of 3 cm, normals inward and tilted by up to 0.3 rad.
    std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> pn;
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector3d p = 0.03 * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)).normalized();
      const Eigen::Vector3d tilt = 0.3 * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)) / std::sqrt(3.0);
      pn.emplace_back(p, (-p.normalized() + tilt).normalized());
    }
    const auto c = Contacts(pn);
    const auto f = InternalGraspForces(c, params);
    double normal = 0.0;
    for (const auto& fi : f) normal += fi.norm();
    if (normal == 0.0) continue;  // not force closure
    ++checked;
    Eigen::Vector3d force = Eigen::Vector3d::Zero(), torque = Eigen::Vector3d::Zero();
    double normal_sum = 0.0;
    for (std::size_t i = 0; i < f.size(); ++i) {
      force += f[i];
      torque += c[i].contact.p_O.cross(f[i]);
      const double fn = f[i].dot(c[i].contact.n_O);
      normal_sum += fn;
      EXPECT_LE((f[i] - fn * c[i].contact.n_O).norm(), params.mu * fn + kForceTolerance) << "trial " << trial << " contact " << i;
    }
    EXPECT_NEAR(force.norm(), 0.0, kForceTolerance) << trial;
    EXPECT_NEAR(torque.norm(), 0.0, kForceTolerance) << trial;
    EXPECT_NEAR(normal_sum, 1.0, kForceTolerance) << trial;
  }
  EXPECT_GE(checked, 10);
}

TEST(Physics, NoInternalForcesWithoutForceClosure) {
  // Three contacts pushing the same way (+z): nothing balances them.
  const auto c = Contacts({{{0, 0, 0}, {0, 0, 1}}, {{0.02, 0, 0}, {0, 0, 1}}, {{0, 0.02, 0}, {0, 0, 1}}});
  for (const auto& f : InternalGraspForces(c, GraspParams{})) EXPECT_EQ(f, Eigen::Vector3d::Zero());
}

TEST(Physics, BadParametersAreNamed) {
  PhysicsParams p;
  p.timestep = 0.0;
  EXPECT_THAT([&] { Validate(p, "test"); }, testing::ThrowsMessage<Error>(testing::HasSubstr("timestep = 0 in test")));
  p = {};
  p.load_max_factor = 0.5;
  EXPECT_THAT([&] { Validate(p, "test"); }, testing::ThrowsMessage<Error>(testing::HasSubstr("load_max_factor = 0.5")));
  p = {};
  p.contact_time_constant = 0.004;
  EXPECT_THAT([&] { Validate(p, "test"); },
              testing::ThrowsMessage<Error>(testing::HasSubstr("contact_time_constant = 0.004 in test; need >= 2 x timestep = 0.008 s")));
  p = {};
  p.hull_tolerance = 0.01;
  EXPECT_THAT([&] { Validate(p, "test"); }, testing::ThrowsMessage<Error>(testing::HasSubstr("hull_tolerance = 0.01 in test; need 0..0.005 m")));
  p = {};
  p.servo_damping_ratio = -1.0;
  EXPECT_THAT([&] { Validate(p, "test"); }, testing::ThrowsMessage<Error>(testing::HasSubstr("servo_damping_ratio = -1 in test; need 0..4")));
  p = {};
  p.contact_search = 0.5;
  EXPECT_THAT([&] { Validate(p, "test"); }, testing::ThrowsMessage<Error>(testing::HasSubstr("contact_search = 0.5 in test; need 0..0.02 (m)")));
}

// A servo's damping is servo_damping_ratio of critical for kp on its armature: Barrett's
// 30 N m joints, kp = 30 / 0.05 = 600 N m / rad on the armature kp dt^2 = 0.0096 kg m^2,
// get 2 x 0.5 x sqrt(600 x 0.0096) = 2.4 N m s / rad; their mimic joints keep `damping`.
TEST(Physics, ServoDampingIsAFractionOfCritical) {
  const hands::HandModel hand = hands::LoadHand(hands::ResolveHandPath("barrett_bh282"));
  objects::ObjectParams op;
  const objects::ObjectModel cylinder = objects::LoadObject(objects::ParseObjectSpec("cylinder"), op);
  PhysicsParams p;
  const std::string xml = BuildGraspMjcf(hand, cylinder, Eigen::Isometry3d::Identity(), p);
  constexpr double kKp = 30.0 / 0.05, kArmature = kKp * 0.004 * 0.004;
  const double expected = 2.0 * 0.5 * std::sqrt(kKp * kArmature);
  EXPECT_NEAR(expected, 2.4, 1e-9);
  EXPECT_THAT(xml, testing::HasSubstr(fmt::format("name=\"J_bh_j12_joint\" type=\"hinge\"")));
  const auto at = xml.find("name=\"J_bh_j12_joint\"");
  const auto damping = xml.find("damping=\"", at);
  ASSERT_NE(damping, std::string::npos);
  EXPECT_NEAR(std::stod(xml.substr(damping + 9)), expected, 1e-9);
  const auto mimic = xml.find("damping=\"", xml.find("name=\"J_bh_j13_joint\""));
  EXPECT_NEAR(std::stod(xml.substr(mimic + 9)), p.damping, 1e-12);
}

// Close until contact: the jaws' goal stops 1 mm short of the box's faces, and their
// servos press only 0.5 mm past it (stiff servos), so they touch only when they close on;
// the search then reports the ~0.5 mm it went on.
TEST(Physics, FingersThatStopShortCloseOnUntilTheyTouch) {
  const GripperCase c = Gripper(0.2);
  auto run = [&](double search) {
    PhysicsParams p;
    p.squeeze = 0.0;
    p.press_torque_fraction = 1.0;  // the pads press with their full force limit, as in Squeeze
    p.press_weight_factor = 0.0;
    p.servo_deflection_prismatic = 0.0005;
    p.contact_search = search;
    return RunGripper(c, p, 0.5, 0.019, 2.0 * 0.5 * kPadForce);
  };
  constexpr double kServoPress = 0.0005, kGap = 0.001;  // m
  const GraspSimResult off = run(0.0), on = run(0.002);
  EXPECT_EQ(off.outcome, SimOutcome::kDropped);
  EXPECT_EQ(off.contact_search, 0.0);
  ASSERT_EQ(on.outcome, SimOutcome::kHeld) << "moved " << on.translation << " m";
  EXPECT_EQ(on.contacts, 2);
  EXPECT_NEAR(on.contact_search, kGap - kServoPress, 0.25 * kGap);
  EXPECT_NEAR(on.load_N, 2.0 * 0.5 * kPadForce, kLoadTolerance * 2.0 * 0.5 * kPadForce);
}

}  // namespace
}  // namespace graspmap::pipeline
