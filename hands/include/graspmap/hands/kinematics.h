#pragma once
// Forward kinematics and fingertip Jacobians (pinocchio-style: immutable model,
// caller-owned data). All poses are in the palm frame P.
#include <span>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "graspmap/core/hand_tree.h"
#include "graspmap/hands/hand_model.h"

namespace graspmap::hands {

// Independent joint values of one finger, in Finger::dofs order; fixed capacity so that
// hot loops do not allocate.
using FingerQ = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxFingerDofs, 1>;
// d p_PC / d q_finger, 3 x k, mimic chain rule included.
using FingerJacobian = Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, kMaxFingerDofs>;

struct HandData {
  std::vector<Eigen::Isometry3d> X_PL;  // every link, indexed like HandModel::links()
  Eigen::VectorXd joint_values;         // every joint, indexed like HandModel::joints()
};

// Poses of every link in the palm frame for independent joint values q.
void ForwardKinematics(const HandModel& model, const Eigen::VectorXd& q, HandData& data);
// The links ForwardKinematics must visit for `wanted` to be right: their ancestors and the
// palm's, in link_order. For the subset form below.
std::vector<int> KinematicSubset(const HandModel& model, std::span<const int> wanted);
// Poses in the palm frame of the links of `subset` (from KinematicSubset) only, bitwise
// those of the full form (the same products in the same order); other links' entries and
// data.joint_values are left as they were. No allocation once data is sized.
void ForwardKinematics(const HandModel& model, const Eigen::VectorXd& q, std::span<const int> subset, HandData& data);

struct FingertipState {
  Eigen::Isometry3d X_PT = Eigen::Isometry3d::Identity();  // tip link pose
  Eigen::Vector3d p_PC = Eigen::Vector3d::Zero();          // fingertip sphere centre
  Eigen::Vector3d pad_axis_P = Eigen::Vector3d::UnitX();   // unit pad axis
  bool mimic_within_limits = true;  // every coupled joint inside its own URDF limits
};

// Fingertip kinematics along the finger's own chain; J (optional) gets d p_PC / d q.
void FingertipKinematics(const Finger& finger, const FingerQ& q_finger, FingertipState& state,
                         FingerJacobian* J = nullptr);

// Poses in P of the child link of every step of the finger's chain (X_PL[i] for
// finger.chain[i]; X_PL needs chain.size() entries), by FingertipKinematics' arithmetic,
// so that the last one is its X_PT bit for bit. No allocation.
void FingerChainPoses(const Finger& finger, const FingerQ& q_finger, std::span<Eigen::Isometry3d> X_PL);
// d p / d q of a point fixed to the child link of chain step `step`, at p_P (palm frame),
// over the finger's dofs (3 x k, mimic chain rule included). Columns of dofs that do not
// move that link are zero.
FingerJacobian ChainPointJacobian(const Finger& finger, const FingerQ& q_finger, int step, const Eigen::Vector3d& p_P);
// The chain step whose child is `link`, or -1 when the link is not on the finger's chain.
int ChainStepOfLink(const HandModel& model, const Finger& finger, int link);

// Gathers a finger's joint values out of the hand's q.
FingerQ FingerJointValues(const Finger& finger, const Eigen::VectorXd& q);

// The hand's kinematic tree in core's plain form (what a map stores in /hand): links in
// link_order, so parents come first; tree_index (optional out) maps each model link
// index to its tree index. Continuous joints become revolute ones.
HandTree KinematicTree(const HandModel& model, std::vector<int>* tree_index = nullptr);

}  // namespace graspmap::hands
