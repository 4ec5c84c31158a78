// Single-pose planner (issue 4): status codes, reachability and limits of the goal,
// soundness of the rICRs, determinism, and the contact Jacobian.
#include <gtest/gtest.h>

#include <algorithm>
#include <numbers>
#include <random>

#include "hand_cases.h"
#include "graspmap/core/error.h"
#include "graspmap/pipeline/hull.h"
#include "graspmap/pipeline/planner.h"
#include "graspmap/pipeline/ray_shooting_lp.h"

namespace graspmap::pipeline {
namespace {

// The thesis cylinder (5 cm across, 12.45 cm long), which the open dlr_hit2_like fits
// around with its tilted thumb.
const objects::ObjectModel& Cylinder() {
  static const objects::ObjectModel m = objects::LoadObject(objects::ParseObjectSpec("cylinder"));
  return m;
}

constexpr double kIkTolerance = 2e-4;  // the planner's default: 0.2 mm
constexpr double kRecomputed = 1e-9;   // m: a distance the planner reports, recomputed here

const hands::HandModel& Hand() { return testing::DlrHand(); }
const hands::HandWorkspace& Workspace() { return testing::DlrWorkspace(); }
const ReachabilityIndex& Index() {
  static const ReachabilityIndex i = BuildReachabilityIndex(Hand(), Workspace(), Cylinder());
  return i;
}

// A random palm pose (X_OP) with the cylinder between thumb and fingers: its axis along
// the palm's y (turned by up to +-0.15 rad), its centre 4-6 cm palmar and 19-21 cm out.
Eigen::Isometry3d GraspReadyPose(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  Eigen::Isometry3d X_PO = Eigen::Isometry3d::Identity();
  X_PO.linear() = (Eigen::AngleAxisd(0.3 * (u01(rng) - 0.5), Eigen::Vector3d::UnitZ()) *
                   Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitX()))
                      .toRotationMatrix();
  X_PO.translation() = Eigen::Vector3d(0.04 + 0.02 * u01(rng), 0.01 * (u01(rng) - 0.5), 0.19 + 0.02 * u01(rng));
  return X_PO.inverse();
}

// Force closure of a grasp on shell points, rechecked independently by the hull (torques
// about the CM, the shell's own tangents).
bool HullSaysForceClosure(const std::vector<int>& points) {
  static HullScratch hs;
  const auto& shell = Cylinder().shell();
  std::vector<Contact> grasp;
  for (const int p : points) {
    const auto k = static_cast<std::size_t>(p);
    grasp.push_back(MakeContact(shell.p_O[k], shell.n_O[k], shell.s_O[k]));
  }
  GraspParams gp;
  gp.torque_reference_O = Cylinder().mass().com_O;
  std::vector<Wrench> w;
  std::vector<int> owner;
  L1WrenchSet(grasp, gp, w, owner);
  WrenchHull hull;
  ComputeHull(w, owner, hs, hull);
  return hull.status == HullStatus::kOk;
}

// The first `count` poses (fixed seed) that plan to kOk.
std::vector<Eigen::Isometry3d> OkPoses(int count) {
  std::mt19937_64 rng(11);
  PlannerScratch sc;
  PlanResult res;
  std::vector<Eigen::Isometry3d> out;
  for (int k = 0; k < 3000 && static_cast<int>(out.size()) < count; ++k) {
    const Eigen::Isometry3d X_OP = GraspReadyPose(rng);
    PlanPose(Hand(), Workspace(), Cylinder(), Index(), X_OP, {}, 1, sc, res);
    if (res.status == PlanStatus::kOk) out.push_back(X_OP);
  }
  return out;
}

TEST(Planner, StatusCodes) {
  PlannerScratch sc;
  PlanResult res;
  Eigen::Isometry3d far = Eigen::Isometry3d::Identity();
  far.translation() = Eigen::Vector3d(1.0, 0.0, 0.0);
  PlanPose(Hand(), Workspace(), Cylinder(), Index(), far, {}, 1, sc, res);
  EXPECT_EQ(res.status, PlanStatus::kNoReachablePoints);
  EXPECT_EQ(PlanStatusName(res.status), "no_reachable_points");
  // The palm at the object's centre: the hand intersects it.
  PlanPose(Hand(), Workspace(), Cylinder(), Index(), Eigen::Isometry3d::Identity(), {}, 1, sc, res);
  EXPECT_EQ(res.status, PlanStatus::kCollision);
}

TEST(Planner, GoalGraspIsReachableWithinLimitsAndHoldsWeight) {
  const auto poses = OkPoses(8);
  ASSERT_GE(poses.size(), 4u);
  const Eigen::VectorXd lo = Hand().q_lower(), hi = Hand().q_upper();
  PlannerScratch sc;
  PlanResult res;
  std::mt19937_64 rng(3);
  int picks = 0, fc = 0, goals = 0, goals_converged = 0, flagged = 0;
  std::vector<double> misses;  // IK errors above the tolerance
  for (const auto& X_OP : poses) {
    PlanPose(Hand(), Workspace(), Cylinder(), Index(), X_OP, {}, 1, sc, res);
    ASSERT_EQ(res.status, PlanStatus::kOk);
    ASSERT_EQ(res.goal.size(), res.fingers.size());
    for (std::size_t i = 0; i < res.fingers.size(); ++i) {
      const auto& mask = sc.reach.fingers[static_cast<std::size_t>(res.fingers[i])].mask;
      for (const int p : res.icr.regions[i]) EXPECT_EQ(mask[static_cast<std::size_t>(p)], 1);  // rICR within psi_i
      const auto& g = res.goal[i];
      const auto& finger = Hand().fingers()[static_cast<std::size_t>(g.finger)];
      for (int k = 0; k < g.q.size(); ++k) {
        const int dof = finger.dofs[static_cast<std::size_t>(k)];
        EXPECT_GE(g.q[k], lo[dof] - 1e-12);
        EXPECT_LE(g.q[k], hi[dof] + 1e-12);
      }
      const Eigen::Vector3d c_O = g.p_O - finger.radius * g.n_O;
      // Within the voxel always; within 0.2 mm unless c lies in the unreachable part of a
      // boundary voxel (counted below).
      EXPECT_LE((g.tip_center_O - c_O).norm(), std::sqrt(3.0) * Workspace().params.resolution) << "finger " << g.finger;
      EXPECT_NEAR(g.ik_error, (g.tip_center_O - c_O).norm(), kRecomputed);
      ++goals;
      goals_converged += g.ik_error <= kIkTolerance;
      if (g.ik_error > kIkTolerance) misses.push_back(g.ik_error);
    }
    // Fingertips do not collide: tip spheres of the goal are disjoint unless flagged
    // (a region with no free candidate).
    for (std::size_t i = 0; i < res.goal.size(); ++i) {
      flagged += res.goal[i].tip_collision;
      if (res.goal[i].tip_collision) continue;
      for (std::size_t j = 0; j < i; ++j) {
        const double rr = Hand().fingers()[static_cast<std::size_t>(res.goal[i].finger)].radius +
                          Hand().fingers()[static_cast<std::size_t>(res.goal[j].finger)].radius;
        EXPECT_GE((res.goal[i].tip_center_O - res.goal[j].tip_center_O).norm(), rr);
      }
    }
    EXPECT_GT(res.weight_torque_limited, 0.0);
    EXPECT_GT(res.weight_unit_normal, 0.0);
    // The goal grasp itself is force closure (checked, with the initial grasp as fallback).
    std::vector<int> goal_points;
    for (const auto& g : res.goal) goal_points.push_back(g.point);
    EXPECT_TRUE(HullSaysForceClosure(goal_points));
    // Soundness of the rICRs: random picks are force closure.
    std::vector<int> pick(res.fingers.size());
    for (int k = 0; k < 50; ++k) {
      for (std::size_t i = 0; i < pick.size(); ++i) {
        const auto& r = res.icr.regions[i];
        pick[i] = r[rng() % r.size()];
      }
      ++picks;
      fc += HullSaysForceClosure(pick);
    }
  }
  EXPECT_EQ(fc, picks);
  std::printf("goal contacts flagged for tip collision: %d of %d\n", flagged, goals);
  EXPECT_LE(flagged, goals / 10);
  // Reported: contacts often sit at the edge of a finger's reach, where part of a
  // reachable voxel is not reachable (see the IK test for reachable targets).
  std::printf("goal contacts within %.1f mm after IK: %d of %d\n", 1e3 * kIkTolerance, goals_converged, goals);
  if (!misses.empty()) {
    std::sort(misses.begin(), misses.end());
    std::printf("  the others: median %.2f mm, max %.2f mm from c\n", 1e3 * misses[misses.size() / 2], 1e3 * misses.back());
  }
  RecordProperty("goals_within_ik_tolerance", std::to_string(goals_converged) + "/" + std::to_string(goals));
}

TEST(Planner, SeededAndDeterministic) {
  const auto poses = OkPoses(1);
  ASSERT_EQ(poses.size(), 1u);
  PlannerScratch a_sc, b_sc;
  PlanResult a, b;
  PlanPose(Hand(), Workspace(), Cylinder(), Index(), poses[0], {}, 42, a_sc, a);
  PlanPose(Hand(), Workspace(), Cylinder(), Index(), poses[0], {}, 42, b_sc, b);
  EXPECT_EQ(a.initial, b.initial);
  EXPECT_EQ(a.icr.regions, b.icr.regions);
  EXPECT_EQ(a.weight_torque_limited, b.weight_torque_limited);
}

// The safe weight (issue 20) is Alg. 6 at mu / friction_safety on the same goal grasp:
// friction_safety changes no other field; 1 gives max_weight itself; and the weight at
// mu / 1.5 is cross-checked against the exact LP (64-edge circumscribed cones, an upper
// bound) on the goal's contacts, Jacobians and torque limits rebuilt here.
TEST(Planner, SafeWeightIsAlg6AtReducedFrictionAgainstLp) {
  const auto poses = OkPoses(8);
  ASSERT_GE(poses.size(), 6u);
  PlannerParams one, safe;
  one.friction_safety = 1.0;
  ASSERT_EQ(safe.friction_safety, 1.5);  // the default
  PlannerScratch sc;
  PlanResult a, b;
  constexpr double kExceedTolerance = 1e-6;  // ring result over the exact LP, relative
  constexpr double kRingRatioMin = 0.9;      // ring / exact: 0.97 median over 1000 cases (test_ray_shooting)
  int below = 0, not_closure = 0;
  for (const auto& X_OP : poses) {
    PlanPose(Hand(), Workspace(), Cylinder(), Index(), X_OP, one, 1, sc, a);
    PlanPose(Hand(), Workspace(), Cylinder(), Index(), X_OP, safe, 1, sc, b);
    ASSERT_EQ(a.status, PlanStatus::kOk);
    ASSERT_EQ(b.status, PlanStatus::kOk);
    EXPECT_EQ(a.weight_safe, a.weight_torque_limited);
    EXPECT_EQ(a.weight_torque_limited, b.weight_torque_limited);
    EXPECT_EQ(a.icr.regions, b.icr.regions);
    ASSERT_EQ(a.goal.size(), b.goal.size());
    for (std::size_t i = 0; i < a.goal.size(); ++i) EXPECT_EQ(a.goal[i].point, b.goal[i].point);
    below += b.weight_safe < b.weight_torque_limited;
    // The exact LP on the goal at mu / 1.5.
    GraspParams gp;
    gp.mu = GraspParams{}.mu / safe.friction_safety;
    gp.torque_reference_O = Cylinder().mass().com_O;
    const Eigen::Isometry3d X_PO = X_OP.inverse();
    std::vector<FingerContact> fc;
    for (const auto& g : b.goal) {
      const auto& finger = Hand().fingers()[static_cast<std::size_t>(g.finger)];
      const auto k = static_cast<std::size_t>(g.point);
      FingerContact c;
      c.contact = MakeContact(g.p_O, g.n_O, Cylinder().shell().s_O[k]);
      c.J_O = X_OP.linear() * TipPointJacobian(finger, g.q, X_PO * g.p_O);
      c.tau_max.resize(static_cast<int>(finger.dofs.size()));
      for (std::size_t j = 0; j < finger.dofs.size(); ++j)
        c.tau_max[static_cast<int>(j)] =
            Hand().joints()[static_cast<std::size_t>(Hand().dof_joints()[static_cast<std::size_t>(finger.dofs[j])])].effort;
      fc.push_back(c);
    }
    const auto exact = MaxDisturbanceLp(fc, gp, GravityDirection(safe.gravity_O), 64, ConeLinearization::kCircumscribed, safe.ray);
    if (exact.status != RayStatus::kOk) {  // force closure at mu only: nothing is safe
      EXPECT_EQ(b.weight_safe, 0.0);
      ++not_closure;
      continue;
    }
    EXPECT_LE(b.weight_safe, exact.t * (1 + kExceedTolerance));
    EXPECT_GE(b.weight_safe, kRingRatioMin * exact.t);
  }
  EXPECT_EQ(below, static_cast<int>(poses.size()));  // less friction holds less on every grasp here
  EXPECT_LT(not_closure, static_cast<int>(poses.size()) / 2);
}

TEST(Planner, FrictionSafetyOutOfRangeIsNamed) {
  PlannerParams p;
  p.friction_safety = 0.5;
  try {
    Validate(p, "job.toml [grasp]");
    FAIL() << "friction_safety 0.5 accepted";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "friction_safety = 0.5 in job.toml [grasp]; need 1..10");
  }
}

// Invariance: moving the object and the hand by one rigid transform T changes nothing.
// The moved object is TransformObject of the same model (same points, moved), the palm
// pose is T X_OP and gravity is turned with it. The point tests run on coordinates with
// different rounding, so a point exactly on a voxel face could flip; none does here.
// Ties (a two-point region's centroid, symmetric Alg. 7 candidates) are broken by index
// up to rounding (pipeline/src/ties.h), and ray shooting starts in a frame that moves
// with the grasp, so the weights agree too.
TEST(Planner, InvariantUnderRigidTransformOfHandAndObject) {
  const auto poses = OkPoses(6);
  ASSERT_GE(poses.size(), 4u);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.9, Eigen::Vector3d(1, -2, 0.5).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.31, -0.12, 0.57);
  const objects::ObjectModel moved = objects::TransformObject(Cylinder(), T);
  const ReachabilityIndex moved_index = BuildReachabilityIndex(Hand(), Workspace(), moved);
  PlannerParams params, moved_params;
  params.optimal = moved_params.optimal = true;
  moved_params.gravity_O = T.linear() * params.gravity_O;
  PlannerScratch sc, moved_sc;
  PlanResult a, b;
  // Relative. Ray shooting stops at a support gap of 1e-6, and a near tie in its ratio
  // test can end it on a neighbouring facet with a slightly different t.
  constexpr double kWeightTolerance = 1e-4;
  for (const auto& X_OP : poses) {
    PlanPose(Hand(), Workspace(), Cylinder(), Index(), X_OP, params, 7, sc, a);
    PlanPose(Hand(), Workspace(), moved, moved_index, T * X_OP, moved_params, 7, moved_sc, b);
    ASSERT_EQ(a.status, b.status);
    EXPECT_EQ(a.reachable, b.reachable);
    EXPECT_EQ(a.initial, b.initial);
    EXPECT_EQ(a.icr.regions, b.icr.regions);
    ASSERT_EQ(a.goal.size(), b.goal.size());
    for (std::size_t i = 0; i < a.goal.size(); ++i) {
      EXPECT_EQ(sc.own[i], moved_sc.own[i]);  // the goal candidates, in the same order
      EXPECT_EQ(a.goal[i].point, b.goal[i].point);
      EXPECT_LT((a.goal[i].q - b.goal[i].q).norm(), 1e-9);
      EXPECT_LT((T * a.goal[i].tip_center_O - b.goal[i].tip_center_O).norm(), 1e-9);
    }
    EXPECT_NEAR(a.weight_torque_limited, b.weight_torque_limited, kWeightTolerance * a.weight_torque_limited);
    EXPECT_NEAR(a.weight_unit_normal, b.weight_unit_normal, kWeightTolerance * a.weight_unit_normal);
    EXPECT_EQ(a.optimal_points, b.optimal_points);
    EXPECT_NEAR(a.weight_optimal, b.weight_optimal, kWeightTolerance * a.weight_optimal);
  }
}

// Alg. 3: closest points, then one contact changed at a time. No randomness: the seed
// does not matter; the initial grasp is force closure whenever the plan is ok.
TEST(Planner, ClosestInitialGrasp) {
  const auto poses = OkPoses(8);
  ASSERT_GE(poses.size(), 4u);
  PlannerParams params;
  params.init = InitialGrasp::kClosest;
  PlannerScratch sc;
  PlanResult a, b;
  int ok = 0;
  for (const auto& X_OP : poses) {
    PlanPose(Hand(), Workspace(), Cylinder(), Index(), X_OP, params, 1, sc, a);
    PlanPose(Hand(), Workspace(), Cylinder(), Index(), X_OP, params, 99, sc, b);
    EXPECT_EQ(a.status, b.status);
    EXPECT_EQ(a.initial, b.initial);
    if (a.status != PlanStatus::kOk) continue;
    ++ok;
    EXPECT_TRUE(HullSaysForceClosure(a.initial));
    EXPECT_LE(a.tries, params.max_tries);
  }
  EXPECT_GE(ok, static_cast<int>(poses.size()) / 2);
}

// Thesis 5.2.2: poses without a reachable force-closure grasp get a suggestion, a
// force-closure grasp over all points found from the closest ones, thumb first.
TEST(Planner, SuggestionWhenNoReachableForceClosure) {
  std::mt19937_64 rng(5);
  PlannerScratch sc;
  PlanResult res;
  int failed = 0, suggested = 0;
  const auto& shell = Cylinder().shell();
  for (int k = 0; k < 300 && suggested < 5; ++k) {
    PlanPose(Hand(), Workspace(), Cylinder(), Index(), GraspReadyPose(rng), {}, 1, sc, res);
    if (res.status != PlanStatus::kNoInitialFc && res.status != PlanStatus::kOneFinger) {
      EXPECT_FALSE(res.has_suggestion());
      if (res.status != PlanStatus::kGoalCollision) {
        EXPECT_EQ(res.suggestion_status, SuggestionStatus::kNotAsked);
      }
      continue;
    }
    ++failed;
    if (!res.has_suggestion()) {
      EXPECT_EQ(res.suggestion_status, SuggestionStatus::kNoForceClosure);
      continue;
    }
    ++suggested;
    const auto& s = res.suggestion;
    ASSERT_EQ(s.points.size(), Hand().fingers().size());
    EXPECT_EQ(Hand().fingers()[static_cast<std::size_t>(s.thumb)].name, "thumb");
    EXPECT_TRUE(HullSaysForceClosure(s.points));
    const auto tp = static_cast<std::size_t>(s.points[static_cast<std::size_t>(s.thumb)]);
    EXPECT_LT((s.thumb_to_O - (shell.p_O[tp] - Hand().fingers()[static_cast<std::size_t>(s.thumb)].radius * shell.n_O[tp])).norm(), 1e-12);
    for (std::size_t f = 0; f < s.points.size(); ++f)
      EXPECT_EQ(s.reachable[f], sc.reach.fingers[f].mask[static_cast<std::size_t>(s.points[f])]);
  }
  EXPECT_GT(failed, 0);
  EXPECT_GE(suggested, 1);
}

// --optimal: Alg. 7 over the goal regions, against brute force over the same candidates.
TEST(Planner, OptimalOverRegionsAgainstBruteForce) {
  const auto poses = OkPoses(4);
  ASSERT_GE(poses.size(), 2u);
  PlannerParams params;
  params.optimal = true;
  PlannerScratch sc;
  PlanResult res;
  int compared = 0;
  for (const auto& X_OP : poses) {
    PlanPose(Hand(), Workspace(), Cylinder(), Index(), X_OP, params, 1, sc, res);
    ASSERT_EQ(res.status, PlanStatus::kOk);
    ASSERT_TRUE(res.optimal_computed);
    ASSERT_EQ(res.optimal_points.size(), res.fingers.size());
    for (std::size_t i = 0; i < res.fingers.size(); ++i) {
      const auto& r = res.icr.regions[i];
      EXPECT_NE(std::find(r.begin(), r.end(), res.optimal_points[i]), r.end());
    }
    double combos = 1;
    for (const auto& v : sc.candidate_views) combos *= static_cast<double>(v.size());
    if (combos > 5000) continue;
    GraspParams gp;
    gp.torque_reference_O = Cylinder().mass().com_O;
    OptimalGraspScratch os;
    OptimalGraspResult brute;
    FindOptimalGraspBruteForce(sc.candidate_views, gp, GravityDirection(params.gravity_O), params.ray, {}, os, brute);
    EXPECT_LE(res.weight_optimal, brute.t * (1 + 1e-9));
    EXPECT_GE(res.weight_optimal, 0.5 * brute.t);
    ++compared;
  }
  EXPECT_GE(compared, 1);
}

// IK on targets that are reachable by construction (FK of random configurations), from
// the configuration of the workspace voxel holding the target: 0.2 mm is met.
TEST(Planner, TipCenterIkReachesReachableTargets) {
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const Eigen::VectorXd lo = Hand().q_lower(), hi = Hand().q_upper();
  PlannerParams params;
  int total = 0, converged = 0, seeded = 0;
  for (std::size_t f = 0; f < Hand().fingers().size(); ++f) {
    const auto& finger = Hand().fingers()[f];
    const auto& fw = Workspace().fingers[f];
    for (int k = 0; k < 100; ++k) {
      hands::FingerQ q(static_cast<int>(finger.dofs.size()));
      for (int j = 0; j < q.size(); ++j) {
        const int dof = finger.dofs[static_cast<std::size_t>(j)];
        q[j] = lo[dof] + (hi[dof] - lo[dof]) * u01(rng);
      }
      hands::FingertipState st;
      hands::FingertipKinematics(finger, q, st);
      if (!st.mimic_within_limits) continue;
      const int cell = fw.FindCell(st.p_PC);
      if (cell < 0) continue;  // a configuration the sampled workspace missed
      ++seeded;
      hands::FingerQ seed = fw.PoseQ(cell, 0);
      hands::FingertipKinematics(finger, seed, st);
      hands::FingertipState target;
      hands::FingertipKinematics(finger, q, target);
      const double before = (st.p_PC - target.p_PC).norm();
      const double after = RefineTipCenter(Hand(), static_cast<int>(f), target.p_PC, params, seed);
      EXPECT_LE(after, before + 1e-15);  // never worse than the seed
      ++total;
      converged += after <= kIkTolerance;
    }
  }
  EXPECT_GT(seeded, 300);
  std::printf("IK on reachable targets: %d of %d within %.1f mm\n", converged, total, 1e3 * kIkTolerance);
  EXPECT_GE(converged, total * 95 / 100);
}

// Cross-check: the tip sphere centre is fixed on the tip link, so its finite-difference
// Jacobian equals the analytic one of FingertipKinematics.
TEST(Planner, TipPointJacobianMatchesAnalytic) {
  const auto& finger = Hand().fingers()[1];
  hands::FingerQ q(static_cast<int>(finger.dofs.size()));
  q.setConstant(0.4);
  hands::FingertipState st;
  hands::FingerJacobian J;
  hands::FingertipKinematics(finger, q, st, &J);
  const ContactJacobian Jc = TipPointJacobian(finger, q, st.p_PC);
  EXPECT_LT((Jc - J).norm(), 1e-8);
}

}  // namespace
}  // namespace graspmap::pipeline
