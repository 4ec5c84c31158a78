#pragma once
// A hand's kinematic tree in plain form (Eigen only), as a map stores it in /hand
// (store/SCHEMA.md), with forward kinematics and point Jacobians: what the server needs
// to recompute the torque-limited weight (Alg. 6) for another gravity and to place the
// hand's geometry in a scene, without the hands library (URDF, FCL, meshes).
// Same conventions as hands::ForwardKinematics: poses in the palm frame P; a joint's
// child link frame is X_parent * X_PJ * motion(value), with value = coeff q[dof] + offset
// (mimic joints share their independent joint's dof).
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace graspmap {

enum class TreeJointKind { kFixed = 0, kRevolute = 1, kPrismatic = 2 };

struct HandTreeLink {
  std::string name;
  int parent = -1;  // parent link, an index below this one's; -1 for the root only
  Eigen::Isometry3d X_PJ = Eigen::Isometry3d::Identity();  // joint frame in the parent link frame
  Eigen::Vector3d axis_J = Eigen::Vector3d::UnitX();       // unit
  TreeJointKind kind = TreeJointKind::kFixed;
  int dof = -1;  // independent joint index into q; -1 for fixed joints
  double coeff = 1.0, offset = 0.0;
};

struct HandTree {
  std::vector<HandTreeLink> links;  // parents before children; links[0] is the root
  int palm = 0;                     // the palm link, frame P
  int num_dofs = 0;
};

// Throws Error naming `where`, the link and the value: parents out of order, dofs out of
// range, non-unit axes, non-finite numbers, a palm out of range.
void Validate(const HandTree& tree, std::string_view where);

// Poses X_PL of every link in the palm frame for independent joint values q
// (q.size() == num_dofs; X_PL.size() == links.size()). No allocation.
void ForwardKinematics(const HandTree& tree, const Eigen::Ref<const Eigen::VectorXd>& q,
                       std::span<Eigen::Isometry3d> X_PL);

// d p_P / d q of the point p_P fixed to link `link`, in the palm frame, from the poses
// ForwardKinematics gave: J is 3 x num_dofs. A joint on the path from the root to the
// link moves the point; one on the path to the palm moves the palm frame the other way;
// one on both does neither.
void PointJacobian(const HandTree& tree, std::span<const Eigen::Isometry3d> X_PL, int link, const Eigen::Vector3d& p_P,
                   Eigen::Ref<Eigen::Matrix3Xd> J);

}  // namespace graspmap
