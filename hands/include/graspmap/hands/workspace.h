#pragma once
// Finger workspaces (thesis 3.4.2): per finger, a voxmap of reachable fingertip sphere
// centres in the palm frame. Each reachable voxel keeps one or several poses: a joint
// configuration and the pad axis it gives, for the directional check theta <= 2 atan(mu)
// of 3.5.2 and as the IK seed of the goal grasp. Around each fingertip a distance field
// to the tip link (3.5.2, last paragraph) serves the closest-point queries of Alg. 3.
#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/kinematics.h"

namespace graspmap::hands {

// An immutable array sharing its storage: the vector a build made, or the mapped cache
// file it views in place (a cache hit copies nothing; the mapping lives while any view
// does). Copies share, which is safe because nothing writes through it.
template <class T>
class SharedArray {
 public:
  SharedArray() = default;
  explicit SharedArray(std::vector<T> v) {
    auto owner = std::make_shared<const std::vector<T>>(std::move(v));
    size_ = owner->size();
    data_ = std::shared_ptr<const T>(owner, owner->data());
  }
  SharedArray(std::shared_ptr<const void> owner, const T* data, std::size_t size)
      : data_(std::move(owner), data), size_(size) {}
  std::size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  const T* data() const { return data_.get(); }
  const T* begin() const { return data_.get(); }
  const T* end() const { return data_.get() + size_; }
  const T& operator[](std::size_t i) const { return data_.get()[i]; }
  const T& front() const { return data_.get()[0]; }
  const T& back() const { return data_.get()[size_ - 1]; }

 private:
  std::shared_ptr<const T> data_;
  std::size_t size_ = 0;
};

// The most poses a voxel may keep (WorkspaceParams::max_poses_per_voxel).
inline constexpr int kMaxPosesPerVoxel = 16;

struct WorkspaceParams {
  double resolution = 0.001;  // voxel edge (m)
  // Joint space is sampled with the low-discrepancy R-sequence in rounds that double the
  // sample count, until one round adds fewer than this share of new voxels. If the
  // sample cap comes first, boundary refinement rounds follow under the same rule.
  double convergence_tolerance = 0.005;
  std::uint64_t initial_samples = 1u << 16;
  // R-sequence samples per finger. 2^24 is where dlr_hit2_like converges; beyond it
  // refinement is cheaper than doubling (Allegro: 26 s against 55 s for 2^26, and 0.3 %
  // fewer valid poses on a soup-can map; hands/README.md).
  std::uint64_t max_samples = 1u << 24;
  std::uint64_t fixed_samples = 0;       // > 0: exactly this many samples, no rounds
  int max_poses_per_voxel = 4;           // distinct pad axes kept per voxel
  double pose_merge_angle_deg = 15.0;    // pad axes closer than this share one pose
  int max_refine_rounds = 400;           // boundary refinement rounds after the cap
  double distance_field_resolution = 0.002;
  double distance_field_margin = 0.03;   // beyond the tip link's bounds (m)
};

// Throws Error naming the field and value when a parameter is out of range.
void Validate(const WorkspaceParams& params);

// Unit vectors in 32 bits: octahedral map onto the square |u| + |v| <= 1 (lower half
// folded onto the corners), u and v rounded to 16 bits. Decoding gives a unit float vector
// within kPadAxisError (Euclidean) of the encoded one (tested).
std::uint32_t EncodeUnitVector(const Eigen::Vector3f& v);
inline Eigen::Vector3f DecodeUnitVector(std::uint32_t code) {
  float u = static_cast<float>(code >> 16) * (1.0f / 32767.5f) - 1.0f;
  float w = static_cast<float>(code & 0xffffu) * (1.0f / 32767.5f) - 1.0f;
  const float z = 1.0f - std::abs(u) - std::abs(w);
  const float t = std::max(-z, 0.0f);
  u += u >= 0.0f ? -t : t;
  w += w >= 0.0f ? -t : t;
  return Eigen::Vector3f(u, w, z).normalized();
}
inline constexpr float kPadAxisError = 1e-4f;

// One stored pose of a reachable voxel (8 bytes): where its joint values come from and
// its pad axis, rounded.
struct PackedPose {
  // R-sequence sample index (its joint values are regenerated exactly), or kRefined | the
  // index of an explicit configuration found by boundary refinement.
  std::uint32_t source = 0;
  std::uint32_t axis = 0;  // EncodeUnitVector of the pad axis
  static constexpr std::uint32_t kRefined = 0x80000000u;
};

// A finger's reachable voxels and their poses, compact: one 16-byte word per 4x4x4 brick
// of the grid (a bit per voxel and the number of reachable voxels before the brick), so
// that a reachable voxel's cell is its rank in brick order; per cell its poses (8 bytes
// each). Nothing is kept per unreachable voxel.
class FingerWorkspace {
 public:
  double resolution() const { return resolution_; }
  // Voxel (i, j, k) of the global lattice spans [i r, (i+1) r) on each axis; the grid
  // covers min_index() .. min_index() + dims() - 1.
  const Eigen::Vector3i& min_index() const { return min_index_; }
  const Eigen::Vector3i& dims() const { return dims_; }
  int num_reachable() const { return pose_begin_.empty() ? 0 : static_cast<int>(pose_begin_.size()) - 1; }
  std::int64_t num_grid_voxels() const { return static_cast<std::int64_t>(dims_.cast<std::int64_t>().prod()); }
  std::size_t num_poses() const { return poses_.size(); }
  int dofs() const { return dofs_; }
  std::size_t bytes() const;

  // Cell of grid voxel v (relative to min_index), or -1.
  int CellOfVoxel(const Eigen::Vector3i& v) const {
    if ((v.array() < 0).any() || (v.array() >= dims_.array()).any()) return -1;
    const std::size_t key = BrickKey(v);
    const Word& w = words_[key >> 6];
    const std::uint64_t bit = std::uint64_t{1} << (key & 63);
    if (!(w.bits & bit)) return -1;
    return static_cast<int>(w.rank) + std::popcount(w.bits & (bit - 1));
  }
  // Reachable cell of the voxel holding p_PC, or -1.
  int FindCell(const Eigen::Vector3d& p_PC) const {
    return CellOfVoxel((p_PC / resolution_).array().floor().cast<int>().matrix() - min_index_);
  }
  // Grid voxel of a cell (relative to min_index); a search over the bricks.
  Eigen::Vector3i CellVoxel(int cell) const;
  // Centre of a reachable cell, palm frame.
  Eigen::Vector3d CellCenter(int cell) const {
    return ((CellVoxel(cell) + min_index_).cast<double>().array() + 0.5).matrix() * resolution_;
  }
  // f(cell, voxel relative to min_index) for every cell, ascending.
  template <class F>
  void ForEachCell(F&& f) const {
    int cell = 0;
    for (std::size_t b = 0; b < words_.size(); ++b) {
      for (std::uint64_t bits = words_[b].bits; bits != 0; bits &= bits - 1) f(cell++, VoxelOfKey((b << 6) + static_cast<std::size_t>(std::countr_zero(bits))));
    }
  }

  // Poses of a cell, nearest to the voxel centre first.
  int NumPoses(int cell) const {
    return static_cast<int>(pose_begin_[static_cast<std::size_t>(cell) + 1] - pose_begin_[static_cast<std::size_t>(cell)]);
  }
  // Index of the cell's first pose among all poses (cells' poses are consecutive).
  std::size_t FirstPose(int cell) const { return pose_begin_[static_cast<std::size_t>(cell)]; }
  const PackedPose& Pose(int cell, int j) const {
    return poses_[pose_begin_[static_cast<std::size_t>(cell)] + static_cast<std::size_t>(j)];
  }
  // The pad axis as stored (within kPadAxisError of ExactPoseAxis).
  Eigen::Vector3f PoseAxis(int cell, int j) const { return DecodeUnitVector(Pose(cell, j).axis); }
  // The pose's joint values (Finger::dofs order) as the sampler stored them: float.
  FingerQ PoseQ(int cell, int j) const;
  // The pad axis of the pose as the sampler computed it, in float, by forward kinematics
  // of `finger` (the finger this workspace was built for).
  Eigen::Vector3f ExactPoseAxis(const Finger& finger, int cell, int j) const;

  // Build statistics.
  std::uint64_t samples = 0;          // R-sequence samples
  int rounds = 0;                     // sampling rounds, refinement rounds included
  int refine_rounds = 0;              // boundary refinement rounds
  std::uint64_t refine_samples = 0;   // configurations tried by refinement
  double last_round_growth = 0.0;     // share of voxels the last round added
  bool converged = false;             // the last round added less than the tolerance

 private:
  friend class WorkspaceBuilder;
  friend class WorkspaceIo;
  struct Word {
    std::uint64_t bits = 0;
    std::uint32_t rank = 0;  // reachable voxels in the bricks before this one
    std::uint32_t spare = 0;
  };
  std::size_t BrickKey(const Eigen::Vector3i& v) const {
    return ((static_cast<std::size_t>(v.x() >> 2) * static_cast<std::size_t>(bricks_.y()) + static_cast<std::size_t>(v.y() >> 2)) *
                static_cast<std::size_t>(bricks_.z()) +
            static_cast<std::size_t>(v.z() >> 2)) * 64 +
           static_cast<std::size_t>(((v.x() & 3) << 4) | ((v.y() & 3) << 2) | (v.z() & 3));
  }
  Eigen::Vector3i VoxelOfKey(std::size_t key) const {
    std::size_t b = key >> 6;
    const int in = static_cast<int>(key & 63);
    const int bz = static_cast<int>(b % static_cast<std::size_t>(bricks_.z()));
    b /= static_cast<std::size_t>(bricks_.z());
    const int by = static_cast<int>(b % static_cast<std::size_t>(bricks_.y()));
    const int bx = static_cast<int>(b / static_cast<std::size_t>(bricks_.y()));
    return {bx * 4 + (in >> 4), by * 4 + ((in >> 2) & 3), bz * 4 + (in & 3)};
  }
  double resolution_ = 0.0;
  Eigen::Vector3i min_index_ = Eigen::Vector3i::Zero();
  Eigen::Vector3i dims_ = Eigen::Vector3i::Zero();
  Eigen::Vector3i bricks_ = Eigen::Vector3i::Zero();  // ceil(dims / 4)
  // Joint sampling box and R-sequence, to regenerate a sample's joint values.
  int dofs_ = 0;
  std::array<double, kMaxFingerDofs> lower_{}, range_{}, alpha_{};
  SharedArray<Word> words_;
  SharedArray<std::uint32_t> pose_begin_;  // num_reachable + 1
  SharedArray<PackedPose> poses_;
  SharedArray<float> refined_q_;  // dofs_ values per refined configuration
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
  SharedArray<float> values_;
};

struct HandWorkspace {
  std::string hand_name;
  std::string hand_hash;
  WorkspaceParams params;
  std::vector<FingerWorkspace> fingers;  // indexed like HandModel::fingers()
  std::vector<TipDistanceField> tip_fields;
  double build_seconds = 0.0;
  // XXH3-128 of the stored content (not the build time): what results depend on.
  std::string digest;
  std::size_t bytes() const;
};

HandWorkspace BuildWorkspace(const HandModel& model, const WorkspaceParams& params);
// One finger's voxmap and distance field (BuildWorkspace runs these for every finger).
FingerWorkspace BuildFingerWorkspace(const HandModel& model, int finger, const WorkspaceParams& params);
TipDistanceField BuildTipDistanceField(const HandModel& model, int finger, const WorkspaceParams& params);

// One line per finger whose sampling stopped by a cap (samples and refinement rounds)
// before the convergence rule held, with its last growth; empty when all converged or
// the sample count was fixed.
std::vector<std::string> ConvergenceWarnings(const HandModel& model, const HandWorkspace& workspace);

// kRebuiltUntrusted: the cache file was someone else's or writable by others, so it was
// not read (its checksum detects damage, not a deliberate change: anyone who can write
// the file can reseal it).
enum class CacheOutcome { kHit, kBuiltMissing, kRebuiltStale, kBuiltNoCache, kRebuiltUntrusted };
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
// Writes the cache file atomically; returns its content digest.
std::string SaveWorkspace(const HandWorkspace& workspace, const std::filesystem::path& file);
std::string WorkspaceDigest(const HandWorkspace& workspace);
HandWorkspace LoadWorkspace(const std::filesystem::path& file);

}  // namespace graspmap::hands
