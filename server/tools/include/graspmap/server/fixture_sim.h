#pragma once
// A simulated operator in the protocol of thesis Study 3 (5.6.1), to compare manual and
// assisted hand positioning without people. The operator model is documented in
// server/README.md and seeded: runs are reproducible.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "graspmap/server/engine.h"
#include "graspmap/server/fixture.h"

namespace graspmap::server {

enum class Condition { kManual, kTriggerNear, kTriggerFar };
enum class StartPosition { kEasy, kMedium, kDifficult };
const char* ToString(Condition c);
const char* ToString(StartPosition s);

struct OperatorModel {
  double speed = 0.15;            // m/s, commanded speed far from the aim
  double slow_radius = 0.10;      // m: within this of the aim the operator slows down linearly
  double min_speed_share = 0.2;   // ... to this share of the speed
  double reaction = 0.25;         // s: the operator sees the scene this late
  double update_period = 0.1;     // s: a new command this often
  double position_noise = 0.02;   // m, per axis: misjudged depth and position (a 3D screen)
  double direction_noise_deg = 10.0;  // std of the command's direction error
  double aim_tolerance = 0.02;    // m: manual, the operator triggers once he sees the hand this close to his aim
};

struct StudyParams {
  int repetitions = 2;          // cycles of the three start positions per condition (thesis: 2)
  double time_limit = 20.0;     // s
  // Trigger distances are measured from the hand's grasp centre to the surface: a point
  // ahead of the palm along the approach axis, at the median over the map's grasps of how
  // far ahead of the palm their contacts' centroid lies (where the closing fingers meet).
  double trigger_near = 0.05;   // m from the surface: manual and trigger-when-near
  double trigger_far = 0.13;    // m: trigger-when-far
  double distortion = 0.3;      // |sigma_ij|, i != j (eq. 5.1)
  double collision = 0.005;     // m: palm centre this close to the surface is a collision
  double grasp_angle_deg = 30.0;  // manual: a valid map pose within one voxel and this angle makes the grasp
  double rate_period = 0.05;    // s between RateTargetPose calls (the loop itself runs at fixture.dt)
  double d3 = 0.0;              // interpolation depth; 0: the map's l_hand
  OperatorModel op;
  std::uint64_t seed = 1;
  // The object on a table: the support plane through the bottom of its box (n = +z). The
  // rating skips poses whose hand meets it (a map with /hand), the hand's palm centre
  // within `collision` of it is a collision, and a manual grasp needs a pose clear of it.
  bool table = false;
  // The conditions run (all three by default); each trial is seeded by its place in the
  // full study, so a subset runs the same trials.
  std::vector<Condition> conditions = {Condition::kManual, Condition::kTriggerNear, Condition::kTriggerFar};
};

struct TrialResult {
  Condition condition;
  StartPosition start;
  bool distorted = false;
  bool success = false;
  std::string outcome;  // "grasped", "timeout", "collision", "no graspable pose"
  double time = 0.0;    // s to the trigger (or the limit)
  double path = 0.0;    // m travelled by the hand until then
  int rate_calls = 0;
};

struct ConditionSummary {
  Condition condition;
  bool distorted = false;
  int trials = 0, successes = 0;
  double mean_time = 0.0, mean_path = 0.0;  // over successful trials
};

struct StudyResult {
  Eigen::Vector3d aim_O = Eigen::Vector3d::Zero();  // the operator's aim (palm position)
  bool aim_graspable = false;  // a valid pose there has the start orientation (manual can succeed)
  double tcp_offset = 0.0;     // m, grasp centre ahead of the palm
  // With a table: successful trials whose grasp pose has the hand through it (by the
  // map's sphere cover; always 0 unless the rating lets such a pose through).
  int through_table = 0;
  std::vector<TrialResult> trials;
  std::vector<ConditionSummary> summary;  // (undistorted, distorted) x (manual, near, far)
};

// Rates a target as the server does (in process, or over gRPC).
using Rater = std::function<RateResult(const RateRequest&)>;

// Runs 3 conditions x 2 mappings x repetitions x 3 start positions. The object stands at
// the world origin in its map frame, gravity -z; the operator grasps from +y ("the right
// side"). `map` gives the geometry (mesh, box, valid poses); `rate` the targets.
StudyResult RunStudy(const ServedMap& map, const Rater& rate, const StudyParams& params);

// Calibration of the operator to the thesis's manual condition (Table 5.6 and 5.6.2:
// success 99.1 % in 8.8 s over 0.80 m undistorted, 100 % in 9.4 s over 0.87 m distorted),
// before the assisted conditions are compared: a grid over the operator's position
// misjudgement and speed, manual trials of both mappings only. The error of a grid point
// is the sum over the two mappings of the squared differences from the targets, each over
// its scale: success share and mean time, and the mean path when path_scale > 0. The path
// is off by default: no grid point reaches the thesis's paths with 29-30 successes of 30
// (the longest, 0.68-0.71 m at 1.5 cm and 0.13 m/s, then takes 8.1-8.4 s; docs/RESULTS.md).
struct CalibrationParams {
  double success_undistorted = 0.991, time_undistorted = 8.8, path_undistorted = 0.80;  // share, s, m
  double success_distorted = 1.0, time_distorted = 9.4, path_distorted = 0.87;          // share, s, m
  double success_scale = 0.05, time_scale = 1.0, path_scale = 0.0;                      // share, s, m (0: path off)
  std::vector<double> position_noise = {0.0, 0.0025, 0.005, 0.0075, 0.01, 0.0125, 0.015, 0.02};  // m
  std::vector<double> speed = {0.05, 0.06, 0.07, 0.08, 0.09, 0.10, 0.11, 0.12, 0.13, 0.15};   // m/s
};

struct CalibrationPoint {
  double position_noise = 0.0, speed = 0.0;
  ConditionSummary undistorted, distorted;  // manual
  double error = 0.0;
};

struct Calibration {
  OperatorModel op;                     // the base model with the best grid point's noise and speed
  std::vector<CalibrationPoint> grid;   // every point, in grid order
  std::size_t best = 0;                 // index into grid (the first of equal errors)
};

// Throws Error for an empty grid or a value out of range. `base` gives everything else
// (seed, repetitions, table, the rest of the operator model).
Calibration CalibrateOperator(const ServedMap& map, const StudyParams& base, const CalibrationParams& params);

// Distance from p to the map's stored mesh (brute force over its triangles).
double SurfaceDistance(const ServedMap& map, const Eigen::Vector3d& p_O);

}  // namespace graspmap::server
