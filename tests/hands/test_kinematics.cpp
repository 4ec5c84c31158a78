// Kinematics: analytic planar 2R, finite differences on every bundled hand, consistency of
// the whole-hand and per-finger forward kinematics.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <numbers>
#include <random>

#include <fmt/format.h>

#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/kinematics.h"
#include "synthetic.h"

namespace graspmap::hands {
namespace {

constexpr double kFdStep = 1e-6;
constexpr double kJacobianTol = 1e-7;  // central differences at h = 1e-6 on ~0.1 m chains
constexpr double kExactTol = 1e-12;
constexpr double kUrdfDecimals = 1e-9;  // m: link lengths the URDF gives as decimals, summed

Eigen::VectorXd RandomQ(const HandModel& m, std::mt19937_64& rng) {
  Eigen::VectorXd q(m.num_dofs());
  for (int i = 0; i < m.num_dofs(); ++i) {
    const Joint& j = m.joints()[static_cast<std::size_t>(m.dof_joints()[static_cast<std::size_t>(i)])];
    q[i] = std::uniform_real_distribution<double>(j.lower, j.upper)(rng);
  }
  return q;
}

TEST(Kinematics, Planar2RMatchesClosedForm) {
  const auto dir = test::FreshDir("kin_planar");
  const HandModel m = LoadHand(test::WritePlanarHand(dir));
  const Finger& f = m.fingers()[0];
  for (double q1 : {-1.0, 0.0, 0.4, 2.0}) {
    for (double q2 : {-2.0, 0.0, 0.7}) {
      FingerQ q(2);
      q << q1, q2;
      FingertipState s;
      FingerJacobian J;
      FingertipKinematics(f, q, s, &J);
      const double c1 = std::cos(q1), s1 = std::sin(q1), c12 = std::cos(q1 + q2), s12 = std::sin(q1 + q2);
      EXPECT_NEAR((s.p_PC - Eigen::Vector3d(test::kL1 * c1 + test::kL2 * c12, test::kL1 * s1 + test::kL2 * s12, 0)).norm(), 0, kExactTol);
      Eigen::Matrix<double, 3, 2> expected;
      expected << -test::kL1 * s1 - test::kL2 * s12, -test::kL2 * s12, test::kL1 * c1 + test::kL2 * c12, test::kL2 * c12, 0, 0;
      EXPECT_NEAR((J - expected).norm(), 0, kExactTol);
      // Pad axis (tip +x) points along the second link.
      EXPECT_NEAR((s.pad_axis_P - Eigen::Vector3d(c12, s12, 0)).norm(), 0, kExactTol);
    }
  }
}

void CheckFiniteDifferences(const HandModel& m, int samples) {
  std::mt19937_64 rng(42);
  HandData data;
  for (int n = 0; n < samples; ++n) {
    const Eigen::VectorXd q = RandomQ(m, rng);
    ForwardKinematics(m, q, data);
    for (const Finger& f : m.fingers()) {
      SCOPED_TRACE(m.name() + "/" + f.name);
      const FingerQ qf = FingerJointValues(f, q);
      FingertipState s;
      FingerJacobian J;
      FingertipKinematics(f, qf, s, &J);
      // Whole-hand FK and the finger chain agree.
      const Eigen::Vector3d p_from_links = data.X_PL[static_cast<std::size_t>(f.tip_link)] * f.p_LC;
      EXPECT_NEAR((p_from_links - s.p_PC).norm(), 0.0, kExactTol);
      ASSERT_EQ(J.cols(), static_cast<Eigen::Index>(f.dofs.size()));
      for (Eigen::Index k = 0; k < qf.size(); ++k) {
        FingerQ plus = qf, minus = qf;
        plus[k] += kFdStep;
        minus[k] -= kFdStep;
        FingertipState sp, sm;
        FingertipKinematics(f, plus, sp);
        FingertipKinematics(f, minus, sm);
        const Eigen::Vector3d fd = (sp.p_PC - sm.p_PC) / (2 * kFdStep);
        EXPECT_NEAR((fd - J.col(k)).norm(), 0.0, kJacobianTol) << "column " << k;
      }
    }
  }
}

TEST(Kinematics, JacobianMatchesFiniteDifferencesOnEveryBundledHand) {
  for (const auto& name : BundledHandNames()) CheckFiniteDifferences(LoadHand(ResolveHandPath(name)), 20);
}

TEST(Kinematics, JacobianMatchesFiniteDifferencesWithPrismaticAndNestedMimic) {
  const auto dir = test::FreshDir("kin_mixed");
  CheckFiniteDifferences(LoadHand(test::WriteMixedHand(dir)), 50);
}

TEST(Kinematics, MimicJointFollowsItsSource) {
  const HandModel m = LoadHand(ResolveHandPath("dlr_hit2_like"));
  Eigen::VectorXd q = m.q_open();
  q[m.joints()[static_cast<std::size_t>(m.FindJoint("index_med"))].dof] = 0.5;
  HandData data;
  ForwardKinematics(m, q, data);
  EXPECT_DOUBLE_EQ(data.joint_values[m.FindJoint("index_dist")], 0.5);
  // Medial and distal links relative rotation equals the coupled angle.
  const Eigen::Isometry3d X_md = data.X_PL[static_cast<std::size_t>(m.FindLink("index_medial"))].inverse() *
                                 data.X_PL[static_cast<std::size_t>(m.FindLink("index_distal"))];
  EXPECT_NEAR(Eigen::AngleAxisd(X_md.linear()).angle(), 0.5, kExactTol);
}

TEST(Kinematics, OpenDlrHandPointsAlongApproachAxis) {
  const HandModel m = LoadHand(ResolveHandPath("dlr_hit2_like"));
  for (const Finger& f : m.fingers()) {
    FingertipState s;
    FingertipKinematics(f, FingerJointValues(f, m.q_open()), s);
    const auto& base = m.joints()[static_cast<std::size_t>(m.FindJoint(f.name + "_abd"))].X_PJ.translation();
    // Straight finger: 55 + 25 + 25 mm along +z from its base; the thumb's mount is tilted
    // 20 deg about y, away from the fingers (tools/make_dlr_hands.py).
    const double tilt = f.name == "thumb" ? 20.0 * std::numbers::pi / 180.0 : 0.0;
    const Eigen::Vector3d along(std::sin(tilt), 0.0, std::cos(tilt));
    EXPECT_NEAR((s.p_PC - base - 0.105 * along).norm(), 0.0, kUrdfDecimals) << f.name;
  }
}

}  // namespace
}  // namespace graspmap::hands

namespace graspmap::hands {
namespace {

// The fingertip kinematics as first written: Eigen isometries composed step by step.
// FingertipKinematics leaves out products that cannot change a bit; workspaces (and the
// maps built on them) depend on those bits, so the two must agree exactly.
void ComposedFingertipKinematics(const Finger& finger, const FingerQ& q_finger, FingertipState& state) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  for (const ChainStep& step : finger.chain) {
    X = X * step.X_PJ;
    const double value = step.local_dof >= 0 ? step.coeff * q_finger[step.local_dof] + step.offset : 0.0;
    Eigen::Isometry3d M = Eigen::Isometry3d::Identity();
    switch (step.type) {
      case JointType::kRevolute:
      case JointType::kContinuous: M.linear() = Eigen::AngleAxisd(value, step.axis_J).toRotationMatrix(); break;
      case JointType::kPrismatic: M.translation() = value * step.axis_J; break;
      case JointType::kFixed: break;
    }
    X = X * M;
  }
  state.X_PT = X;
  state.p_PC = X * finger.p_LC;
  state.pad_axis_P = X.linear() * finger.pad_axis_L;
}

// Equal as numbers (+0 and -0 alike): what the workspace's floors and float casts see.
bool SameBits(const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return a.x() == b.x() && a.y() == b.y() && a.z() == b.z(); }

TEST(Kinematics, FingertipKinematicsEqualsComposedIsometriesBitwise) {
  std::mt19937_64 rng(11);
  for (const char* name : {"dlr_hit2_like", "dlr2_like", "allegro_hand_right", "barrett_bh282", "schunk_sdh", "shadow_hand_right"}) {
    const HandModel m = LoadHand(ResolveHandPath(name), HandLoadOptions{{}, false});
    for (const Finger& f : m.fingers()) {
      int differ = 0;
      for (int n = 0; n < 20000; ++n) {
        const FingerQ q = FingerJointValues(f, RandomQ(m, rng));
        FingertipState fast, composed;
        FingerJacobian J;
        FingertipKinematics(f, q, fast, n % 2 ? &J : nullptr);
        ComposedFingertipKinematics(f, q, composed);
        differ += !SameBits(fast.p_PC, composed.p_PC) || !SameBits(fast.pad_axis_P, composed.pad_axis_P);
      }
      EXPECT_EQ(differ, 0) << name << " " << f.name;
    }
  }
}


// The subset form visits only what the wanted links need and gives their poses bitwise.
TEST(Kinematics, SubsetForwardKinematicsEqualsFullBitwise) {
  std::mt19937_64 rng(12);
  for (const char* name : {"dlr_hit2_like", "allegro_hand_right", "barrett_bh282", "schunk_sdh", "shadow_hand_right"}) {
    const HandModel m = LoadHand(ResolveHandPath(name), HandLoadOptions{{}, false});
    for (const Finger& f : m.fingers()) {
      const std::vector<int> wanted = {f.tip_link};
      const std::vector<int> subset = KinematicSubset(m, wanted);
      EXPECT_LT(subset.size(), m.links().size()) << name << " " << f.name;
      EXPECT_NE(std::find(subset.begin(), subset.end(), m.palm_link()), subset.end());
      HandData full, part;
      for (int n = 0; n < 200; ++n) {
        const Eigen::VectorXd q = RandomQ(m, rng);
        ForwardKinematics(m, q, full);
        ForwardKinematics(m, q, subset, part);
        for (const int l : subset)
          ASSERT_TRUE(part.X_PL[static_cast<std::size_t>(l)].matrix() == full.X_PL[static_cast<std::size_t>(l)].matrix())
              << name << " link " << m.links()[static_cast<std::size_t>(l)].name;
      }
    }
  }
  const HandModel m = LoadHand(ResolveHandPath("dlr_hit2_like"));
  const std::vector<int> bad = {999};
  EXPECT_THAT(test::ErrorOf([&] { KinematicSubset(m, bad); }), testing::HasSubstr("link index 999 out of range"));
}

// The plain tree (core, what a map stores in /hand): its forward kinematics equals the
// model's for every link, its point Jacobian equals finite differences of its own
// kinematics for a point on every link (links above the palm included) and, restricted
// to a finger's dofs, the fingertip Jacobian; on every bundled hand and the synthetic
// hand with prismatic and nested mimic joints.
void CheckTree(const HandModel& m, int samples) {
  std::mt19937_64 rng(21);
  std::vector<int> index;
  const HandTree tree = KinematicTree(m, &index);
  Validate(tree, m.name());
  ASSERT_EQ(tree.links.size(), m.links().size());
  EXPECT_EQ(tree.links[static_cast<std::size_t>(tree.palm)].name, m.links()[static_cast<std::size_t>(m.palm_link())].name);
  std::vector<Eigen::Isometry3d> X(tree.links.size()), Xp(tree.links.size()), Xm(tree.links.size());
  Eigen::Matrix3Xd J(3, tree.num_dofs);
  HandData data;
  for (int n = 0; n < samples; ++n) {
    const Eigen::VectorXd q = RandomQ(m, rng);
    ForwardKinematics(m, q, data);
    ForwardKinematics(tree, q, X);
    for (std::size_t l = 0; l < m.links().size(); ++l) {
      const auto t = static_cast<std::size_t>(index[l]);
      ASSERT_NEAR((X[t].matrix() - data.X_PL[l].matrix()).norm(), 0.0, kExactTol) << m.name() << " link " << m.links()[l].name;
      const Eigen::Vector3d p_L(0.01, -0.02, 0.03);
      const Eigen::Vector3d p_P = X[t] * p_L;
      PointJacobian(tree, X, static_cast<int>(t), p_P, J);
      for (int k = 0; k < tree.num_dofs; ++k) {
        Eigen::VectorXd plus = q, minus = q;
        plus[k] += kFdStep;
        minus[k] -= kFdStep;
        ForwardKinematics(tree, plus, Xp);
        ForwardKinematics(tree, minus, Xm);
        const Eigen::Vector3d fd = (Xp[t] * p_L - Xm[t] * p_L) / (2 * kFdStep);
        ASSERT_NEAR((fd - J.col(k)).norm(), 0.0, kJacobianTol) << m.name() << " link " << m.links()[l].name << " dof " << k;
      }
    }
    for (const Finger& f : m.fingers()) {
      FingertipState s;
      FingerJacobian Jf;
      FingertipKinematics(f, FingerJointValues(f, q), s, &Jf);
      PointJacobian(tree, X, index[static_cast<std::size_t>(f.tip_link)], s.p_PC, J);
      for (std::size_t k = 0; k < f.dofs.size(); ++k)
        EXPECT_NEAR((J.col(f.dofs[k]) - Jf.col(static_cast<Eigen::Index>(k))).norm(), 0.0, kExactTol) << m.name() << " " << f.name;
    }
  }
}

TEST(HandTree, KinematicsAndJacobiansEqualTheModelsOnEveryHand) {
  for (const auto& name : BundledHandNames()) CheckTree(LoadHand(ResolveHandPath(name), HandLoadOptions{{}, false}), 5);
  const auto dir = test::FreshDir("tree_mixed");
  CheckTree(LoadHand(test::WriteMixedHand(dir)), 20);
}

TEST(HandTree, BadTreesAreNamed) {
  const HandTree good = KinematicTree(LoadHand(ResolveHandPath("dlr_hit2_like"), HandLoadOptions{{}, false}));
  HandTree t = good;
  t.links[3].parent = 7;
  EXPECT_THAT(test::ErrorOf([&] { Validate(t, "map.h5 /hand"); }),
              testing::HasSubstr("map.h5 /hand: link 3 (" + t.links[3].name + ") has parent 7; need 0..2"));
  t = good;
  t.palm = 99;
  EXPECT_THAT(test::ErrorOf([&] { Validate(t, "map.h5 /hand"); }), testing::HasSubstr("palm = 99; need 0.."));
  t = good;
  for (auto& l : t.links)
    if (l.dof >= 0) {
      l.axis_J = Eigen::Vector3d(0.0, 0.0, 2.0);
      break;
    }
  EXPECT_THAT(test::ErrorOf([&] { Validate(t, "map.h5 /hand"); }), testing::HasSubstr("has axis of length 2; need 1"));
  t = good;
  for (auto& l : t.links)
    if (l.dof >= 0) {
      l.dof = t.num_dofs;
      break;
    }
  EXPECT_THAT(test::ErrorOf([&] { Validate(t, "map.h5 /hand"); }),
              testing::HasSubstr(fmt::format("has dof {}; need 0..{}", t.num_dofs, t.num_dofs - 1)));
  t = good;
  t.links[2].X_PJ.translation().x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(test::ErrorOf([&] { Validate(t, "map.h5 /hand"); }), testing::HasSubstr("non-finite joint origin"));
  std::vector<Eigen::Isometry3d> X(3);
  EXPECT_THAT(test::ErrorOf([&] { ForwardKinematics(good, Eigen::VectorXd::Zero(good.num_dofs), X); }),
              testing::HasSubstr("poses; need"));
}

}  // namespace
}  // namespace graspmap::hands
