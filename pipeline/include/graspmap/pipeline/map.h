#pragma once
// The graspability map (thesis 4.2): hand-pose sampling (Alg. 8, eq. 4.2-4.6), the map
// computation over every potential pose (Alg. 9 with Alg. 10), and the nearest valid
// voxel of every voxel (4.3.3).
#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "graspmap/core/map_stats.h"
#include "graspmap/core/voxel_grid.h"
#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/workspace.h"
#include "graspmap/objects/object_model.h"
#include "graspmap/pipeline/planner.h"

namespace graspmap::pipeline {

// The voxel grid of eq. 4.2-4.6. n is odd on every axis so that the object's CM is the
// centre of the middle voxel. p_min is the lower corner of voxel 0 (object frame); eq. 4.4
// as printed gives the centre of voxel 0 relative to the CM, which is p_min + r/2 - CM.
using MapGrid = graspmap::VoxelGrid;  // core/voxel_grid.h (eq. 4.5-4.6)

// Eq. 4.2-4.4: l_map = bbox extent + 2 l_hand, n = ceil(l_map / r) + 1, made odd.
MapGrid MakeMapGrid(const Eigen::AlignedBox3d& object_bbox_O, const Eigen::Vector3d& com_O, double l_hand,
                    double resolution);

// Alg. 8 lines 4-7: k_z approach directions on a latitude/longitude grid, (k_z - 2) / 12
// latitude rings of 12 longitudes plus the two poles, and k_xy rolls about each. The hand's
// approach axis is turned onto the direction; the hand's x axis then lies along the
// direction's latitude tangent (e_theta, e_phi, e_r form the frame), rolled by
// 2 pi k / k_xy. Orientation o = direction * k_xy + roll; R_OP per orientation.
std::vector<Eigen::Matrix3d> MapOrientations(const Eigen::Vector3d& approach_axis_P, int k_z, int k_xy);

// The largest distance from the palm origin to a fingertip surface point over the
// finger workspaces (max |c| + r), the thesis's l_hand.
double HandLength(const hands::HandModel& hand, const hands::HandWorkspace& workspace);

struct MapParams {
  double resolution = 0.02;  // r (m)
  int k_z = 122;             // approach directions: 12 * rings + 2
  int k_xy = 12;             // rolls per direction
  double l_hand = 0.0;       // 0: HandLength of the hand
  std::uint64_t seed = 1;    // pose seeds derive from (seed, pose index)
  PlannerParams planner;     // max_tries, mu, cone edges, alpha, ...
  // Skip poses that provably reach nothing and touch nothing (far voxels; orientations
  // whose hand and workspace boxes miss the object). Changes no result (tested).
  bool cull = true;
};
void Validate(const MapParams& params, std::string_view where = "map parameters");

// Further contacts a closing finger may store besides its first (its patch).
inline constexpr int kMapPatchContacts = kMaxClosingContacts - 1;

// One valid pose, fixed-size per finger (F = fingers of the hand, Q = its independent
// joints). Fingers outside the grasp have NaN contacts, region size 0, link -1 and their
// open joint values (the preshape's) in q_goal.
struct MapPose {
  std::uint32_t voxel = 0;
  std::uint16_t orientation = 0;
  std::uint8_t preshape = 0;         // index into HandModel::preshapes()
  float epsilon = 0.0f;
  float max_weight = 0.0f;           // N along object -z (Alg. 6)
  float safe_weight = 0.0f;          // the same at mu / friction_safety (PlanResult::weight_safe)
  std::uint16_t finger_mask = 0;     // bit f: finger f in the grasp
  std::vector<std::uint16_t> region_size;  // F
  std::vector<float> q_goal;               // Q
  std::vector<std::array<float, 3>> contact_p, contact_n;  // F
  std::vector<std::int16_t> contact_link;  // F: the hand link of each contact (HandModel::links() index), -1
  // Closing fingers' further contacts: F x kMapPatchContacts, NaN / -1 where unused.
  std::vector<std::array<float, 3>> patch_p, patch_n;
  std::vector<std::int16_t> patch_link;
  // Centred coupled jaws: the palm's move from the pose to the grasp (object frame).
  std::array<float, 3> palm_offset{0.0f, 0.0f, 0.0f};
};

using graspmap::MapStats;  // core/map_stats.h

struct GraspMap {
  MapGrid grid;
  int k_z = 0, k_xy = 0;
  double l_hand = 0.0;
  std::vector<Eigen::Quaternionf> orientations;  // R_OP, k_z * k_xy
  std::vector<MapPose> poses;                    // sorted by (voxel, orientation, preshape)
  int num_preshapes = 1;
  std::vector<std::uint16_t> valid_count;        // per voxel
  std::vector<std::uint32_t> first_pose;         // CSR over voxels, n_c + 1
  std::vector<std::int32_t> nearest_valid;       // per voxel: itself if valid, else the nearest valid voxel, -1 if none
  MapStats stats;
  std::int64_t evaluated = 0;  // poses not culled
  double compute_seconds = 0.0;
  int num_fingers = 0, num_joints = 0;
};

struct MapProgress {
  std::int64_t done_poses = 0, total_poses = 0, valid = 0;
  double seconds = 0.0;
};

struct MapBuildOptions {
  int threads = 0;  // 0: oneTBB's default
  // Called from the calling thread about every `progress_interval` seconds, and once at
  // the end.
  std::function<void(const MapProgress&)> progress;
  double progress_interval = 2.0;
  // Set to true (e.g. from a signal handler) to stop early; the chunk is then incomplete.
  const std::atomic<bool>* cancel = nullptr;
};

// The results of the voxels [first_voxel, last_voxel), poses sorted.
struct MapChunk {
  std::int64_t first_voxel = 0, last_voxel = 0;
  std::vector<MapPose> poses;
  MapStats stats;
  std::int64_t evaluated = 0;  // poses not culled (collision-checked at least)
  double seconds = 0.0;
  bool complete = false;  // false when cancelled
};

// Everything a map computation needs that does not depend on the voxel, prepared once
// (grid, orientations, reachability index, open-hand collider, culling boxes), so that
// the map can be computed in chunks (checkpoints, shards, MPI ranks). It keeps references
// to the hand, workspace and object, which must outlive it.
class MapComputation {
 public:
  MapComputation(const hands::HandModel& hand, const hands::HandWorkspace& workspace, const objects::ObjectModel& object,
                 const MapParams& params);
  ~MapComputation();
  MapComputation(const MapComputation&) = delete;
  MapComputation& operator=(const MapComputation&) = delete;

  const MapGrid& grid() const;
  const std::vector<Eigen::Matrix3d>& orientations() const;  // R_OP
  double l_hand() const;
  const MapParams& params() const;
  int num_orientations() const { return static_cast<int>(orientations().size()); }

  // Alg. 9 over the voxels [first, last) (clamped to the grid).
  MapChunk Compute(std::int64_t first, std::int64_t last, const MapBuildOptions& options = {}) const;
  // The map from chunks that cover the grid once, in any order (throws otherwise).
  GraspMap Assemble(std::vector<MapChunk> chunks) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Alg. 9 over every potential pose of Alg. 8, in one chunk. Results do not depend on the
// thread count: each pose's random choices are seeded from (params.seed, pose index).
GraspMap BuildGraspMap(const hands::HandModel& hand, const hands::HandWorkspace& workspace,
                       const objects::ObjectModel& object, const MapParams& params, const MapBuildOptions& options = {});

// The seed of pose (voxel, orientation, preshape): SplitMix64 of the job seed and the pose
// index (v O + o) S + s, which for one preshape is v O + o.
std::uint64_t PoseSeed(std::uint64_t seed, std::uint64_t pose_index);
// The seed a build planned pose (voxel, orientation, preshape) with, of num_orientations
// and num_preshapes (map.cpp's pose index): what `plan` replays the pose with.
inline std::uint64_t PoseSeedOf(std::uint64_t seed, std::uint64_t voxel, std::uint64_t orientation, std::uint64_t preshape,
                                std::uint64_t num_orientations, std::uint64_t num_preshapes) {
  return PoseSeed(seed, (voxel * num_orientations + orientation) * num_preshapes + preshape);
}

// Exact nearest valid voxel (Euclidean distance between voxel centres; ties go to the
// lower index) for every voxel, by a separable exact distance transform (Felzenszwalb and
// Huttenlocher's lower envelope per axis, carrying the nearest site). -1 when no voxel is
// valid. valid: per voxel, non-zero when it has a valid pose.
std::vector<std::int32_t> NearestValidVoxels(const Eigen::Vector3i& n, const std::vector<std::uint16_t>& valid);

// Fills valid_count, first_pose and nearest_valid from poses (sorted).
void IndexGraspMap(GraspMap& map);

}  // namespace graspmap::pipeline
