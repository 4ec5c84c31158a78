// Goal configurations that do not penetrate (issue 19): the mesh utilities of the finger
// collider, analytic placements of a finger against a box, and the planner's goals
// checked against the collider (and shown to collide without the check).
#include <gtest/gtest.h>

#include <numbers>
#include <random>

#include "hand_cases.h"
#include <gmock/gmock.h>

#include "graspmap/core/error.h"
#include "test_support.h"
#include "graspmap/pipeline/finger_collision.h"
#include "graspmap/pipeline/planner.h"

namespace graspmap::pipeline {
namespace {

constexpr double kTolerance = 5e-4;    // the collider's default contact tolerance
constexpr double kGeometryEps = 1e-12;  // rounding in the containment checks

TEST(FingerCollision, CircumscribedMeshesContainTheirPrimitives) {
  using Kind = hands::CollisionShape::Kind;
  for (const auto& [kind, size] : std::vector<std::pair<Kind, Eigen::Vector3d>>{
           {Kind::kSphere, {0.011, 0, 0}}, {Kind::kCylinder, {0.009, 0.025, 0}}, {Kind::kBox, {0.02, 0.03, 0.04}}}) {
    hands::CollisionShape s;
    s.kind = kind;
    s.size = size;
    const double gap = 5e-5;
    const TriangleMesh m = CircumscribedMesh(s, gap);
    ASSERT_FALSE(m.empty());
    // Every face plane has the primitive on its inner side (support distance <= offset),
    // and no vertex stands out by more than the gap (primitives' own support function).
    for (const auto& t : m.triangles) {
      const Eigen::Vector3d& a = m.vertices[static_cast<std::size_t>(t[0])];
      Eigen::Vector3d n = (m.vertices[static_cast<std::size_t>(t[1])] - a).cross(m.vertices[static_cast<std::size_t>(t[2])] - a);
      ASSERT_GT(n.norm(), 0.0);
      n.normalize();
      const double offset = n.dot(a);
      ASSERT_GT(offset, 0.0) << "faces point outwards";
      double support = 0.0;
      if (kind == Kind::kSphere) support = size.x();
      if (kind == Kind::kCylinder) support = size.x() * std::hypot(n.x(), n.y()) + 0.5 * size.y() * std::abs(n.z());
      if (kind == Kind::kBox) support = 0.5 * (size.array() * n.array().abs()).sum();
      EXPECT_LE(support, offset + kGeometryEps);
    }
    if (kind != Kind::kBox)
      for (const auto& v : m.vertices) {
        const double r = kind == Kind::kSphere ? v.norm() : std::hypot(v.x(), v.y());
        if (r > 1e-9) {
          EXPECT_LE(r, size.x() + gap + kGeometryEps);
        }
      }
  }
}

TEST(FingerCollision, CutOutBallKeepsExactlyTheOutsideUpToTheTriangleSize) {
  hands::CollisionShape s;
  s.kind = hands::CollisionShape::Kind::kCylinder;
  s.size = {0.009, 0.025, 0.0};
  const TriangleMesh whole = CircumscribedMesh(s, 1e-5);
  const Eigen::Vector3d c(0.0, 0.0, 0.0125);
  const double R = 0.0115, size = 2.5e-4;
  const TriangleMesh cut = CutOutBall(whole, c, R, size);
  ASSERT_FALSE(cut.empty());
  double area_whole = 0.0, area_cut = 0.0;
  for (const auto& t : whole.triangles)
    area_whole += 0.5 * (whole.vertices[static_cast<std::size_t>(t[1])] - whole.vertices[static_cast<std::size_t>(t[0])])
                            .cross(whole.vertices[static_cast<std::size_t>(t[2])] - whole.vertices[static_cast<std::size_t>(t[0])])
                            .norm();
  for (const auto& t : cut.triangles) {
    const Eigen::Vector3d& a = cut.vertices[static_cast<std::size_t>(t[0])];
    const Eigen::Vector3d& b = cut.vertices[static_cast<std::size_t>(t[1])];
    const Eigen::Vector3d& d = cut.vertices[static_cast<std::size_t>(t[2])];
    area_cut += 0.5 * (b - a).cross(d - a).norm();
    // Kept: some vertex outside the ball; a kept triangle reaching into the ball is small.
    const double out = std::max({(a - c).norm(), (b - c).norm(), (d - c).norm()});
    EXPECT_GT(out, R);
    const double inner = std::min({(a - c).norm(), (b - c).norm(), (d - c).norm()});
    if (inner < R) {
      EXPECT_LE(std::max({(b - a).norm(), (d - b).norm(), (a - d).norm()}), size + kGeometryEps);
    }
  }
  // The end caps lie inside the ball except for a ring; the side keeps its lower part.
  EXPECT_LT(area_cut, area_whole);
  EXPECT_GT(area_cut, 0.3 * area_whole);
}

// dlr_hit2_like's index finger, straight, pointing along -z of a box object: the tip
// sphere touches the top face at a chosen depth, or a thin plate crosses the proximal link.
struct BoxCase {
  objects::ObjectModel object;
  Eigen::Isometry3d X_OP;
};
BoxCase PlaceFinger(const std::string& spec, double tip_depth, double tip_above_top) {
  const auto& hand = testing::DlrHand();
  const int f = hand.FindFinger("index");
  BoxCase b{objects::LoadObject(objects::ParseObjectSpec(spec)), Eigen::Isometry3d::Identity()};
  hands::FingertipState st;
  const auto& finger = hand.fingers()[static_cast<std::size_t>(f)];
  hands::FingertipKinematics(finger, hands::FingerJointValues(finger, hand.q_open()), st);
  // Palm z (the straight finger's direction) along -z of O.
  b.X_OP.linear() = Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const double top = b.object.bbox_O().max().z();
  const Eigen::Vector3d c_O(0.0, 0.0, top + finger.radius - tip_depth + tip_above_top);
  b.X_OP.translation() = c_O - b.X_OP.linear() * st.p_PC;
  return b;
}

TEST(FingerCollision, AnalyticPlacementsAgainstABox) {
  const auto& hand = testing::DlrHand();
  const int f = hand.FindFinger("index");
  const FingerCollider collider(hand, FingerColliderParams{});
  FingerColliderScratch sc;
  const auto& finger = hand.fingers()[static_cast<std::size_t>(f)];
  const hands::FingerQ q = hands::FingerJointValues(finger, hand.q_open());
  auto check = [&](const BoxCase& b) { return CheckFingerAt(collider, hand, b.object, b.X_OP, f, q, sc); };
  // Touching within the tolerance: clear. Sunk by twice the tolerance: the tip is in.
  EXPECT_EQ(check(PlaceFinger("box:x=0.1,y=0.1,z=0.05", 0.5 * kTolerance, 0.0)), FingerCollision::kClear);
  const BoxCase sunk = PlaceFinger("box:x=0.1,y=0.1,z=0.05", 2.0 * kTolerance, 0.0);
  EXPECT_EQ(check(sunk), FingerCollision::kTipInObject);
  // Named in messages: the link, and how deep its geometry's vertices are (the tip is a
  // sphere, met through its circumscribed mesh: up to kMeshGap more than 2 tolerances).
  EXPECT_EQ(sc.hit_link, finger.tip_link);
  constexpr double kMeshGap = 1e-4;
  const double depth = LinkPenetration(hand, sunk.object, sunk.X_OP, f, q, finger.tip_link);
  EXPECT_GT(depth, 2.0 * kTolerance - kMeshGap);
  EXPECT_LT(depth, 2.0 * kTolerance + kMeshGap);
  EXPECT_EQ(check(PlaceFinger("box:x=0.1,y=0.1,z=0.05", 0.0, 0.001)), FingerCollision::kClear);
  // A 1 cm plate whose top is 8 cm above the fingertip's lowest point: the plate crosses
  // the proximal link (the finger is 5.5 + 2.5 + 2.5 cm plus the tip), not the tip.
  EXPECT_EQ(check(PlaceFinger("box:x=0.1,y=0.1,z=0.01", 0.0, -0.08)), FingerCollision::kLinkInObject);
  EXPECT_EQ(hand.links()[static_cast<std::size_t>(sc.hit_link)].name, "index_proximal");
  // The closing motion: the proximal joint flexes by 80 degrees, the tip sweeping a
  // quarter circle of radius L about it; a 1 cm cube sits on that circle at 40 degrees.
  // Open and goal configurations are clear (the cube is L sin 40 deg from both finger
  // lines), the motion between is not.
  hands::FingerQ q_goal = q;
  int prox = -1;
  for (std::size_t k = 0; k < finger.dofs.size(); ++k)
    if (hand.joints()[static_cast<std::size_t>(hand.dof_joints()[static_cast<std::size_t>(finger.dofs[k])])].name == "index_prox")
      prox = static_cast<int>(k);
  ASSERT_GE(prox, 0);
  const double theta = 80.0 * std::numbers::pi / 180.0;
  q_goal[prox] = theta;
  hands::HandData data;
  hands::ForwardKinematics(hand, hand.q_open(), data);
  const Eigen::Vector3d p_PJ = data.X_PL[static_cast<std::size_t>(hand.FindLink("index_proximal"))].translation();
  hands::FingertipState st;
  hands::FingertipKinematics(finger, q, st);
  const double L = (st.p_PC - p_PJ).norm();
  BoxCase sweep{objects::LoadObject(objects::ParseObjectSpec("box:x=0.01,y=0.01,z=0.01")), Eigen::Isometry3d::Identity()};
  sweep.X_OP.linear() = Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Vector3d cube_O = sweep.object.bbox_O().center();
  const double half = 0.5 * theta;
  const Eigen::Vector3d p_OJ = cube_O - L * Eigen::Vector3d(std::sin(half), 0.0, -std::cos(half));
  sweep.X_OP.translation() = p_OJ - sweep.X_OP.linear() * p_PJ;
  EXPECT_EQ(CheckFingerAt(collider, hand, sweep.object, sweep.X_OP, f, q, sc), FingerCollision::kClear);
  EXPECT_EQ(CheckFingerAt(collider, hand, sweep.object, sweep.X_OP, f, q_goal, sc), FingerCollision::kClear);
  EXPECT_NE(CheckClosingMotion(collider, hand, sweep.object, sweep.X_OP, f, q_goal, sc), FingerCollision::kClear);
}

TEST(FingerCollision, ParamsValidatedWithTheValue) {
  FingerColliderParams p;
  p.tolerance = -1.0;
  EXPECT_THAT(graspmap::test::ErrorOf([&] { Validate(p, "job.toml [grasp]"); }),
              ::testing::HasSubstr("contact_tolerance = -1 in job.toml [grasp]; need 0..0.01 m"));
}

// The planner's goals with the check on are clear by the collider's own tests, and the
// same poses planned without it give goals that collide: the check does something.
TEST(FingerCollision, PlannerGoalsAreClearAndWouldCollideWithoutTheCheck) {
  const auto& hand = testing::DlrHand();
  const auto& ws = testing::DlrWorkspace();
  static const objects::ObjectModel cylinder = objects::LoadObject(objects::ParseObjectSpec("cylinder"));
  const ReachabilityIndex index = BuildReachabilityIndex(hand, ws, cylinder);
  const FingerCollider collider(hand, FingerColliderParams{});
  FingerColliderScratch fsc;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  PlannerParams on, off;
  off.check_goal_collision = false;
  PlannerScratch sc;
  PlanResult res;
  int ok_on = 0, colliding_off = 0, goal_collision = 0, tried = 0;
  for (; tried < 3000 && (ok_on < 40 || colliding_off < 3); ++tried) {
    // Palm poses with the cylinder between thumb and fingers (as in test_planner.cpp):
    // its axis along the palm's y turned by up to +-0.3 rad, 3-7 cm palmar, 18-22 cm out.
    Eigen::Isometry3d X_PO = Eigen::Isometry3d::Identity();
    X_PO.linear() = (Eigen::AngleAxisd(0.3 * u(rng), Eigen::Vector3d::UnitZ()) *
                     Eigen::AngleAxisd(std::numbers::pi / 2 + 0.3 * u(rng), Eigen::Vector3d::UnitX()))
                        .toRotationMatrix();
    X_PO.translation() = Eigen::Vector3d(0.05 + 0.02 * u(rng), 0.02 * u(rng), 0.20 + 0.02 * u(rng));
    const Eigen::Isometry3d X_OP = X_PO.inverse();
    const std::uint64_t seed = rng();
    PlanPose(hand, ws, cylinder, index, X_OP, on, seed, sc, res);
    if (res.status == PlanStatus::kGoalCollision) ++goal_collision;
    if (res.status == PlanStatus::kOk) {
      ++ok_on;
      for (std::size_t i = 0; i < res.goal.size(); ++i) {
        const auto& g = res.goal[i];
        EXPECT_EQ(CheckClosingMotion(collider, hand, cylinder, X_OP, g.finger, g.q, fsc), FingerCollision::kClear);
        for (std::size_t j = 0; j < i; ++j)
          EXPECT_FALSE(FingersTouch(collider, hand, g.finger, g.q, res.goal[j].finger, res.goal[j].q, fsc));
      }
    }
    PlanPose(hand, ws, cylinder, index, X_OP, off, seed, sc, res);
    if (res.status == PlanStatus::kOk) {
      bool any = false;
      for (std::size_t i = 0; i < res.goal.size() && !any; ++i) {
        const auto& g = res.goal[i];
        any = CheckClosingMotion(collider, hand, cylinder, X_OP, g.finger, g.q, fsc) != FingerCollision::kClear;
        for (std::size_t j = 0; j < i && !any; ++j)
          any = FingersTouch(collider, hand, g.finger, g.q, res.goal[j].finger, res.goal[j].q, fsc);
      }
      colliding_off += any;
    }
  }
  std::printf("%d poses: %d ok with the check (%d goal collisions); without it %d ok goals collide\n", tried, ok_on,
              goal_collision, colliding_off);
  EXPECT_GE(ok_on, 40);
  EXPECT_GE(colliding_off, 3);
}

}  // namespace
}  // namespace graspmap::pipeline
