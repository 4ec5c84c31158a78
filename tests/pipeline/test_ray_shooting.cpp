// Zheng ray shooting (Alg. 5), torque-limited forces (Alg. 6) and the LP reference
// (issue 3, items 5-6).
#include <gtest/gtest.h>

#include <algorithm>
#include <numbers>
#include <random>

#include <Eigen/Geometry>

#include "graspmap/pipeline/force_closure.h"
#include "graspmap/pipeline/ray_shooting.h"
#include "graspmap/pipeline/ray_shooting_lp.h"
#include "grasp_cases.h"
#include "test_support.h"

namespace graspmap::pipeline {
namespace {

using testing::RandomGrasp;
using testing::SphereContact;

constexpr double kResidualTolerance = 1e-6;  // |sum G f + t d|, from the issue
constexpr double kExceedTolerance = 1e-6;    // ring result over exact, relative
constexpr double kBracketTolerance = 0.005;  // Alg. 5 within 0.5 % of the m = 64 LPs
constexpr double kMinStrictness = 0.1;       // force-closure LP strictness of the sampled grasps
constexpr double kStopGap = 1e-6;   // the iterations stop at a gap of 1e-6 (RayShootingParams::tolerance)
constexpr double kTorsionGap = 1e-8;  // N m: the same gap on the small torsion answer (0.02)
constexpr double kLimitsOff = 1e-5;   // relative: Alg. 6 with limits of 1e9 against unit normal forces

Wrench Unit(int axis) {
  Wrench d = Wrench::Zero();
  d(axis) = 1.0;
  return d;
}

// Soft-finger antipodal pair on a sphere: pushing along the axis is resisted by one
// normal force (t = 1); a tangential push by both frictions (t = 2 mu); a twist about
// the axis by both torsional moments (t = 2 gamma / rho).
TEST(RayShooting, AntipodalSoftFingersMatchClosedForm) {
  const std::vector<Contact> pair = {SphereContact({1, 0, 0}), SphereContact({-1, 0, 0})};
  GraspParams p;
  p.contact_model = ContactModel::kSoftFinger;
  p.mu = 0.4;
  p.torsion_coefficient = 0.01;
  RayShootingScratch sc;
  RayShootingResult res;
  ShootRayUnitNormal(pair, p, Unit(0), {}, sc, res);
  ASSERT_EQ(res.status, RayStatus::kOk);
  EXPECT_NEAR(res.t, 1.0, kStopGap);
  ShootRayUnitNormal(pair, p, Unit(1), {}, sc, res);
  ASSERT_EQ(res.status, RayStatus::kOk);
  EXPECT_NEAR(res.t, 0.8, kStopGap);
  EXPECT_LT(res.residual, kResidualTolerance);
  ShootRayUnitNormal(pair, p, Unit(3), {}, sc, res);
  ASSERT_EQ(res.status, RayStatus::kOk);
  EXPECT_NEAR(res.t, 0.02, kTorsionGap);
  // Point contacts are not force closure (no twist about the axis), yet a push along the
  // axis is still resisted: the ray needs no interior. A twist is not.
  p.contact_model = ContactModel::kPointWithFriction;
  ShootRayUnitNormal(pair, p, Unit(0), {}, sc, res);
  EXPECT_EQ(res.status, RayStatus::kOk);
  EXPECT_NEAR(res.t, 1.0, kStopGap);
  ShootRayUnitNormal(pair, p, Unit(3), {}, sc, res);
  EXPECT_EQ(res.status, RayStatus::kNotForceClosure);
  EXPECT_EQ(res.t, 0.0);
}

// Circular cones make Alg. 5 independent of the tangent frames, so the regular
// tetrahedron's rotation group maps t(d) to t(Q d) exactly.
TEST(RayShooting, TetrahedronSymmetry) {
  const std::vector<Eigen::Vector3d> dirs = {{1, 1, 1}, {1, -1, -1}, {-1, 1, -1}, {-1, -1, 1}};
  std::vector<Contact> tet;
  for (const auto& d : dirs) tet.push_back(SphereContact(d));
  GraspParams p;
  RayShootingScratch sc;
  RayShootingResult a, b;
  const Wrench d = (Wrench() << 0.3, -0.5, 0.2, 0.01, 0.02, -0.03).finished().normalized();
  ShootRayUnitNormal(tet, p, d, {}, sc, a);
  ASSERT_EQ(a.status, RayStatus::kOk);
  // 120 degrees about (1,1,1) and 180 degrees about x permute the contacts.
  for (const Eigen::Matrix3d& R : {Eigen::AngleAxisd(2 * std::numbers::pi / 3, Eigen::Vector3d(1, 1, 1).normalized()).toRotationMatrix(),
                                  Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()).toRotationMatrix()}) {
    Wrench Qd;
    Qd << R * d.head<3>(), R * d.tail<3>();
    ShootRayUnitNormal(tet, p, Qd, {}, sc, b);
    ASSERT_EQ(b.status, RayStatus::kOk);
    EXPECT_NEAR(b.t, a.t, kStopGap * a.t);
  }
  EXPECT_LT(a.residual, kResidualTolerance);
}

// Cross-check: Alg. 5 (circular cones) lies between the LP over inscribed and
// circumscribed 64-edge cones, within 0.5 % of both.
TEST(RayShooting, Alg5BetweenInscribedAndCircumscribedLp) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> g;
  ForceClosureScratch fc;
  RayShootingScratch sc;
  RayShootingResult res;
  std::vector<Wrench> w;
  std::vector<int> owner;
  int checked = 0;
  std::vector<double> gaps_lo, gaps_hi;
  for (int k = 0; k < 3000 && checked < 200; ++k) {
    GraspParams p;
    p.mu = std::vector<double>{0.2, 0.5, 0.8}[static_cast<std::size_t>(k % 3)];
    p.contact_model = k % 7 == 6 ? ContactModel::kSoftFinger : ContactModel::kPointWithFriction;
    const auto c = RandomGrasp(rng, 3 + k % 3, 0.3);
    L1WrenchSet(c, p, w, owner);
    // Grasps close to losing force closure are ill-conditioned: t there depends on mu
    // so steeply that even the two 64-edge LPs differ by percent. Keep healthy ones.
    double strictness = 0.0;
    if (TestForceClosure(w, fc, &strictness) != ForceClosure::kForceClosure || strictness < kMinStrictness) continue;
    Wrench d;
    for (int i = 0; i < 6; ++i) d(i) = g(rng);
    d.normalize();
    ShootRayUnitNormal(c, p, d, {}, sc, res);
    ASSERT_EQ(res.status, RayStatus::kOk) << "case " << k;
    const auto lo = MaxDisturbanceLp(c, p, d, 64, ConeLinearization::kInscribed);
    const auto hi = MaxDisturbanceLp(c, p, d, 64, ConeLinearization::kCircumscribed);
    ASSERT_EQ(lo.status, RayStatus::kOk);
    ASSERT_EQ(hi.status, RayStatus::kOk);
    EXPECT_GE(res.t, lo.t * (1 - 1e-6)) << "case " << k;
    EXPECT_LE(res.t, hi.t * (1 + 1e-6)) << "case " << k;
    EXPECT_LE(std::min(res.t / lo.t - 1, 1 - res.t / hi.t), kBracketTolerance) << "case " << k;
    gaps_lo.push_back(res.t / lo.t - 1);
    gaps_hi.push_back(1 - res.t / hi.t);
    EXPECT_LT(res.residual, kResidualTolerance);
    ++checked;
  }
  EXPECT_EQ(checked, 200);
  std::sort(gaps_lo.begin(), gaps_lo.end());
  std::sort(gaps_hi.begin(), gaps_hi.end());
  std::printf("Alg.5 over inscribed LP: median %.5f p90 %.5f max %.5f; under circumscribed: median %.5f p90 %.5f max %.5f\n",
              gaps_lo[100], gaps_lo[180], gaps_lo.back(), gaps_hi[100], gaps_hi[180], gaps_hi.back());
}

struct TorqueCase {
  std::vector<FingerContact> fingers;
  Wrench d;
};

// Random force-closure grasps with random 3-joint Jacobians (lever arms ~5 cm) and
// torque limits 0.5-2.5 Nm, disturbed along a random gravity direction.
std::vector<TorqueCase> TorqueCases(int count, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  ForceClosureScratch fc;
  std::vector<Wrench> w;
  std::vector<int> owner;
  std::vector<TorqueCase> out;
  GraspParams p;
  while (static_cast<int>(out.size()) < count) {
    const auto c = RandomGrasp(rng, 3 + static_cast<int>(out.size() % 3), 0.3);
    L1WrenchSet(c, p, w, owner);
    if (TestForceClosure(w, fc) != ForceClosure::kForceClosure) continue;
    TorqueCase tc;
    for (const auto& ci : c) {
      FingerContact f;
      f.contact = ci;
      const int dofs = 2 + static_cast<int>(rng() % 3);
      f.J_O.resize(3, dofs);
      f.tau_max.resize(dofs);
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < dofs; ++b) f.J_O(a, b) = 0.05 * g(rng);
      for (int b = 0; b < dofs; ++b) f.tau_max(b) = 0.5 + 2.0 * std::abs(g(rng)) / 3.0;
      tc.fingers.push_back(f);
    }
    tc.d = GravityDirection({g(rng), g(rng), g(rng)});
    out.push_back(tc);
  }
  return out;
}

// Ring method (Alg. 6) against the exact LP with circumscribed 64-edge cones (an upper
// bound of the circular-cone optimum): it never exceeds it, and its forces obey the
// torque limits, the cones and the equilibrium.
TEST(RayShooting, RingMethodAgainstExactOn1000Cases) {
  const GraspParams p;
  RayShootingParams rp;
  RayShootingScratch sc;
  RayShootingResult res;
  std::vector<double> ratios;
  for (const auto& tc : TorqueCases(1000, 11)) {
    ShootRayTorqueLimited(tc.fingers, p, tc.d, rp, sc, res);
    ASSERT_EQ(res.status, RayStatus::kOk);
    const auto exact = MaxDisturbanceLp(tc.fingers, p, tc.d, 64, ConeLinearization::kCircumscribed, rp);
    ASSERT_EQ(exact.status, RayStatus::kOk);
    EXPECT_LE(res.t, exact.t * (1 + kExceedTolerance));
    ratios.push_back(res.t / exact.t);
    EXPECT_LT(res.residual, kResidualTolerance);
    for (std::size_t i = 0; i < tc.fingers.size(); ++i) {
      const auto& f = tc.fingers[i];
      const Eigen::Vector3d& F = res.forces_O[i];
      const auto tau = (f.J_O.transpose() * F).eval();
      for (int l = 0; l < tau.size(); ++l) EXPECT_LE(std::abs(tau(l)), f.tau_max(l) * (1 + 1e-9));
      const double fn = F.dot(f.contact.n_O);
      EXPECT_GE(fn, -1e-12);
      EXPECT_LE((F - fn * f.contact.n_O).norm(), p.mu * fn * (1 + 1e-9) + 1e-12);
    }
    // The sum of contact wrenches equals -t d, checked independently of the result.
    Wrench total = Wrench::Zero();
    for (std::size_t i = 0; i < tc.fingers.size(); ++i) {
      const Eigen::Vector3d r = tc.fingers[i].contact.p_O - p.torque_reference_O;
      total.head<3>() += res.forces_O[i];
      total.tail<3>() += r.cross(res.forces_O[i]);
    }
    EXPECT_LT((total + res.t * tc.d).norm(), kResidualTolerance);
  }
  std::sort(ratios.begin(), ratios.end());
  const double median = ratios[ratios.size() / 2];
  std::printf("ring/exact over 1000 cases: min %.4f p10 %.4f median %.4f p90 %.4f max %.6f\n", ratios.front(),
              ratios[100], median, ratios[900], ratios.back());
  RecordProperty("ratio_median", std::to_string(median));
  RecordProperty("ratio_p10", std::to_string(ratios[100]));
  EXPECT_GE(median, 0.97);
}

// Property: Alg. 5 and 6 are invariant under a rigid motion of the whole grasp (contacts,
// Jacobians, disturbance and torque reference moved together). Alg. 5's support is exact,
// so every case agrees. Alg. 6's ring support is a lower bound of the true support, so the
// iteration can stop early, at a point that depends on its path; the iteration starts in
// a frame that moves with the grasp, which makes nearly every case agree, and the rest
// stay within the ring method's own accuracy (see RingMethodAgainstExactOn1000Cases).
TEST(RayShooting, InvariantUnderRigidMotion) {
  constexpr double kInvariance = 1e-6;      // relative; the iterations stop at a gap of 1e-6
  constexpr double kRingPathSpread = 0.02;  // relative, for the Alg. 6 cases that differ
  std::mt19937_64 rng(23);
  std::normal_distribution<double> g;
  RayShootingParams rp;
  RayShootingScratch sc;
  RayShootingResult a, b;
  int checked = 0, ring_same = 0;
  double ring_worst = 0.0;
  for (const auto& tc : TorqueCases(200, 29)) {
    const Eigen::Matrix3d R =
        Eigen::AngleAxisd(3.0 * std::abs(g(rng)), Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized()).toRotationMatrix();
    const Eigen::Vector3d shift(g(rng), g(rng), g(rng));
    GraspParams p, moved_p;
    moved_p.torque_reference_O = R * p.torque_reference_O + shift;
    std::vector<FingerContact> moved = tc.fingers;
    std::vector<Contact> plain, moved_plain;
    for (auto& f : moved) {
      plain.push_back(f.contact);
      f.contact.p_O = R * f.contact.p_O + shift;
      f.contact.n_O = R * f.contact.n_O;
      f.contact.s_O = R * f.contact.s_O;
      f.contact.t_O = R * f.contact.t_O;
      f.J_O = R * f.J_O;
      moved_plain.push_back(f.contact);
    }
    Wrench moved_d;
    moved_d << R * tc.d.head<3>(), R * tc.d.tail<3>();
    ShootRayTorqueLimited(tc.fingers, p, tc.d, rp, sc, a);
    ShootRayTorqueLimited(moved, moved_p, moved_d, rp, sc, b);
    ASSERT_EQ(a.status, b.status);
    const double ring_diff = std::abs(a.t - b.t) / a.t;
    ring_same += ring_diff <= kInvariance;
    ring_worst = std::max(ring_worst, ring_diff);
    EXPECT_LE(ring_diff, kRingPathSpread);
    ShootRayUnitNormal(plain, p, tc.d, rp, sc, a);
    ShootRayUnitNormal(moved_plain, moved_p, moved_d, rp, sc, b);
    ASSERT_EQ(a.status, b.status);
    EXPECT_NEAR(a.t, b.t, kInvariance * a.t);
    ++checked;
  }
  EXPECT_EQ(checked, 200);
  std::printf("Alg. 6 after a rigid motion: %d of %d equal within 1e-6, worst %.2e relative\n", ring_same, checked,
              ring_worst);
  EXPECT_GE(ring_same, checked * 95 / 100);
}

// The exact LP's own forces satisfy the same constraints, and the inscribed LP is below
// the circumscribed one. (Not by a fixed factor: the normal-force and torque limits do
// not scale with the cone's opening.)
TEST(RayShooting, ExactLpForcesAreFeasible) {
  const GraspParams p;
  RayShootingParams rp;
  for (const auto& tc : TorqueCases(50, 12)) {
    const auto hi = MaxDisturbanceLp(tc.fingers, p, tc.d, 64, ConeLinearization::kCircumscribed, rp);
    const auto lo = MaxDisturbanceLp(tc.fingers, p, tc.d, 64, ConeLinearization::kInscribed, rp);
    ASSERT_EQ(lo.status, RayStatus::kOk);
    EXPECT_LE(lo.t, hi.t * (1 + 1e-9));
    Wrench total = Wrench::Zero();
    for (std::size_t i = 0; i < tc.fingers.size(); ++i) {
      const auto& f = tc.fingers[i];
      const Eigen::Vector3d& F = lo.forces_O[i];
      total.head<3>() += F;
      total.tail<3>() += f.contact.p_O.cross(F);
      const auto tau = (f.J_O.transpose() * F).eval();
      for (int l = 0; l < tau.size(); ++l) EXPECT_LE(std::abs(tau(l)), f.tau_max(l) * (1 + 1e-7));
    }
    EXPECT_LT((total + lo.t * tc.d).norm(), kResidualTolerance);
  }
}

TEST(RayShooting, UnlimitedTorquesReduceToUnitNormalScaled) {
  // With huge torque limits and a normal cap of 1, Alg. 6 with many rings approaches
  // Alg. 5 from below (rings only add interior forces).
  const GraspParams p;
  RayShootingParams rp;
  rp.max_normal_force = 1.0;
  rp.rings = 1;
  RayShootingScratch sc;
  RayShootingResult a5, a6;
  for (auto tc : TorqueCases(20, 13)) {
    std::vector<Contact> c;
    for (auto& f : tc.fingers) {
      f.tau_max.setConstant(1e9);
      c.push_back(f.contact);
    }
    ShootRayUnitNormal(c, p, tc.d, rp, sc, a5);
    ShootRayTorqueLimited(tc.fingers, p, tc.d, rp, sc, a6);
    EXPECT_NEAR(a6.t, a5.t, kLimitsOff * a5.t);
  }
}

TEST(RayShooting, BadInputIsNamed) {
  FingerContact f;
  f.contact = SphereContact({1, 0, 0});
  f.J_O.resize(3, 2);
  f.J_O.setZero();
  f.tau_max.resize(3);
  f.tau_max.setOnes();
  EXPECT_EQ(graspmap::test::ErrorOf([&] { Validate(f, "contacts[0]"); }),
            "contacts[0]: tau_max has 3 entries but the jacobian has 2 columns");
  RayShootingParams rp;
  rp.rings = 0;
  EXPECT_EQ(graspmap::test::ErrorOf([&] { Validate(rp); }), "rings = 0 in ray shooting parameters; need 1..32");
}

}  // namespace
}  // namespace graspmap::pipeline
