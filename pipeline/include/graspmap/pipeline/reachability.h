#pragma once
// Reachable sets psi_i of one hand pose (thesis 3.5.2): the object points each finger can
// touch. A point p with inward normal n is reachable by finger i when the fingertip
// sphere centre c = p - r n lies in a reachable voxel of the finger's workspace (with
// the hand pose applied), and the contact direction n is within
// min(2 atan(mu), pad half-angle) of a pad axis stored at that voxel.
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/workspace.h"
#include "graspmap/objects/object_model.h"

namespace graspmap::pipeline {

// The tables of one hand and object for ComputeReachableSets (built once, shared by the
// threads of a map build; copies share them). Its contents are private
// (pipeline/src/reachability_tables.h).
class ReachabilityIndex {
 public:
  struct Tables;
  ReachabilityIndex();
  explicit ReachabilityIndex(std::shared_ptr<const Tables> tables);
  // Whether the index has no tables and tests every shell point (DirectReachabilityIndex).
  bool direct() const;
  const Tables& tables() const { return *tables_; }

 private:
  std::shared_ptr<const Tables> tables_;
};

// m, the cells of the coarse reachability tables over the shell (map builds use it).
inline constexpr double kReachCellSize = 0.0075;
// mu: the friction coefficient the directional cones are made for. ComputeReachableSets
// with another mu gives the same result, without the cone shortcut.
ReachabilityIndex BuildReachabilityIndex(const hands::HandModel& hand, const hands::HandWorkspace& workspace,
                                         const objects::ObjectModel& object, double cell_size = kReachCellSize,
                                         double mu = 0.5);

// An index without tables, for one or a few poses (graspmap plan): each call tests every
// shell point against the workspace directly (about a millisecond per finger for 18k
// points) with the same results, where building the tables would take a second for a
// 16-DoF hand at 1 mm.
ReachabilityIndex DirectReachabilityIndex(const hands::HandModel& hand);

// A reachable point: its shell index, the workspace cell of its tip centre, and the
// stored pose of that cell whose pad axis is best aligned with n (the IK seed).
struct ReachablePoint {
  int point = -1;
  int cell = -1;
  int pose = -1;
};

// One finger's reachable set psi_i, points ascending.
struct FingerReach {
  std::vector<ReachablePoint> points;
  std::vector<std::uint8_t> mask;  // size of the shell, 1 for reachable points (for rICR growth)
};

// ComputeReachableSets's working buffers (one per thread): no allocation per call once warm.
class ReachabilityScratch {
 public:
  struct Impl;
  ReachabilityScratch();
  ~ReachabilityScratch();
  ReachabilityScratch(ReachabilityScratch&&) noexcept;
  ReachabilityScratch& operator=(ReachabilityScratch&&) noexcept;
  Impl& impl() { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

struct ReachabilityResult {
  std::vector<FingerReach> fingers;  // indexed like HandModel::fingers()
  int candidates_tested = 0;         // points in cells that passed the cell tests (bounding volumes)
  int exact_direction_tests = 0;     // directional checks decided on exact (recomputed) pad axes
};

// X_OP: the palm frame in the object frame. mu sets the directional limit 2 atan(mu).
// Reuses scratch's and out's buffers across calls.
void ComputeReachableSets(const hands::HandModel& hand, const hands::HandWorkspace& workspace,
                          const objects::ObjectModel& object, const ReachabilityIndex& index,
                          const Eigen::Isometry3d& X_OP, double mu, ReachabilityScratch& scratch, ReachabilityResult& out);

}  // namespace graspmap::pipeline
