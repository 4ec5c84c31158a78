#include "graspmap/hands/kinematics.h"

#include "graspmap/core/error.h"

namespace graspmap::hands {
namespace {

// Motion of a joint's child frame relative to its joint frame.
inline Eigen::Isometry3d JointMotion(JointType type, const Eigen::Vector3d& axis, double value) {
  Eigen::Isometry3d M = Eigen::Isometry3d::Identity();
  switch (type) {
    case JointType::kRevolute:
    case JointType::kContinuous: M.linear() = Eigen::AngleAxisd(value, axis).toRotationMatrix(); break;
    case JointType::kPrismatic: M.translation() = value * axis; break;
    case JointType::kFixed: break;
  }
  return M;
}

}  // namespace

void ForwardKinematics(const HandModel& model, const Eigen::VectorXd& q, HandData& data) {
  data.joint_values = FullJointValues(model, q);
  const auto& links = model.links();
  data.X_PL.resize(links.size());
  // Root-frame poses first, then re-expressed in the palm frame.
  for (int l : model.link_order()) {
    const Link& link = links[static_cast<std::size_t>(l)];
    if (link.parent_joint < 0) {
      data.X_PL[static_cast<std::size_t>(l)] = Eigen::Isometry3d::Identity();
      continue;
    }
    const Joint& joint = model.joints()[static_cast<std::size_t>(link.parent_joint)];
    data.X_PL[static_cast<std::size_t>(l)] = data.X_PL[static_cast<std::size_t>(joint.parent_link)] * joint.X_PJ *
                                             JointMotion(joint.type, joint.axis_J, data.joint_values[link.parent_joint]);
  }
  const Eigen::Isometry3d X_PR = data.X_PL[static_cast<std::size_t>(model.palm_link())].inverse();
  for (auto& X : data.X_PL) X = X_PR * X;
}

void FingertipKinematics(const Finger& finger, const FingerQ& q_finger, FingertipState& state, FingerJacobian* J) {
  // Joint origins and axes in P, for the Jacobian columns (fixed capacity: no allocation).
  constexpr int kMaxChain = 32;
  std::array<Eigen::Vector3d, kMaxChain> origin;
  std::array<Eigen::Vector3d, kMaxChain> axis;
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  bool within = true;
  const int n = static_cast<int>(finger.chain.size());
  for (int i = 0; i < n; ++i) {
    const ChainStep& step = finger.chain[static_cast<std::size_t>(i)];
    X = X * step.X_PJ;
    double value = 0.0;
    if (step.local_dof >= 0) {
      value = step.coeff * q_finger[step.local_dof] + step.offset;
      if (step.coeff != 1.0 || step.offset != 0.0) {
        within = within && value >= step.lower - 1e-12 && value <= step.upper + 1e-12;
      }
    }
    if (i < kMaxChain) {
      origin[static_cast<std::size_t>(i)] = X.translation();
      axis[static_cast<std::size_t>(i)] = X.linear() * step.axis_J;
    }
    X = X * JointMotion(step.type, step.axis_J, value);
  }
  state.X_PT = X;
  state.p_PC = X * finger.p_LC;
  state.pad_axis_P = X.linear() * finger.pad_axis_L;
  state.mimic_within_limits = within;
  if (J != nullptr) {
    J->setZero(3, static_cast<Eigen::Index>(finger.dofs.size()));
    for (int i = 0; i < std::min(n, kMaxChain); ++i) {
      const ChainStep& step = finger.chain[static_cast<std::size_t>(i)];
      if (step.local_dof < 0) continue;
      const auto& a = axis[static_cast<std::size_t>(i)];
      if (step.type == JointType::kPrismatic) {
        J->col(step.local_dof) += step.coeff * a;
      } else {
        J->col(step.local_dof) += step.coeff * a.cross(state.p_PC - origin[static_cast<std::size_t>(i)]);
      }
    }
  }
}

FingerQ FingerJointValues(const Finger& finger, const Eigen::VectorXd& q) {
  FingerQ qf(static_cast<Eigen::Index>(finger.dofs.size()));
  for (std::size_t i = 0; i < finger.dofs.size(); ++i) {
    Require(finger.dofs[i] < q.size(), "finger {}: q has {} entries, need at least {}", finger.name, q.size(), finger.dofs[i] + 1);
    qf[static_cast<Eigen::Index>(i)] = q[finger.dofs[i]];
  }
  return qf;
}

}  // namespace graspmap::hands
