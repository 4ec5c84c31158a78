// The LP reference of ray_shooting.h (GLPK): part of graspmap::pipeline, not of the
// Eigen-only graspmap::grasp library that holds Alg. 5 and 6.
#include "graspmap/pipeline/ray_shooting_lp.h"

#include <cmath>
#include <numbers>
#include <vector>

#include <Eigen/Geometry>

#include "glpk_util.h"
#include "graspmap/core/error.h"

namespace graspmap::pipeline {

namespace {

// Edge force j of m of the linearised cone (object frame), normal part 1.
Eigen::Vector3d EdgeForce(const Contact& c, double mu_edge, int j, int m) {
  const double a = 2.0 * std::numbers::pi * j / m;
  return c.n_O + mu_edge * (std::cos(a) * c.s_O + std::sin(a) * c.t_O);
}

// Shared LP: contacts' edge columns, t column last. jac may be null (unit-normal mode).
LpDisturbanceResult SolveDisturbanceLp(std::span<const Contact> contacts, std::span<const FingerContact> fingers,
                                       const GraspParams& gp, const Wrench& d, int m, ConeLinearization cone,
                                       double normal_cap) {
  Require(m >= 3 && m <= 1024, "edges = {} for the LP reference; need 3..1024", m);
  const int n = static_cast<int>(contacts.size());
  const bool frictionless = gp.contact_model == ContactModel::kFrictionless;
  const bool torsion = gp.contact_model == ContactModel::kSoftFinger && fingers.empty();
  const int edges = frictionless ? 1 : m;
  const int per = edges * (torsion ? 2 : 1);
  const double mu_edge =
      frictionless ? 0.0 : (cone == ConeLinearization::kCircumscribed ? gp.mu / std::cos(std::numbers::pi / m) : gp.mu);
  int torque_rows = 0;
  for (const auto& f : fingers) torque_rows += static_cast<int>(f.J_O.cols());
  const int rows = 6 + n + torque_rows;
  const int cols = n * per + 1;

  GlpkProblem problem;
  glp_prob* lp = problem.Reset(rows, cols);
  glp_set_obj_dir(lp, GLP_MAX);
  for (int r = 1; r <= 6; ++r) glp_set_row_bnds(lp, r, GLP_FX, 0.0, 0.0);
  for (int i = 0; i < n; ++i) glp_set_row_bnds(lp, 7 + i, GLP_UP, 0.0, normal_cap);
  {
    int row = 7 + n;
    for (const auto& f : fingers)
      for (int l = 0; l < f.J_O.cols(); ++l, ++row) {
        const double lim = f.tau_max(l);
        glp_set_row_bnds(lp, row, GLP_DB, -lim, lim);
      }
  }
  std::vector<int> idx(static_cast<std::size_t>(rows) + 1);
  std::vector<double> val(static_cast<std::size_t>(rows) + 1);
  std::vector<Eigen::Vector3d> col_force(static_cast<std::size_t>(cols));
  int torque_row0 = 7 + n;
  for (int i = 0; i < n; ++i) {
    const Contact& c = contacts[static_cast<std::size_t>(i)];
    const Matrix64 G = GraspMatrix(c, gp);
    const Eigen::Vector3d r = (c.p_O - gp.torque_reference_O) / gp.torque_scale;
    for (int j = 0; j < per; ++j) {
      const int col = 1 + i * per + j;
      const int e = torsion ? j / 2 : j;
      const Eigen::Vector3d f = EdgeForce(c, mu_edge, e, edges);
      Wrench w;
      w << f, r.cross(f);
      if (torsion) w += (j % 2 == 0 ? 1.0 : -1.0) * gp.torsion_coefficient * G.col(3);
      int k = 0;
      for (int rr = 0; rr < 6; ++rr) {
        idx[static_cast<std::size_t>(++k)] = rr + 1;
        val[static_cast<std::size_t>(k)] = w(rr);
      }
      idx[static_cast<std::size_t>(++k)] = 7 + i;
      val[static_cast<std::size_t>(k)] = 1.0;  // normal part of every edge is 1
      if (!fingers.empty()) {
        const auto& fc = fingers[static_cast<std::size_t>(i)];
        const auto tau = (fc.J_O.transpose() * f).eval();
        for (int l = 0; l < tau.size(); ++l) {
          idx[static_cast<std::size_t>(++k)] = torque_row0 + l;
          val[static_cast<std::size_t>(k)] = tau(l);
        }
      }
      glp_set_col_bnds(lp, col, GLP_LO, 0.0, 0.0);
      glp_set_mat_col(lp, col, k, idx.data(), val.data());
      col_force[static_cast<std::size_t>(col - 1)] = f;
    }
    if (!fingers.empty()) torque_row0 += static_cast<int>(fingers[static_cast<std::size_t>(i)].J_O.cols());
  }
  // t column: + t d in the equality rows (wrenches sum to -t d).
  const Wrench dn = d.normalized();
  for (int rr = 0; rr < 6; ++rr) {
    idx[static_cast<std::size_t>(rr + 1)] = rr + 1;
    val[static_cast<std::size_t>(rr + 1)] = dn(rr);
  }
  glp_set_col_bnds(lp, cols, GLP_LO, 0.0, 0.0);
  glp_set_obj_coef(lp, cols, 1.0);
  glp_set_mat_col(lp, cols, 6, idx.data(), val.data());

  LpDisturbanceResult out;
  const double t = problem.SolveSimplex();
  if (std::isnan(t) || t == GlpkProblem::kUnbounded) {
    out.status = RayStatus::kSolverFailed;
    return out;
  }
  out.forces_O.assign(static_cast<std::size_t>(n), Eigen::Vector3d::Zero());
  if (!(t > 0.0)) return out;  // infeasible is impossible (t = 0 is feasible): t = 0, nothing resisted
  out.status = RayStatus::kOk;
  out.t = t;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < per; ++j) {
      const int col = 1 + i * per + j;
      out.forces_O[static_cast<std::size_t>(i)] += glp_get_col_prim(lp, col) * col_force[static_cast<std::size_t>(col - 1)];
    }
  return out;
}

}  // namespace

LpDisturbanceResult MaxDisturbanceLp(std::span<const Contact> contacts, const GraspParams& grasp, const Wrench& d,
                                     int edges, ConeLinearization cone) {
  return SolveDisturbanceLp(contacts, {}, grasp, d, edges, cone, 1.0);
}

LpDisturbanceResult MaxDisturbanceLp(std::span<const FingerContact> fingers, const GraspParams& grasp,
                                     const Wrench& d, int edges, ConeLinearization cone,
                                     const RayShootingParams& params) {
  std::vector<Contact> contacts;
  contacts.reserve(fingers.size());
  for (const auto& f : fingers) contacts.push_back(f.contact);
  return SolveDisturbanceLp(contacts, fingers, grasp, d, edges, cone, params.max_normal_force);
}

}  // namespace graspmap::pipeline
