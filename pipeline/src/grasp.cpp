#include "graspmap/pipeline/grasp.h"

#include <cmath>
#include <numbers>

#include <Eigen/Geometry>

#include "graspmap/core/error.h"

namespace graspmap::pipeline {

std::string_view ContactModelName(ContactModel model) {
  switch (model) {
    case ContactModel::kFrictionless: return "frictionless";
    case ContactModel::kPointWithFriction: return "point";
    case ContactModel::kSoftFinger: return "soft";
  }
  return "?";
}

ContactModel ParseContactModel(std::string_view name) {
  if (name == "frictionless") return ContactModel::kFrictionless;
  if (name == "point" || name == "pcwf") return ContactModel::kPointWithFriction;
  if (name == "soft" || name == "soft_finger") return ContactModel::kSoftFinger;
  Fail("contact_model = \"{}\"; need frictionless, point or soft", name);
}

void Validate(const GraspParams& p, std::string_view where) {
  Require(std::isfinite(p.mu) && p.mu >= 0.0 && p.mu <= 10.0, "mu = {} in {}; need 0..10", p.mu, where);
  Require(p.cone_edges >= 3 && p.cone_edges <= kMaxConeEdges, "cone_edges = {} in {}; need 3..{}", p.cone_edges,
          where, kMaxConeEdges);
  Require(std::isfinite(p.torsion_coefficient) && p.torsion_coefficient >= 0.0,
          "torsion_coefficient = {} in {}; need a finite value >= 0", p.torsion_coefficient, where);
  Require(p.torque_reference_O.allFinite(), "torque_reference = [{}, {}, {}] in {}; need finite values",
          p.torque_reference_O.x(), p.torque_reference_O.y(), p.torque_reference_O.z(), where);
  Require(std::isfinite(p.torque_scale) && p.torque_scale > 0.0, "torque_scale = {} in {}; need a finite value > 0",
          p.torque_scale, where);
  Require(p.contact_model != ContactModel::kPointWithFriction || p.mu > 0.0,
          "mu = 0 in {} with contact_model = point; use contact_model = frictionless", where);
}

Contact MakeContact(const Eigen::Vector3d& p_O, const Eigen::Vector3d& n_O) {
  const Eigen::Vector3d ref = std::abs(n_O.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return MakeContact(p_O, n_O, ref);
}

Contact MakeContact(const Eigen::Vector3d& p_O, const Eigen::Vector3d& n_O, const Eigen::Vector3d& s_O) {
  Contact c;
  c.p_O = p_O;
  c.n_O = n_O.normalized();
  c.s_O = (s_O - s_O.dot(c.n_O) * c.n_O).normalized();
  c.t_O = c.n_O.cross(c.s_O);  // n = s x t  <=>  t = n x s for an orthonormal frame
  return c;
}

Matrix64 GraspMatrix(const Contact& c, const GraspParams& params) {
  const Eigen::Vector3d r = (c.p_O - params.torque_reference_O) / params.torque_scale;
  Matrix64 G;
  G.col(0) << c.n_O, r.cross(c.n_O);
  G.col(1) << c.s_O, r.cross(c.s_O);
  G.col(2) << c.t_O, r.cross(c.t_O);
  G.col(3) << Eigen::Vector3d::Zero(), c.n_O / params.torque_scale;
  return G;
}

int PrimitiveWrenchCount(const GraspParams& params) {
  switch (params.contact_model) {
    case ContactModel::kFrictionless: return 1;
    case ContactModel::kPointWithFriction: return params.cone_edges;
    case ContactModel::kSoftFinger: return 2 * params.cone_edges;
  }
  return 0;
}

void PrimitiveWrenches(const Contact& c, const GraspParams& params, std::span<Wrench> out) {
  const Matrix64 G = GraspMatrix(c, params);
  if (params.contact_model == ContactModel::kFrictionless) {
    out[0] = G.col(0);
    return;
  }
  const int m = params.cone_edges;
  for (int j = 0; j < m; ++j) {
    const double a = 2.0 * std::numbers::pi * j / m;  // eq. 3.3 edge j, normal component 1
    const Wrench w = G.col(0) + params.mu * (std::cos(a) * G.col(1) + std::sin(a) * G.col(2));
    if (params.contact_model == ContactModel::kPointWithFriction) {
      out[static_cast<std::size_t>(j)] = w;
    } else {
      out[static_cast<std::size_t>(2 * j)] = w + params.torsion_coefficient * G.col(3);
      out[static_cast<std::size_t>(2 * j + 1)] = w - params.torsion_coefficient * G.col(3);
    }
  }
}

void L1WrenchSet(std::span<const Contact> contacts, const GraspParams& params, std::vector<Wrench>& out,
                 std::vector<int>& owner) {
  const int k = PrimitiveWrenchCount(params);
  out.resize(contacts.size() * static_cast<std::size_t>(k));
  owner.resize(out.size());
  for (std::size_t i = 0; i < contacts.size(); ++i) {
    PrimitiveWrenches(contacts[i], params, std::span<Wrench>(out).subspan(i * static_cast<std::size_t>(k), static_cast<std::size_t>(k)));
    for (int j = 0; j < k; ++j) owner[i * static_cast<std::size_t>(k) + static_cast<std::size_t>(j)] = static_cast<int>(i);
  }
}

void Validate(const Contact& c, std::string_view where) {
  Require(c.p_O.allFinite() && c.n_O.allFinite() && c.s_O.allFinite() && c.t_O.allFinite(),
          "{}: non-finite value in p, n or s", where);
  Require(std::abs(c.n_O.norm() - 1.0) <= 1e-6, "{}: n = [{}, {}, {}] has norm {}; need a unit normal", where,
          c.n_O.x(), c.n_O.y(), c.n_O.z(), c.n_O.norm());
  Require(std::abs(c.s_O.norm() - 1.0) <= 1e-6 && std::abs(c.s_O.dot(c.n_O)) <= 1e-6,
          "{}: s = [{}, {}, {}] is not a unit vector orthogonal to n", where, c.s_O.x(), c.s_O.y(), c.s_O.z());
  Require((c.s_O.cross(c.t_O) - c.n_O).norm() <= 1e-6, "{}: n != s x t", where);
}

}  // namespace graspmap::pipeline
