// Physics verification (issue 20): the MJCF of a hand and an object, and the grasp
// protocol of physics.h, on MuJoCo 2.2.
#include "graspmap/pipeline/physics.h"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <memory>
#include <numbers>
#include <span>

#include <Eigen/Eigenvalues>
#include <fmt/format.h>
#include <glpk.h>
#include <libqhull_r/qhull_ra.h>

#include "graspmap/core/error.h"
#include "graspmap/core/markup.h"
#include "graspmap/hands/kinematics.h"
#include "graspmap/pipeline/planner.h"
#include "convex_hull.h"
#include "glpk_util.h"

namespace graspmap::pipeline {
namespace {

constexpr const char* kModelFile = "graspmap_grasp.xml";
constexpr double kMinInertia = 1e-9;  // kg m^2, floor of each principal moment given to MuJoCo
constexpr double kSqueezeDamping = 1e-6;  // m^2, damped least squares near singular fingers

std::string PoseAttributes(const Eigen::Isometry3d& X) {
  const Eigen::Quaterniond q(X.linear());
  const Eigen::Vector3d p = X.translation();
  return fmt::format("pos=\"{:.17g} {:.17g} {:.17g}\" quat=\"{:.17g} {:.17g} {:.17g} {:.17g}\"", p.x(), p.y(), p.z(), q.w(), q.x(),
                     q.y(), q.z());
}

// A mesh asset for collision: the vertices of the hull of X * vertices, less those
// within `tolerance` of it (`what` names the mesh in an error). MuJoCo collides a mesh by
// its convex hull, climbing the hull's vertex graph for every support point: the default
// object's 256-sided cylinder took most of each step's collision time.
void AppendMesh(std::string& out, const std::string& name, const std::string& what, std::span<const Eigen::Vector3d> vertices,
                const Eigen::Isometry3d& X, double tolerance) {
  std::vector<Eigen::Vector3d> placed(vertices.size());
  for (std::size_t i = 0; i < vertices.size(); ++i) placed[i] = X * vertices[i];
  const auto hull = ConvexHull3(placed, tolerance);
  Require(hull.has_value(), "{}: Qhull found no convex hull of its {} vertices (flat or degenerate)", what, vertices.size());
  out += fmt::format("    <mesh name=\"{}\" vertex=\"", EscapeMarkup(name));
  for (const auto& w : hull->vertices) out += fmt::format("{:.9g} {:.9g} {:.9g} ", w.x(), w.y(), w.z());
  out += "\"/>\n";
}

// A servo's joint damping (physics.h): servo_damping_ratio of the critical damping of kp
// on the joint's armature, at least `damping`.
double ServoDamping(const PhysicsParams& params, double kp, double armature) {
  return std::max(params.damping, 2.0 * params.servo_damping_ratio * std::sqrt(kp * armature));
}

struct Builder {
  const hands::HandModel& hand;
  const PhysicsParams& params;
  hands::HandData open;
  std::vector<std::vector<int>> child_joints;  // per link, the joints whose parent it is
  std::vector<bool> below_palm;
  std::string assets, bodies, equalities, actuators;
  int mesh_count = 0;

  Builder(const hands::HandModel& h, const PhysicsParams& p) : hand(h), params(p) {
    hands::ForwardKinematics(hand, hand.q_open(), open);
    child_joints.resize(hand.links().size());
    for (std::size_t j = 0; j < hand.joints().size(); ++j)
      child_joints[static_cast<std::size_t>(hand.joints()[j].parent_link)].push_back(static_cast<int>(j));
    below_palm.assign(hand.links().size(), false);
    std::function<void(int)> mark = [&](int l) {
      below_palm[static_cast<std::size_t>(l)] = true;
      for (const int j : child_joints[static_cast<std::size_t>(l)]) mark(hand.joints()[static_cast<std::size_t>(j)].child_link);
    };
    mark(hand.palm_link());
  }

  // The geoms of link l, placed by X_BL in the body they go into.
  void Geoms(std::string& out, int l, const Eigen::Isometry3d& X_BL, const std::string& indent) {
    const auto& link = hand.links()[static_cast<std::size_t>(l)];
    for (std::size_t s = 0; s < link.collisions.size(); ++s) {
      const auto& shape = link.collisions[s];
      const Eigen::Isometry3d X_BG = X_BL * shape.X_LG;
      const std::string common = "class=\"hand\"";
      switch (shape.kind) {
        case hands::CollisionShape::Kind::kBox:
          out += fmt::format("{}<geom {} type=\"box\" size=\"{:.17g} {:.17g} {:.17g}\" {}/>\n", indent, common, 0.5 * shape.size.x(),
                             0.5 * shape.size.y(), 0.5 * shape.size.z(), PoseAttributes(X_BG));
          break;
        case hands::CollisionShape::Kind::kSphere:
          out += fmt::format("{}<geom {} type=\"sphere\" size=\"{:.17g}\" {}/>\n", indent, common, shape.size.x(), PoseAttributes(X_BG));
          break;
        case hands::CollisionShape::Kind::kCylinder:
          out += fmt::format("{}<geom {} type=\"cylinder\" size=\"{:.17g} {:.17g}\" {}/>\n", indent, common, shape.size.x(),
                             0.5 * shape.size.y(), PoseAttributes(X_BG));
          break;
        case hands::CollisionShape::Kind::kMesh: {
          Require(shape.mesh && !shape.mesh->empty(), "hand {}: link {} collision {} has no mesh loaded ({})", hand.name(), link.name,
                  s, shape.mesh_path.string());
          // Vertices in the body frame, the geom at the body's origin: MuJoCo re-centres a
          // mesh on its own inertial frame, and this keeps where it ends up obvious.
          const std::string name = fmt::format("mesh{}", mesh_count++);
          AppendMesh(assets, name, fmt::format("hand {}: link {} collision mesh {}", hand.name(), link.name, shape.mesh_path.string()),
                     shape.mesh->vertices, X_BG, params.hull_tolerance);
          out += fmt::format("{}<geom {} type=\"mesh\" mesh=\"{}\"/>\n", indent, common, name);
          break;
        }
      }
    }
  }

  void Body(int joint_index, const std::string& indent) {
    const auto& joint = hand.joints()[static_cast<std::size_t>(joint_index)];
    const int l = joint.child_link;
    const auto& link = hand.links()[static_cast<std::size_t>(l)];
    bodies += fmt::format("{}<body name=\"L_{}\" {}>\n", indent, EscapeMarkup(link.name), PoseAttributes(joint.X_PJ));
    const double I = params.link_mass * 1e-4;  // a 1 cm radius of gyration
    bodies += fmt::format("{}  <inertial pos=\"0 0 0\" mass=\"{:.17g}\" diaginertia=\"{:.17g} {:.17g} {:.17g}\"/>\n", indent,
                          params.link_mass, I, I, I);
    if (joint.type != hands::JointType::kFixed) {
      const Eigen::Vector3d a = joint.axis_J.normalized();
      const bool slide = joint.type == hands::JointType::kPrismatic;
      std::string range;
      if (joint.type != hands::JointType::kContinuous && params.joint_limits) range = fmt::format(" range=\"{:.17g} {:.17g}\"", joint.lower, joint.upper);
      // A servo of stiffness kp on an armature I oscillates at sqrt(kp / I); semi-implicit
      // Euler keeps it stable while that times the step stays below 2, so a stiff joint
      // (a large effort) gets the armature that keeps it at 1 (physics.h).
      const double kp = joint.effort / (slide ? params.servo_deflection_prismatic : params.servo_deflection);
      const double armature = std::max(params.armature, kp * params.timestep * params.timestep);
      bodies += fmt::format("{}  <joint name=\"J_{}\" type=\"{}\" axis=\"{:.17g} {:.17g} {:.17g}\"{} armature=\"{:.17g}\" "
                            "damping=\"{:.17g}\"/>\n",
                            indent, EscapeMarkup(joint.name), slide ? "slide" : "hinge", a.x(), a.y(), a.z(), range, armature,
                            joint.independent() ? ServoDamping(params, kp, armature) : params.damping);
      if (joint.independent()) {
        Require(joint.effort > 0.0, "hand {}: joint {} has effort {}; physics needs its torque limit > 0", hand.name(), joint.name,
                joint.effort);
        actuators += fmt::format("    <position name=\"A_{0}\" joint=\"J_{0}\" kp=\"{1:.17g}\" forcelimited=\"true\" "
                                 "forcerange=\"{2:.17g} {3:.17g}\"/>\n",
                                 EscapeMarkup(joint.name), kp, -joint.effort, joint.effort);
      } else {
        const auto& master = hand.joints()[static_cast<std::size_t>(hand.dof_joints()[static_cast<std::size_t>(joint.dof)])];
        equalities += fmt::format("    <joint joint1=\"J_{}\" joint2=\"J_{}\" polycoef=\"{:.17g} {:.17g} 0 0 0\"/>\n",
                                  EscapeMarkup(joint.name), EscapeMarkup(master.name), joint.offset, joint.coeff);
      }
    }
    Geoms(bodies, l, Eigen::Isometry3d::Identity(), indent + "  ");
    // The fingertip spheres the planner made its contacts with (sidecar), on their links:
    // a URDF's meshes need not reach them (the Shadow hand's distal meshes do not).
    for (const auto& finger : hand.fingers())
      if (finger.tip_link == l && finger.method == hands::GraspMethod::kIcr)
        bodies += fmt::format("{}  <geom class=\"hand\" type=\"sphere\" size=\"{:.17g}\" pos=\"{:.17g} {:.17g} {:.17g}\"/>\n", indent,
                              finger.radius, finger.p_LC.x(), finger.p_LC.y(), finger.p_LC.z());
    for (const int j : child_joints[static_cast<std::size_t>(l)]) Body(j, indent + "  ");
    bodies += fmt::format("{}</body>\n", indent);
  }
};

}  // namespace

// InternalGraspForces (physics.h): columns t, then mu_ij = lambda_ij - t >= 0; rows the 6
// wrench components and the normalisation.
std::vector<Eigen::Vector3d> InternalGraspForces(std::span<const FingerContact> contacts, const GraspParams& grasp) {
  const int n = static_cast<int>(contacts.size());
  std::vector<Eigen::Vector3d> f(contacts.size(), Eigen::Vector3d::Zero());
  if (n == 0 || grasp.contact_model == ContactModel::kFrictionless) return f;
  GraspParams point = grasp;
  point.contact_model = ContactModel::kPointWithFriction;
  const int m = point.cone_edges;
  std::vector<Wrench> w(static_cast<std::size_t>(m));
  std::vector<Eigen::Vector3d> edge(static_cast<std::size_t>(n * m));
  GlpkProblem problem;
  glp_prob* lp = problem.Reset(7, 1 + n * m);
  glp_set_obj_dir(lp, GLP_MAX);
  for (int r = 1; r <= 6; ++r) glp_set_row_bnds(lp, r, GLP_FX, 0.0, 0.0);
  glp_set_row_bnds(lp, 7, GLP_FX, 1.0, 1.0);
  Wrench sum = Wrench::Zero();
  std::array<int, 8> idx{};
  std::array<double, 8> val{};
  for (int i = 0; i < n; ++i) {
    const Contact& c = contacts[static_cast<std::size_t>(i)].contact;
    PrimitiveWrenches(c, point, w);
    for (int j = 0; j < m; ++j) {
      const Wrench& wj = w[static_cast<std::size_t>(j)];
      edge[static_cast<std::size_t>(i * m + j)] = wj.head<3>();  // the edge's force (eq. 3.3): G's force rows
      sum += wj;
      for (int r = 0; r < 6; ++r) idx[static_cast<std::size_t>(r + 1)] = r + 1, val[static_cast<std::size_t>(r + 1)] = wj[r];
      idx[7] = 7, val[7] = 1.0;
      glp_set_col_bnds(lp, 2 + i * m + j, GLP_LO, 0.0, 0.0);
      glp_set_mat_col(lp, 2 + i * m + j, 7, idx.data(), val.data());
    }
  }
  for (int r = 0; r < 6; ++r) idx[static_cast<std::size_t>(r + 1)] = r + 1, val[static_cast<std::size_t>(r + 1)] = sum[r];
  idx[7] = 7, val[7] = static_cast<double>(n * m);
  glp_set_col_bnds(lp, 1, GLP_FR, 0.0, 0.0);
  glp_set_obj_coef(lp, 1, 1.0);
  glp_set_mat_col(lp, 1, 7, idx.data(), val.data());
  const double t = problem.SolveSimplex();
  if (!(t > 0.0) || !std::isfinite(t)) return f;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < m; ++j)
      f[static_cast<std::size_t>(i)] += (t + glp_get_col_prim(lp, 2 + i * m + j)) * edge[static_cast<std::size_t>(i * m + j)];
  return f;
}

void Validate(const PhysicsParams& p, const std::string& where) {
  auto positive = [&](double v, const char* name) {
    Require(std::isfinite(v) && v > 0.0, "{} = {} in {}; need a finite value > 0", name, v, where);
  };
  positive(p.timestep, "timestep");
  Require(std::isfinite(p.contact_time_constant) && p.contact_time_constant >= 2.0 * p.timestep,
          "contact_time_constant = {} in {}; need >= 2 x timestep = {} s", p.contact_time_constant, where, 2.0 * p.timestep);
  Require(p.timestep <= 0.01, "timestep = {} in {}; need <= 0.01 s", p.timestep, where);
  Require(std::isfinite(p.mu) && p.mu >= 0.0, "mu = {} in {}; need >= 0", p.mu, where);
  Require(std::isfinite(p.torsional_friction) && p.torsional_friction >= 0.0, "torsional_friction = {} in {}; need >= 0",
          p.torsional_friction, where);
  positive(p.link_mass, "link_mass");
  positive(p.armature, "armature");
  Require(std::isfinite(p.damping) && p.damping >= 0.0, "damping = {} in {}; need >= 0", p.damping, where);
  Require(std::isfinite(p.servo_damping_ratio) && p.servo_damping_ratio >= 0.0 && p.servo_damping_ratio <= 4.0,
          "servo_damping_ratio = {} in {}; need 0..4", p.servo_damping_ratio, where);
  Require(std::isfinite(p.contact_search) && p.contact_search >= 0.0 && p.contact_search <= 0.02,
          "contact_search = {} in {}; need 0..0.02 (m)", p.contact_search, where);
  positive(p.contact_search_speed, "contact_search_speed");
  positive(p.servo_deflection, "servo_deflection");
  positive(p.servo_deflection_prismatic, "servo_deflection_prismatic");
  Require(std::isfinite(p.squeeze) && p.squeeze >= 0.0, "squeeze = {} in {}; need >= 0", p.squeeze, where);
  Require(std::isfinite(p.press_torque_fraction) && p.press_torque_fraction >= 0.0 && p.press_torque_fraction <= 1.0,
          "press_torque_fraction = {} in {}; need 0..1", p.press_torque_fraction, where);
  positive(p.close_seconds, "close_seconds");
  Require(std::isfinite(p.settle_seconds) && p.settle_seconds >= 0.0, "settle_seconds = {} in {}; need >= 0", p.settle_seconds,
          where);
  positive(p.release_seconds, "release_seconds");
  positive(p.hold_seconds, "hold_seconds");
  positive(p.max_translation, "max_translation");
  positive(p.max_rotation_deg, "max_rotation_deg");
  positive(p.load_step_fraction, "load_step_fraction");
  positive(p.load_step_seconds, "load_step_seconds");
  Require(std::isfinite(p.load_max_factor) && p.load_max_factor >= 1.0, "load_max_factor = {} in {}; need >= 1",
          p.load_max_factor, where);
  positive(p.max_hull_excess, "max_hull_excess");
  Require(std::isfinite(p.hull_tolerance) && p.hull_tolerance >= 0.0 && p.hull_tolerance <= 0.005,
          "hull_tolerance = {} in {}; need 0..0.005 m", p.hull_tolerance, where);
  positive(p.gravity, "gravity");
}

std::string Describe(const ObjectCollision& collision) {
  switch (collision.primitive) {
    case objects::PrimitiveKind::kCylinder: return "cylinder";
    case objects::PrimitiveKind::kBox: return "box";
    case objects::PrimitiveKind::kSphere: return "sphere";
    case objects::PrimitiveKind::kEllipsoid: return "ellipsoid";
    case objects::PrimitiveKind::kNone: break;
  }
  return collision.pieces == 1 ? "mesh hull" : "convex pieces";
}

std::string BuildGraspMjcf(const hands::HandModel& hand, const objects::ObjectModel& object, const Eigen::Isometry3d& X_OP,
                           const PhysicsParams& params, ObjectCollision* collision) {
  Validate(params, "physics parameters");
  Builder b(hand, params);
  // The palm, fixed at X_OP, with the links not below it where the open hand has them.
  const int palm = hand.palm_link();
  b.bodies += fmt::format("    <body name=\"L_{}\" {}>\n", EscapeMarkup(hand.links()[static_cast<std::size_t>(palm)].name), PoseAttributes(X_OP));
  b.Geoms(b.bodies, palm, Eigen::Isometry3d::Identity(), "      ");
  for (std::size_t l = 0; l < hand.links().size(); ++l)
    if (!b.below_palm[l]) b.Geoms(b.bodies, static_cast<int>(l), b.open.X_PL[l], "      ");
  for (const int j : b.child_joints[static_cast<std::size_t>(palm)]) b.Body(j, "      ");
  b.bodies += "    </body>\n";
  // The object, free, at rest in its own frame (the world).
  const auto& mp = object.mass();
  Require(mp.mass > 0.0 && std::isfinite(mp.mass), "object {}: mass {} kg; physics needs a positive mass", object.name(), mp.mass);
  // The object's collision geometry: its mesh when its hull is close enough to it, else
  // the convex pieces of its decomposition.
  std::string object_geoms;
  ObjectCollision used;
  const objects::PrimitiveShape& shape = object.primitive();
  if (shape.kind != objects::PrimitiveKind::kNone) {
    // The exact shape the mesh tessellates (the mesh lies within 3 um of it for the
    // default cylinder); MuJoCo's sizes are these semi-extents.
    const Eigen::Vector3d& e = shape.semi_extents;
    used.primitive = shape.kind;
    used.excess = 0.0;
    const std::string pose = PoseAttributes(shape.X_OS);
    switch (shape.kind) {
      case objects::PrimitiveKind::kCylinder:
        object_geoms = fmt::format("      <geom class=\"object\" type=\"cylinder\" size=\"{:.17g} {:.17g}\" {}/>\n", e.x(), e.z(), pose);
        break;
      case objects::PrimitiveKind::kSphere:
        object_geoms = fmt::format("      <geom class=\"object\" type=\"sphere\" size=\"{:.17g}\" {}/>\n", e.x(), pose);
        break;
      case objects::PrimitiveKind::kBox:
      case objects::PrimitiveKind::kEllipsoid:
        object_geoms = fmt::format("      <geom class=\"object\" type=\"{}\" size=\"{:.17g} {:.17g} {:.17g}\" {}/>\n",
                                   shape.kind == objects::PrimitiveKind::kBox ? "box" : "ellipsoid", e.x(), e.y(), e.z(), pose);
        break;
      case objects::PrimitiveKind::kNone: break;
    }
  } else if ((used.excess = HullExcess(object)) <= params.max_hull_excess) {
    AppendMesh(b.assets, "object", fmt::format("object {}", object.name()), object.mesh().vertices, Eigen::Isometry3d::Identity(),
               params.hull_tolerance);
    object_geoms = "      <geom class=\"object\" type=\"mesh\" mesh=\"object\"/>\n";
  } else {
    const ConvexDecomposition parts = DecomposeConvex(object, params.decomposition);
    Require(parts.excess <= params.max_hull_excess,
            "object {}: its convex hull is {:.1f} % larger than its mesh, and a decomposition into {} convex pieces still "
            "{:.1f} % (limit {:.0f} %): MuJoCo collides meshes by convex hulls, so grasps on it cannot be verified",
            object.name(), 100.0 * HullExcess(object), parts.pieces.size(), 100.0 * parts.excess, 100.0 * params.max_hull_excess);
    used.pieces = static_cast<int>(parts.pieces.size());
    used.excess = parts.excess;
    for (std::size_t i = 0; i < parts.pieces.size(); ++i) {
      const std::string name = fmt::format("object{}", i);
      AppendMesh(b.assets, name, fmt::format("object {}: convex piece {}", object.name(), i), parts.pieces[i],
                 Eigen::Isometry3d::Identity(), params.hull_tolerance);
      object_geoms += fmt::format("      <geom class=\"object\" type=\"mesh\" mesh=\"{}\"/>\n", name);
    }
  }
  const Eigen::Matrix3d I = 0.5 * (mp.inertia_com + mp.inertia_com.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(I);
  const Eigen::Vector3d moments = eig.eigenvalues().cwiseMax(kMinInertia);
  Eigen::Quaterniond q_principal(eig.eigenvectors().determinant() > 0 ? eig.eigenvectors() : Eigen::Matrix3d(-eig.eigenvectors()));
  q_principal.normalize();
  const std::string object_body = fmt::format(
      "    <body name=\"object\">\n      <freejoint name=\"object\"/>\n      <inertial pos=\"{:.17g} {:.17g} {:.17g}\" "
      "quat=\"{:.17g} {:.17g} {:.17g} {:.17g}\" mass=\"{:.17g}\" diaginertia=\"{:.17g} {:.17g} {:.17g}\"/>\n"
      "{}    </body>\n",
      mp.com_O.x(), mp.com_O.y(), mp.com_O.z(), q_principal.w(), q_principal.x(), q_principal.y(), q_principal.z(), mp.mass,
      moments.x(), moments.y(), moments.z(), object_geoms);
  // Hand geoms collide with the object's only: contype & conaffinity pairs 1-2. Contacts
  // have the time constant of PhysicsParams and a stiffer impedance than MuJoCo's
  // default, 0.99-0.999: with 0.9-0.95, a 5 N pad sank 1.7 mm into a 0.2 kg box and
  // pressed with 0.7 N (the servo's error used up); the analytic gripper test checks that
  // the force reaches the limit.
  const int condim = params.torsional_friction > 0.0 ? 4 : 3;
  const int hand_condim = params.torsional_friction > 0.0 || (params.patch_torsion && hand.has_closing_fingers()) ? 4 : 3;
  std::string xml = fmt::format(
      "<mujoco model=\"graspmap {} on {}\">\n"
      "  <compiler angle=\"radian\" inertiafromgeom=\"false\" autolimits=\"true\"/>\n"
      "  <option timestep=\"{:.17g}\" cone=\"elliptic\" impratio=\"10\" noslip_iterations=\"5\" gravity=\"0 0 0\"/>\n"
      "  <default>\n"
      "    <default class=\"hand\"><geom contype=\"1\" conaffinity=\"2\" condim=\"{}\" friction=\"{:.17g} {:.17g} 0.0001\" solref=\"{:.17g} 1\" solimp=\"0.99 0.999 0.001\"/></default>\n"
      "    <default class=\"object\"><geom contype=\"2\" conaffinity=\"1\" condim=\"{}\" friction=\"{:.17g} {:.17g} 0.0001\" solref=\"{:.17g} 1\" solimp=\"0.99 0.999 0.001\"/></default>\n"
      "  </default>\n"
      "  <asset>\n{}  </asset>\n"
      "  <worldbody>\n{}{}  </worldbody>\n",
      EscapeMarkup(hand.name()), EscapeMarkup(object.name()), params.timestep, hand_condim, params.mu, params.torsional_friction,
      params.contact_time_constant, condim, params.mu, params.torsional_friction, params.contact_time_constant, b.assets, b.bodies, object_body);
  if (collision) *collision = used;
  // The support that holds the object while the fingers close (GraspSim::Run): a weld to
  // the world at its rest pose, as stiff as the contacts.
  b.equalities += fmt::format("    <weld name=\"hold\" body1=\"object\" solref=\"{:.17g} 1\" solimp=\"0.99 0.999 0.001\"/>\n",
                              params.contact_time_constant);
  xml += "  <equality>\n" + b.equalities + "  </equality>\n";
  if (!b.actuators.empty()) xml += "  <actuator>\n" + b.actuators + "  </actuator>\n";
  xml += "</mujoco>\n";
  return xml;
}

double HullExcess(const objects::ObjectModel& object) {
  const auto& v = object.mesh().vertices;
  const auto hull = ConvexHull3(v);
  Require(hull.has_value(), "object {}: Qhull failed on its {} vertices", object.name(), v.size());
  const double volume = object.mass().volume;
  Require(volume > 0.0, "object {}: mesh volume {} m^3", object.name(), volume);
  return hull->volume / volume - 1.0;
}

ConvexDecomposition DecomposeConvex(const objects::ObjectModel& object, const DecompositionParams& params) {
  Require(params.grid >= 8 && params.grid <= 256, "decomposition grid = {}; need 8..256", params.grid);
  Require(params.max_pieces >= 1 && params.max_pieces <= 1024, "decomposition max_pieces = {}; need 1..1024", params.max_pieces);
  const double volume = object.mass().volume;
  Require(volume > 0.0, "object {}: mesh volume {} m^3", object.name(), volume);
  // The grid: cells of side h over the bounding box, each centre inside the object or not.
  const Eigen::AlignedBox3d box = object.bbox_O();
  const double h = box.sizes().maxCoeff() / params.grid;
  Eigen::Array3i n = ((box.sizes() / h).array().ceil().cast<int>()).max(1);
  std::vector<Eigen::Vector3d> cells;
  std::vector<char> inside;
  for (int k = 0; k < n.z(); ++k)
    for (int j = 0; j < n.y(); ++j)
      for (int i = 0; i < n.x(); ++i) {
        const Eigen::Vector3d c = box.min() + h * Eigen::Vector3d(i + 0.5, j + 0.5, k + 0.5);
        cells.push_back(c);
        inside.push_back(object.IsInside(c) ? 1 : 0);
      }
  const auto& surface = object.mesh().vertices;
  const auto& shell = object.shell().p_O;
  // A piece: an axis-aligned region; its points are the surface vertices and the inside
  // cell centres in it. Its excess: cells in its hull but outside the object, over the
  // hull's volume.
  struct Piece {
    Eigen::AlignedBox3d region;
    Hull3 hull;
    double excess_volume = 0.0;
  };
  auto make = [&](const Eigen::AlignedBox3d& region) -> std::optional<Piece> {
    std::vector<Eigen::Vector3d> pts;
    for (const auto& p : surface)
      if (region.contains(p)) pts.push_back(p);
    for (const auto& p : shell)
      if (region.contains(p)) pts.push_back(p);
    // Inside cells, and those within a cell of the region's faces moved onto them, so
    // that neighbouring pieces meet at their common face.
    for (std::size_t c = 0; c < cells.size(); ++c) {
      if (!inside[c] || !region.contains(cells[c])) continue;
      pts.push_back(cells[c]);
      for (int a = 0; a < 3; ++a)
        for (const double face : {region.min()[a], region.max()[a]})
          if (std::abs(cells[c][a] - face) < h) {
            Eigen::Vector3d q = cells[c];
            q[a] = face;
            pts.push_back(q);
          }
    }
    auto hull = ConvexHull3(pts);
    if (!hull) return std::nullopt;
    Piece piece{region, std::move(*hull), 0.0};
    int outside = 0;
    for (std::size_t c = 0; c < cells.size(); ++c) {
      if (inside[c] || !region.contains(cells[c])) continue;
      bool in = true;
      for (const auto& pl : piece.hull.planes)
        if (pl.head<3>().dot(cells[c]) + pl.w() > 0.0) {
          in = false;
          break;
        }
      outside += in;
    }
    piece.excess_volume = outside * h * h * h;
    return piece;
  };
  Eigen::AlignedBox3d all = box;
  all.min().array() -= h;
  all.max().array() += h;
  std::vector<Piece> pieces;
  if (auto p = make(all)) pieces.push_back(std::move(*p));
  Require(!pieces.empty(), "object {}: Qhull failed on its points", object.name());
  // Split the piece with the most excess at the middle of its region's longest side,
  // until every piece is within max_excess of its hull or the budget is used.
  while (static_cast<int>(pieces.size()) < params.max_pieces) {
    std::size_t worst = 0;
    for (std::size_t i = 1; i < pieces.size(); ++i)
      if (pieces[i].excess_volume > pieces[worst].excess_volume) worst = i;
    const Piece& w = pieces[worst];
    if (w.excess_volume <= params.max_excess * w.hull.volume) break;
    Eigen::Index axis = 0;
    w.region.sizes().maxCoeff(&axis);
    if (w.region.sizes()[axis] < 2.0 * h) break;
    Eigen::AlignedBox3d lo = w.region, hi = w.region;
    lo.max()[axis] = hi.min()[axis] = 0.5 * (w.region.min()[axis] + w.region.max()[axis]);
    const Piece old = w;
    pieces.erase(pieces.begin() + static_cast<std::ptrdiff_t>(worst));
    auto a = make(lo), b = make(hi);
    if (!a && !b) {
      pieces.push_back(old);
      break;
    }
    if (a) pieces.push_back(std::move(*a));
    if (b) pieces.push_back(std::move(*b));
  }
  // Coverage on the grid: cells outside the object in some piece (excess), inside it in
  // none (missing).
  auto in_hull = [](const Hull3& hull, const Eigen::Vector3d& x) {
    for (const auto& pl : hull.planes)
      if (pl.head<3>().dot(x) + pl.w() > 0.0) return false;
    return true;
  };
  int over = 0, under = 0;
  for (std::size_t c = 0; c < cells.size(); ++c) {
    bool covered = false;
    for (const auto& p : pieces)
      if (p.region.contains(cells[c]) && in_hull(p.hull, cells[c])) {
        covered = true;
        break;
      }
    over += covered && !inside[c];
    under += !covered && inside[c];
  }
  ConvexDecomposition out;
  for (auto& p : pieces) out.pieces.push_back(std::move(p.hull.vertices));
  out.excess = over * h * h * h / volume;
  out.missing = under * h * h * h / volume;
  return out;
}

const char* ToString(SimOutcome o) {
  switch (o) {
    case SimOutcome::kHeld: return "held";
    case SimOutcome::kDropped: return "dropped";
    case SimOutcome::kUnstable: return "unstable";
  }
  return "?";
}

struct GraspSim::Impl {
  PhysicsParams params;
  const hands::HandModel* hand = nullptr;
  mjModel* m = nullptr;
  mjData* d = nullptr;
  int object_body = -1, object_joint = -1, object_qpos = -1, palm_body = -1, hold = -1;
  std::vector<int> joint_qpos;     // per hand joint (HandModel order), its qpos address or -1
  std::vector<int> dof_actuator;   // per hand dof, its actuator
  std::vector<std::vector<int>> link_geoms;  // per hand link, its geoms
  std::vector<int> geom_finger;    // per geom, the finger whose chain it is on, or -1
  std::vector<char> touching;      // per finger, scratch of the contact search
  double object_weight = 0.0;      // N

  ~Impl() {
    if (d) mj_deleteData(d);
    if (m) mj_deleteModel(m);
  }
  Eigen::Vector3d ObjectPosition() const { return {d->xpos[3 * object_body], d->xpos[3 * object_body + 1], d->xpos[3 * object_body + 2]}; }
  Eigen::Quaterniond ObjectQuat() const {
    const mjtNum* q = d->xquat + 4 * object_body;
    return Eigen::Quaterniond(q[0], q[1], q[2], q[3]);
  }
  bool Diverged() const {
    for (int i = 0; i < m->nq; ++i)
      if (!std::isfinite(d->qpos[i])) return true;
    return d->warning[mjWARN_BADQACC].number > 0;
  }
};

GraspSim::GraspSim(const hands::HandModel& hand, const objects::ObjectModel& object, const PhysicsParams& params)
    : impl_(new Impl) {
  impl_->params = params;
  impl_->hand = &hand;
  mjcf_ = BuildGraspMjcf(hand, object, Eigen::Isometry3d::Identity(), params, &collision_);
  auto vfs = std::make_unique<mjVFS>();
  mj_defaultVFS(vfs.get());
  Require(mj_makeEmptyFileVFS(vfs.get(), kModelFile, static_cast<int>(mjcf_.size())) == 0, "MuJoCo: cannot make the model file");
  std::memcpy(vfs->filedata[mj_findFileVFS(vfs.get(), kModelFile)], mjcf_.data(), mjcf_.size());
  char error[1024] = "";
  impl_->m = mj_loadXML(kModelFile, vfs.get(), error, sizeof error);
  mj_deleteVFS(vfs.get());
  if (!impl_->m) {
    delete impl_;
    impl_ = nullptr;
    Fail("MuJoCo cannot compile the model of hand {} on object {}: {}", hand.name(), object.name(), error);
  }
  auto& s = *impl_;
  s.d = mj_makeData(s.m);
  s.object_body = mj_name2id(s.m, mjOBJ_BODY, "object");
  s.palm_body = mj_name2id(s.m, mjOBJ_BODY, ("L_" + hand.links()[static_cast<std::size_t>(hand.palm_link())].name).c_str());
  s.object_joint = mj_name2id(s.m, mjOBJ_JOINT, "object");
  s.object_qpos = s.m->jnt_qposadr[s.object_joint];
  s.hold = mj_name2id(s.m, mjOBJ_EQUALITY, "hold");
  s.joint_qpos.assign(hand.joints().size(), -1);
  for (std::size_t j = 0; j < hand.joints().size(); ++j) {
    if (hand.joints()[j].type == hands::JointType::kFixed) continue;
    const int id = mj_name2id(s.m, mjOBJ_JOINT, ("J_" + hand.joints()[j].name).c_str());
    if (id >= 0) s.joint_qpos[j] = s.m->jnt_qposadr[id];
  }
  for (const int j : hand.dof_joints())
    s.dof_actuator.push_back(mj_name2id(s.m, mjOBJ_ACTUATOR, ("A_" + hand.joints()[static_cast<std::size_t>(j)].name).c_str()));
  s.link_geoms.resize(hand.links().size());
  for (std::size_t l = 0; l < hand.links().size(); ++l) {
    const int body = mj_name2id(s.m, mjOBJ_BODY, ("L_" + hand.links()[l].name).c_str());
    for (int g = 0; g < s.m->ngeom && body >= 0; ++g)
      if (s.m->geom_bodyid[g] == body) s.link_geoms[l].push_back(g);
  }
  s.geom_finger.assign(static_cast<std::size_t>(s.m->ngeom), -1);
  for (std::size_t f = 0; f < hand.fingers().size(); ++f)
    for (const auto& step : hand.fingers()[f].chain)
      for (const int g : s.link_geoms[static_cast<std::size_t>(hand.joints()[static_cast<std::size_t>(step.joint)].child_link)])
        s.geom_finger[static_cast<std::size_t>(g)] = static_cast<int>(f);
  s.touching.resize(hand.fingers().size());
  s.object_weight = object.mass().mass * params.gravity;
}

GraspSim::~GraspSim() { delete impl_; }

GraspSimResult GraspSim::Run(const Eigen::Isometry3d& X_OP, const Eigen::VectorXd& q_open, const Eigen::VectorXd& q_goal,
                             std::span<const SimContact> contacts, const GraspParams& grasp, const RayShootingParams& ray,
                             const Eigen::Vector3d& gravity_O, double predicted_N) {
  auto& s = *impl_;
  const auto& p = s.params;
  const auto& hand = *s.hand;
  const int Q = hand.num_dofs();
  Require(q_open.size() == Q && q_goal.size() == Q, "GraspSim::Run: q of {} and {} values; the hand has {} joints", q_open.size(),
          q_goal.size(), Q);
  const auto t0 = std::chrono::steady_clock::now();
  GraspSimResult r;
  mj_resetData(s.m, s.d);
  s.m->eq_active[s.hold] = 1;
  if (p.patch_torsion) {
    // Patch torsion (physics.h): per touching link of a closing finger, mu times its
    // contacts' mean distance from their centroid.
    for (const auto& geoms : s.link_geoms)
      for (const int g : geoms) s.m->geom_friction[3 * g + 1] = p.torsional_friction;
    for (std::size_t i = 0; i < contacts.size(); ++i) {
      const auto& finger = hand.fingers()[static_cast<std::size_t>(contacts[i].finger)];
      if (finger.method != hands::GraspMethod::kClose || contacts[i].link < 0) continue;
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      int n = 0;
      for (const auto& o : contacts)
        if (o.finger == contacts[i].finger && o.link == contacts[i].link) c += o.p_O, ++n;
      c /= n;
      double r = 0.0;
      for (const auto& o : contacts)
        if (o.finger == contacts[i].finger && o.link == contacts[i].link) r += (o.p_O - c).norm() / n;
      for (const int g : s.link_geoms[static_cast<std::size_t>(contacts[i].link)])
        s.m->geom_friction[3 * g + 1] = std::max(p.torsional_friction, p.mu * r);
    }
  }
  // The palm is a static body: its pose in the model, read by every step's kinematics.
  const Eigen::Quaterniond q_OP(X_OP.linear());
  for (int k = 0; k < 3; ++k) s.m->body_pos[3 * s.palm_body + k] = X_OP.translation()[k];
  s.m->body_quat[4 * s.palm_body] = q_OP.w();
  for (int k = 0; k < 3; ++k) s.m->body_quat[4 * s.palm_body + 1 + k] = q_OP.vec()[k];
  const Eigen::VectorXd full = hands::FullJointValues(hand, q_open);
  for (std::size_t j = 0; j < s.joint_qpos.size(); ++j)
    if (s.joint_qpos[j] >= 0) s.d->qpos[s.joint_qpos[j]] = full[static_cast<Eigen::Index>(j)];
  for (int k = 0; k < 7; ++k) s.d->qpos[s.object_qpos + k] = k == 3 ? 1.0 : 0.0;
  for (int k = 0; k < 3; ++k) s.m->opt.gravity[k] = 0.0;
  mj_forward(s.m, s.d);

  // Targets (physics.h): q_goal + J^T f / kp for internal forces f in equilibrium, plus
  // `squeeze` along each inward normal.
  const Eigen::Matrix3d R_PO = X_OP.linear().transpose();
  // Each contact's point Jacobian on its own link (eq. 3.29), and the joints' limits shared
  // among the contacts they carry, as the map's Alg. 6 has them (ShareTorqueLimits).
  std::vector<FingerContact> fc(contacts.size());
  std::vector<int> steps_of(contacts.size());
  std::vector<std::span<const int>> dofs(contacts.size());
  for (std::size_t i = 0; i < contacts.size(); ++i) {
    const auto& c = contacts[i];
    Require(c.finger >= 0 && c.finger < static_cast<int>(hand.fingers().size()), "GraspSim::Run: contact {} has finger {}", i,
            c.finger);
    const auto& finger = hand.fingers()[static_cast<std::size_t>(c.finger)];
    const int step = c.link < 0 ? static_cast<int>(finger.chain.size()) - 1 : hands::ChainStepOfLink(hand, finger, c.link);
    Require(step >= 0, "GraspSim::Run: contact {} is on link {}, which is not on finger {}'s chain", i, c.link, finger.name);
    steps_of[i] = step;
    fc[i].contact = MakeContact(c.p_O, c.n_O.normalized());
    const hands::FingerQ q_f = hands::FingerJointValues(finger, q_goal);
    fc[i].J_O = X_OP.linear() * (finger.method == hands::GraspMethod::kIcr
                                     ? TipPointJacobian(finger, q_f, X_OP.inverse() * c.p_O)  // as the map's Alg. 6
                                     : ContactJacobian(hands::ChainPointJacobian(finger, q_f, step, X_OP.inverse() * c.p_O)));
    fc[i].tau_max.resize(static_cast<Eigen::Index>(finger.dofs.size()));
    for (std::size_t k = 0; k < finger.dofs.size(); ++k)
      fc[i].tau_max[static_cast<Eigen::Index>(k)] =
          hand.joints()[static_cast<std::size_t>(hand.dof_joints()[static_cast<std::size_t>(finger.dofs[k])])].effort;
    dofs[i] = finger.dofs;
  }
  ShareTorqueLimits(fc, dofs);
  const std::vector<Eigen::Vector3d> f_int = InternalGraspForces(fc, grasp);
  double peak = 0.0;  // the largest |tau| / tau_max of the internal forces
  for (std::size_t i = 0; i < fc.size(); ++i)
    peak = std::max(peak, ((fc[i].J_O.transpose() * f_int[i]).cwiseAbs().array() / fc[i].tau_max.array()).maxCoeff());
  double largest = 0.0;  // the internal forces' largest contact force
  for (const auto& f : f_int) largest = std::max(largest, f.norm());
  // The press at a load (N): at most press_torque_fraction of the torque limits, and the
  // largest contact force at most press_weight_factor x the load (with press_with_load)
  // or x the weight.
  const double press_torque = peak > 0.0 ? p.press_torque_fraction / peak : 0.0;
  auto press_at = [&](double load_N) {
    const double l = p.press_with_load ? std::max(load_N, s.object_weight) : s.object_weight;  // grip force grows with the load
    return largest > 0.0 && p.press_weight_factor > 0.0 ? std::min(press_torque, p.press_weight_factor * l / largest)
                                                        : press_torque;
  };
  // Feed-forward of the load (physics.h): Alg. 6's forces along gravity, sum G f_g = -t_g d.
  const Eigen::Vector3d g = gravity_O.normalized();
  std::vector<Eigen::Vector3d> f_g(fc.size(), Eigen::Vector3d::Zero());
  double t_g = 0.0;
  if (p.feed_forward) {
    RayShootingScratch scratch;
    RayShootingResult out;
    ShootRayTorqueLimited(fc, grasp, GravityDirection(g), ray, scratch, out);
    if (out.status != RayStatus::kNotForceClosure && out.t > 0.0) {
      f_g = out.forces_O;
      t_g = out.t;
    }
  }
  // Per finger dof, the squeeze along the normals, the internal forces' torque and the
  // load's torque per newton.
  std::vector<Eigen::VectorXd> search_dir(hand.fingers().size());
  Eigen::VectorXd dq_base = Eigen::VectorXd::Zero(Q), tau_int = Eigen::VectorXd::Zero(Q), tau_load = Eigen::VectorXd::Zero(Q),
                  tau_limit = Eigen::VectorXd::Ones(Q);
  for (std::size_t i = 0; i < fc.size(); ++i) {
    const auto& finger = hand.fingers()[static_cast<std::size_t>(contacts[i].finger)];
    // The squeeze once per finger and link: a link's further contacts (its patch) do not
    // push it further in.
    bool squeezed = false;
    for (std::size_t j = 0; j < i; ++j)
      squeezed = squeezed || (contacts[j].finger == contacts[i].finger && steps_of[j] == steps_of[i]);
    // An icr finger squeezes its fingertip sphere's centre along the normal, a closing
    // finger its link's point at the contact.
    hands::FingerJacobian J;
    if (finger.method == hands::GraspMethod::kIcr) {
      hands::FingertipState tip;
      hands::FingertipKinematics(finger, hands::FingerJointValues(finger, q_goal), tip, &J);
    } else {
      J = hands::ChainPointJacobian(finger, hands::FingerJointValues(finger, q_goal), steps_of[i],
                                    R_PO * (contacts[i].p_O - X_OP.translation()));
    }
    const Eigen::Vector3d dx = squeezed ? Eigen::Vector3d::Zero() : Eigen::Vector3d(p.squeeze * (R_PO * fc[i].contact.n_O));
    const Eigen::Matrix3d JJt = J * J.transpose() + kSqueezeDamping * Eigen::Matrix3d::Identity();
    const Eigen::VectorXd dq_squeeze = J.transpose() * JJt.ldlt().solve(dx);
    if (search_dir[static_cast<std::size_t>(contacts[i].finger)].size() == 0) {
      // The finger's search motion: its first contact along the inward normal, per metre,
      // by the joints that close it (a closing finger's held joints stay).
      hands::FingerJacobian Jm = J;
      if (finger.method == hands::GraspMethod::kClose)
        for (std::size_t k = 0; k < finger.dofs.size(); ++k)
          if (finger.closing[k] == 0) Jm.col(static_cast<Eigen::Index>(k)).setZero();
      const Eigen::Matrix3d JmJt = Jm * Jm.transpose() + kSqueezeDamping * Eigen::Matrix3d::Identity();
      const Eigen::VectorXd dq_unit = Jm.transpose() * JmJt.ldlt().solve(Eigen::Vector3d(R_PO * fc[i].contact.n_O));
      Eigen::VectorXd dir = Eigen::VectorXd::Zero(Q);
      for (std::size_t k = 0; k < finger.dofs.size(); ++k) dir[finger.dofs[k]] = dq_unit[static_cast<Eigen::Index>(k)];
      search_dir[static_cast<std::size_t>(contacts[i].finger)] = dir;
    }
    const Eigen::VectorXd ti = fc[i].J_O.transpose() * f_int[i];  // per unit press
    const Eigen::VectorXd tl = t_g > 0.0 ? Eigen::VectorXd(fc[i].J_O.transpose() * f_g[i] / t_g) : Eigen::VectorXd::Zero(ti.size());
    for (std::size_t k = 0; k < finger.dofs.size(); ++k) {
      const auto kk = static_cast<Eigen::Index>(k);
      const int dof = finger.dofs[k];
      dq_base[dof] += dq_squeeze[kk];
      tau_int[dof] += ti[kk];
      tau_load[dof] += tl[kk];
      tau_limit[dof] = hand.joints()[static_cast<std::size_t>(hand.dof_joints()[static_cast<std::size_t>(dof)])].effort;
    }
  }
  // A servo presses with kp (target - q) = tau at q = q_goal: target = q_goal + tau / kp.
  Eigen::VectorXd deflection(Q);
  for (int k = 0; k < Q; ++k)
    deflection[k] = hand.joints()[static_cast<std::size_t>(hand.dof_joints()[static_cast<std::size_t>(k)])].type ==
                            hands::JointType::kPrismatic
                        ? p.servo_deflection_prismatic
                        : p.servo_deflection;
  Eigen::VectorXd base = q_goal + dq_base;
  auto targets = [&](double load_N, Eigen::VectorXd& target) {
    target = base + (press_at(load_N) * tau_int + load_N * tau_load).cwiseQuotient(tau_limit).cwiseProduct(deflection);
    for (int k = 0; k < Q; ++k) {
      const auto& joint = hand.joints()[static_cast<std::size_t>(hand.dof_joints()[static_cast<std::size_t>(k)])];
      if (joint.type != hands::JointType::kContinuous) target[k] = std::clamp(target[k], joint.lower, joint.upper);
    }
  };
  auto command = [&](const Eigen::VectorXd& target) {
    for (int k = 0; k < Q; ++k) s.d->ctrl[s.dof_actuator[static_cast<std::size_t>(k)]] = target[k];
  };
  Eigen::VectorXd target;
  targets(0.0, target);
  auto steps = [&](double seconds) { return std::max(1, static_cast<int>(std::lround(seconds / p.timestep))); };
  auto finish = [&](SimOutcome o) {

    r.outcome = o;
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return r;
  };
  // The object is held where it rests while the fingers close and settle (by the weld
  // "hold", as a support or the operator would hold it): a finger that arrives first
  // would otherwise push a free, weightless object away before the others touch it. Then
  // it is released and left to settle between the fingers, gravity still off. (Resetting
  // its pose every step instead left it free in each step's contact solve, so every
  // contact showed sliding friction.)
  const int n_close = steps(p.close_seconds);
  for (int i = 0; i < n_close; ++i) {
    const double a = static_cast<double>(i + 1) / n_close;
    for (int k = 0; k < Q; ++k) s.d->ctrl[s.dof_actuator[static_cast<std::size_t>(k)]] = q_open[k] + a * (target[k] - q_open[k]);
    mj_step(s.m, s.d);
  }
  auto settle = [&](double seconds) {
    for (int i = 0, n = seconds > 0.0 ? steps(seconds) : 0; i < n; ++i) mj_step(s.m, s.d);
  };
  // Close until contact (physics.h): after the first half of the settle, a finger that
  // does not touch the object goes on along its first contact's inward normal at
  // contact_search_speed, as a hand's controller closes until its fingers meet
  // resistance, by at most contact_search.
  auto search = [&] {
    if (p.contact_search <= 0.0) return;
    const double dx = p.contact_search_speed * p.timestep;
    double advanced = 0.0;
    for (int i = 0, n = steps(p.contact_search / p.contact_search_speed); i < n; ++i) {
      std::fill(s.touching.begin(), s.touching.end(), 0);
      for (int c = 0; c < s.d->ncon; ++c) {
        const int g1 = s.d->contact[c].geom1, g2 = s.d->contact[c].geom2;
        const int other = s.m->geom_bodyid[g1] == s.object_body ? g2 : s.m->geom_bodyid[g2] == s.object_body ? g1 : -1;
        const int f = other >= 0 ? s.geom_finger[static_cast<std::size_t>(other)] : -1;
        if (f >= 0) s.touching[static_cast<std::size_t>(f)] = 1;
      }
      bool moving = false;
      for (std::size_t f = 0; f < s.touching.size(); ++f) {
        if (s.touching[f] || search_dir[f].size() == 0) continue;
        base += dx * search_dir[f];
        moving = true;
      }
      if (!moving) break;
      advanced += dx;
      targets(0.0, target);
      command(target);
      mj_step(s.m, s.d);
    }
    r.contact_search = advanced;
  };
  if (p.grasp_on_contact) {
    // Where the fingers stopped on the object, they now press with the intended torques
    // alone: the servo error left by the fingers meeting the object a little off the
    // plan (a hull piece bulging 0.5 mm, a link mesh touching first) no longer adds to it.
    settle(0.5 * p.settle_seconds);
    search();
    for (int k = 0; k < Q; ++k)
      base[k] = s.d->qpos[s.joint_qpos[static_cast<std::size_t>(hand.dof_joints()[static_cast<std::size_t>(k)])]];
    targets(0.0, target);
    command(target);
    settle(0.5 * p.settle_seconds);
  } else {
    settle(p.settle_seconds);
  }
  s.m->eq_active[s.hold] = 0;
  for (int i = 0, n = steps(p.release_seconds); i < n; ++i) mj_step(s.m, s.d);
  if (s.Diverged()) return finish(SimOutcome::kUnstable);
  const Eigen::Vector3d x0 = s.ObjectPosition();
  const Eigen::Quaterniond q0 = s.ObjectQuat();
  r.close_translation = x0.norm();
  for (int c = 0; c < s.d->ncon; ++c) {
    const int b1 = s.m->geom_bodyid[s.d->contact[c].geom1], b2 = s.m->geom_bodyid[s.d->contact[c].geom2];
    r.contacts += (b1 == s.object_body) != (b2 == s.object_body);
  }
  // Gravity on (and its feed-forward); held while the object stays within the limits
  // over the whole hold.
  for (int k = 0; k < 3; ++k) s.m->opt.gravity[k] = p.gravity * g[k];
  targets(s.object_weight, target);
  command(target);
  const double max_rot = p.max_rotation_deg * std::numbers::pi / 180.0;
  auto moved = [&](const Eigen::Vector3d& x_ref, const Eigen::Quaterniond& q_ref, double& translation, double& rotation) {
    translation = std::max(translation, (s.ObjectPosition() - x_ref).norm());
    rotation = std::max(rotation, s.ObjectQuat().angularDistance(q_ref));
    return translation > p.max_translation || rotation > max_rot;
  };
  double rot = 0.0;
  bool dropped = false;
  for (int i = 0, n = steps(p.hold_seconds); i < n && !dropped; ++i) {
    mj_step(s.m, s.d);
    dropped = moved(x0, q0, r.translation, rot);
  }
  r.rotation_deg = rot * 180.0 / std::numbers::pi;

  if (s.Diverged()) return finish(SimOutcome::kUnstable);
  if (dropped) return finish(SimOutcome::kDropped);
  // Load test: an extra force along gravity at the CM, raised in steps until it slips.
  const double scale = std::max(predicted_N, s.object_weight);
  const double step_N = p.load_step_fraction * scale;
  const Eigen::Vector3d x1 = s.ObjectPosition();
  const Eigen::Quaterniond q1 = s.ObjectQuat();
  double held_extra = 0.0, t_ignored = 0.0, r_ignored = 0.0;
  r.load_capped = true;
  for (double extra = step_N; s.object_weight + extra <= p.load_max_factor * scale + 1e-12; extra += step_N) {
    for (int k = 0; k < 3; ++k) s.d->xfrc_applied[6 * s.object_body + k] = extra * g[k];
    targets(s.object_weight + extra, target);
    command(target);
    bool slipped = false;
    for (int i = 0, n = steps(p.load_step_seconds); i < n && !slipped; ++i) {
      mj_step(s.m, s.d);
      slipped = moved(x1, q1, t_ignored, r_ignored);
    }
    if (slipped || s.Diverged()) {
      r.load_capped = false;
      break;
    }
    held_extra = extra;
  }
  for (int k = 0; k < 3; ++k) s.d->xfrc_applied[6 * s.object_body + k] = 0.0;
  r.load_N = s.object_weight + held_extra;
  return finish(SimOutcome::kHeld);
}

}  // namespace graspmap::pipeline
