#include "graspmap/pipeline/planner.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>

#include <Eigen/Cholesky>
#include <fcl/fcl.h>

#include "graspmap/core/error.h"
#include "ties.h"

namespace graspmap::pipeline {

std::string_view PlanStatusName(PlanStatus status) {
  switch (status) {
    case PlanStatus::kOk: return "ok";
    case PlanStatus::kCollision: return "collision";
    case PlanStatus::kNoReachablePoints: return "no_reachable_points";
    case PlanStatus::kOneFinger: return "one_finger";
    case PlanStatus::kNoInitialFc: return "no_initial_fc";
    case PlanStatus::kGoalCollision: return "goal_collision";
  }
  return "?";
}

std::string_view SuggestionStatusName(SuggestionStatus status) {
  switch (status) {
    case SuggestionStatus::kNotAsked: return "not_asked";
    case SuggestionStatus::kFound: return "found";
    case SuggestionStatus::kTooFewFingers: return "too_few_fingers";
    case SuggestionStatus::kNoForceClosure: return "no_force_closure";
  }
  return "?";
}

void Validate(const PlannerParams& p, std::string_view where) {
  Validate(p.grasp, where);
  Validate(p.icr, where);
  Validate(p.ray, where);
  Require(p.max_tries >= 1 && p.max_tries <= 1'000'000, "max_tries = {} in {}; need 1..1000000", p.max_tries, where);
  Require(p.gravity_O.allFinite() && p.gravity_O.norm() > 1e-9, "gravity = [{}, {}, {}] in {}; need a non-zero direction",
          p.gravity_O.x(), p.gravity_O.y(), p.gravity_O.z(), where);
  Require(std::isfinite(p.ik_tolerance) && p.ik_tolerance > 0.0, "ik_tolerance = {} in {}; need > 0", p.ik_tolerance, where);
  Require(p.ik_iterations >= 0, "ik_iterations = {} in {}; need >= 0", p.ik_iterations, where);
  Require(std::isfinite(p.ik_damping) && p.ik_damping >= 0.0, "ik_damping = {} in {}; need >= 0", p.ik_damping, where);
  Validate(p.goal_collision, where);
  Validate(p.closing, where);
  Require(p.preshape >= 0 && p.preshape < hands::kMaxPreshapes, "preshape = {} in {}; need 0..{}", p.preshape, where,
          hands::kMaxPreshapes - 1);
  Require(std::isfinite(p.friction_safety) && p.friction_safety >= 1.0 && p.friction_safety <= 10.0,
          "friction_safety = {} in {}; need 1..10", p.friction_safety, where);
}

const FingerCollider& EnsureFingerCollider(const hands::HandModel& hand, const FingerColliderParams& params,
                                           PlannerScratch& sc) {
  const FingerCollider* c = sc.finger_collider.get();
  if (!c || c->hand_hash() != hand.content_hash() || c->num_fingers() != static_cast<int>(hand.fingers().size()) ||
      c->params().tolerance != params.tolerance || c->params().closing_step != params.closing_step ||
      c->params().trim_size != params.trim_size)
    sc.finger_collider = std::make_shared<const FingerCollider>(hand, params);
  return *sc.finger_collider;
}

const ClosingHand& EnsureClosingHand(const hands::HandModel& hand, const ClosingParams& params, PlannerScratch& sc) {
  if (!sc.closing_hand || !sc.closing_hand->BuiltFrom(hand, params)) sc.closing_hand = std::make_shared<const ClosingHand>(hand, params);
  return *sc.closing_hand;
}

const ClosingObject& EnsureClosingObject(const objects::ObjectModel& object, const ClosingParams& params, PlannerScratch& sc) {
  if (!sc.closing_object || !sc.closing_object->BuiltFrom(object, params.sample_spacing))
    sc.closing_object = std::make_shared<const ClosingObject>(object, params);
  return *sc.closing_object;
}

bool HandCollides(const hands::HandModel& hand, const Eigen::VectorXd& q, const objects::ObjectModel& object,
                  const Eigen::Isometry3d& X_OP, hands::HandData& data) {
  hands::ForwardKinematics(hand, q, data);
  const auto geometry = object.collision_geometry();
  if (!geometry) return false;
  fcl::CollisionObjectd obj(geometry, fcl::Transform3d::Identity());
  fcl::CollisionObjectd obj_obb(object.obb_collision_geometry(), fcl::Transform3d::Identity());
  fcl::CollisionRequestd request;
  for (std::size_t l = 0; l < hand.links().size(); ++l) {
    for (const auto& shape : hand.links()[l].collisions) {
      if (!shape.fcl_geometry) continue;
      const Eigen::Isometry3d X_OG = X_OP * data.X_PL[l] * shape.X_LG;
      fcl::CollisionObjectd link(shape.fcl_geometry, fcl::Transform3d(X_OG.matrix()));
      fcl::CollisionResultd result;
      fcl::CollisionObjectd& against = object.collision_geometry_for(*shape.fcl_geometry) == geometry ? obj : obj_obb;
      if (fcl::collide(&link, &against, request, result) > 0) return true;
    }
  }
  return false;
}

ContactJacobian TipPointJacobian(const hands::Finger& finger, const hands::FingerQ& q, const Eigen::Vector3d& p_P) {
  constexpr double kStep = 1e-6;  // rad or m; central differences are exact to ~1e-10 here
  hands::FingertipState st;
  hands::FingertipKinematics(finger, q, st);
  const Eigen::Vector3d p_T = st.X_PT.inverse() * p_P;
  ContactJacobian J(3, q.size());
  hands::FingerQ qq = q;
  for (int k = 0; k < q.size(); ++k) {
    qq[k] = q[k] + kStep;
    hands::FingertipKinematics(finger, qq, st);
    const Eigen::Vector3d plus = st.X_PT * p_T;
    qq[k] = q[k] - kStep;
    hands::FingertipKinematics(finger, qq, st);
    J.col(k) = (plus - st.X_PT * p_T) / (2 * kStep);
    qq[k] = q[k];
  }
  return J;
}

double RefineTipCenter(const hands::HandModel& hand, int f, const Eigen::Vector3d& c_P, const PlannerParams& params,
                       hands::FingerQ& q) {
  const auto& finger = hand.fingers()[static_cast<std::size_t>(f)];
  hands::FingertipState st;
  hands::FingerJacobian J;
  const double lambda2 = params.ik_damping * params.ik_damping;
  auto error_at = [&](const hands::FingerQ& x) {
    hands::FingertipKinematics(finger, x, st);
    return (c_P - st.p_PC).norm();
  };
  double err = error_at(q);
  if (!(err > params.ik_tolerance)) return err;  // the stored configuration is close enough
  const Eigen::VectorXd lo = hand.q_lower(), hi = hand.q_upper();
  hands::FingerQ trial = q;
  for (int it = 0; it < params.ik_iterations && err > params.ik_tolerance; ++it) {
    hands::FingertipKinematics(finger, q, st, &J);
    const Eigen::Vector3d e = c_P - st.p_PC;
    // Damped least squares: dq = J^T (J J^T + lambda^2 I)^-1 e, clamped to the joint
    // limits. Clamping can make a full step worse, so steps are halved until the error
    // drops (at most 6 times); the best configuration is kept.
    const Eigen::Matrix3d A = J * J.transpose() + lambda2 * Eigen::Matrix3d::Identity();
    const hands::FingerQ dq = J.transpose() * A.ldlt().solve(e);
    bool improved = false;
    for (double alpha = 1.0; alpha > 1.0 / 64.0 && !improved; alpha *= 0.5) {
      for (int k = 0; k < q.size(); ++k) {
        const int dof = finger.dofs[static_cast<std::size_t>(k)];
        trial[k] = std::clamp(q[k] + alpha * dq[k], lo[dof], hi[dof]);
      }
      const double e_trial = error_at(trial);
      if (e_trial < err) {
        err = e_trial;
        q = trial;
        improved = true;
      }
    }
    if (!improved) break;
  }
  return err;
}

namespace {

// The seed-plus-IK step of the goal grasp: the workspace pose stored for reachable point
// rp of finger f, refined by IK so that its tip centre lies on the point's inward offset
// (c = p - r n). Returns the IK error; q gets the configuration.
double SeededIk(const hands::HandModel& hand, const hands::HandWorkspace& ws, const objects::PointShell& shell,
                const Eigen::Isometry3d& X_PO, int f, const ReachablePoint& rp, const PlannerParams& params, hands::FingerQ& q) {
  const auto& finger = hand.fingers()[static_cast<std::size_t>(f)];
  q = ws.fingers[static_cast<std::size_t>(f)].PoseQ(rp.cell, rp.pose);
  const auto point = static_cast<std::size_t>(rp.point);
  return RefineTipCenter(hand, f, X_PO * (shell.p_O[point] - finger.radius * shell.n_O[point]), params, q);
}

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

const ReachablePoint* FindReachable(const FingerReach& reach, int point) {
  const auto it = std::lower_bound(reach.points.begin(), reach.points.end(), point,
                                   [](const ReachablePoint& r, int p) { return r.point < p; });
  return it != reach.points.end() && it->point == point ? &*it : nullptr;
}

}  // namespace

namespace {

// One candidate grasp: finger fingers[i] on shell point points[i], with the closing
// fingers' contacts sc.fixed. The fingertip spheres must not overlap (centres c = p - r n
// stay r_i + r_j apart), then the force-closure test.
bool TipsApartAndForceClosure(const hands::HandModel& hand, std::span<const int> fingers, std::span<const int> points,
                              const ContactPoints& pts, const GraspParams& gp, PlannerScratch& sc) {
  const std::size_t n = points.size();
  // Two contacts without torsion never hold: every wrench [f; (p - c) x f / rho] has no
  // moment about the line through them, so W has rank <= 5 and TestForceClosure answers
  // kRankDeficient (after the wrenches and an eigen decomposition). Half of Alg. 10's
  // picks are such pairs on a mesh hand.
  if (n + sc.fixed.size() == 2 && gp.contact_model != ContactModel::kSoftFinger) return false;
  sc.contacts.resize(n + sc.fixed.size());
  for (std::size_t j = 0; j < sc.fixed.size(); ++j) sc.contacts[n + j] = sc.fixed[j];
  for (std::size_t i = 0; i < n; ++i) {
    sc.contacts[i] = pts.contact(points[i]);
    const double r_i = hand.fingers()[static_cast<std::size_t>(fingers[i])].radius;
    const Eigen::Vector3d c_i = sc.contacts[i].p_O - r_i * sc.contacts[i].n_O;
    for (std::size_t j = 0; j < i; ++j) {
      const double r_j = hand.fingers()[static_cast<std::size_t>(fingers[j])].radius;
      if ((c_i - (sc.contacts[j].p_O - r_j * sc.contacts[j].n_O)).norm() < r_i + r_j) return false;
    }
  }
  L1WrenchSet(sc.contacts, gp, sc.wrenches, sc.owner);
  return TestForceClosure(sc.wrenches, sc.fc, nullptr, &sc.separation) == ForceClosure::kForceClosure;
}

// Whether sc.separation separates the wrenches of every reachable point of the grasp
// fingers from the origin: then no pick of one point per finger is force closure.
bool SeparatesEveryPick(std::span<const int> fingers, const ReachabilityResult& reach, const ContactPoints& pts,
                        const GraspParams& gp, PlannerScratch& sc) {
  if (sc.separation.isZero()) return false;
  const auto k = static_cast<std::size_t>(PrimitiveWrenchCount(gp));
  sc.union_wrenches.clear();
  for (const Contact& c : sc.fixed) {
    sc.union_wrenches.resize(sc.union_wrenches.size() + k);
    PrimitiveWrenches(c, gp, std::span<Wrench>(sc.union_wrenches).last(k));
  }
  for (const int f : fingers)
    for (const auto& rp : reach.fingers[static_cast<std::size_t>(f)].points) {
      sc.union_wrenches.resize(sc.union_wrenches.size() + k);
      PrimitiveWrenches(pts.contact(rp.point), gp, std::span<Wrench>(sc.union_wrenches).last(k));
    }
  return Separates(sc.union_wrenches, sc.separation);
}

// Closest first (Alg. 3 lines 6-10, and 5.2.2): points[i] = order[i][0]; while the grasp
// is not force closure, one contact at a time, in `sequence`, moves to its next-closest
// point (our simplification of the relocation of [172]); at most max_tries tests.
template <class Test>
bool RelocateUntilForceClosure(std::vector<int>& points, const std::vector<std::vector<std::pair<double, int>>>& order,
                               std::span<const std::size_t> sequence, int max_tries, int& tries, Test&& test) {
  for (std::size_t i = 0; i < points.size(); ++i) points[i] = order[i].front().second;
  ++tries;
  if (test()) return true;
  for (std::size_t rank = 1; tries < max_tries; ++rank) {
    bool any = false;
    for (const std::size_t i : sequence) {
      if (tries >= max_tries) break;
      if (rank >= order[i].size()) continue;
      any = true;
      const int keep = points[i];
      points[i] = order[i][rank].second;
      ++tries;
      if (test()) return true;
      points[i] = keep;
    }
    if (!any) break;
  }
  return false;
}

// Thesis 5.2.2 (Fig. 5.5) and Alg. 3 line 4: per finger, every shell point ordered by its
// distance to the open hand's tip link (distance field); the closest ones form a grasp,
// then one contact at a time moves to its next-closest point, the thumb first, until the
// grasp is force closure (within max_tries tests).
void Suggest(const hands::HandModel& hand, const hands::HandWorkspace& ws, const objects::ObjectModel& object,
             const Eigen::Isometry3d& X_OP, const GraspParams& gp, const PlannerParams& params, PlannerScratch& sc,
             PlanResult& out) {
  const auto& shell = object.shell();
  const ContactPoints pts = PointsOf(shell);
  const std::size_t nf = hand.fingers().size();
  // The fingers allowed by params.fingers, the thumb first (or the first allowed one).
  auto& used = sc.all_fingers;
  used.clear();
  int thumb = -1;
  for (std::size_t f = 0; f < nf; ++f)
    if (params.fingers >> f & 1u) {
      used.push_back(static_cast<int>(f));
      if (thumb < 0 && hand.fingers()[f].name == "thumb") thumb = static_cast<int>(f);
    }
  if (used.size() < 2 || shell.size() == 0) {
    out.suggestion_status = SuggestionStatus::kTooFewFingers;
    return;
  }
  if (thumb < 0) thumb = used.front();
  std::stable_partition(used.begin(), used.end(), [&](int f) { return f == thumb; });
  const std::size_t nu = used.size();
  Suggestion& s = out.suggestion;
  s = Suggestion{};
  s.thumb = thumb;
  std::vector<std::size_t> sequence(nu);
  for (std::size_t i = 0; i < nu; ++i) sequence[i] = i;
  sc.order.resize(nu);
  for (std::size_t i = 0; i < nu; ++i) {
    const auto f = static_cast<std::size_t>(used[i]);
    const auto& finger = hand.fingers()[f];
    hands::FingertipState st;
    hands::FingertipKinematics(finger, hands::FingerJointValues(finger, hand.q_open()), st);
    if (static_cast<int>(f) == s.thumb) s.thumb_from_O = X_OP * st.p_PC;
    const Eigen::Isometry3d X_TO = (X_OP * st.X_PT).inverse();
    auto& order = sc.order[i];
    order.clear();
    for (std::size_t k = 0; k < shell.size(); ++k)
      order.push_back({ws.tip_fields[f].Distance(X_TO * shell.p_O[k]), static_cast<int>(k)});
    std::sort(order.begin(), order.end());
  }
  std::vector<int> points(nu, -1);
  const bool found = RelocateUntilForceClosure(points, sc.order, sequence, params.max_tries, s.tries, [&] {
    return TipsApartAndForceClosure(hand, used, points, pts, gp, sc);
  });
  if (!found) {
    out.suggestion_status = SuggestionStatus::kNoForceClosure;
    return;
  }
  s.points.assign(nf, -1);
  s.reachable.assign(nf, 0);
  for (std::size_t i = 0; i < nu; ++i) {
    const auto f = static_cast<std::size_t>(used[i]);
    s.points[f] = points[i];
    const auto& mask = sc.reach.fingers[f].mask;
    s.reachable[f] = !mask.empty() && mask[static_cast<std::size_t>(points[i])];
  }
  const auto t = static_cast<std::size_t>(s.thumb);
  s.thumb_to_O = shell.p_O[static_cast<std::size_t>(s.points[t])] -
                 hand.fingers()[t].radius * shell.n_O[static_cast<std::size_t>(s.points[t])];
  out.suggestion_status = SuggestionStatus::kFound;
}

// The regions made disjoint (end of 3.5.1): a point in several regions goes to the region
// whose initial contact is nearest (our choice; the thesis only asks for disjoint sets).
// sc.own[i] gets region i's own points; sc.owner_of is left all -1 for the next call.
void OwnRegions(const objects::PointShell& shell, std::span<const int> initial, const std::vector<std::vector<int>>& regions,
                PlannerScratch& sc) {
  const std::size_t n = initial.size();
  if (sc.owner_of.size() != shell.size()) sc.owner_of.assign(shell.size(), -1);
  auto dist2 = [&](int p, std::size_t i) {
    return (shell.p_O[static_cast<std::size_t>(p)] - shell.p_O[static_cast<std::size_t>(initial[i])]).squaredNorm();
  };
  for (std::size_t i = 0; i < n; ++i)
    for (const int p : regions[i]) {
      int& o = sc.owner_of[static_cast<std::size_t>(p)];
      if (o < 0 || DistanceKey(dist2(p, i)) < DistanceKey(dist2(p, static_cast<std::size_t>(o)))) o = static_cast<int>(i);
    }
  sc.own.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    sc.own[i].clear();
    for (const int p : regions[i])
      if (sc.owner_of[static_cast<std::size_t>(p)] == static_cast<int>(i)) sc.own[i].push_back(p);
  }
  for (std::size_t i = 0; i < n; ++i)
    for (const int p : regions[i]) sc.owner_of[static_cast<std::size_t>(p)] = -1;
}

// Alg. 6 at the goal grasp (contact Jacobians in O, the joint torque limits, gravity
// along params.gravity_O): the torque-limited weight, again at mu / friction_safety (the
// safe weight), with unit normal forces, and with params.optimal Alg. 7 over the own
// regions sc.own.
void GoalWeights(const hands::HandModel& hand, const hands::HandWorkspace& ws, const objects::ObjectModel& object,
                 const Eigen::Isometry3d& X_OP, const GraspParams& gp, const PlannerParams& params, std::uint64_t seed,
                 PlannerScratch& sc, PlanResult& out) {
  const auto& shell = object.shell();
  const ContactPoints pts = PointsOf(shell);
  const Eigen::Isometry3d X_PO = X_OP.inverse();
  const Wrench d = GravityDirection(params.gravity_O);
  // One contact per icr finger (its goal point on the tip link), every contact of a
  // closing finger (on the links that touch), each with its own link's Jacobian; joints
  // that carry several contacts share their limits (ShareTorqueLimits).
  sc.finger_contacts.clear();
  sc.contacts.clear();
  std::array<std::span<const int>, kMaxContacts> dofs;
  auto add = [&](const hands::Finger& finger, const Contact& contact, const ContactJacobian& J_P) {
    Require(sc.finger_contacts.size() < static_cast<std::size_t>(kMaxContacts), "hand {}: a grasp of more than {} contacts",
            hand.name(), kMaxContacts);
    FingerContact fc;
    fc.contact = contact;
    fc.J_O = X_OP.linear() * J_P;
    fc.tau_max.resize(static_cast<int>(finger.dofs.size()));
    for (std::size_t k = 0; k < finger.dofs.size(); ++k) {
      const int joint = hand.dof_joints()[static_cast<std::size_t>(finger.dofs[k])];
      fc.tau_max[static_cast<int>(k)] = hand.joints()[static_cast<std::size_t>(joint)].effort;
    }
    dofs[sc.finger_contacts.size()] = finger.dofs;
    sc.finger_contacts.push_back(fc);
    sc.contacts.push_back(contact);
  };
  for (const auto& g : out.goal) {
    const auto& finger = hand.fingers()[static_cast<std::size_t>(g.finger)];
    if (g.method == hands::GraspMethod::kIcr) {
      add(finger, pts.contact(g.point), TipPointJacobian(finger, g.q, X_PO * g.p_O));
      continue;
    }
    for (const ClosingContact& c : g.contact_span())
      add(finger, MakeContact(c.p_O, c.n_O), hands::ChainPointJacobian(finger, g.q, c.step, X_PO * c.p_O));
  }
  const std::size_t n = sc.finger_contacts.size();
  ShareTorqueLimits(sc.finger_contacts, std::span<const std::span<const int>>(dofs.data(), n));
  ShootRayTorqueLimited(sc.finger_contacts, gp, d, params.ray, sc.ray, sc.ray_result);
  out.weight_torque_limited = sc.ray_result.status == RayStatus::kNotForceClosure ? 0.0 : sc.ray_result.t;
  out.weight_safe = out.weight_torque_limited;
  if (params.friction_safety > 1.0) {
    GraspParams safe = gp;
    safe.mu = gp.mu / params.friction_safety;
    ShootRayTorqueLimited(sc.finger_contacts, safe, d, params.ray, sc.ray, sc.ray_result);
    out.weight_safe = sc.ray_result.status == RayStatus::kNotForceClosure ? 0.0 : sc.ray_result.t;
  }
  ShootRayUnitNormal(sc.contacts, gp, d, params.ray, sc.ray, sc.ray_result);
  out.weight_unit_normal = sc.ray_result.status == RayStatus::kNotForceClosure ? 0.0 : sc.ray_result.t;
  // Alg. 7 chooses one point per region: for grasps of icr fingers only (a closing
  // finger's contacts are where it stops, not a region to choose from).
  const bool all_icr = std::all_of(out.goal.begin(), out.goal.end(),
                                   [](const GoalContact& g) { return g.method == hands::GraspMethod::kIcr; });
  if (params.optimal && all_icr) {
    // Alg. 7 over the regions: every point of each (disjoint) region as a candidate with
    // its refined configuration, contact Jacobian and the finger's torque limits.
    sc.candidates.resize(n);
    sc.candidate_views.clear();
    for (std::size_t i = 0; i < n; ++i) {
      const int f = out.fingers[i];
      const auto& finger = hand.fingers()[static_cast<std::size_t>(f)];
      auto& cand = sc.candidates[i];
      cand.clear();
      for (const int point : sc.own[i]) {
        hands::FingerQ q;
        SeededIk(hand, ws, shell, X_PO, f, *FindReachable(sc.reach.fingers[static_cast<std::size_t>(f)], point), params, q);
        const Eigen::Vector3d& p_O = shell.p_O[static_cast<std::size_t>(point)];
        FingerContact fc;
        fc.contact = pts.contact(point);
        fc.J_O = X_OP.linear() * TipPointJacobian(finger, q, X_PO * p_O);
        fc.tau_max = sc.finger_contacts[i].tau_max;
        cand.push_back(fc);
      }
      sc.candidate_views.emplace_back(cand);
    }
    OptimalGraspParams op = params.optimal_params;
    op.seed = seed ^ 0x5851F42D4C957F2Dull;  // a stream of its own, from the plan's seed
    FindOptimalGrasp(sc.candidate_views, gp, d, params.ray, op, sc.optimal, sc.optimal_result);
    out.optimal_computed = true;
    out.weight_optimal = sc.optimal_result.status == RayStatus::kOk ? sc.optimal_result.t : 0.0;
    out.optimal_points.clear();
    for (std::size_t i = 0; i < n; ++i)
      out.optimal_points.push_back(sc.own[i][static_cast<std::size_t>(sc.optimal_result.choice[i])]);
  }
}

}  // namespace

namespace {

// One pose's plan (Alg. 9 for one pose, 3.5): the steps of PlanPose, sharing the pose's
// inputs, its scratch and its result.
class PosePlan {
 public:
  PosePlan(const hands::HandModel& hand, const hands::HandWorkspace& ws, const objects::ObjectModel& object,
           const Eigen::Isometry3d& X_OP, const PlannerParams& params, std::uint64_t seed, PlannerScratch& sc, PlanResult& out)
      : hand_(hand), ws_(ws), object_(object), shell_(object.shell()), pts_(PointsOf(shell_)), X_OP_(X_OP), X_PO_(X_OP.inverse()),
        params_(params), seed_(seed), sc_(sc), out_(out), rng_(seed) {
    gp_ = params.grasp;
    gp_.torque_reference_O = object.mass().com_O;  // thesis 3.2: torques about the CM
  }

  // Alg. 9 line 1 and 3.5.2: the open hand clear of the object, then the reachable sets
  // and the grasp fingers. False with out.status set when the pose ends here.
  bool CollisionAndReach(const ReachabilityIndex& index);
  // The initial grasp (Alg. 10 or Alg. 3). False with out.status set when none is found.
  bool FindInitialGrasp();
  // Alg. 4 and the goal grasp, once per initial pick, until a pick has a sound goal (the
  // next clear force-closure pick with kRandom). False with out.status set when none has.
  bool RegionsAndGoal();
  void Weights() { GoalWeights(hand_, ws_, object_, Shifted(), gp_, params_, seed_, sc_, out_); }
  // The palm pose of the grasp: X_OP, moved by the jaws' centring.
  Eigen::Isometry3d Shifted() const {
    Eigen::Isometry3d X = X_OP_;
    X.translation() += out_.palm_shift_O;
    return X;
  }
  // Whether any grasp finger aims (method icr): then Alg. 10 and Alg. 4 run over those,
  // with the closing fingers' contacts fixed; else the closing contacts are the grasp.
  bool HasIcrFingers() const { return n_ > 0; }
  // A grasp of closing fingers only: force closure, fingers apart, epsilon. False with
  // out.status set when it fails.
  bool ClosingOnly();
  // out.fingers, initial, regions and goal over every grasp finger, ascending, from the
  // icr part and the closing fingers (whatever stage the plan ended at).
  void Merge(bool with_goal);
  // Coupled jaws that both touch centre the object (PlanResult::palm_shift_O): both at
  // the mean of their touching values, the palm moved so that each keeps its contact.
  void CentreCoupledJaws(const ClosingHand& closing_hand);
  // Whether a link of no touching finger (the palm, fingers that do not close) meets the
  // object with the palm moved by palm_shift_O (FCL, as HandCollides).
  bool PalmCollides();

 private:
  void Suggestion() {
    // The suggestion aims fingertips at shell points: hands whose fingers all aim.
    if (params_.suggest && !hand_.has_closing_fingers()) Suggest(hand_, ws_, object_, X_OP_, gp_, params_, sc_, out_);
  }
  // Every closing finger of the grasp clear of icr finger fingers[i] at q (link checks).
  bool ClearOfClosing(std::size_t i, const hands::FingerQ& q) {
    if (!links_) return true;
    for (const std::size_t c : sc_.close_fingers)
      if (FingersTouch(*links_, hand_, out_.fingers[i], q, static_cast<int>(c), out_.closing[c].q, sc_.finger_scratch)) return false;
    return true;
  }
  // Per grasp finger i and reachable point k: the stored configuration refined by IK onto
  // it and, with link checks, whether its closing motion is clear; computed once per pose.
  const PointGoal& Goal(std::size_t i, std::size_t k);
  const PointGoal& GoalAt(std::size_t i, int point) {
    const auto& reach = sc_.reach.fingers[static_cast<std::size_t>(out_.fingers[i])];
    return Goal(i, static_cast<std::size_t>(FindReachable(reach, point) - reach.points.data()));
  }
  // Finger fingers[i] at goal a against finger fingers[j] at goal b.
  bool FingersTouchAt(std::size_t i, const hands::FingerQ& a, std::size_t j, const hands::FingerQ& b) {
    return links_ && FingersTouch(*links_, hand_, out_.fingers[i], a, out_.fingers[j], b, sc_.finger_scratch);
  }
  bool IsForceClosure() { return TipsApartAndForceClosure(hand_, out_.fingers, out_.initial, pts_, gp_, sc_); }
  // A pick whose own configurations are clear: each finger's closing motion clear of the
  // object, no two fingers touching. Its initial grasp is then always a sound goal.
  bool PickIsClear();
  // Alg. 10's next random pick that is force closure (and clear when asked), within
  // min(max_tries, prod |psi_i|) picks over the whole pose.
  bool NextRandomPick(bool clear);
  // Alg. 3: the closest (clear) force-closure grasp by relocation.
  bool ClosestPick(bool& pick_collided);
  // The goal of grasp finger i from its own region sc.own[i]: of its points nearest the
  // centroid, the first with a clear, converged configuration. False if none is clear.
  bool FingerGoal(std::size_t i, GoalContact& g);

  const hands::HandModel& hand_;
  const hands::HandWorkspace& ws_;
  const objects::ObjectModel& object_;
  const objects::PointShell& shell_;
  const ContactPoints pts_;
  const Eigen::Isometry3d X_OP_, X_PO_;
  const PlannerParams& params_;
  const std::uint64_t seed_;
  PlannerScratch& sc_;
  PlanResult& out_;
  GraspParams gp_;
  const FingerCollider* links_ = nullptr;
  std::size_t n_ = 0;  // grasp fingers
  std::mt19937_64 rng_;
  int cap_ = 0;        // Alg. 10's picks: min(max_tries, prod |psi_i|)
  bool union_checked_ = false;
};

bool PosePlan::CollisionAndReach(const ReachabilityIndex& index) {
  const int nf = static_cast<int>(hand_.fingers().size());
  Require(params_.preshape < static_cast<int>(hand_.preshapes().size()), "preshape = {} for hand {}; it has {} (0..{})",
          params_.preshape, hand_.name(), hand_.preshapes().size(), hand_.preshapes().size() - 1);
  out_.preshape = params_.preshape;
  out_.reachable.assign(static_cast<std::size_t>(nf), 0);
  out_.closing.assign(static_cast<std::size_t>(nf), FingerClosing{});
  sc_.fixed.clear();
  sc_.fixed_finger.clear();
  sc_.close_fingers.clear();
  const auto t0 = Clock::now();
  const Eigen::VectorXd& q_open = hand_.preshapes()[static_cast<std::size_t>(params_.preshape)].q;
  const bool collides = params_.check_collision && HandCollides(hand_, q_open, object_, X_OP_, sc_.hand_data);
  const auto tc = Clock::now();
  out_.collision_seconds = Seconds(t0, tc);
  if (collides) {
    out_.status = PlanStatus::kCollision;
    return false;
  }
  bool any_icr = false;
  for (int f = 0; f < nf; ++f) any_icr = any_icr || hand_.fingers()[static_cast<std::size_t>(f)].method == hands::GraspMethod::kIcr;
  if (any_icr) ComputeReachableSets(hand_, ws_, object_, index, X_OP_, gp_.mu, sc_.reach_scratch, sc_.reach);
  // Closing fingers (closing.h): each closes from the preshape until its links touch.
  const ClosingHand* closing_hand = hand_.has_closing_fingers() ? &EnsureClosingHand(hand_, params_.closing, sc_) : nullptr;
  const ClosingObject* closing_object = closing_hand ? &EnsureClosingObject(object_, params_.closing, sc_) : nullptr;
  int grasp_fingers = 0;
  for (int f = 0; f < nf; ++f) {
    const auto fu = static_cast<std::size_t>(f);
    const bool allowed = (params_.fingers >> f & 1u) != 0;
    if (hand_.fingers()[fu].method == hands::GraspMethod::kIcr) {
      out_.reachable[fu] = static_cast<int>(sc_.reach.fingers[fu].points.size());
      if (out_.reachable[fu] > 0 && allowed) {
        out_.fingers.push_back(f);
        ++grasp_fingers;
      }
      continue;
    }
    if (!allowed) continue;
    CloseFinger(*closing_hand, *closing_object, hand_, X_OP_, f, params_.preshape, sc_.closing_scratch, out_.closing[fu]);
  }
  if (closing_hand && out_.fingers.empty()) CentreCoupledJaws(*closing_hand);
  for (int f = 0; f < nf; ++f) {
    const auto fu = static_cast<std::size_t>(f);
    const FingerClosing& c = out_.closing[fu];
    if (hand_.fingers()[fu].method == hands::GraspMethod::kIcr) continue;
    out_.reachable[fu] = c.num_contacts;
    if (c.status != ClosingStatus::kContact) continue;
    sc_.close_fingers.push_back(fu);
    ++grasp_fingers;
    for (const ClosingContact& k : c.contact_span()) {
      sc_.fixed.push_back(MakeContact(k.p_O, k.n_O));
      sc_.fixed_finger.push_back(f);
    }
  }
  out_.reach_seconds = Seconds(tc, Clock::now());
  n_ = out_.fingers.size();
  if (grasp_fingers == 0) {
    out_.status = PlanStatus::kNoReachablePoints;
    return false;
  }
  if (grasp_fingers == 1) {
    out_.status = PlanStatus::kOneFinger;
    Suggestion();
    return false;
  }
  Require(static_cast<int>(out_.fingers.size() + sc_.fixed.size()) <= kMaxContacts,
          "hand {}: {} contacts in one grasp; at most {} (lower [closing] max_contacts)", hand_.name(),
          out_.fingers.size() + sc_.fixed.size(), kMaxContacts);
  links_ = params_.check_goal_collision ? &EnsureFingerCollider(hand_, params_.goal_collision, sc_) : nullptr;
  if (n_ == 0) return true;
  sc_.contacts.resize(n_);
  out_.initial.assign(n_, -1);
  sc_.point_goals.resize(n_);
  if (++sc_.pose_stamp == 0) {  // wrapped: forget every entry once
    for (auto& v : sc_.point_goals) v.clear();
    sc_.pose_stamp = 1;
  }
  for (std::size_t i = 0; i < n_; ++i) {
    const std::size_t points = sc_.reach.fingers[static_cast<std::size_t>(out_.fingers[i])].points.size();
    if (sc_.point_goals[i].size() < points) sc_.point_goals[i].resize(points);
  }
  double combos = 1.0;
  for (const int f : out_.fingers) combos *= out_.reachable[static_cast<std::size_t>(f)];
  cap_ = static_cast<int>(std::min<double>(params_.max_tries, combos));
  return true;
}

bool PosePlan::ClosingOnly() {
  const auto t1 = Clock::now();
  out_.tries = 1;
  L1WrenchSet(sc_.fixed, gp_, sc_.wrenches, sc_.owner);
  const bool fc = TestForceClosure(sc_.wrenches, sc_.fc) == ForceClosure::kForceClosure;
  out_.init_seconds = Seconds(t1, Clock::now());
  if (!fc) {
    out_.status = PlanStatus::kNoInitialFc;
    return false;
  }
  // Centred jaws: the hand has slid by palm_shift_O; its other links must stay clear.
  if (!out_.palm_shift_O.isZero() && PalmCollides()) {
    out_.status = PlanStatus::kGoalCollision;
    out_.goal_failure = FingerCollision::kLinkInObject;
    return false;
  }
  if (links_)
    for (std::size_t a = 0; a < sc_.close_fingers.size(); ++a)
      for (std::size_t b = 0; b < a; ++b) {
        const std::size_t fa = sc_.close_fingers[a], fb = sc_.close_fingers[b];
        if (FingersTouch(*links_, hand_, static_cast<int>(fa), out_.closing[fa].q, static_cast<int>(fb), out_.closing[fb].q,
                         sc_.finger_scratch)) {
          out_.status = PlanStatus::kGoalCollision;
          out_.goal_failure = FingerCollision::kTouchesFinger;
          ++out_.goal_rejections;
          return false;
        }
      }
  // Epsilon of the grasp (the hull of its wrenches); there are no regions to grow.
  const auto t2 = Clock::now();
  ComputeIcr(pts_, {}, gp_, params_.icr, sc_.icr, out_.icr, {}, sc_.fixed);
  out_.icr_seconds = Seconds(t2, Clock::now());
  return true;
}

bool PosePlan::PalmCollides() {
  Eigen::VectorXd q = hand_.preshapes()[static_cast<std::size_t>(params_.preshape)].q;
  std::vector<char> touching(hand_.links().size(), 0);
  for (const std::size_t f : sc_.close_fingers) {
    const auto& finger = hand_.fingers()[f];
    for (std::size_t k = 0; k < finger.dofs.size(); ++k) q[finger.dofs[k]] = out_.closing[f].q[static_cast<Eigen::Index>(k)];
    for (const auto& step : finger.chain)
      if (step.local_dof >= 0 || touching[static_cast<std::size_t>(hand_.joints()[static_cast<std::size_t>(step.joint)].parent_link)])
        touching[static_cast<std::size_t>(hand_.joints()[static_cast<std::size_t>(step.joint)].child_link)] = 1;
  }
  hands::ForwardKinematics(hand_, q, sc_.hand_data);
  const auto geometry = object_.collision_geometry();
  if (!geometry) return false;
  fcl::CollisionObjectd obj(geometry, fcl::Transform3d::Identity());
  fcl::CollisionObjectd obj_obb(object_.obb_collision_geometry(), fcl::Transform3d::Identity());
  const Eigen::Isometry3d X_OP = Shifted();
  fcl::CollisionRequestd request;
  for (std::size_t l = 0; l < hand_.links().size(); ++l) {
    if (touching[l]) continue;
    for (const auto& shape : hand_.links()[l].collisions) {
      if (!shape.fcl_geometry) continue;
      fcl::CollisionObjectd link(shape.fcl_geometry, fcl::Transform3d((X_OP * sc_.hand_data.X_PL[l] * shape.X_LG).matrix()));
      fcl::CollisionResultd result;
      if (fcl::collide(&link, object_.collision_geometry_for(*shape.fcl_geometry) == geometry ? &obj : &obj_obb, request, result) > 0)
        return true;
    }
  }
  return false;
}

void PosePlan::CentreCoupledJaws(const ClosingHand& closing_hand) {
  for (const CoupledJaws& jaws : CoupledJawPairs(closing_hand)) {
    if (!(params_.fingers >> jaws.a & 1u) || !(params_.fingers >> jaws.b & 1u)) continue;
    FingerClosing& A = out_.closing[static_cast<std::size_t>(jaws.a)];
    FingerClosing& B = out_.closing[static_cast<std::size_t>(jaws.b)];
    if (A.status != ClosingStatus::kContact || B.status != ClosingStatus::kContact) continue;
    // The jaws' relative motion is a line along the joint, so each one's first touch on the
    // object is where it meets the object pushed by the other.
    const auto& fa = hand_.fingers()[static_cast<std::size_t>(jaws.a)];
    const double qa = A.q[jaws.k_a], qb = B.q[jaws.k_b], mid = 0.5 * (qa + qb);
    const Eigen::Vector3d u_P =
        hands::ChainPointJacobian(fa, A.q, static_cast<int>(fa.chain.size()) - 1, Eigen::Vector3d::Zero()).col(jaws.k_a);
    out_.palm_shift_O += X_OP_.linear() * (u_P * (qa - mid));
    A.q[jaws.k_a] = mid;
    B.q[jaws.k_b] = mid;
  }
}

void PosePlan::Merge(bool with_goal) {
  if (sc_.close_fingers.empty()) return;  // an icr grasp as it is
  std::vector<int> fingers;
  std::vector<int> initial;
  std::vector<std::vector<int>> regions;
  std::vector<GoalContact> goal;
  const bool have_goal = with_goal && out_.goal.size() == n_;
  std::size_t i = 0, c = 0;
  while (i < n_ || c < sc_.close_fingers.size()) {
    const bool take_icr = c == sc_.close_fingers.size() ||
                          (i < n_ && static_cast<std::size_t>(out_.fingers[i]) < sc_.close_fingers[c]);
    if (take_icr) {
      fingers.push_back(out_.fingers[i]);
      initial.push_back(i < out_.initial.size() ? out_.initial[i] : -1);
      regions.push_back(i < out_.icr.regions.size() ? std::move(out_.icr.regions[i]) : std::vector<int>{});
      if (have_goal) goal.push_back(out_.goal[i]);
      ++i;
      continue;
    }
    const std::size_t f = sc_.close_fingers[c++];
    const FingerClosing& cl = out_.closing[f];
    fingers.push_back(static_cast<int>(f));
    initial.push_back(-1);
    regions.emplace_back();
    if (!have_goal) continue;
    GoalContact g;
    g.finger = static_cast<int>(f);
    g.method = hands::GraspMethod::kClose;
    g.q = cl.q;
    g.p_O = cl.contacts[0].p_O;
    g.n_O = cl.contacts[0].n_O;
    g.link = cl.contacts[0].link;
    g.contacts = cl.contacts;
    g.num_contacts = cl.num_contacts;
    hands::FingertipState st;
    hands::FingertipKinematics(hand_.fingers()[f], cl.q, st);
    g.tip_center_O = Shifted() * st.p_PC;
    goal.push_back(g);
  }
  out_.fingers = std::move(fingers);
  out_.initial = std::move(initial);
  out_.icr.regions = std::move(regions);
  out_.goal = std::move(goal);
}

const PointGoal& PosePlan::Goal(std::size_t i, std::size_t k) {
  PointGoal& pg = sc_.point_goals[i][k];
  if (pg.pose_stamp == sc_.pose_stamp) return pg;
  pg.pose_stamp = sc_.pose_stamp;
  const int f = out_.fingers[i];
  const ReachablePoint& rp = sc_.reach.fingers[static_cast<std::size_t>(f)].points[k];
  pg.ik_error = SeededIk(hand_, ws_, shell_, X_PO_, f, rp, params_, pg.q);
  hands::FingertipState st;
  hands::FingertipKinematics(hand_.fingers()[static_cast<std::size_t>(f)], pg.q, st);
  pg.tip_center_O = X_OP_ * st.p_PC;
  pg.collision = links_ ? CheckClosingMotion(*links_, hand_, object_, X_OP_, f, pg.q, sc_.finger_scratch) : FingerCollision::kClear;
  pg.hit_link = pg.collision == FingerCollision::kClear ? -1 : sc_.finger_scratch.hit_link;
  pg.state = pg.collision == FingerCollision::kClear ? PointGoal::kClear : PointGoal::kCollides;
  return pg;
}

bool PosePlan::PickIsClear() {
  for (std::size_t i = 0; i < n_; ++i)
    if (GoalAt(i, out_.initial[i]).state != PointGoal::kClear || !ClearOfClosing(i, GoalAt(i, out_.initial[i]).q)) return false;
  for (std::size_t i = 0; i < n_; ++i)
    for (std::size_t j = 0; j < i; ++j)
      if (FingersTouchAt(i, GoalAt(i, out_.initial[i]).q, j, GoalAt(j, out_.initial[j]).q)) return false;
  return true;
}

bool PosePlan::NextRandomPick(bool clear) {
  // Once per pose, after kUnionCheckAfter failed picks: when the direction that separated
  // the last one separates every reachable point's wrenches, every later pick fails too,
  // so the picks stop as if all were tried (the same result; most poses without a
  // force-closure pick end here instead of after max_tries tests).
  constexpr int kUnionCheckAfter = 8;
  while (out_.tries < cap_) {
    for (std::size_t i = 0; i < n_; ++i) {
      const auto& reach = sc_.reach.fingers[static_cast<std::size_t>(out_.fingers[i])];
      out_.initial[i] = reach.points[rng_() % reach.points.size()].point;
    }
    ++out_.tries;
    sc_.separation.setZero();
    if (IsForceClosure()) {
      if (!clear || PickIsClear()) return true;
    } else if (!union_checked_ && out_.tries >= kUnionCheckAfter && !sc_.separation.isZero()) {
      union_checked_ = true;
      if (SeparatesEveryPick(out_.fingers, sc_.reach, pts_, gp_, sc_)) {
        out_.tries = cap_;
        return false;
      }
    }
  }
  return false;
}

bool PosePlan::ClosestPick(bool& pick_collided) {
  // Alg. 3: per finger, its reachable points by distance from the open hand's tip link
  // (the workspace's distance field, 3.5.2); the closest ones form C_init. While it is
  // not force closure, one contact at a time is changed to its next-closest points (our
  // simplification of the relocation of [172]), within max_tries tests.
  sc_.order.resize(n_);
  for (std::size_t i = 0; i < n_; ++i) {
    const int f = out_.fingers[i];
    const auto& finger = hand_.fingers()[static_cast<std::size_t>(f)];
    hands::FingertipState st;
    hands::FingertipKinematics(finger, hands::FingerJointValues(finger, hand_.q_open()), st);
    const Eigen::Isometry3d X_TO = (X_OP_ * st.X_PT).inverse();
    const auto& field = ws_.tip_fields[static_cast<std::size_t>(f)];
    auto& order = sc_.order[i];
    order.clear();
    for (const auto& rp : sc_.reach.fingers[static_cast<std::size_t>(f)].points)
      order.push_back({field.Distance(X_TO * shell_.p_O[static_cast<std::size_t>(rp.point)]), rp.point});
    std::sort(order.begin(), order.end());
  }
  sc_.sequence.resize(n_);
  for (std::size_t i = 0; i < n_; ++i) sc_.sequence[i] = i;
  // With link checks the relocation also asks the pick's own configurations to be clear
  // (so its initial grasp is a sound goal): the closest clear force-closure grasp.
  return RelocateUntilForceClosure(out_.initial, sc_.order, sc_.sequence, params_.max_tries, out_.tries, [&] {
    if (!IsForceClosure()) return false;
    if (!links_ || PickIsClear()) return true;
    pick_collided = true;
    return false;
  });
}

bool PosePlan::FindInitialGrasp() {
  const auto t1 = Clock::now();
  bool pick_collided = false;
  // Alg. 10 (random picks, one reachable point per finger, until one is force closure)
  // or Alg. 3.
  const bool found = params_.init == InitialGrasp::kRandom ? NextRandomPick(false) : ClosestPick(pick_collided);
  out_.init_seconds = Seconds(t1, Clock::now());
  if (found) return true;
  out_.status = pick_collided ? PlanStatus::kGoalCollision : PlanStatus::kNoInitialFc;
  out_.initial.clear();
  Suggestion();
  return false;
}

bool PosePlan::FingerGoal(std::size_t i, GoalContact& g) {
  const int f = out_.fingers[i];
  const auto& finger = hand_.fingers()[static_cast<std::size_t>(f)];
  std::vector<int>& own = sc_.own[i];
  if (own.empty()) own.push_back(out_.initial[i]);
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const int p : own) centroid += shell_.p_O[static_cast<std::size_t>(p)];
  centroid /= static_cast<double>(own.size());
  // Candidates by distance to the centroid. A voxel can be reachable in part only, so the
  // nearest point's tip centre may lie just outside the finger's reach: then the next
  // candidates are tried (up to 32), and the first that IK brings within ik_tolerance
  // wins, else the one with the smallest error.
  std::sort(own.begin(), own.end(), [&](int a, int b) {
    const auto da = DistanceKey((shell_.p_O[static_cast<std::size_t>(a)] - centroid).squaredNorm());
    const auto db = DistanceKey((shell_.p_O[static_cast<std::size_t>(b)] - centroid).squaredNorm());
    return da < db || (da == db && a < b);
  });
  constexpr std::size_t kGoalCandidates = 32;
  // Fingertip-fingertip collisions: a candidate whose tip sphere would overlap a goal
  // already placed (earlier fingers) is passed over; only if every candidate collides is
  // the best one kept, and flagged. A candidate whose links collide (with the object on
  // the way or at the goal, or with an earlier finger at its goal) is never kept; it is
  // checked only when it would win.
  auto tips_overlap = [&](const Eigen::Vector3d& tip_O) {
    for (const auto& other : out_.goal) {
      const double rr = finger.radius + hand_.fingers()[static_cast<std::size_t>(other.finger)].radius;
      if ((other.tip_center_O - tip_O).squaredNorm() < rr * rr) return true;
    }
    return false;
  };
  auto links_collide = [&](const PointGoal& pg) {
    if (!links_) return false;
    if (pg.state != PointGoal::kClear) {
      ++out_.goal_rejections;
      return true;
    }
    for (std::size_t j = 0; j < out_.goal.size(); ++j)
      if (FingersTouchAt(i, pg.q, j, out_.goal[j].q)) {
        ++out_.goal_rejections;
        return true;
      }
    if (!ClearOfClosing(i, pg.q)) {
      ++out_.goal_rejections;
      return true;
    }
    return false;
  };
  g.ik_error = std::numeric_limits<double>::infinity();
  bool g_overlaps = true, have = false;
  for (std::size_t c = 0; c < std::min(kGoalCandidates, own.size()); ++c) {
    const int point = own[c];
    const PointGoal& pg = GoalAt(i, point);
    const bool hit = tips_overlap(pg.tip_center_O);
    // Prefer: no overlap, then the smaller IK error.
    if (!((g_overlaps && !hit) || (hit == g_overlaps && pg.ik_error < g.ik_error))) continue;
    if (links_collide(pg)) {
      out_.goal_failure = pg.state != PointGoal::kClear ? pg.collision : FingerCollision::kTouchesFinger;
      out_.goal_failure_finger = f;
      out_.goal_failure_link = pg.state != PointGoal::kClear ? pg.hit_link : -1;
      out_.goal_failure_q = pg.q;
      continue;
    }
    g.finger = f;
    g.point = point;
    g.p_O = shell_.p_O[static_cast<std::size_t>(point)];
    g.n_O = shell_.n_O[static_cast<std::size_t>(point)];
    g.q = pg.q;
    g.ik_error = pg.ik_error;
    g.tip_center_O = pg.tip_center_O;
    g_overlaps = hit;
    have = true;
    if (!g_overlaps && g.ik_error <= params_.ik_tolerance) break;
  }
  g.tip_collision = g_overlaps;
  return have;
}

bool PosePlan::RegionsAndGoal() {
  auto t2 = Clock::now();
  for (;;) {
    // Alg. 4: ICRs restricted to the reachable sets.
    sc_.mask_views.clear();
    for (const int f : out_.fingers) sc_.mask_views.emplace_back(sc_.reach.fingers[static_cast<std::size_t>(f)].mask);
    ComputeIcr(pts_, out_.initial, gp_, params_.icr, sc_.icr, out_.icr, sc_.mask_views, sc_.fixed);
    const auto t3 = Clock::now();
    out_.icr_seconds += Seconds(t2, t3);
    if (out_.icr.status != IcrStatus::kOk) {  // cannot happen for a force-closure pick; kept exact
      out_.status = PlanStatus::kNoInitialFc;
      return false;
    }
    // Goal grasp (end of 3.5.1), from each finger's own part of its region. The goal is
    // checked for force closure. The search-zone test (the default) guarantees it up to
    // Qhull's roundoff; Alg. 2's test (InclusionTest::kThesis) does not: in a map of
    // dlr_hit2_like on the cylinder, 6 of 60 goals of points nearest the centroids were
    // not force closure (the strict test had none). Such a goal is replaced by the
    // initial grasp, which is force closure and reachable. So is a goal with a finger
    // that has no clear candidate near its centroid.
    OwnRegions(shell_, out_.initial, out_.icr.regions, sc_);
    bool goal_found = false;
    for (int attempt = 0; attempt < 2 && !goal_found; ++attempt) {
      if (attempt == 1) {
        out_.goal_is_initial = true;
        for (std::size_t i = 0; i < n_; ++i) sc_.own[i].assign(1, out_.initial[i]);
      }
      out_.goal.clear();
      bool every_finger = true;
      for (std::size_t i = 0; i < n_ && every_finger; ++i) {
        GoalContact g;
        every_finger = FingerGoal(i, g);
        if (every_finger) out_.goal.push_back(g);
      }
      if (!every_finger) continue;  // the initial grasp next, or the next pick
      sc_.goal_points.clear();
      for (const auto& g : out_.goal) sc_.goal_points.push_back(g.point);
      goal_found = attempt == 1 || TipsApartAndForceClosure(hand_, out_.fingers, sc_.goal_points, pts_, gp_, sc_);
    }
    t2 = Clock::now();
    out_.goal_seconds += Seconds(t3, t2);
    if (goal_found) return true;
    // Neither the centroid goals nor the initial grasp: the next pick, which must be clear
    // itself, so that at most two rICRs are computed per pose (kRandom; with kClosest the
    // pose fails).
    out_.goal.clear();
    out_.goal_is_initial = false;
    if (params_.init != InitialGrasp::kRandom || !NextRandomPick(true)) {
      out_.status = PlanStatus::kGoalCollision;
      return false;
    }
    const auto t_pick = Clock::now();
    out_.init_seconds += Seconds(t2, t_pick);
    t2 = t_pick;
  }
}

}  // namespace

// Alg. 9 for one pose: collision, reachable sets, initial grasp, rICRs and goal, weight.
void PlanPose(const hands::HandModel& hand, const hands::HandWorkspace& ws, const objects::ObjectModel& object,
              const ReachabilityIndex& index, const Eigen::Isometry3d& X_OP, const PlannerParams& params,
              std::uint64_t seed, PlannerScratch& sc, PlanResult& out) {
  out = PlanResult{};
  PosePlan plan(hand, ws, object, X_OP, params, seed, sc, out);
  if (!plan.CollisionAndReach(index)) {
    if (out.status != PlanStatus::kCollision) plan.Merge(false);
    return;
  }
  const bool goal = plan.HasIcrFingers() ? plan.FindInitialGrasp() && plan.RegionsAndGoal() : plan.ClosingOnly();
  plan.Merge(goal);
  if (!goal) return;
  const auto t4 = Clock::now();
  plan.Weights();
  out.weight_seconds = Seconds(t4, Clock::now());
  out.status = PlanStatus::kOk;
}

}  // namespace graspmap::pipeline
