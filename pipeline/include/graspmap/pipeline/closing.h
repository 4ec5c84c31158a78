#pragma once
// Close-until-contact grasps (pipeline/README.md, "Closing fingers"): for fingers whose
// fingertip moves in fewer than three dimensions (grippers, underactuated and few-DoF
// hands; hands/README.md "Grasp methods"), the thesis's rICR aiming (3.5) has no volume to
// aim into. Such a finger starts at the preshape and closes its joints towards their
// closing limits (mimic couplings included) until one of its links first touches the
// object, by conservative advancement (every step shorter than the gap divided by the
// fastest any point of the moving links can move), so that the motion never passes
// through the object. The contacts are where the links touch: fingertip pads, middle
// and proximal links alike. When a link touches, the joints that move it stop and the
// closing joints beyond it go on (a finger wraps), until they too touch or reach their
// limits.
//
// Geometry: the object as dense surface samples (a lattice on every triangle, at most
// sample_spacing apart) in a sphere tree, and each link of a closing finger as a
// distance field in its own frame (exact distances near the surface, lower bounds
// further out). A finger stops when a sample is within stop_distance of a link.
#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/kinematics.h"
#include "graspmap/objects/object_model.h"

namespace graspmap::pipeline {

// Most contact points one closing finger contributes (its patch).
inline constexpr int kMaxClosingContacts = 4;

struct ClosingParams {
  double stop_distance = 2e-4;       // m: a finger stops when a link is within this of the object
  double patch_distance = 5e-4;      // m: further contacts of the finger lie within this of the object ...
  double patch_angle_deg = 5.0;      // ... where the link's surface is within this of its first contact's (a flat pad)
  double patch_separation = 2e-3;    // m: and at least this far from the contacts already taken
  int max_contacts = kMaxClosingContacts;  // per finger, 1..kMaxClosingContacts
  int max_steps = 256;               // advancement steps per finger
  double sample_spacing = 1e-3;      // m: object surface samples
  double field_resolution = 1e-3;    // m: link distance fields
  double field_margin = 8e-3;        // m: around each link's geometry
  // The first phase from each preshape is also precomputed as a swept-time field (cells
  // of this size, palm frame): advancement then tests a sample only from its cell's value on.
  double swept_resolution = 2e-3;    // m
  // false: every phase advances by a best-first search over the whole sample tree per
  // step, with the same stops (the tests' reference) and no swept-time fields to build;
  // true: by one heap of lower bounds per phase (pipeline/README.md, "Closing fingers").
  bool swept_times = true;
};
void Validate(const ClosingParams& params, std::string_view where);

// The object's surface samples and their sphere tree (built once per object).
class ClosingObject {
 public:
  ClosingObject(const objects::ObjectModel& object, const ClosingParams& params);
  ~ClosingObject();
  ClosingObject(ClosingObject&&) noexcept;
  std::size_t num_samples() const;
  double spacing() const;
  // Whether this was built from `object` (its mesh and content) at this sample spacing.
  bool BuiltFrom(const objects::ObjectModel& object, double spacing) const;
  struct Impl;
  const Impl& impl() const { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

// The closing fingers of a hand: per finger the links that move, their distance fields
// and motion bounds (built once per hand).
class ClosingHand {
 public:
  ClosingHand(const hands::HandModel& hand, const ClosingParams& params);
  ~ClosingHand();
  ClosingHand(ClosingHand&&) noexcept;
  const ClosingParams& params() const;
  const std::string& hand_hash() const;
  // Whether this was built from a hand of this content with these field parameters.
  bool BuiltFrom(const hands::HandModel& hand, const ClosingParams& params) const;
  struct Impl;
  const Impl& impl() const { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

struct ClosingContact {
  int link = -1;  // hand link index
  int step = -1;  // its step in the finger's chain (for ChainPointJacobian)
  Eigen::Vector3d p_O = Eigen::Vector3d::Zero();  // on the object's surface
  Eigen::Vector3d n_O = Eigen::Vector3d::UnitZ();  // unit, into the object (from the link towards the point)
  double gap = 0.0;  // m, link to point at the stop
};

enum class ClosingStatus {
  kContact,        // a link touches (the finger may have wrapped: several links touch)
  kNoContact,      // the closing joints reached their limits without touching
  kNoConvergence,  // max_steps ran out before contact or the limits (the finger counts as missing)
};
std::string_view ClosingStatusName(ClosingStatus status);

struct FingerClosing {
  ClosingStatus status = ClosingStatus::kNoContact;
  hands::FingerQ q;  // the finger's joints (Finger::dofs order) where it stopped
  std::array<ClosingContact, kMaxClosingContacts> contacts{};
  int num_contacts = 0;
  int steps = 0;
  std::span<const ClosingContact> contact_span() const {
    return {contacts.data(), static_cast<std::size_t>(num_contacts)};
  }
};

// Per-thread buffers.
struct ClosingScratch {
  std::vector<Eigen::Isometry3d> X_PL;  // chain poses
  std::vector<std::pair<int, double>> stack;
  // The first phase's lower bounds on s: kind -1 a sphere-tree node, else 2 * link slot
  // + 1 for a node of that link, + 0 for a sample.
  struct Bound {
    double s = 0.0;
    int kind = 0;
    int index = 0;
  };
  std::vector<Bound> heap, pending;
  struct Candidate {
    int link_slot = 0;
    int sample = 0;
    double gap = 0.0;
    Eigen::Vector3d n_O = Eigen::Vector3d::Zero();
  };
  std::vector<Candidate> candidates;
};

// Closes finger f of the hand from preshape `preshape` with the palm at X_OP (palm frame in
// the object frame). The finger's other joints (held ones) keep the preshape's values.
void CloseFinger(const ClosingHand& closing_hand, const ClosingObject& closing_object, const hands::HandModel& hand,
                 const Eigen::Isometry3d& X_OP, int f, int preshape, ClosingScratch& scratch, FingerClosing& out);

// Coupled jaws: two closing fingers whose only closing joint is one prismatic joint they
// share, moving them against each other (a parallel gripper's jaws): (finger a, finger b,
// the joint's index in a's and b's dofs).
struct CoupledJaws {
  int a = -1, b = -1;
  int k_a = -1, k_b = -1;
};
const std::vector<CoupledJaws>& CoupledJawPairs(const ClosingHand& closing_hand);

// The largest distance from the palm origin to a point of a closing finger's links over
// every configuration (a bound from the chain's lengths), for culling; 0 for icr fingers.
double ClosingReach(const ClosingHand& closing_hand, int f);

}  // namespace graspmap::pipeline
