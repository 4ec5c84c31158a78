#pragma once
// Finger workspaces (thesis 3.4.2): per finger, a voxmap of reachable fingertip sphere
// centres in the palm frame. Each reachable voxel keeps one or several poses: a joint
// configuration and the pad axis it gives, for the directional check theta <= 2 atan(mu)
// of 3.5.2 and as the IK seed of the goal grasp. Around each fingertip a distance field
// to the tip link (3.5.2, last paragraph) serves the closest-point queries of Alg. 3.
#include <array>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "graspmap/hands/hand_model.h"

namespace graspmap::hands {

struct WorkspaceParams {
  double resolution = 0.001;  // voxel edge (m)
  // Joint space is sampled with the low-discrepancy R-sequence in rounds that double the
  // sample count, until one round adds fewer than this share of new voxels.
  double convergence_tolerance = 0.005;
  std::uint64_t initial_samples = 1u << 16;
  std::uint64_t max_samples = 1u << 26;  // per finger
  std::uint64_t fixed_samples = 0;       // > 0: exactly this many samples, no rounds
  int max_poses_per_voxel = 4;           // distinct pad axes kept per voxel
  double pose_merge_angle_deg = 15.0;    // pad axes closer than this share one pose
  double distance_field_resolution = 0.002;
  double distance_field_margin = 0.03;   // beyond the tip link's bounds (m)
};

// Throws Error naming the field and value when a parameter is out of range.
void Validate(const WorkspaceParams& params);

struct VoxelPose {
  std::array<float, kMaxFingerDofs> q{};  // finger joint values, Finger::dofs order
  std::array<float, 3> pad_axis_P{};      // unit pad axis at that configuration
};

class FingerWorkspace {
 public:
  double resolution() const { return resolution_; }
  // Voxel (i, j, k) of the global lattice spans [i r, (i+1) r) on each axis.
  const Eigen::Vector3i& min_index() const { return min_index_; }
  const Eigen::Vector3i& dims() const { return dims_; }
  int num_reachable() const { return static_cast<int>(cell_voxel_.size()); }
  std::int64_t num_grid_voxels() const { return static_cast<std::int64_t>(dims_.prod()); }
  std::size_t num_poses() const { return poses_.size(); }
  std::size_t bytes() const;

  // Reachable cell of the voxel holding p_PC, or -1.
  int FindCell(const Eigen::Vector3d& p_PC) const {
    const Eigen::Vector3i v = (p_PC / resolution_).array().floor().cast<int>().matrix() - min_index_;
    if ((v.array() < 0).any() || (v.array() >= dims_.array()).any()) return -1;
    return cell_of_voxel_[static_cast<std::size_t>((static_cast<std::int64_t>(v.x()) * dims_.y() + v.y()) * dims_.z() + v.z())];
  }
  std::span<const VoxelPose> Poses(int cell) const {
    return {poses_.data() + pose_begin_[static_cast<std::size_t>(cell)],
            poses_.data() + pose_begin_[static_cast<std::size_t>(cell) + 1]};
  }
  // Centre of a reachable cell, palm frame.
  Eigen::Vector3d CellCenter(int cell) const;

  // Build statistics.
  std::uint64_t samples = 0;
  int rounds = 0;
  double last_round_growth = 0.0;  // share of voxels the last round added

 private:
  friend class WorkspaceBuilder;
  friend class WorkspaceIo;
  double resolution_ = 0.0;
  Eigen::Vector3i min_index_ = Eigen::Vector3i::Zero();
  Eigen::Vector3i dims_ = Eigen::Vector3i::Zero();
  std::vector<std::int32_t> cell_of_voxel_;  // dense over the grid, -1 if unreachable
  std::vector<std::int32_t> cell_voxel_;     // grid-linear voxel of each cell
  std::vector<std::uint32_t> pose_begin_;    // num_reachable + 1
  std::vector<VoxelPose> poses_;
};

// Unsigned distance to the tip link's collision geometry united with the fingertip
// sphere, sampled in the tip link frame T; 0 inside.
class TipDistanceField {
 public:
  // Trilinear interpolation inside the grid; outside it the sphere distance is exact
  // enough (the margin exceeds every query that matters) and is returned instead.
  double Distance(const Eigen::Vector3d& p_T) const;
  const Eigen::Vector3d& origin_T() const { return origin_T_; }
  const Eigen::Vector3i& dims() const { return dims_; }
  double resolution() const { return resolution_; }
  std::size_t bytes() const { return values_.size() * sizeof(float); }

 private:
  friend class WorkspaceBuilder;
  friend class WorkspaceIo;
  Eigen::Vector3d origin_T_ = Eigen::Vector3d::Zero();  // position of grid sample (0,0,0)
  Eigen::Vector3i dims_ = Eigen::Vector3i::Zero();
  double resolution_ = 0.0;
  Eigen::Vector3d sphere_center_T_ = Eigen::Vector3d::Zero();
  double sphere_radius_ = 0.0;
  std::vector<float> values_;
};

struct HandWorkspace {
  std::string hand_name;
  std::string hand_hash;
  WorkspaceParams params;
  std::vector<FingerWorkspace> fingers;  // indexed like HandModel::fingers()
  std::vector<TipDistanceField> tip_fields;
  double build_seconds = 0.0;
  std::size_t bytes() const;
};

HandWorkspace BuildWorkspace(const HandModel& model, const WorkspaceParams& params);
// One finger's voxmap and distance field (BuildWorkspace runs these for every finger).
FingerWorkspace BuildFingerWorkspace(const HandModel& model, int finger, const WorkspaceParams& params);
TipDistanceField BuildTipDistanceField(const HandModel& model, int finger, const WorkspaceParams& params);

enum class CacheOutcome { kHit, kBuiltMissing, kRebuiltStale, kBuiltNoCache };
struct CachedWorkspace {
  HandWorkspace workspace;
  CacheOutcome outcome = CacheOutcome::kBuiltNoCache;
  std::filesystem::path file;
};

// Cache file for this hand and these parameters (keyed by the hand's content hash).
std::filesystem::path WorkspaceCachePath(const HandModel& model, const WorkspaceParams& params,
                                         const std::filesystem::path& cache_dir);
// Loads the cached workspace, or builds and stores it. A file whose recorded hand hash
// differs is rebuilt (never used); a file that cannot be read throws Error naming it.
CachedWorkspace LoadOrBuildWorkspace(const HandModel& model, const WorkspaceParams& params,
                                     const std::filesystem::path& cache_dir, bool force_rebuild = false);
void SaveWorkspace(const HandWorkspace& workspace, const std::filesystem::path& file);
HandWorkspace LoadWorkspace(const std::filesystem::path& file);

}  // namespace graspmap::hands
