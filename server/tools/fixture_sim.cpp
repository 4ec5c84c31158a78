// A simulated operator in the protocol of thesis Study 3 (5.6.1); the model is described
// in server/README.md.
#include "graspmap/server/fixture_sim.h"

#include <algorithm>
#include <array>
#include <optional>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>

#include "graspmap/core/error.h"
#include "graspmap/core/splitmix.h"
#include "graspmap/store/export.h"

namespace graspmap::server {
namespace {

double AngleBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) { return a.angularDistance(b); }

// Eq. 5.1: unit diagonal, off-diagonals of `share` with signs that push away from the
// object (towards the start's side of each axis), each column normalised so that the
// commanded speed is kept.
Eigen::Matrix3d Distortion(const Eigen::Vector3d& start_minus_object, double share) {
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (i != j) S(i, j) = (start_minus_object[i] >= 0.0 ? 1.0 : -1.0) * share;
  for (int j = 0; j < 3; ++j) S.col(j).normalize();
  return S;
}

struct Geometry {
  std::vector<Eigen::Vector3d> a, b, c;
};

Geometry Triangles(const ServedMap& map) {
  Geometry g;
  const TriangleMesh mesh = store::ObjectMesh(*map.data().object);
  for (const auto& t : mesh.triangles) {
    g.a.push_back(mesh.vertices[static_cast<std::size_t>(t[0])]);
    g.b.push_back(mesh.vertices[static_cast<std::size_t>(t[1])]);
    g.c.push_back(mesh.vertices[static_cast<std::size_t>(t[2])]);
  }
  return g;
}

// Whether p is inside the closed mesh: the parity of crossings of a ray from p
// (Moller-Trumbore; the ray direction is skewed so that it hits no edge of a regular mesh).
bool Inside(const Geometry& g, const Eigen::Vector3d& p) {
  const Eigen::Vector3d dir = Eigen::Vector3d(1.0, 0.000123, 0.000371).normalized();
  int crossings = 0;
  for (std::size_t i = 0; i < g.a.size(); ++i) {
    const Eigen::Vector3d e1 = g.b[i] - g.a[i], e2 = g.c[i] - g.a[i];
    const Eigen::Vector3d h = dir.cross(e2);
    const double det = e1.dot(h);
    if (std::abs(det) < 1e-18) continue;
    const Eigen::Vector3d s = p - g.a[i];
    const double u = s.dot(h) / det;
    if (u < 0.0 || u > 1.0) continue;
    const Eigen::Vector3d q = s.cross(e1);
    const double v = dir.dot(q) / det;
    if (v < 0.0 || u + v > 1.0) continue;
    crossings += e2.dot(q) / det > 0.0;
  }
  return crossings % 2 == 1;
}

// Distance from p to the object: to its surface outside, 0 inside.
double Distance(const Geometry& g, const Eigen::Vector3d& p) {
  if (Inside(g, p)) return 0.0;
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < g.a.size(); ++i) best = std::min(best, (ClosestPointOnTriangle(p, g.a[i], g.b[i], g.c[i]) - p).squaredNorm());
  return std::sqrt(best);
}

// Whether the map has a valid pose in p's voxel within max_angle of q (a manual grasp).
// A valid pose of the voxel at p with about the hand's orientation (and, with a scene,
// its hand clear of it).
bool GraspableHere(const ServedMap& map, const Eigen::Vector3d& p, const Eigen::Quaterniond& q, double max_angle,
                   const LocalScene* scene, WeightScratch& scratch) {
  const auto& d = map.data();
  const std::int64_t v = map.VoxelAt(p);
  if (v < 0) return false;
  for (std::uint32_t row = d.first_pose[static_cast<std::size_t>(v)]; row < d.first_pose[static_cast<std::size_t>(v) + 1]; ++row)
    if (AngleBetween(map.R_OP(d.orientation[row]), q) <= max_angle && !(scene && map.CollidesWithScene(row, *scene, scratch)))
      return true;
  return false;
}


}  // namespace

const char* ToString(Condition c) {
  switch (c) {
    case Condition::kManual: return "manual";
    case Condition::kTriggerNear: return "trigger-when-near";
    case Condition::kTriggerFar: return "trigger-when-far";
  }
  return "?";
}

const char* ToString(StartPosition s) {
  switch (s) {
    case StartPosition::kEasy: return "easy";
    case StartPosition::kMedium: return "medium";
    case StartPosition::kDifficult: return "difficult";
  }
  return "?";
}

Calibration CalibrateOperator(const ServedMap& map, const StudyParams& base, const CalibrationParams& cp) {
  Require(!cp.position_noise.empty() && !cp.speed.empty(), "calibration grid: {} position noises x {} speeds; need at least one of each",
          cp.position_noise.size(), cp.speed.size());
  for (const double n : cp.position_noise)
    Require(std::isfinite(n) && n >= 0.0 && n <= 0.5, "calibration position noise = {}; need 0..0.5 m", n);
  Require(cp.success_scale > 0.0 && cp.time_scale > 0.0 && cp.path_scale >= 0.0, "calibration scales = {}, {}, {}; need > 0, > 0, >= 0",
          cp.success_scale, cp.time_scale, cp.path_scale);
  StudyParams sp = base;
  sp.conditions = {Condition::kManual};
  // Manual trials never rate a target.
  const Rater no_rating = [](const RateRequest&) -> RateResult { Fail("CalibrateOperator: a manual trial asked for a rating"); };
  Calibration out;
  for (const double noise : cp.position_noise)
    for (const double speed : cp.speed) {
      sp.op.position_noise = noise;
      sp.op.speed = speed;
      const StudyResult r = RunStudy(map, no_rating, sp);
      CalibrationPoint c;
      c.position_noise = noise;
      c.speed = speed;
      for (const auto& s : r.summary) (s.distorted ? c.distorted : c.undistorted) = s;
      auto term = [&](const ConditionSummary& s, double success, double time, double path) {
        const double share = s.trials ? static_cast<double>(s.successes) / s.trials : 0.0;
        // No success has no mean time or path: count them as the time limit and no path.
        const double t = s.successes ? s.mean_time : sp.time_limit;
        return std::pow((share - success) / cp.success_scale, 2) + std::pow((t - time) / cp.time_scale, 2) +
               (cp.path_scale > 0.0 ? std::pow((s.mean_path - path) / cp.path_scale, 2) : 0.0);
      };
      c.error = term(c.undistorted, cp.success_undistorted, cp.time_undistorted, cp.path_undistorted) +
                term(c.distorted, cp.success_distorted, cp.time_distorted, cp.path_distorted);
      if (out.grid.empty() || c.error < out.grid[out.best].error) out.best = out.grid.size();
      out.grid.push_back(c);
    }
  out.op = base.op;
  out.op.position_noise = out.grid[out.best].position_noise;
  out.op.speed = out.grid[out.best].speed;
  return out;
}

double SurfaceDistance(const ServedMap& map, const Eigen::Vector3d& p_O) { return Distance(Triangles(map), p_O); }

namespace {

// What every trial of a study shares: the scene, the operator's aim and start orientation,
// the fixture's parameters and the step counts.
struct StudySetup {
  Geometry geometry;
  Eigen::Vector3d cm = Eigen::Vector3d::Zero();
  Eigen::Vector3d aim = Eigen::Vector3d::Zero();
  Eigen::Quaterniond R_init = Eigen::Quaterniond::Identity();
  double tcp = 0.0;
  double grasp_angle = 0.0;
  double table_z = 0.0;
  std::optional<Scene> scene;
  std::optional<LocalScene> local;
  FixtureParams fp;
  int delay_steps = 0, update_steps = 1, rate_steps = 1;
};

// The grasp centre's distance ahead of the palm: the median over the map's grasps of how
// far ahead of the palm, along the approach axis, their contacts' centroid lies.
double GraspCentreOffset(const ServedMap& map) {
  const auto& d = map.data();
  std::vector<double> ahead;
  const auto F = static_cast<std::size_t>(d.num_fingers);
  for (std::size_t row = 0; row < d.num_poses(); ++row) {
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    int n = 0;
    for (std::size_t f = 0; f < F; ++f)
      if (d.finger_mask[row] >> f & 1u) {
        const float* c = &d.contact_p[(row * F + f) * 3];
        centroid += Eigen::Vector3d(c[0], c[1], c[2]);
        ++n;
      }
    if (n == 0) continue;
    const Eigen::Vector3d a = map.R_OP(d.orientation[row]) * map.approach_axis_P();
    ahead.push_back((centroid / n - map.VoxelCenter(d.voxel[row])).dot(a));
  }
  if (ahead.empty()) return 0.0;
  std::nth_element(ahead.begin(), ahead.begin() + static_cast<std::ptrdiff_t>(ahead.size() / 2), ahead.end());
  return std::max(0.0, ahead[ahead.size() / 2]);
}

StudySetup PrepareStudy(const ServedMap& map, const StudyParams& sp, StudyResult& result) {
  Require(sp.repetitions >= 1 && sp.repetitions <= 100, "repetitions = {}; need 1..100", sp.repetitions);
  Require(sp.time_limit > 0.0 && sp.time_limit <= 600.0, "time_limit = {}; need 0..600 s", sp.time_limit);
  Require(sp.op.speed > 0.0 && sp.op.speed <= 2.0, "operator speed = {}; need 0..2 m/s", sp.op.speed);
  const auto& d = map.data();
  StudySetup st;
  st.geometry = Triangles(map);
  st.cm = map.com_O();
  st.grasp_angle = sp.grasp_angle_deg * std::numbers::pi / 180.0;
  // The table: the object frame is the world here (the object at the origin).
  st.table_z = d.object->bbox_min[2];
  if (sp.table) {
    st.scene = Scene{};
    st.scene->planes.push_back({Eigen::Vector3d::UnitZ(), st.table_z});
    st.local = ToObjectFrame(*st.scene, Eigen::Isometry3d::Identity());
  }
  st.tcp = result.tcp_offset = GraspCentreOffset(map);
  // The operator grasps from the right (+y). His aim and the hand's start orientation are
  // those of the map's side grasp from the right: a valid pose with its approach axis
  // within grasp_angle of -y, on the right of the CM, whose voxel is closest to the line
  // through the CM along +y. Without one, a hand facing -y aims 3 cm right of the object's
  // box; manual grasps then cannot succeed (aim_graspable = false).
  const Eigen::Vector3d right = Eigen::Vector3d::UnitY();
  st.R_init = Eigen::Quaterniond::FromTwoVectors(map.approach_axis_P(), -right);
  st.aim = st.cm + right * (d.object->bbox_max[1] - st.cm.y() + 0.03);
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t row = 0; row < d.num_poses(); ++row) {
    const Eigen::Vector3d c = map.VoxelCenter(d.voxel[row]);
    const Eigen::Vector3d a = map.R_OP(d.orientation[row]) * map.approach_axis_P();
    if ((c - st.cm).dot(right) <= 0.0 || a.dot(-right) < std::cos(st.grasp_angle)) continue;
    const Eigen::Vector3d off = (c - st.cm) - (c - st.cm).dot(right) * right;
    const double score = off.norm() - 1e-3 * a.dot(-right);  // ties: the straighter approach
    if (score >= best) continue;
    best = score;
    st.aim = c;
    st.R_init = map.R_OP(d.orientation[row]);
    result.aim_graspable = true;
  }
  result.aim_O = st.aim;
  st.fp.d1 = map.d1();
  st.fp.d2 = map.d2();
  st.fp.d3 = sp.d3 > 0.0 ? sp.d3 : std::max(d.attrs.l_hand, 0.05);
  st.fp.seed = sp.seed;
  Validate(st.fp);
  st.delay_steps = static_cast<int>(std::lround(sp.op.reaction / st.fp.dt));
  st.update_steps = std::max(1, static_cast<int>(std::lround(sp.op.update_period / st.fp.dt)));
  st.rate_steps = std::max(1, static_cast<int>(std::lround(sp.rate_period / st.fp.dt)));
  return st;
}

// The target the engine rated, offered to the fixture.
void OfferRated(const ServedMap& map, const RateResult& rr, const FixtureParams& fp, const Eigen::Vector3d& v_user, FixtureState& fs) {
  const auto& d = map.data();
  FixtureTarget offer;
  offer.valid = true;
  offer.voxel = d.voxel[rr.target.row];
  offer.orientation = d.orientation[rr.target.row];
  offer.p_W = rr.X_WT.translation();
  offer.q_W = Eigen::Quaterniond(rr.X_WT.linear());
  offer.lambda = rr.target.lambda;
  OfferTarget(fp, offer, rr.current ? rr.current->lambda : -1.0, v_user, fs);
}

// One trial: the operator drives the hand from the start towards his aim (eq. 5.1 when
// distorted), assisted by the fixture unless manual, until he triggers, collides or runs
// out of time. `trial_index` seeds its noise.
TrialResult RunTrial(const ServedMap& map, const Rater& rate, const StudyParams& sp, const StudySetup& st, Condition cond,
                     bool distorted, int si, std::uint64_t trial_index, WeightScratch& scratch, int& through_table) {
  static const std::array<Eigen::Vector3d, 3> kStarts = {Eigen::Vector3d(0.0, 0.7, 0.0), Eigen::Vector3d(0.4, 0.6, 0.0),
                                                         Eigen::Vector3d(0.4, 0.6, 0.35)};
  constexpr int kDistanceSteps = 10;  // surface distance every 10 ms
  const auto& d = map.data();
  const double dt = st.fp.dt;
  TrialResult tr;
  tr.condition = cond;
  tr.start = static_cast<StartPosition>(si);
  tr.distorted = distorted;
  std::mt19937_64 rng(sp.seed * kSplitMixGamma + trial_index);
  std::normal_distribution<double> gauss(0.0, 1.0);
  const Eigen::Vector3d start = st.cm + kStarts[static_cast<std::size_t>(si)];
  const Eigen::Matrix3d S = distorted ? Distortion(start - st.cm, sp.distortion) : Eigen::Matrix3d::Identity();
  FixtureParams trial_fp = st.fp;
  trial_fp.seed = sp.seed + trial_index;
  FixtureState fs = StartFixture(trial_fp, st.R_init);
  std::vector<Eigen::Vector3d> history(static_cast<std::size_t>(st.delay_steps + 1), start);
  Eigen::Vector3d p = start, v_cmd = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = st.R_init;
  const double trigger = cond == Condition::kTriggerFar ? sp.trigger_far : sp.trigger_near;
  auto tcp_surface = [&] { return Distance(st.geometry, p + q * map.approach_axis_P() * st.tcp); };
  double surface = Distance(st.geometry, p), tcp_distance = tcp_surface(), allowed_since = -1.0;
  bool near_aim = false, at_target = false;
  const int steps = static_cast<int>(std::lround(sp.time_limit / dt));
  tr.outcome = "timeout";
  tr.time = sp.time_limit;
  for (int k = 0; k < steps; ++k) {
    const double t = k * dt;
    history[static_cast<std::size_t>(k % (st.delay_steps + 1))] = p;
    if (k % st.update_steps == 0) {
      // The operator sees the hand as it was `reaction` ago, misjudged by noise.
      const Eigen::Vector3d seen = history[static_cast<std::size_t>((k + 1) % (st.delay_steps + 1))] +
                                   sp.op.position_noise * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
      // Assisted, once the fixture has taken over (within d1 + d2), the operator pushes
      // towards the object and leaves the final placement to it.
      const bool push = cond != Condition::kManual && (seen - st.cm).norm() <= st.fp.d1 + st.fp.d2;
      const Eigen::Vector3d to_aim = (push ? st.cm : st.aim) - seen;
      near_aim = (st.aim - seen).norm() <= sp.op.aim_tolerance;
      Eigen::Vector3d dir = to_aim.normalized();
      Eigen::Vector3d axis = dir.cross(Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)));
      if (axis.norm() > 1e-9)
        dir = Eigen::AngleAxisd(sp.op.direction_noise_deg * std::numbers::pi / 180.0 * gauss(rng), axis.normalized()) * dir;
      const double share = std::clamp(to_aim.norm() / sp.op.slow_radius, sp.op.min_speed_share, 1.0);
      v_cmd = sp.op.speed * share * dir;
    }
    const Eigen::Vector3d v_user = S * v_cmd;  // eq. 5.1
    Eigen::Vector3d v = v_user;
    if (cond != Condition::kManual) {
      if (k % st.rate_steps == 0) {
        RateRequest rq;
        rq.X_WE.translation() = p;
        rq.X_WE.linear() = q.toRotationMatrix();
        rq.v_user_W = v_user;
        rq.R_init_W = st.R_init;
        if (fs.target.valid) rq.current = std::pair{fs.target.voxel, fs.target.orientation};
        rq.scene = st.scene;
        const RateResult rr = rate(rq);
        ++tr.rate_calls;
        if (rr.reason == RateReason::kTargetFound) OfferRated(map, rr, trial_fp, v_user, fs);
      }
      FixtureInput in;
      in.p_msr_W = p;
      in.v_user_W = v_user;
      in.p_obj_W = st.cm;
      FixtureOutput out;
      FixtureStep(trial_fp, in, fs, out);
      at_target = out.at_target;
      v = out.v_res_W;
      q = out.q_cmd_W;
    }
    p += v * dt;
    tr.path += v.norm() * dt;
    if (k % kDistanceSteps == 0) {
      surface = Distance(st.geometry, p);
      tcp_distance = tcp_surface();
    }
    if (surface < sp.collision || (sp.table && p.z() - st.table_z < sp.collision)) {
      tr.outcome = "collision";
      tr.time = t;
      return tr;
    }
    // The trigger is authorised (the object turns green) with the grasp centre within the
    // trigger distance, and a target when assisted. The operator presses once it has been
    // green for a reaction time; manually, also only once he sees the hand at his aim. At
    // the target (the fixture stops there) the grasp is enabled too, wherever its grasp
    // centre lies.
    const bool allowed = cond == Condition::kManual ? tcp_distance <= trigger && near_aim
                                                    : fs.target.valid && (tcp_distance <= trigger || at_target);
    if (!allowed) {
      allowed_since = -1.0;
    } else if (allowed_since < 0.0) {
      allowed_since = t;
    } else if (t - allowed_since >= sp.op.reaction) {
      tr.time = t;
      // Assisted: the hand moves to the planned target, a valid force-closure pose.
      // Manual: the predefined closing grasps only if the map has a valid pose here with
      // the hand's orientation.
      tr.success = cond != Condition::kManual ||
                   GraspableHere(map, p, q, st.grasp_angle, st.local ? &*st.local : nullptr, scratch);
      tr.outcome = tr.success ? "grasped" : "no graspable pose";
      if (tr.success && st.local && cond != Condition::kManual) {
        const std::int64_t row = FindRow(d, fs.target.voxel, fs.target.orientation);
        if (row < 0 || map.CollidesWithScene(static_cast<std::uint32_t>(row), *st.local, scratch)) ++through_table;
      }
      return tr;
    }
  }
  return tr;
}

// Per (mapping, condition) run: success count, and mean time and path over the successes.
std::vector<ConditionSummary> Summarize(const StudyParams& sp, const std::vector<TrialResult>& trials) {
  std::vector<ConditionSummary> out;
  for (const bool distorted : {false, true})
    for (const Condition cond : sp.conditions) {
      ConditionSummary s;
      s.condition = cond;
      s.distorted = distorted;
      for (const auto& t : trials) {
        if (t.condition != cond || t.distorted != distorted) continue;
        ++s.trials;
        if (!t.success) continue;
        ++s.successes;
        s.mean_time += t.time;
        s.mean_path += t.path;
      }
      if (s.successes > 0) {
        s.mean_time /= s.successes;
        s.mean_path /= s.successes;
      }
      out.push_back(s);
    }
  return out;
}

}  // namespace

StudyResult RunStudy(const ServedMap& map, const Rater& rate, const StudyParams& sp) {
  Require(!sp.conditions.empty(), "a study needs at least one condition");
  StudyResult result;
  const StudySetup st = PrepareStudy(map, sp, result);
  WeightScratch scratch;
  for (const bool distorted : {false, true})
    for (const Condition cond : sp.conditions)
      for (int rep = 0; rep < sp.repetitions; ++rep)
        for (int si = 0; si < 3; ++si) {
          // Each trial's seed depends on its place in the full study only, so that a study
          // of some conditions runs the same trials as the full one.
          const std::uint64_t index =
              ((static_cast<std::uint64_t>(distorted) * 3 + static_cast<std::uint64_t>(cond)) * static_cast<std::uint64_t>(sp.repetitions) +
               static_cast<std::uint64_t>(rep)) * 3 + static_cast<std::uint64_t>(si) + 1;
          result.trials.push_back(RunTrial(map, rate, sp, st, cond, distorted, si, index, scratch, result.through_table));
        }
  result.summary = Summarize(sp, result.trials);
  return result;
}

}  // namespace graspmap::server
