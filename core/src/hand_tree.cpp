#include "graspmap/core/hand_tree.h"

#include <cmath>

#include "graspmap/core/error.h"

namespace graspmap {
namespace {

constexpr double kUnitTolerance = 1e-6;  // | |axis| - 1 | accepted
constexpr int kMaxDepth = 256;           // links on one root path (URDF hands have < 20)

bool Finite(const Eigen::Isometry3d& X) { return X.matrix().allFinite(); }

// The child link frame relative to the joint frame (hands::JointMotion's arithmetic).
Eigen::Isometry3d Motion(const HandTreeLink& l, double value) {
  Eigen::Isometry3d M = Eigen::Isometry3d::Identity();
  if (l.kind == TreeJointKind::kRevolute) M.linear() = Eigen::AngleAxisd(value, l.axis_J).toRotationMatrix();
  if (l.kind == TreeJointKind::kPrismatic) M.translation() = value * l.axis_J;
  return M;
}

}  // namespace

void Validate(const HandTree& tree, std::string_view where) {
  const int n = static_cast<int>(tree.links.size());
  Require(n >= 1, "{}: a hand tree with no links", where);
  Require(tree.palm >= 0 && tree.palm < n, "{}: palm = {}; need 0..{}", where, tree.palm, n - 1);
  Require(tree.num_dofs >= 0 && tree.num_dofs <= 1024, "{}: num_dofs = {}; need 0..1024", where, tree.num_dofs);
  for (int i = 0; i < n; ++i) {
    const auto& l = tree.links[static_cast<std::size_t>(i)];
    Require(i == 0 ? l.parent == -1 : (l.parent >= 0 && l.parent < i), "{}: link {} ({}) has parent {}; need {}", where, i,
            l.name, l.parent, i == 0 ? std::string("-1 (the root)") : fmt::format("0..{}", i - 1));
    Require(Finite(l.X_PJ) && l.axis_J.allFinite() && std::isfinite(l.coeff) && std::isfinite(l.offset),
            "{}: link {} ({}) has a non-finite joint origin, axis or coupling", where, i, l.name);
    Require(l.X_PJ.linear().isUnitary(kUnitTolerance) && l.X_PJ.linear().determinant() > 0.0,
            "{}: link {} ({}) has a joint origin whose rotation is not a rotation", where, i, l.name);
    if (l.kind == TreeJointKind::kFixed) {
      Require(l.dof == -1, "{}: link {} ({}) has a fixed joint with dof {}; need -1", where, i, l.name, l.dof);
      continue;
    }
    Require(l.kind == TreeJointKind::kRevolute || l.kind == TreeJointKind::kPrismatic,
            "{}: link {} ({}) has joint kind {}; need 0 (fixed), 1 (revolute) or 2 (prismatic)", where, i, l.name,
            static_cast<int>(l.kind));
    Require(l.dof >= 0 && l.dof < tree.num_dofs, "{}: link {} ({}) has dof {}; need 0..{}", where, i, l.name, l.dof,
            tree.num_dofs - 1);
    Require(std::abs(l.axis_J.norm() - 1.0) <= kUnitTolerance, "{}: link {} ({}) has axis of length {}; need 1", where, i,
            l.name, l.axis_J.norm());
  }
  int depth = 0;
  for (int l = tree.palm; l >= 0; l = tree.links[static_cast<std::size_t>(l)].parent)
    Require(++depth <= kMaxDepth, "{}: the palm is more than {} links deep", where, kMaxDepth);
}

void ForwardKinematics(const HandTree& tree, const Eigen::Ref<const Eigen::VectorXd>& q,
                       std::span<Eigen::Isometry3d> X_PL) {
  Require(q.size() == tree.num_dofs && X_PL.size() == tree.links.size(),
          "hand tree kinematics: {} joint values and {} poses; need {} and {}", q.size(), X_PL.size(), tree.num_dofs,
          tree.links.size());
  // Root-frame poses first, then in the palm frame (as hands::ForwardKinematics).
  for (std::size_t i = 0; i < tree.links.size(); ++i) {
    const auto& l = tree.links[i];
    if (l.parent < 0) {
      X_PL[i] = Eigen::Isometry3d::Identity();
      continue;
    }
    const double value = l.dof >= 0 ? l.coeff * q[l.dof] + l.offset : 0.0;
    X_PL[i] = X_PL[static_cast<std::size_t>(l.parent)] * l.X_PJ * Motion(l, value);
  }
  const Eigen::Isometry3d X_PR = X_PL[static_cast<std::size_t>(tree.palm)].inverse();
  for (auto& X : X_PL) X = X_PR * X;
}

void PointJacobian(const HandTree& tree, std::span<const Eigen::Isometry3d> X_PL, int link, const Eigen::Vector3d& p_P,
                   Eigen::Ref<Eigen::Matrix3Xd> J) {
  const int n = static_cast<int>(tree.links.size());
  Require(link >= 0 && link < n && static_cast<int>(X_PL.size()) == n && J.cols() == tree.num_dofs,
          "hand tree Jacobian: link {} of {}, {} poses, {} columns; need a link in range, {} poses, {} columns", link, n,
          X_PL.size(), J.cols(), n, tree.num_dofs);
  J.setZero();
  // Joints (child links) on the root paths of the link (+1) and of the palm (-1).
  auto add = [&](int from, double sign) {
    for (int c = from; c >= 0; c = tree.links[static_cast<std::size_t>(c)].parent) {
      const auto& l = tree.links[static_cast<std::size_t>(c)];
      if (l.dof < 0) continue;
      // The child frame's axis and origin: the joint frame moves by the motion only,
      // which keeps both.
      const Eigen::Isometry3d& X = X_PL[static_cast<std::size_t>(c)];
      const Eigen::Vector3d axis_P = X.linear() * l.axis_J;
      const Eigen::Vector3d v =
          l.kind == TreeJointKind::kRevolute ? Eigen::Vector3d(axis_P.cross(p_P - X.translation())) : axis_P;
      J.col(l.dof) += sign * l.coeff * v;
    }
  };
  add(link, 1.0);
  add(tree.palm, -1.0);
}

}  // namespace graspmap
