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

// R = R * AngleAxis(value, e_k).toRotationMatrix(), with the same non-zero terms in the
// same order (Eigen's matrix has c on the diagonal, (1 - c) + c on the axis, +-s off it),
// so the result is bitwise that product's (up to the sign of zeros).
inline void RotateAboutUnitAxis(Eigen::Matrix3d& R, int k, double value) {
  const double s = std::sin(value), c = std::cos(value), d = (1.0 - c) + c;
  const Eigen::Vector3d r0 = R.col(0), r1 = R.col(1), r2 = R.col(2);
  switch (k) {
    case 0:  // [[d, 0, 0], [0, c, -s], [0, s, c]]
      R.col(0) = r0 * d;
      R.col(1) = r1 * c + r2 * s;
      R.col(2) = r1 * (0.0 - s) + r2 * c;
      break;
    case 1:  // [[c, 0, s], [0, d, 0], [-s, 0, c]]
      R.col(0) = r0 * c + r2 * (0.0 - s);
      R.col(1) = r1 * d;
      R.col(2) = r0 * s + r2 * c;
      break;
    default:  // [[c, -s, 0], [s, c, 0], [0, 0, d]]
      R.col(0) = r0 * c + r1 * s;
      R.col(1) = r0 * (0.0 - s) + r1 * c;
      R.col(2) = r2 * d;
      break;
  }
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

std::vector<int> KinematicSubset(const HandModel& model, std::span<const int> wanted) {
  std::vector<char> need(model.links().size(), 0);
  auto mark = [&](int l) {
    while (l >= 0 && !need[static_cast<std::size_t>(l)]) {
      need[static_cast<std::size_t>(l)] = 1;
      const int j = model.links()[static_cast<std::size_t>(l)].parent_joint;
      l = j < 0 ? -1 : model.joints()[static_cast<std::size_t>(j)].parent_link;
    }
  };
  for (const int l : wanted) {
    Require(l >= 0 && static_cast<std::size_t>(l) < need.size(), "hand {}: link index {} out of range", model.name(), l);
    mark(l);
  }
  mark(model.palm_link());
  std::vector<int> subset;
  for (const int l : model.link_order())
    if (need[static_cast<std::size_t>(l)]) subset.push_back(l);
  return subset;
}

void ForwardKinematics(const HandModel& model, const Eigen::VectorXd& q, std::span<const int> subset, HandData& data) {
  Require(q.size() == model.num_dofs(), "hand {}: got {} joint values, need {} (independent joints)", model.name(), q.size(),
          model.num_dofs());
  const auto& links = model.links();
  data.X_PL.resize(links.size());
  for (const int l : subset) {
    const Link& link = links[static_cast<std::size_t>(l)];
    if (link.parent_joint < 0) {
      data.X_PL[static_cast<std::size_t>(l)] = Eigen::Isometry3d::Identity();
      continue;
    }
    const Joint& joint = model.joints()[static_cast<std::size_t>(link.parent_joint)];
    // FullJointValues' arithmetic for this joint.
    const double value = joint.dof >= 0 ? joint.coeff * q[joint.dof] + joint.offset : 0.0;
    data.X_PL[static_cast<std::size_t>(l)] =
        data.X_PL[static_cast<std::size_t>(joint.parent_link)] * joint.X_PJ * JointMotion(joint.type, joint.axis_J, value);
  }
  const Eigen::Isometry3d X_PR = data.X_PL[static_cast<std::size_t>(model.palm_link())].inverse();
  for (const int l : subset) data.X_PL[static_cast<std::size_t>(l)] = X_PR * data.X_PL[static_cast<std::size_t>(l)];
}

namespace {

// One step of the chain walk of FingertipKinematics, FingerChainPoses and
// ChainPointJacobian: X = X X_PJ M(q) with the products that cannot change a bit left out.
inline void ChainStepMotion(const ChainStep& step, bool first, const FingerQ& q_finger, Eigen::Matrix3d& R,
                            Eigen::Vector3d& t, Eigen::Vector3d* origin, Eigen::Vector3d* axis) {
  if (first) {
    R = step.X_PJ.linear();
    t = step.X_PJ.translation();
  } else {
    t = R * step.X_PJ.translation() + t;
    if (!step.rotation_identity) R = (R * step.X_PJ.linear()).eval();
  }
  const double value = step.local_dof >= 0 ? step.coeff * q_finger[step.local_dof] + step.offset : 0.0;
  if (origin != nullptr) *origin = t;
  if (axis != nullptr) *axis = R * step.axis_J;
  switch (step.type) {
    case JointType::kRevolute:
    case JointType::kContinuous:
      if (step.unit_axis >= 0) {
        RotateAboutUnitAxis(R, step.unit_axis, value);
      } else {
        R = (R * Eigen::AngleAxisd(value, step.axis_J).toRotationMatrix()).eval();
      }
      break;
    case JointType::kPrismatic: t = R * (value * step.axis_J) + t; break;
    case JointType::kFixed: break;
  }
}

}  // namespace

void FingertipKinematics(const Finger& finger, const FingerQ& q_finger, FingertipState& state, FingerJacobian* J) {
  // Joint origins and axes in P, for the Jacobian columns (fixed capacity: no allocation).
  // The arithmetic is that of composing Eigen isometries step by step, X = X X_PJ M(q),
  // with the products that cannot change a bit left out (tested bitwise against that
  // composition): the identity start, the identity motion of fixed joints and the zero
  // translation of revolute motions.
  constexpr int kMaxChain = 32;
  std::array<Eigen::Vector3d, kMaxChain> origin;
  std::array<Eigen::Vector3d, kMaxChain> axis;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  bool within = true;
  const int n = static_cast<int>(finger.chain.size());
  for (int i = 0; i < n; ++i) {
    const ChainStep& step = finger.chain[static_cast<std::size_t>(i)];
    if (step.local_dof >= 0 && (step.coeff != 1.0 || step.offset != 0.0)) {
      const double value = step.coeff * q_finger[step.local_dof] + step.offset;
      within = within && value >= step.lower - 1e-12 && value <= step.upper + 1e-12;
    }
    const bool keep = J != nullptr && i < kMaxChain;
    ChainStepMotion(step, i == 0, q_finger, R, t, keep ? &origin[static_cast<std::size_t>(i)] : nullptr,
                    keep ? &axis[static_cast<std::size_t>(i)] : nullptr);
  }
  state.X_PT.linear() = R;
  state.X_PT.translation() = t;
  state.p_PC = state.X_PT * finger.p_LC;
  state.pad_axis_P = R * finger.pad_axis_L;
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

void FingerChainPoses(const Finger& finger, const FingerQ& q_finger, std::span<Eigen::Isometry3d> X_PL) {
  Require(X_PL.size() >= finger.chain.size(), "finger {}: {} poses for a chain of {} steps", finger.name, X_PL.size(),
          finger.chain.size());
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < finger.chain.size(); ++i) {
    ChainStepMotion(finger.chain[i], i == 0, q_finger, R, t, nullptr, nullptr);
    X_PL[i].linear() = R;
    X_PL[i].translation() = t;
  }
}

FingerJacobian ChainPointJacobian(const Finger& finger, const FingerQ& q_finger, int step, const Eigen::Vector3d& p_P) {
  Require(step >= 0 && static_cast<std::size_t>(step) < finger.chain.size(), "finger {}: chain step {} out of range 0..{}",
          finger.name, step, finger.chain.size() - 1);
  FingerJacobian J = FingerJacobian::Zero(3, static_cast<Eigen::Index>(finger.dofs.size()));
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero(), origin, axis;
  for (int i = 0; i <= step; ++i) {
    const ChainStep& s = finger.chain[static_cast<std::size_t>(i)];
    ChainStepMotion(s, i == 0, q_finger, R, t, &origin, &axis);
    if (s.local_dof < 0) continue;
    if (s.type == JointType::kPrismatic) {
      J.col(s.local_dof) += s.coeff * axis;
    } else {
      J.col(s.local_dof) += s.coeff * axis.cross(p_P - origin);
    }
  }
  return J;
}

int ChainStepOfLink(const HandModel& model, const Finger& finger, int link) {
  for (std::size_t i = 0; i < finger.chain.size(); ++i)
    if (model.joints()[static_cast<std::size_t>(finger.chain[i].joint)].child_link == link) return static_cast<int>(i);
  return -1;
}

FingerQ FingerJointValues(const Finger& finger, const Eigen::VectorXd& q) {
  FingerQ qf(static_cast<Eigen::Index>(finger.dofs.size()));
  for (std::size_t i = 0; i < finger.dofs.size(); ++i) {
    Require(finger.dofs[i] < q.size(), "finger {}: q has {} entries, need at least {}", finger.name, q.size(), finger.dofs[i] + 1);
    qf[static_cast<Eigen::Index>(i)] = q[finger.dofs[i]];
  }
  return qf;
}

HandTree KinematicTree(const HandModel& model, std::vector<int>* tree_index) {
  std::vector<int> index(model.links().size(), -1);
  HandTree tree;
  tree.num_dofs = model.num_dofs();
  for (const int l : model.link_order()) {
    const Link& link = model.links()[static_cast<std::size_t>(l)];
    index[static_cast<std::size_t>(l)] = static_cast<int>(tree.links.size());
    HandTreeLink t;
    t.name = link.name;
    if (link.parent_joint >= 0) {
      const Joint& joint = model.joints()[static_cast<std::size_t>(link.parent_joint)];
      t.parent = index[static_cast<std::size_t>(joint.parent_link)];
      t.X_PJ = joint.X_PJ;
      t.axis_J = joint.axis_J;
      switch (joint.type) {
        case JointType::kRevolute:
        case JointType::kContinuous: t.kind = TreeJointKind::kRevolute; break;
        case JointType::kPrismatic: t.kind = TreeJointKind::kPrismatic; break;
        case JointType::kFixed: t.kind = TreeJointKind::kFixed; break;
      }
      if (t.kind != TreeJointKind::kFixed && joint.dof >= 0) {
        t.dof = joint.dof;
        t.coeff = joint.coeff;
        t.offset = joint.offset;
      } else {
        t.kind = TreeJointKind::kFixed;  // a joint with no dof stays at zero (FullJointValues)
      }
    }
    tree.links.push_back(std::move(t));
  }
  tree.palm = index[static_cast<std::size_t>(model.palm_link())];
  if (tree_index) *tree_index = std::move(index);
  return tree;
}

}  // namespace graspmap::hands
