// A simulated operator in the protocol of thesis Study 3 (5.6.1); the model is described
// in server/README.md.
#include "graspmap/server/fixture_sim.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>

#include "graspmap/core/error.h"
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

double SurfaceDistance(const ServedMap& map, const Eigen::Vector3d& p_O) { return Distance(Triangles(map), p_O); }

StudyResult RunStudy(const ServedMap& map, const Rater& rate, const StudyParams& sp) {
  Require(sp.repetitions >= 1 && sp.repetitions <= 100, "repetitions = {}; need 1..100", sp.repetitions);
  Require(sp.time_limit > 0.0 && sp.time_limit <= 600.0, "time_limit = {}; need 0..600 s", sp.time_limit);
  const Geometry geometry = Triangles(map);
  const auto& d = map.data();
  const Eigen::Vector3d cm = map.com_O();
  const Eigen::Vector3d right = Eigen::Vector3d::UnitY();
  const double grasp_angle = sp.grasp_angle_deg * std::numbers::pi / 180.0;
  StudyResult result;
  // The table: the object frame is the world here (the object at the origin).
  const double table_z = d.object->bbox_min[2];
  std::optional<Scene> scene;
  if (sp.table) {
    scene = Scene{};
    scene->planes.push_back({Eigen::Vector3d::UnitZ(), table_z});
  }
  const std::optional<LocalScene> local = scene ? std::optional(ToObjectFrame(*scene, Eigen::Isometry3d::Identity())) : std::nullopt;
  WeightScratch scratch;
  {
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
    if (!ahead.empty()) {
      std::nth_element(ahead.begin(), ahead.begin() + static_cast<std::ptrdiff_t>(ahead.size() / 2), ahead.end());
      result.tcp_offset = std::max(0.0, ahead[ahead.size() / 2]);
    }
  }
  const double tcp = result.tcp_offset;
  // The operator grasps from the right (+y). His aim and the hand's start orientation are
  // those of the map's side grasp from the right: a valid pose with its approach axis
  // within grasp_angle of -y, on the right of the CM, whose voxel is closest to the line
  // through the CM along +y. Without one, a hand facing -y aims 3 cm right of the object's
  // box; manual grasps then cannot succeed (aim_graspable = false).
  Eigen::Quaterniond R_init = Eigen::Quaterniond::FromTwoVectors(map.approach_axis_P(), -right);
  Eigen::Vector3d aim = cm + right * (d.object->bbox_max[1] - cm.y() + 0.03);
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t row = 0; row < d.num_poses(); ++row) {
    const Eigen::Vector3d c = map.VoxelCenter(d.voxel[row]);
    const Eigen::Vector3d a = map.R_OP(d.orientation[row]) * map.approach_axis_P();
    if ((c - cm).dot(right) <= 0.0 || a.dot(-right) < std::cos(grasp_angle)) continue;
    const Eigen::Vector3d off = (c - cm) - (c - cm).dot(right) * right;
    const double score = off.norm() - 1e-3 * a.dot(-right);  // ties: the straighter approach
    if (score >= best) continue;
    best = score;
    aim = c;
    R_init = map.R_OP(d.orientation[row]);
    result.aim_graspable = true;
  }
  result.aim_O = aim;
  FixtureParams fp;
  fp.d1 = map.d1();
  fp.d2 = map.d2();
  fp.d3 = sp.d3 > 0.0 ? sp.d3 : std::max(d.attrs.l_hand, 0.05);
  fp.seed = sp.seed;
  Validate(fp);
  const double dt = fp.dt;
  const std::array<Eigen::Vector3d, 3> starts = {Eigen::Vector3d(0.0, 0.7, 0.0), Eigen::Vector3d(0.4, 0.6, 0.0),
                                                 Eigen::Vector3d(0.4, 0.6, 0.35)};
  const int delay_steps = static_cast<int>(std::lround(sp.op.reaction / dt));
  const int update_steps = std::max(1, static_cast<int>(std::lround(sp.op.update_period / dt)));
  const int rate_steps = std::max(1, static_cast<int>(std::lround(sp.rate_period / dt)));
  constexpr int kDistanceSteps = 10;  // surface distance every 10 ms
  std::uint64_t trial_index = 0;
  for (const bool distorted : {false, true})
    for (const Condition cond : {Condition::kManual, Condition::kTriggerNear, Condition::kTriggerFar})
      for (int rep = 0; rep < sp.repetitions; ++rep)
        for (int si = 0; si < 3; ++si) {
          TrialResult tr;
          tr.condition = cond;
          tr.start = static_cast<StartPosition>(si);
          tr.distorted = distorted;
          std::mt19937_64 rng(sp.seed * 0x9e3779b97f4a7c15ULL + ++trial_index);
          std::normal_distribution<double> gauss(0.0, 1.0);
          const Eigen::Vector3d start = cm + starts[static_cast<std::size_t>(si)];
          const Eigen::Matrix3d S = distorted ? Distortion(start - cm, sp.distortion) : Eigen::Matrix3d::Identity();
          FixtureParams trial_fp = fp;
          trial_fp.seed = sp.seed + trial_index;
          FixtureState fs = StartFixture(trial_fp, R_init);
          std::vector<Eigen::Vector3d> history(static_cast<std::size_t>(delay_steps + 1), start);
          Eigen::Vector3d p = start, v_cmd = Eigen::Vector3d::Zero();
          Eigen::Quaterniond q = R_init;
          const double trigger = cond == Condition::kTriggerFar ? sp.trigger_far : sp.trigger_near;
          auto tcp_surface = [&] { return Distance(geometry, p + q * map.approach_axis_P() * tcp); };
          double surface = Distance(geometry, p), tcp_distance = tcp_surface(), allowed_since = -1.0;
          bool near_aim = false, at_target = false;
          const int steps = static_cast<int>(std::lround(sp.time_limit / dt));
          tr.outcome = "timeout";
          for (int k = 0; k < steps; ++k) {
            const double t = k * dt;
            history[static_cast<std::size_t>(k % (delay_steps + 1))] = p;
            if (k % update_steps == 0) {
              // The operator sees the hand as it was `reaction` ago, misjudged by noise.
              const Eigen::Vector3d seen = history[static_cast<std::size_t>((k + 1) % (delay_steps + 1))] +
                                           sp.op.position_noise * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
              // Assisted, once the fixture has taken over (within d1 + d2), the operator
              // pushes towards the object and leaves the final placement to it.
              const bool push = cond != Condition::kManual && (seen - cm).norm() <= fp.d1 + fp.d2;
              const Eigen::Vector3d to_aim = (push ? cm : aim) - seen;
              near_aim = (aim - seen).norm() <= sp.op.aim_tolerance;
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
              if (k % rate_steps == 0) {
                RateRequest rq;
                rq.X_WE.translation() = p;
                rq.X_WE.linear() = q.toRotationMatrix();
                rq.v_user_W = v_user;
                rq.R_init_W = R_init;
                if (fs.target.valid) rq.current = std::pair{fs.target.voxel, fs.target.orientation};
                rq.scene = scene;
                const RateResult rr = rate(rq);
                ++tr.rate_calls;
                if (rr.reason == RateReason::kTargetFound) {
                  FixtureTarget offer;
                  offer.valid = true;
                  offer.voxel = d.voxel[rr.target.row];
                  offer.orientation = d.orientation[rr.target.row];
                  offer.p_W = rr.X_WT.translation();
                  offer.q_W = Eigen::Quaterniond(rr.X_WT.linear());
                  offer.lambda = rr.target.lambda;
                  OfferTarget(trial_fp, offer, rr.current ? rr.current->lambda : -1.0, v_user, fs);
                }
              }
              FixtureInput in;
              in.p_msr_W = p;
              in.v_user_W = v_user;
              in.p_obj_W = cm;
              FixtureOutput out;
              FixtureStep(trial_fp, in, fs, out);
              at_target = out.at_target;
              v = out.v_res_W;
              q = out.q_cmd_W;
            }
            p += v * dt;
            tr.path += v.norm() * dt;
            if (k % kDistanceSteps == 0) {
              surface = Distance(geometry, p);
              tcp_distance = tcp_surface();
            }
            if (surface < sp.collision || (sp.table && p.z() - table_z < sp.collision)) {
              tr.outcome = "collision";
              tr.time = t;
              break;
            }
            // The trigger is authorised (the object turns green) with the grasp centre within
            // the trigger distance, and a target when assisted. The operator presses once it
            // has been green for a reaction time; manually, also only once he sees the hand
            // at his aim.
            // At the target (the fixture stops there) the grasp is enabled too, wherever its
            // grasp centre lies.
            const bool allowed = cond == Condition::kManual ? tcp_distance <= trigger && near_aim
                                                            : fs.target.valid && (tcp_distance <= trigger || at_target);
            if (!allowed) {
              allowed_since = -1.0;
            } else if (allowed_since < 0.0) {
              allowed_since = t;
            } else if (t - allowed_since >= sp.op.reaction) {
              tr.time = t;
              // Assisted: the hand moves to the planned target, a valid force-closure pose.
              // Manual: the predefined closing grasps only if the map has a valid pose here
              // with the hand's orientation.
              tr.success = cond != Condition::kManual || GraspableHere(map, p, q, grasp_angle, local ? &*local : nullptr, scratch);
              tr.outcome = tr.success ? "grasped" : "no graspable pose";
              if (tr.success && local && cond != Condition::kManual) {
                const std::int64_t row = FindRow(d, fs.target.voxel, fs.target.orientation);
                if (row < 0 || map.CollidesWithScene(static_cast<std::uint32_t>(row), *local, scratch)) ++result.through_table;
              }
              break;
            }
          }
          if (tr.outcome == "timeout") tr.time = sp.time_limit;
          result.trials.push_back(tr);
        }
  for (const bool distorted : {false, true})
    for (const Condition cond : {Condition::kManual, Condition::kTriggerNear, Condition::kTriggerFar}) {
      ConditionSummary s;
      s.condition = cond;
      s.distorted = distorted;
      for (const auto& t : result.trials) {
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
      result.summary.push_back(s);
    }
  return result;
}

}  // namespace graspmap::server
