#include "graspmap/pipeline/ray_shooting.h"

#include <cmath>
#include <limits>

#include <Eigen/Geometry>
#include <Eigen/LU>

#include "ring_support.h"
#include "graspmap/core/error.h"

namespace graspmap::pipeline {

void Validate(const RayShootingParams& p, std::string_view where) {
  Require(p.rings >= 1 && p.rings <= 32, "rings = {} in {}; need 1..32", p.rings, where);
  Require(std::isfinite(p.tolerance) && p.tolerance > 0.0 && p.tolerance < 0.1, "tolerance = {} in {}; need 0..0.1",
          p.tolerance, where);
  Require(p.max_iterations >= 1, "max_iterations = {} in {}; need >= 1", p.max_iterations, where);
  Require(std::isfinite(p.max_normal_force) && p.max_normal_force > 0.0,
          "max_normal_force = {} in {}; need a finite value > 0", p.max_normal_force, where);
}

void Validate(const FingerContact& c, std::string_view where) {
  Validate(c.contact, where);
  Require(c.J_O.cols() >= 1 && c.J_O.cols() <= kMaxContactJoints, "{}: jacobian has {} columns; need 1..{}", where,
          c.J_O.cols(), kMaxContactJoints);
  Require(c.tau_max.size() == c.J_O.cols(), "{}: tau_max has {} entries but the jacobian has {} columns", where,
          c.tau_max.size(), c.J_O.cols());
  Require(c.J_O.allFinite(), "{}: non-finite value in the jacobian", where);
  for (int l = 0; l < c.tau_max.size(); ++l)
    Require(std::isfinite(c.tau_max(l)) && c.tau_max(l) > 0.0, "{}: tau_max[{}] = {}; need a finite value > 0", where,
            l, c.tau_max(l));
}

void ShareTorqueLimits(std::span<FingerContact> contacts, std::span<const std::span<const int>> dofs) {
  Require(dofs.size() == contacts.size(), "ShareTorqueLimits: {} dof lists for {} contacts", dofs.size(), contacts.size());
  constexpr double kMovesJoint = 1e-12;  // m per rad (or m): a column that moves the contact point at all
  std::array<std::pair<int, int>, kMaxContacts * kMaxContactJoints> counts{};  // (dof, contacts)
  std::size_t used = 0;
  auto slot = [&](int dof) -> int& {
    for (std::size_t i = 0; i < used; ++i)
      if (counts[i].first == dof) return counts[i].second;
    Require(used < counts.size(), "ShareTorqueLimits: more than {} joints", counts.size());
    counts[used] = {dof, 0};
    return counts[used++].second;
  };
  for (std::size_t i = 0; i < contacts.size(); ++i) {
    Require(static_cast<Eigen::Index>(dofs[i].size()) == contacts[i].J_O.cols(), "ShareTorqueLimits: contact {} has {} dofs for {} columns",
            i, dofs[i].size(), contacts[i].J_O.cols());
    for (std::size_t k = 0; k < dofs[i].size(); ++k)
      if (contacts[i].J_O.col(static_cast<Eigen::Index>(k)).norm() > kMovesJoint) ++slot(dofs[i][k]);
  }
  for (std::size_t i = 0; i < contacts.size(); ++i)
    for (std::size_t k = 0; k < dofs[i].size(); ++k) {
      const int n = slot(dofs[i][k]);
      if (n > 1) contacts[i].tau_max[static_cast<Eigen::Index>(k)] /= n;
    }
}

Wrench GravityDirection(const Eigen::Vector3d& gravity_O) {
  Wrench d;
  d << gravity_O.normalized(), Eigen::Vector3d::Zero();
  return d;
}

namespace {

using Matrix6 = Eigen::Matrix<double, 6, 6>;
using Vector4 = Eigen::Vector4d;

// A frame that moves with the object and hand: x along the disturbance's force (its
// moment if it has no force), y from the first contact's normal (its tangent s when the
// normal is nearly parallel to x), z = x cross y. Columns are F's axes in O.
Eigen::Matrix3d RayFrame(const Wrench& d, const Contact& first) {
  Eigen::Vector3d x = d.head<3>().squaredNorm() >= 1e-24 ? d.head<3>() : d.tail<3>();
  x.normalize();
  const Eigen::Vector3d& seed = std::abs(x.dot(first.n_O)) < 0.9 ? first.n_O : first.s_O;
  const Eigen::Vector3d y = (seed - seed.dot(x) * x).normalized();
  Eigen::Matrix3d R;
  R << x, y, x.cross(y);
  return R;
}

// Zheng's iteration (Alg. 5/6) for any support oracle. The thesis starts from a simplex
// of m + 1 points of W around the origin and keeps the facet the ray crosses. We start
// directly from a facet: six artificial points delta * (r + q_k), with q_k a regular
// simplex orthogonal to r, so r is inside their cone. For a force-closure grasp they lie
// inside W when delta is below W's inscribed radius, and they cannot stay on a facet
// that supports W; so any artificial point left in the final facet certifies that W has
// no interior along the ray (not force closure, to within delta). The thesis's search
// for the facet with min(c_j) >= 0 (lines 4-8) is the ratio test below.
//
// The simplex is built in a frame F made from the inputs (RayFrame), not from the object
// axes, so that the iteration is covariant: moving the object and hand rigidly rotates
// every iterate and gives the same t. This matters for Alg. 6, whose ring support is
// approximate, so its result depends (by about 1%) on the path the iteration takes.
template <class Support>
void Shoot(int n, const Wrench& d, const Eigen::Matrix3d& R_OF, double delta, const RayShootingParams& params,
           RayShootingScratch& sc, Support&& support, RayShootingResult& out) {
  const Wrench r = -d.normalized();
  Matrix6 B = Matrix6::Zero();  // wrenches in F -> in O: force and moment blocks rotate alike
  B.topLeftCorner<3, 3>() = R_OF;
  B.bottomRightCorner<3, 3>() = R_OF;
  const Wrench r_F = B.transpose() * r;
  // Householder reflection taking e = 1/sqrt(6) to r_F; columns of H (I - 11^T/6) are the q_k.
  const Wrench e = Wrench::Constant(1.0 / std::sqrt(6.0));
  Matrix6 H = Matrix6::Identity();
  const Wrench v = e - r_F;
  if (v.squaredNorm() > 1e-24) H -= 2.0 * v * v.transpose() / v.squaredNorm();
  Matrix6 A;
  for (int k = 0; k < 6; ++k) {
    Wrench q = -Wrench::Constant(1.0 / 6.0);
    q(k) += 1.0;
    A.col(k) = delta * (r + B * (H * q));
  }
  std::array<bool, 6> artificial;
  artificial.fill(true);
  sc.facet_forces.resize(static_cast<std::size_t>(n));
  for (auto& f : sc.facet_forces) f.fill(Vector4::Zero());
  sc.best.resize(static_cast<std::size_t>(n));

  Eigen::PartialPivLU<Matrix6> lu;
  Wrench c, u, w_hat;
  const Wrench ones = Wrench::Ones();
  out.status = RayStatus::kNoConvergence;
  out.iterations = 0;
  for (int it = 0; it < params.max_iterations; ++it) {
    lu.compute(A);
    c = lu.solve(r);
    u = lu.transpose().solve(ones);  // eq. 3.14: the facet normal, u . a_k = 1
    const double u_hat = support(u, w_hat);  // eq. 3.18-3.19 (or 3.33 for rings)
    out.iterations = it + 1;
    out.gap = u_hat - 1.0;
    if (!(u_hat - 1.0 > params.tolerance)) {  // line 12 (also ends on NaN)
      out.status = RayStatus::kOk;
      break;
    }
    // Ratio test: the facet through w_hat whose cone holds r.
    const Wrench beta = lu.solve(w_hat);
    int leave = -1;
    double best_ratio = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 6; ++k)
      if (beta(k) > 1e-14 * beta.cwiseAbs().maxCoeff() && c(k) / beta(k) < best_ratio) {
        best_ratio = c(k) / beta(k);
        leave = k;
      }
    if (leave < 0) {  // numerically on the plane already
      out.status = RayStatus::kOk;
      break;
    }
    A.col(leave) = w_hat;
    artificial[static_cast<std::size_t>(leave)] = false;
    for (int i = 0; i < n; ++i)
      sc.facet_forces[static_cast<std::size_t>(i)][static_cast<std::size_t>(leave)] = sc.best[static_cast<std::size_t>(i)];
  }
  c = c.cwiseMax(0.0);
  const double sum_c = c.sum();
  out.facet_normal = u;
  out.forces_O.assign(static_cast<std::size_t>(n), Eigen::Vector3d::Zero());
  out.moments.assign(static_cast<std::size_t>(n), 0.0);
  for (int k = 0; k < 6; ++k)
    if (artificial[static_cast<std::size_t>(k)] && c(k) > 1e-9 * sum_c) {
      out.status = RayStatus::kNotForceClosure;
      out.t = 0.0;
      out.residual = 0.0;
      return;
    }
  out.t = 1.0 / sum_c;  // eq. 3.12 with |r| = 1
  Wrench total = Wrench::Zero();
  for (int i = 0; i < n; ++i) {
    Vector4 f = Vector4::Zero();
    for (int k = 0; k < 6; ++k) f += (c(k) / sum_c) * sc.facet_forces[static_cast<std::size_t>(i)][static_cast<std::size_t>(k)];
    const Matrix64& G = sc.G[static_cast<std::size_t>(i)];
    out.forces_O[static_cast<std::size_t>(i)] = G.topLeftCorner<3, 3>() * f.head<3>();
    out.moments[static_cast<std::size_t>(i)] = f(3);
    total += G * f;
  }
  out.residual = (total + out.t * d.normalized()).norm();
}

}  // namespace

void ShootRayUnitNormal(std::span<const Contact> contacts, const GraspParams& gp, const Wrench& d,
                        const RayShootingParams& params, RayShootingScratch& sc, RayShootingResult& out) {
  const int n = static_cast<int>(contacts.size());
  Require(n >= 1 && n <= kMaxContacts, "ray shooting with {} contacts; need 1..{}", n, kMaxContacts);
  sc.G.resize(static_cast<std::size_t>(n));
  double scale = 0.0;
  for (int i = 0; i < n; ++i) {
    sc.G[static_cast<std::size_t>(i)] = GraspMatrix(contacts[static_cast<std::size_t>(i)], gp);
    scale += sc.G[static_cast<std::size_t>(i)].col(0).norm();
  }
  const double mu = gp.contact_model == ContactModel::kFrictionless ? 0.0 : gp.mu;
  const double gamma = gp.contact_model == ContactModel::kSoftFinger ? gp.torsion_coefficient : 0.0;
  auto support = [&](const Wrench& u, Wrench& w_hat) {
    double total = 0.0;
    w_hat.setZero();
    for (int i = 0; i < n; ++i) {
      const Matrix64& G = sc.G[static_cast<std::size_t>(i)];
      const Vector4 f = G.transpose() * u;  // eq. 3.20
      double value = 0.0;
      Vector4 best = ConeSupport(f, mu, value);
      if (gamma > 0.0) {
        best(3) = f(3) >= 0.0 ? gamma : -gamma;
        value += gamma * std::abs(f(3));
      }
      // Lemma 1: the Minkowski sum's support takes each finger's force only if it helps.
      if (value > 0.0) {
        total += value;
        w_hat += G * best;  // eq. 3.24
      } else {
        best.setZero();
      }
      sc.best[static_cast<std::size_t>(i)] = best;
    }
    return total;
  };
  Shoot(n, d, RayFrame(d, contacts[0]), 1e-7 * scale, params, sc, support, out);
}

void ShootRayTorqueLimited(std::span<const FingerContact> contacts, const GraspParams& gp, const Wrench& d,
                           const RayShootingParams& params, RayShootingScratch& sc, RayShootingResult& out) {
  const int n = static_cast<int>(contacts.size());
  Require(n >= 1 && n <= kMaxContacts, "ray shooting with {} contacts; need 1..{}", n, kMaxContacts);
  sc.G.resize(static_cast<std::size_t>(n));
  sc.JtG.resize(static_cast<std::size_t>(n));
  double scale = 0.0;
  for (int i = 0; i < n; ++i) {
    const auto& fc = contacts[static_cast<std::size_t>(i)];
    sc.G[static_cast<std::size_t>(i)] = GraspMatrix(fc.contact, gp);
    sc.JtG[static_cast<std::size_t>(i)] = TorquePerContactForce(fc);
    scale += TorqueLimitedScale(fc, sc.JtG[static_cast<std::size_t>(i)], Eigen::Vector3d::UnitX(), params) *
             sc.G[static_cast<std::size_t>(i)].col(0).norm();
  }
  auto support = [&](const Wrench& u, Wrench& w_hat) {
    double total = 0.0;
    w_hat.setZero();
    for (int i = 0; i < n; ++i) {
      const Matrix64& G = sc.G[static_cast<std::size_t>(i)];
      Vector4 best;
      const double value = RingSupport(contacts[static_cast<std::size_t>(i)], G, sc.JtG[static_cast<std::size_t>(i)], u,
                                       gp, params, best);
      if (value > 0.0) {
        total += value;
        w_hat += G * best;
      }
      sc.best[static_cast<std::size_t>(i)] = best;
    }
    return total;
  };
  Shoot(n, d, RayFrame(d, contacts[0].contact), 1e-7 * scale, params, sc, support, out);
}

}  // namespace graspmap::pipeline
