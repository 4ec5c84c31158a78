#pragma once
// The exact reference of ray shooting (ray_shooting.h): an LP over linearised cones
// (GLPK), in graspmap::pipeline.
#include <span>
#include <vector>

#include <Eigen/Core>

#include "graspmap/pipeline/ray_shooting.h"

namespace graspmap::pipeline {

// The exact reference: max t s.t. sum of edge wrenches = -t d over m-edge cones that
// inscribe (edges on the circular cone) or circumscribe it (edges at mu / cos(pi/m)).
// Unit-normal mode caps each contact's normal force at 1; torque mode (contacts with
// Jacobians) applies |J^T f| <= tau_max and the max_normal_force cap.
enum class ConeLinearization { kInscribed, kCircumscribed };
struct LpDisturbanceResult {
  RayStatus status = RayStatus::kNotForceClosure;  // kOk, kNotForceClosure (t = 0) or kSolverFailed
  double t = 0.0;
  std::vector<Eigen::Vector3d> forces_O;
};
LpDisturbanceResult MaxDisturbanceLp(std::span<const Contact> contacts, const GraspParams& grasp, const Wrench& d,
                                     int edges, ConeLinearization cone);
LpDisturbanceResult MaxDisturbanceLp(std::span<const FingerContact> contacts, const GraspParams& grasp,
                                     const Wrench& d, int edges, ConeLinearization cone,
                                     const RayShootingParams& params);

}  // namespace graspmap::pipeline
