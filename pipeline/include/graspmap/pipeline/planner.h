#pragma once
// Single-pose planner (thesis 3.5-3.6, Alg. 4, 6 and 10): for one hand pose relative to
// the object, the reachable sets, a random initial force-closure grasp, the reachable
// ICRs, the goal grasp with its joint configuration, and the weight the goal grasp can
// hold within the finger torque limits.
#include <cstdint>
#include <memory>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/kinematics.h"
#include "graspmap/hands/workspace.h"
#include "graspmap/objects/object_model.h"
#include "graspmap/pipeline/closing.h"
#include "graspmap/pipeline/finger_collision.h"
#include "graspmap/pipeline/force_closure.h"
#include "graspmap/pipeline/icr.h"
#include "graspmap/pipeline/optimal_grasp.h"
#include "graspmap/pipeline/ray_shooting.h"
#include "graspmap/pipeline/reachability.h"

namespace graspmap::pipeline {

enum class PlanStatus {
  kOk,
  kCollision,           // the hand at its open configuration intersects the object
  kNoReachablePoints,   // no finger reaches the object
  kOneFinger,           // only one finger reaches it
  kNoInitialFc,         // no force-closure grasp among the random picks (Alg. 10)
  kGoalCollision,       // every goal candidate of some finger collides (finger_collision.h)
};
std::string_view PlanStatusName(PlanStatus status);  // "ok", "collision", ...

enum class InitialGrasp {
  kRandom,   // Alg. 10: random picks (the map pipeline's choice)
  kClosest,  // Alg. 3: per finger the reachable point closest to its open fingertip, then
             // one contact changed at a time until force closure
};

constexpr std::uint32_t kAllFingers = 0xFFFFFFFFu;

struct PlannerParams {
  GraspParams grasp;  // the torque reference is set to the object's CM by the planner
  IcrParams icr;
  RayShootingParams ray;
  InitialGrasp init = InitialGrasp::kRandom;
  int max_tries = 100;  // force-closure tests for the initial grasp (Alg. 10: capped at prod |psi_i|)
  Eigen::Vector3d gravity_O{0.0, 0.0, -1.0};
  double ik_tolerance = 2e-4;  // m, tip centre to target
  int ik_iterations = 30;
  double ik_damping = 1e-3;    // m, damped least squares
  bool check_collision = true;
  // Goal configurations and closing motions checked link by link (finger_collision.h);
  // a candidate that fails gives way to the next one.
  bool check_goal_collision = true;
  FingerColliderParams goal_collision;
  // Alg. 6 once more with mu / friction_safety: the weight the map promises as liftable
  // (PlanResult::weight_safe). Our choice, not the thesis's: Alg. 6's forces lie on the
  // friction cones' edges, and in MuJoCo 15-26 % of the grasps whose max_weight just
  // exceeds the object's weight slip (docs/RESULTS.md, issue 20). 1 skips the second ray.
  double friction_safety = 1.5;
  // Bit f set: finger f may be used (in the grasp and the suggestion). Others are still
  // reported in `reachable` and still collide. Default: every finger.
  std::uint32_t fingers = kAllFingers;
  // Alg. 7 over the goal regions (after the overlap split), each point with its own IK
  // configuration and Jacobian; the seed comes from the plan's seed.
  bool optimal = false;
  OptimalGraspParams optimal_params;
  // Thesis 5.2.2: when no reachable force-closure grasp exists, suggest the closest
  // force-closure grasp over all object points, starting with the thumb (hands whose
  // fingers all aim, method icr, only).
  bool suggest = true;
  // Fingers that close until contact (method close, closing.h): how, and from which of
  // HandModel::preshapes() (its held joints; the open hand is tested for collision there).
  ClosingParams closing;
  int preshape = 0;
};
void Validate(const PlannerParams& params, std::string_view where = "planner parameters");

struct GoalContact {
  int finger = -1;  // index into HandModel::fingers()
  int point = -1;   // shell index
  Eigen::Vector3d p_O = Eigen::Vector3d::Zero();
  Eigen::Vector3d n_O = Eigen::Vector3d::UnitZ();
  hands::FingerQ q;                                   // the finger's independent joints
  Eigen::Vector3d tip_center_O = Eigen::Vector3d::Zero();  // FK of q
  double ik_error = 0.0;  // |tip centre - (p - r n)| after refinement (m)
  bool tip_collision = false;  // its tip sphere overlaps an earlier finger's (no free candidate)
  hands::GraspMethod method = hands::GraspMethod::kIcr;
  int link = -1;  // the link the contact (p_O, n_O) is on: the tip link for icr fingers
  // Closing fingers: every contact of the finger, the first being (p_O, n_O, link); point
  // is -1 (contacts are where the links touch, not shell points). Icr fingers: none.
  std::array<ClosingContact, kMaxClosingContacts> contacts{};
  int num_contacts = 0;
  std::span<const ClosingContact> contact_span() const {
    return {contacts.data(), static_cast<std::size_t>(num_contacts)};
  }
};

// Where the fingers should go when the pose has no reachable force-closure grasp: per
// finger the suggested shell point (reachable or not), and the thumb's "arrow" from its
// tip centre at the open hand to the tip centre that touches its suggested point.
struct Suggestion {
  std::vector<int> points;           // per finger of the hand; -1 for fingers not allowed by PlannerParams::fingers
  std::vector<std::uint8_t> reachable;  // per finger: the suggested point is in psi_i
  int thumb = -1;                    // finger index treated as the thumb
  Eigen::Vector3d thumb_from_O = Eigen::Vector3d::Zero();
  Eigen::Vector3d thumb_to_O = Eigen::Vector3d::Zero();
  int tries = 0;
};

// Why a plan has a suggestion or not (thesis 5.2.2): one is looked for only when the pose
// has no reachable force-closure grasp (one finger, no initial grasp, no clear goal).
enum class SuggestionStatus {
  kNotAsked,         // the plan is ok, nothing is reachable, the hand collides, or suggest is off
  kFound,
  kTooFewFingers,    // fewer than 2 fingers allowed (PlannerParams::fingers), or no shell points
  kNoForceClosure,   // no force-closure grasp over the whole object within max_tries relocations
};
std::string_view SuggestionStatusName(SuggestionStatus status);  // "not_asked", "found", ...

struct PlanResult {
  PlanStatus status = PlanStatus::kNoReachablePoints;
  std::vector<int> reachable;  // |psi_i| per finger
  std::vector<int> fingers;    // the fingers in the grasp: those with reachable points
  std::vector<int> initial;    // Alg. 10's force-closure pick, one shell point per grasp finger
  IcrResult icr;               // rICRs, regions indexed like `fingers`
  std::vector<GoalContact> goal;
  bool goal_is_initial = false;  // the centroid goal was not force closure: the initial grasp is the goal
  double weight_torque_limited = 0.0;  // N along gravity (Alg. 6)
  double weight_unit_normal = 0.0;     // along gravity with normal forces <= 1 (Alg. 5)
  double weight_safe = 0.0;            // Alg. 6 at mu / PlannerParams::friction_safety (N)
  int tries = 0;                        // initial-grasp candidates tested
  int goal_rejections = 0;              // goal candidates passed over for a link collision
  FingerCollision goal_failure = FingerCollision::kClear;  // with kGoalCollision: the last reason
  // ... and where: the finger, the link (-1 when unknown, e.g. fingers touching) and the
  // finger's joints at the rejected candidate (for LinkPenetration).
  int goal_failure_finger = -1, goal_failure_link = -1;
  hands::FingerQ goal_failure_q;
  // With PlannerParams::optimal: Alg. 7's contacts (shell points, per grasp finger) and
  // the weight they hold (N); brute-force checked in the tests.
  SuggestionStatus suggestion_status = SuggestionStatus::kNotAsked;
  Suggestion suggestion;  // set when suggestion_status is kFound
  bool has_suggestion() const { return suggestion_status == SuggestionStatus::kFound; }
  // Per finger of the hand: how each closing finger ended (status kNoContact for icr
  // fingers and fingers outside PlannerParams::fingers), and the preshape used.
  std::vector<FingerClosing> closing;
  int preshape = 0;
  // Coupled jaws (two fingers on one prismatic closing joint, moving against each other)
  // centre the object: the first jaw to touch pushes it until the other touches. The
  // grasp is then the one at the palm pose moved by this (object frame), both jaws at the
  // mean of their touching values (pipeline/README.md, "Closing fingers"). Zero otherwise.
  Eigen::Vector3d palm_shift_O = Eigen::Vector3d::Zero();
  bool optimal_computed = false;
  std::vector<int> optimal_points;
  double weight_optimal = 0.0;
  // Wall time per step (s).
  double collision_seconds = 0.0, reach_seconds = 0.0, init_seconds = 0.0, icr_seconds = 0.0, goal_seconds = 0.0, weight_seconds = 0.0;
};

// One finger on one reachable point of the pose being planned (computed on demand).
struct PointGoal {
  enum State : std::uint8_t { kUnknown, kClear, kCollides };
  State state = kUnknown;
  std::uint32_t pose_stamp = 0;  // the fields hold this pose's values when == PlannerScratch::pose_stamp
  FingerCollision collision = FingerCollision::kClear;
  int hit_link = -1;  // with kCollides: the link that hit the object
  hands::FingerQ q;  // the stored configuration refined by IK onto the point
  double ik_error = 0.0;
  Eigen::Vector3d tip_center_O = Eigen::Vector3d::Zero();
};

// Per-thread buffers.
struct PlannerScratch {
  ReachabilityScratch reach_scratch;
  ReachabilityResult reach;
  ForceClosureScratch fc;
  IcrScratch icr;
  RayShootingScratch ray;
  RayShootingResult ray_result;
  std::vector<Wrench> wrenches;
  std::vector<int> owner;
  Wrench separation = Wrench::Zero();  // the last pick's separating direction (or zero)
  std::vector<Wrench> union_wrenches;  // every reachable point's wrenches, for one pose
  std::vector<Contact> contacts;
  std::vector<FingerContact> finger_contacts;
  std::vector<std::vector<std::uint8_t>> masks;
  std::vector<std::span<const std::uint8_t>> mask_views;
  std::vector<std::vector<std::pair<double, int>>> order;  // Alg. 3: (distance, point) per finger
  std::vector<std::size_t> sequence;  // relocation order of the grasp's fingers
  std::vector<int> all_fingers;       // the suggestion's fingers, thumb first
  std::vector<int> owner_of;           // per shell point, the region that keeps it (-1)
  std::vector<std::vector<int>> own;   // per region, its points after the overlap split
  std::vector<int> goal_points;
  std::vector<std::vector<PointGoal>> point_goals;  // per grasp finger, per reachable point
  std::uint32_t pose_stamp = 0;                     // bumped per pose: no clearing of point_goals
  hands::HandData hand_data;
  std::vector<std::vector<FingerContact>> candidates;  // Alg. 7 regions
  std::vector<std::span<const FingerContact>> candidate_views;
  OptimalGraspScratch optimal;
  OptimalGraspResult optimal_result;
  // Built from the hand on first use (or set by the caller to share one across threads);
  // rebuilt when another hand or other goal_collision parameters are passed.
  std::shared_ptr<const FingerCollider> finger_collider;
  FingerColliderScratch finger_scratch;
  // Closing fingers: built on first use like the finger collider (or set by the caller).
  std::shared_ptr<const ClosingHand> closing_hand;
  std::shared_ptr<const ClosingObject> closing_object;
  ClosingScratch closing_scratch;
  std::vector<Contact> fixed;        // the closing fingers' contacts of the grasp
  std::vector<int> fixed_finger;     // the finger of each
  std::vector<std::size_t> close_fingers;  // the grasp's closing fingers (hand indices)
};

// The scratch's closing models for this hand, object and parameters, built if needed.
const ClosingHand& EnsureClosingHand(const hands::HandModel& hand, const ClosingParams& params, PlannerScratch& scratch);
const ClosingObject& EnsureClosingObject(const objects::ObjectModel& object, const ClosingParams& params,
                                         PlannerScratch& scratch);

// The scratch's finger collider for this hand and these parameters, built if needed.
const FingerCollider& EnsureFingerCollider(const hands::HandModel& hand, const FingerColliderParams& params,
                                           PlannerScratch& scratch);

// X_OP: the palm frame in the object frame. seed: every random choice derives from it
// (the map pipeline passes a hash of the job seed and the pose index).
void PlanPose(const hands::HandModel& hand, const hands::HandWorkspace& workspace, const objects::ObjectModel& object,
              const ReachabilityIndex& index, const Eigen::Isometry3d& X_OP, const PlannerParams& params,
              std::uint64_t seed, PlannerScratch& scratch, PlanResult& out);

// Hand-object collision with the hand at independent joints q (FCL, link collision
// geometry against the object's BVH).
bool HandCollides(const hands::HandModel& hand, const Eigen::VectorXd& q, const objects::ObjectModel& object,
                  const Eigen::Isometry3d& X_OP, hands::HandData& data);

// d p / d q of a point fixed on the tip link, in the palm frame, by central differences
// of the tip link pose (3 x k). The contact point's Jacobian for Alg. 6.
ContactJacobian TipPointJacobian(const hands::Finger& finger, const hands::FingerQ& q, const Eigen::Vector3d& p_P);

// Damped least squares on the finger's joints (within their limits) so that the tip
// centre reaches c_P; returns the remaining distance.
double RefineTipCenter(const hands::HandModel& hand, int finger, const Eigen::Vector3d& c_P, const PlannerParams& params,
                       hands::FingerQ& q);

}  // namespace graspmap::pipeline
