#pragma once
// Physics verification of stored grasps (issue 20): the hand and the object as a MuJoCo
// model built from our own models, and a seeded, deterministic protocol that closes the
// fingers on the object, turns gravity on, holds, and then raises a load along gravity
// until the object slips. An independent check of what a map promises: that a stored
// grasp holds its object, and how much it lifts within the joint torque limits (Alg. 6).
//
// Choices the issue leaves open, and why:
// - The hand's base (its palm) is fixed at the stored pose; links that are not below the
//   palm in the tree (a forearm) are fixed where the open hand has them.
// - Links get a nominal mass and inertia (HandModel has no inertials, and with a fixed
//   base under position servos they only shape transients); joints an armature and
//   damping so that the servos are stable at the time step.
// - Servos: position actuators on the independent joints, stiffness kp = effort /
//   servo_deflection, force capped at the joint's torque limit (effort). 0.05 rad, about
//   3 degrees at the full torque, is a stiff impedance controller; at 0.02 rad the Shadow
//   map held 62 % of its liftable grasps instead of 74 % (a fingertip 0.05 mm off its
//   contact lost 1 N there). Prismatic joints (grippers' jaws) use 5 mm. A stiff joint gets
//   the armature that keeps its servo stable at the time step (kp dt^2, when above
//   `armature`): with a 30 N m joint at 0.05 rad the default 0.002 made it oscillate.
//   Its damping is half of critical for kp on that armature (servo_damping_ratio), the
//   same for every hand: a fixed damping left stiff joints ringing at 1 % of critical.
// - Pressing: internal forces in equilibrium (InternalGraspForces: no net wrench, as far
//   inside the friction cones as the geometry allows), scaled so that the largest joint
//   torque is press_torque_fraction of its limit and the largest contact force at most
//   press_weight_factor x the load (the weight, then the load test's force). A servo's
//   target is q_goal + J^T f / kp (it presses with J^T f while the fingertip stays at the
//   contact), plus `squeeze` along the inward normal, so that the contact is made. With grasp_on_contact, halfway through the
//   settle the targets become where the joints stopped plus J^T f / kp, so that what the
//   fingers press with no longer depends on where exactly they met the object; before
//   that, a finger that touches nothing closes on until it does (contact_search). With
//   feed_forward, the servos add J^T f for Alg. 6's forces holding the current load
//   (weight, then the load test's force): a check of the prediction's contact forces in
//   physics, beyond which the servos saturate at their torque limits and the object
//   slips. (Equal squeezes pushed the released object about and lost contacts: 23 of 40
//   held on the default map.)
// - The object is held where it rests while the fingers close (by a weld to the world, as
//   a support or the operator would hold it), then released between them before gravity
//   comes on: the first finger to arrive would otherwise push a free, weightless object
//   away.
// - Mimic joints are MuJoCo joint equalities (value = coeff * master + offset).
// - Each icr finger's fingertip sphere (sidecar) collides too: the planner's contacts are
//   made with it, and a URDF's meshes need not reach it (the Shadow hand's do not). A
//   closing finger's contacts are made with its links' own geometry, which alone collides.
// - Friction does not creep: 5 noslip iterations after each step's solve (MuJoCo's soft
//   contacts otherwise let a steady tangential load slide a pinched object a few mm/s:
//   a gripper's jaws held 33 of 46 liftable grasps on the soup can, 46 of 46 with them;
//   the default map's 79 of 81 are unchanged).
// - Contacts: hand against object only (no self-collision), friction mu of the map (or
//   another, to check a map planned with a friction safety factor), elliptic cones, a
//   20 ms time constant; MuJoCo collides a mesh by its convex hull, so an object whose hull
//   volume exceeds its mesh volume by more than max_hull_excess is split into convex
//   pieces (DecomposeConvex), and refused when their hulls still exceed it. A primitive
//   object collides as MuJoCo's exact cylinder, box, sphere or ellipsoid.
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "graspmap/hands/hand_model.h"
#include "graspmap/objects/object_model.h"
#include "graspmap/pipeline/ray_shooting.h"

namespace graspmap::pipeline {

// An approximate convex decomposition of an object (voxel-based, ours): the bounding box
// split at the middle of its longest side, the piece whose hull leaves the most volume
// outside the object first, until each piece's hull is within max_excess of the object
// inside it (measured on a grid of `grid` cells along the longest side) or max_pieces.
struct DecompositionParams {
  int grid = 48;
  int max_pieces = 48;
  double max_excess = 0.02;
};
struct ConvexDecomposition {
  std::vector<std::vector<Eigen::Vector3d>> pieces;  // hull vertices per piece, object frame
  double excess = 0.0;   // grid volume outside the object inside some piece, over the mesh volume
  double missing = 0.0;  // grid volume inside the object in no piece, over the mesh volume
};
ConvexDecomposition DecomposeConvex(const objects::ObjectModel& object, const DecompositionParams& params = {});

// Internal forces of a grasp (object frame, per contact): no net wrench, each contact
// pressing as far inside its friction cone as equilibrium allows. Our choice (the thesis
// closes its fingers by impedance control and says nothing on the squeeze): the LP
//   max t  over  lambda_ij >= t,  sum_ij lambda_ij = 1,  sum_ij lambda_ij w_ij = 0,
// with w_ij the wrench of cone edge j at contact i (eq. 3.3, normal part 1), puts the same
// least weight t on every edge of every cone. Normal forces sum to 1 N; all zero when
// t <= 0 (not force closure) or the LP fails. Only contact, not J_O or tau_max, is read.
// (The sum of Alg. 6's forces along the +-6 wrench axes, which lie on the cones' edges,
// held 139 of 165 liftable grasps on the default map, without grasp_on_contact; these
// forces with it hold 150.)
std::vector<Eigen::Vector3d> InternalGraspForces(std::span<const FingerContact> contacts, const GraspParams& grasp);

struct PhysicsParams {
  double timestep = 0.004;          // s
  // s, of the contacts' spring-damper (MuJoCo's solref, critically damped). 20 ms is
  // MuJoCo's default. With it the liftable grasps held on the default map are 150, 151
  // and 152 of 165 at 4, 2 and 1 ms steps; 2 steps (8 ms) hold 148, 105 and 119 on the
  // three maps of docs/RESULTS.md where 20 ms holds 150, 108 and 126.
  double contact_time_constant = 0.02;
  double mu = 0.5;                  // Coulomb friction, hand-object
  double torsional_friction = 0.0;  // > 0: soft-finger contacts (condim 4), m
  // A closing finger's link that touches with a patch (several stored contacts) twists
  // against the object with torsional friction mu r (condim 4), r the mean distance of its
  // contacts from their centroid: MuJoCo 2.2 makes one contact per pair of convex shapes,
  // so a flat pad on a mesh object would otherwise turn freely about its one contact, where
  // the map's patch (and a real pad) resists the twist.
  bool patch_torsion = true;
  double link_mass = 0.02;          // kg, nominal per moving link
  double armature = 0.002;          // kg m^2 (or kg) per joint
  double damping = 0.05;            // N m s / rad per joint, at least
  // A servo's joint damping is this fraction of critical for its kp on the joint's
  // armature (and at least `damping`): 2 zeta sqrt(kp I). With `damping` alone a 30 N m
  // joint rang at zeta 0.01 and its finger bounced off the object (SDH held 57 % of its
  // liftable soup-can grasps, 73 % with 0.5; 1.0 held fewer gripper grasps).
  double servo_damping_ratio = 0.5;
  double servo_deflection = 0.05;   // rad, revolute joints: kp = effort / this
  // m, prismatic joints: a gripper's 0.05 m would exceed its stroke, and a target past the
  // joint's limit is clamped, so its jaws could not press with their full force.
  double servo_deflection_prismatic = 0.005;
  double squeeze = 0.0005;          // m: each fingertip's target past its contact, along the inward normal
  double press_torque_fraction = 0.3;  // of the torque limits, the internal forces' largest joint torque
  double press_weight_factor = 2.0;    // > 0: and their largest contact force at most this x the weight
  // The internal forces' cap grows with the load (weight plus the load test's force):
  // press_weight_factor x the load, as a grasp controller squeezes harder under a heavier
  // load. Off, the cap stays at the weight, and a hand whose torque limits predict 100 x
  // the weight holds the load test's steps on Alg. 6's forces alone, which lie on the
  // cones' edges: Barrett's load / max_weight median was 0.12 (docs/RESULTS.md).
  bool press_with_load = true;
  // Model-based grasp force control: the servos also add the torques of Alg. 6's contact
  // forces for the current load (the weight once gravity is on, plus the load test's
  // force), as a hand that knows its object would. Off: the fingers only press and yield.
  bool feed_forward = true;
  // Halfway through the settle, each servo's target becomes where its joint stopped plus
  // the intended torques, as a grasp controller switches from closing to pressing.
  bool grasp_on_contact = true;
  // With grasp_on_contact, before the targets are reset: a finger that touches nothing goes
  // on along its first contact's inward normal at contact_search_speed until it touches,
  // by at most contact_search (m; 0: off), as a hand closes until its fingers meet
  // resistance. The planner stops a closing finger within ClosingParams::stop_distance and
  // the simulated object is its convex pieces, so a finger may stop a fraction of a mm
  // short of the simulated surface.
  double contact_search = 0.002;
  double contact_search_speed = 0.01;  // m/s
  // The joints' limits as MuJoCo limits. Off is a diagnostic: a finger pressed against its
  // limit then holds only by its servo's torque, as Alg. 6 assumes.
  bool joint_limits = true;
  double close_seconds = 0.4;       // open -> goal + squeeze, linearly
  double settle_seconds = 0.2;      // at the target, gravity off (the object held where it rests)
  double release_seconds = 0.1;     // the object released between the fingers, gravity off
  double hold_seconds = 2.0;        // gravity on
  double max_translation = 0.01;    // m: held while the object moves less
  double max_rotation_deg = 10.0;   // and turns less
  // Load test after a successful hold: an extra force along gravity, raised by
  // load_step_fraction of the predicted weight (at least of the object's weight) every
  // load_step_seconds, until the object slips or load_max_factor x the prediction.
  double load_step_fraction = 0.1;
  double load_step_seconds = 0.1;
  double load_max_factor = 3.0;
  // Meshes collide by the hull of their vertices less those within this of it (m): fewer
  // vertices for MuJoCo's support search, a surface within this of the true hull.
  double hull_tolerance = 1e-4;
  double max_hull_excess = 0.05;  // hull volume / mesh volume - 1 accepted for the object (or its pieces)
  DecompositionParams decomposition;  // for an object whose own hull exceeds that
  double gravity = objects::kStandardGravity;  // m/s^2
};
// Throws Error naming the field and value.
void Validate(const PhysicsParams& params, const std::string& where);

// How the object collides in the model: a primitive object as its exact shape (MuJoCo's
// cylinder, box, sphere or ellipsoid: analytic support points, a sixth less time per step
// than the 256-sided cylinder's hull on the default map), else its mesh's hull (1 piece)
// or convex pieces, and the grid volume outside the object they cover, over its volume.
struct ObjectCollision {
  objects::PrimitiveKind primitive = objects::PrimitiveKind::kNone;
  int pieces = 1;
  double excess = 0.0;
};
// "cylinder", "box", "sphere", "ellipsoid"; "mesh hull" or "convex pieces" otherwise.
std::string Describe(const ObjectCollision& collision);
// The MJCF text of the hand at palm pose X_OP (object frame = world) and the object free
// at rest. Throws Error naming the hand or object when a shape cannot be expressed.
std::string BuildGraspMjcf(const hands::HandModel& hand, const objects::ObjectModel& object, const Eigen::Isometry3d& X_OP,
                           const PhysicsParams& params, ObjectCollision* collision = nullptr);

// The object's convex-hull volume over its mesh volume, minus 1.
double HullExcess(const objects::ObjectModel& object);

enum class SimOutcome {
  kHeld,            // moved and turned less than the limits over the hold
  kDropped,         // moved or turned more
  kUnstable,        // the simulation diverged (NaN or a warning)
};
const char* ToString(SimOutcome outcome);

struct GraspSimResult {
  SimOutcome outcome = SimOutcome::kDropped;
  double close_translation = 0.0;  // m, the object's motion from release to gravity on
  double translation = 0.0;        // m, over the hold (from the pose when gravity came on)
  double rotation_deg = 0.0;
  int contacts = 0;                // hand-object contacts when gravity came on
  double load_N = 0.0;             // simulated maximum load along gravity (weight + extra force); 0 if not held
  bool load_capped = false;        // held up to load_max_factor x the prediction
  double seconds = 0.0;            // wall time of the simulation
  double contact_search = 0.0;     // m, the farthest a finger went on past its plan to touch
};

// One contact of a stored grasp: the finger and the point and inward normal (object frame),
// and the hand link it is on (-1: the finger's tip link). A closing finger may have several.
struct SimContact {
  int finger = -1;
  Eigen::Vector3d p_O = Eigen::Vector3d::Zero(), n_O = Eigen::Vector3d::UnitZ();
  int link = -1;
};

// A compiled model of one hand and object (MuJoCo's mjModel and mjData), reused for every
// grasp: the palm's pose is set per run. The hand must outlive it.
class GraspSim {
 public:
  GraspSim(const hands::HandModel& hand, const objects::ObjectModel& object, const PhysicsParams& params);
  ~GraspSim();
  GraspSim(const GraspSim&) = delete;
  GraspSim& operator=(const GraspSim&) = delete;

  // Runs the protocol with the palm at X_OP, from q_open to q_goal, the grasp's contacts
  // (object frame), gravity along gravity_O (object frame); predicted_N scales the load
  // test's steps (the stored max_weight). grasp and ray are the map's Alg. 6 parameters.
  GraspSimResult Run(const Eigen::Isometry3d& X_OP, const Eigen::VectorXd& q_open, const Eigen::VectorXd& q_goal,
                     std::span<const SimContact> contacts, const GraspParams& grasp, const RayShootingParams& ray,
                     const Eigen::Vector3d& gravity_O, double predicted_N);
  const std::string& mjcf() const { return mjcf_; }
  const ObjectCollision& object_collision() const { return collision_; }

 private:
  struct Impl;
  Impl* impl_ = nullptr;
  std::string mjcf_;
  ObjectCollision collision_;
};

}  // namespace graspmap::pipeline
