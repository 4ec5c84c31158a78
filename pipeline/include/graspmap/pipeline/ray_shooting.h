#pragma once
// Largest disturbance a grasp resists along a direction (thesis 3.6): Zheng's ray
// shooting (Alg. 5, eq. 3.9-3.24) on the L-infinity set of circular cones with unit
// normal forces, and its torque-limited generalisation with rings of friction cones
// (Alg. 6, eq. 3.25-3.33). An LP over linearised cones (GLPK) is the exact reference
// (ray_shooting_lp.h). This and grasp.h are the graspmap::grasp library: Eigen and core
// only, linked by the pipeline and by the server (f3 under another gravity).
#include <array>
#include <span>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "graspmap/pipeline/grasp.h"

namespace graspmap::pipeline {

inline constexpr int kMaxContactJoints = 8;  // joints of one finger (matches hands::kMaxFingerDofs)

using ContactJacobian = Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, kMaxContactJoints>;
using JointTorques = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxContactJoints, 1>;

// A contact with the finger behind it: J_O maps joint velocities to the contact point's
// velocity in the object frame (3 x k), so joint torques are J_O^T f for a contact force f
// (eq. 3.29). Torque limits are symmetric: |J_O^T f| <= tau_max.
struct FingerContact {
  Contact contact;
  ContactJacobian J_O;
  JointTorques tau_max;
};

// Throws Error naming `where` when sizes differ, limits are not positive or values are
// not finite.
void Validate(const FingerContact& contact, std::string_view where);

// Joint torque limits of a grasp whose contacts share joints (several contacts on one
// finger, fingers that share a joint): column k of contact i's Jacobian belongs to joint
// dofs[i][k]; each joint's limit is divided evenly among the contacts whose column for
// it is non-zero, so that the torques J_1^T f_1 + J_2^T f_2 + ... on a joint stay within
// its limit for any forces Alg. 6 finds (it bounds each contact's J^T f alone, eq. 3.29):
// a lower bound of the weight. Leaves a grasp of one contact per finger on joints of its
// own unchanged.
void ShareTorqueLimits(std::span<FingerContact> contacts, std::span<const std::span<const int>> dofs);

struct RayShootingParams {
  int rings = 3;              // k of eq. 3.26: mu_k = mu k / rings, k = 1..rings
  // Stop when h_W(u) - 1 <= tolerance (Alg. 5 line 12). h_W(u) t bounds the true
  // answer from above, so this is the relative gap on t. Degenerate (symmetric) grasps
  // converge slowly, ~300 iterations at 1e-6; random ones take ~40-70.
  double tolerance = 1e-6;
  int max_iterations = 1000;
  // A contact's force is also capped at this normal force (N), so that a finger posed at
  // a singularity (J^T f = 0) stays bounded. The LP reference uses the same cap.
  double max_normal_force = 1000.0;
};
void Validate(const RayShootingParams& params, std::string_view where = "ray shooting parameters");

enum class RayStatus {
  kOk,
  kNotForceClosure,  // the origin is not inside W: no facet encloses it along the ray
  kNoConvergence,    // Zheng's iteration hit max_iterations; t is a valid lower bound
  kSolverFailed,     // the LP reference's solver failed (MaxDisturbanceLp); t = 0, no bound
};

struct RayShootingResult {
  RayStatus status = RayStatus::kNotForceClosure;
  double t = 0.0;                        // largest resisted magnitude along d
  std::vector<Eigen::Vector3d> forces_O;  // per contact, object frame
  std::vector<double> moments;           // soft finger: moment about n per contact, else 0
  Wrench facet_normal = Wrench::Zero();  // u of the final facet (u . x = 1 on it)
  int iterations = 0;
  double gap = 0.0;       // h_W(u) - 1 at the end: t is within a factor 1 + gap of the optimum
  double residual = 0.0;  // |sum G_i f_i + t d|
};

// Reusable buffers (one per thread).
struct RayShootingScratch {
  std::vector<Matrix64> G;
  std::vector<std::array<Eigen::Vector4d, 7>> facet_forces;  // [contact][facet slot], contact frame
  std::vector<Eigen::Vector4d> best;                        // per contact, the support force
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, 3, 0, kMaxContactJoints, 3>> JtG;  // J^T [n s t]
};

// Alg. 5: unit normal force per finger, circular cones (soft finger: plus |m| <= gamma f_n).
// d is a unit 6-D direction; the ray is r = -d (wrenches sum to -t d).
void ShootRayUnitNormal(std::span<const Contact> contacts, const GraspParams& grasp, const Wrench& d,
                        const RayShootingParams& params, RayShootingScratch& scratch, RayShootingResult& out);

// Alg. 6: forces shaped by the joint torque limits, rings of friction cones. Soft-finger
// torsion is not used here (it needs the finger's rotational Jacobian): a soft contact is
// treated as a point contact with friction, which is conservative.
void ShootRayTorqueLimited(std::span<const FingerContact> contacts, const GraspParams& grasp, const Wrench& d,
                           const RayShootingParams& params, RayShootingScratch& scratch, RayShootingResult& out);

// Gravity on the object as a disturbance direction: d = [g; 0], unit.
Wrench GravityDirection(const Eigen::Vector3d& gravity_O);

}  // namespace graspmap::pipeline
