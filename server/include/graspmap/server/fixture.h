#pragma once
// The client side of the adaptive virtual fixture (thesis 4.3.2): the velocity mapping
// that runs in the robot's 1 kHz loop. No gRPC and no allocation in here: the loop asks
// the server (RateTargetPose) for targets on its own schedule and offers each reply to
// OfferTarget; FixtureStep turns the operator's velocity into the commanded one.
#include <cstdint>

#include <Eigen/Geometry>

namespace graspmap::server {

// Where the hand is relative to the object (Fig. 4.10), by its distance d from the map's
// centre (the object's CM).
enum class Zone {
  kOuter,          // d > d1 + d2 + d3: alpha = 0
  kInterpolation,  // d1 + d2 < d <= d1 + d2 + d3: alpha and t go from 0 to 1
  kBuffer,         // d1 < d <= d1 + d2: alpha = 1, orientation reached, targets still change
  kAutonomous,     // d <= d1: alpha = 1, the target is fixed
};
const char* ToString(Zone z);

struct FixtureParams {
  double d1 = 0.0;  // inscribed-sphere radius of BB_map (MapInfo.d1)
  double d2 = 0.0;  // circumscribed radius - d1 (MapInfo.d2)
  double d3 = 0.0;  // interpolation zone depth; >= the hand length (MapInfo.l_hand)
  double dt = 1e-3;              // control period (s)
  double arrive_tolerance = 1e-3;  // m: at the target
  double improvement = 0.2;        // a target better by this share replaces the current one
  double drastic_turn_deg = 45.0;  // a v_user turn beyond this since the last target change, too
  std::uint64_t seed = 1;          // the random draw of damped updates
};

// Throws Error naming the field: d1 > 0, d2 >= 0, d3 > 0, dt > 0, ...
void Validate(const FixtureParams& p);

struct FixtureTarget {
  bool valid = false;
  std::uint32_t voxel = 0, orientation = 0;  // the map pose, to ask the server for its rating
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q_W = Eigen::Quaterniond::Identity();
  double lambda = 0.0;
};

struct FixtureState {
  Eigen::Quaterniond q_init_W = Eigen::Quaterniond::Identity();  // the hand's orientation at the start
  FixtureTarget target;
  Eigen::Vector3d v_at_change_W = Eigen::Vector3d::Zero();  // v_user when the target last changed
  double alpha = 0.0;                                       // of the last step
  Zone zone = Zone::kOuter;
  std::uint64_t rng = 0;  // SplitMix64 state
  bool retracting = false;
};

// A fresh state for an approach starting with the hand at orientation q_init_W.
FixtureState StartFixture(const FixtureParams& p, const Eigen::Quaterniond& q_init_W);

struct FixtureInput {
  Eigen::Vector3d p_msr_W = Eigen::Vector3d::Zero();   // hand (palm) position
  Eigen::Vector3d v_user_W = Eigen::Vector3d::Zero();  // the operator's command
  Eigen::Vector3d p_obj_W = Eigen::Vector3d::Zero();   // the map's centre (object CM) in W
};

struct FixtureOutput {
  Eigen::Vector3d v_res_W = Eigen::Vector3d::Zero();  // eq. 4.15
  Eigen::Quaterniond q_cmd_W = Eigen::Quaterniond::Identity();  // eq. 4.19
  double alpha = 0.0, t = 0.0, d = 0.0;
  Zone zone = Zone::kOuter;
  bool at_target = false;
  bool retracting = false;  // v_user points away from the object: the user has control
};

// One control step (no allocation).
// - alpha (eq. 4.17): 1 within d1 + d2; in the interpolation zone
//   (e^-x - e^-1) / (1 - e^-1) with x = (d - d1 - d2) / d3; 0 outside. The printed eq.
//   4.17, min(e^-(d - d1) / d3, 1), would be below 1 in the buffer zone, where Fig. 4.10
//   has alpha = 1, and jump from e^-1 to 0 at the outer border; ours is continuous and
//   keeps the exponential shape.
// - t (eq. 4.18): 1 - x in the interpolation zone (the printed (d - d1 - d2) / d3 runs the
//   wrong way: it would be 1 at the outer border and 0 where the orientation must be
//   reached), 1 within d1 + d2, 0 outside.
// - v_res = (1 - alpha) v_user + alpha |v_user| (p_targ - p_msr) / |p_targ - p_msr|
//   (eq. 4.15, 4.16), never overshooting the target; 0 at the target (the end effector
//   cannot move further towards the object there) unless the user retracts.
// - Retraction (v_user pointing away from the object) gives the user full control.
// - q_cmd = slerp(q_init, q_targ, t) (eq. 4.19); q_init without a target.
void FixtureStep(const FixtureParams& p, const FixtureInput& in, FixtureState& s, FixtureOutput& out);

// Offers a target from a RateTargetPose reply; returns whether it became the target.
// Refused in the autonomous zone and while retracting. Otherwise taken when there is no
// target, in the outer zone, and else with probability 1 - alpha (damped updates, 4.3.2),
// or when it rates `improvement` better than the current target rates now
// (current_lambda from the same reply; < 0: unknown, use the stored rating), or when
// v_user turned by more than drastic_turn_deg since the last change.
bool OfferTarget(const FixtureParams& p, const FixtureTarget& offer, double current_lambda, const Eigen::Vector3d& v_user_W,
                 FixtureState& s);

}  // namespace graspmap::server
