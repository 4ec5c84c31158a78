#pragma once
// Reachable sets psi_i of one hand pose (thesis 3.5.2): the object points each finger can
// touch. A point p with inward normal n is reachable by finger i when the fingertip
// sphere centre c = p - r n lies in a reachable voxel of the finger's workspace (with
// the hand pose applied), and the contact direction n is within
// min(2 atan(mu), pad half-angle) of a pad axis stored at that voxel.
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/workspace.h"
#include "graspmap/objects/object_model.h"

namespace graspmap::pipeline {

// floor(x) as int for |x| < 2^31, without a libm call (the baseline x86-64 target has no
// SSE4.1 round instruction, so std::floor is a function call in the hot loops here).
inline int FloorToInt(double x) {
  const int i = static_cast<int>(x);
  return i - (static_cast<double>(i) > x);
}
inline Eigen::Vector3i FloorToInt(const Eigen::Vector3d& x) { return {FloorToInt(x.x()), FloorToInt(x.y()), FloorToInt(x.z())}; }

// A cone bounding unit vectors: its unit axis and half-angle h (with cos h, sin h).
struct NormalCone {
  float x = 0.0f, y = 0.0f, z = 1.0f, h = 0.0f, cos_h = 1.0f, sin_h = 0.0f;
};

// A uniform grid over points (for reachability: the fingertip centres c = p - r n of a
// point shell for one tip radius), built once per object, so that a pose only touches
// the points near each finger's workspace.
class ShellIndex {
 public:
  ShellIndex() = default;
  // normals: one per point, stored (as float) beside the points in cell order.
  ShellIndex(const std::vector<Eigen::Vector3d>& points, const std::vector<Eigen::Vector3d>& normals, double cell_size);
  double cell_size() const { return cell_; }
  // Half the diagonal of a cell: every point of a cell is this close to its centre.
  double cell_radius() const { return 0.5 * std::sqrt(3.0) * cell_; }
  // Calls f(centre, first, last) for every non-empty cell whose centre lies in the box
  // [lo, hi] grown by the cell radius (object frame); the cell's points are
  // points()[first, last), their coordinates grouped_points()[first, last) and normals
  // grouped_normals()[first, last), contiguous so that a cell streams from memory.
  template <class F>
  void ForEachCellNear(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, F&& f) const {
    const Eigen::Vector3d a = lo.array() - cell_radius(), b = hi.array() + cell_radius();
    for (std::size_t c = 0; c < centres_.size(); ++c) {
      const Eigen::Vector3d& x = centres_[c];
      if ((x.array() < a.array()).any() || (x.array() > b.array()).any()) continue;
      f(x, cell_first_[c], cell_first_[c + 1], cell_cones_[c]);
    }
  }
  const std::vector<int>& points() const { return points_; }
  const std::vector<Eigen::Vector3d>& grouped_points() const { return grouped_points_; }
  const std::vector<Eigen::Vector3f>& grouped_normals() const { return grouped_normals_; }

 private:
  double cell_ = 0.0;
  std::vector<int> points_;               // grouped by cell
  std::vector<Eigen::Vector3d> grouped_points_;  // points[points_[e]]
  std::vector<Eigen::Vector3f> grouped_normals_;
  std::vector<Eigen::Vector3d> centres_;  // of the non-empty cells
  std::vector<int> cell_first_;           // non-empty cell c holds points_[first[c], first[c+1])
  std::vector<NormalCone> cell_cones_;    // of the normals of cell c's points
};

// A finger workspace at coarse resolution, dilated: a block is set when a point of it may
// lie within `margin` of a reachable voxel. With the centre grid's
// cell radius as margin, a cell whose centre falls in an unset block cannot hold a
// reachable point.
class CoarseReach {
 public:
  CoarseReach() = default;
  // L: the directional limit (3.5.2) the cones are widened by; < 0: no cones.
  CoarseReach(const hands::FingerWorkspace& fw, double block, double margin, double L = -1.0);
  static constexpr std::size_t kOutside = ~std::size_t{0};
  // The block holding p_P, or kOutside.
  std::size_t Locate(const Eigen::Vector3d& p_P) const {
    const Eigen::Vector3i v = FloorToInt(((p_P - origin_) / block_).eval());
    if ((v.array() < 0).any() || (v.array() >= dims_.array()).any()) return kOutside;
    return static_cast<std::size_t>((v.x() * dims_.y() + v.y()) * dims_.z() + v.z());
  }
  void Prefetch(std::size_t b) const {
    if (b == kOutside) return;
    __builtin_prefetch(&set_[b]);
    if (!cones_.empty()) __builtin_prefetch(&cones_[b]);
  }
  bool MayReachAt(std::size_t b) const { return b != kOutside && set_[b] != 0; }
  // As MayReachAt, and false also when no pad axis stored near the block is within L of
  // any normal of the cone `normals` (axis n_P in P): angle(n_P, block axis) > h_block +
  // L + h_normals. Per block, the cone bounds the pad axes of the reachable voxels of
  // every block the dilation reaches, so that it holds for any tip centre MayReach admits.
  bool MayReachAt(std::size_t b, const Eigen::Vector3f& n_P, const NormalCone& normals) const {
    if (!MayReachAt(b)) return false;
    if (cones_.empty()) return true;
    const NormalCone& c = cones_[b];
    if (c.h + normals.h >= static_cast<float>(M_PI)) return true;
    const float limit = c.cos_h * normals.cos_h - c.sin_h * normals.sin_h;  // cos(h_block + h_normals)
    return n_P.x() * c.x + n_P.y() * c.y + n_P.z() * c.z >= limit;
  }
  // Block b's cone of pad axes (widened by L), or nullptr without cones. It bounds the
  // pad axes at every tip centre MayReachAt(b) admits, so a single normal farther from
  // its axis than h cannot pass at any of them.
  const NormalCone* ConeAt(std::size_t b) const { return cones_.empty() || b == kOutside ? nullptr : &cones_[b]; }
  bool MayReach(const Eigen::Vector3d& p_P) const { return MayReachAt(Locate(p_P)); }
  bool MayReach(const Eigen::Vector3d& p_P, const Eigen::Vector3f& n_P, const NormalCone& normals) const {
    return MayReachAt(Locate(p_P), n_P, normals);
  }
  bool has_cones() const { return !cones_.empty(); }

 private:
  double block_ = 1.0;
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  Eigen::Vector3i dims_ = Eigen::Vector3i::Zero();
  std::vector<std::uint8_t> set_;
  std::vector<NormalCone> cones_;  // per block; h includes L
};

// The point-level lookup of a finger workspace: one bit per voxel of its grid, set for
// reachable voxels, with the count of set bits before each 64-bit word beside it, so
// that one cache line gives both "reachable?" and the voxel's rank among the reachable
// voxels (grid order). Per rank, the pad axis of the voxel's first stored pose is kept
// in a 16-byte entry (almost every voxel holds one pose), so that the directional check
// of a point costs one more line, instead of the workspace's dense cell table (4 bytes
// per grid voxel), its pose offsets and its 44-byte poses: three dependent cache misses
// per point in the planner's cold-cache sequence. The few further poses of a voxel are
// in an overflow array; the workspace cell is looked up only for a point that passes.
class ReachBits {
 public:
  ReachBits() = default;
  // mu: the friction coefficient of the index (ComputeReachableSets uses its cell-level
  // cones only at this mu).
  ReachBits(const hands::FingerWorkspace& fw, double mu);
  static constexpr std::size_t kOutside = ~std::size_t{0};
  // Grid-linear index of the voxel holding p_P (the voxel rule of
  // FingerWorkspace::FindCell), or kOutside.
  std::size_t Locate(const Eigen::Vector3d& p_P) const { return LocateScaled((p_P / res_).eval()); }
  // The same for x = p_P / resolution, which batched callers get from one affine map
  // (no division per point; it may differ from Locate in the last bit of a coordinate
  // exactly on a voxel face, which no real point is).
  std::size_t LocateScaled(const Eigen::Vector3d& x) const {
    const Eigen::Vector3i v = FloorToInt(x) - min_index_;
    if ((v.array() < 0).any() || (v.array() >= dims_.array()).any()) return kOutside;
    return static_cast<std::size_t>((static_cast<std::int64_t>(v.x()) * dims_.y() + v.y()) * dims_.z() + v.z());
  }
  double resolution() const { return res_; }
  // Rank of voxel i among the reachable voxels, or -1 (also for kOutside).
  int RankAt(std::size_t i) const {
    if (i == kOutside) return -1;
    const Word& w = words_[i >> 6];
    const std::uint64_t bit = std::uint64_t{1} << (i & 63);
    if (!(w.bits & bit)) return -1;
    return static_cast<int>(w.rank) + std::popcount(w.bits & (bit - 1));
  }
  int Find(const Eigen::Vector3d& p_P) const { return RankAt(Locate(p_P)); }
  // Batched callers fetch ahead: the word of voxel i, the entry of a rank.
  void PrefetchWord(std::size_t i) const {
    if (i != kOutside) __builtin_prefetch(&words_[i >> 6]);
  }
  void PrefetchEntry(int rank) const {
    if (rank >= 0) __builtin_prefetch(&entries_[static_cast<std::size_t>(rank)]);
  }
  struct Entry {
    std::array<float, 3> axis;  // pad axis of the voxel's first pose (pose 0)
    std::uint32_t more;         // its poses 1.. are more_axes()[more, next entry's more)
  };
  const Entry& entry(int rank) const { return entries_[static_cast<std::size_t>(rank)]; }
  // Pad axes of poses 1, 2, ... of the voxel of `rank`.
  std::span<const std::array<float, 3>> more_axes(int rank) const {
    const auto r = static_cast<std::size_t>(rank);
    return {more_.data() + entries_[r].more, more_.data() + entries_[r + 1].more};
  }
  // The workspace cell of the voxel of `rank`.
  int cell(int rank) const { return cells_[static_cast<std::size_t>(rank)]; }
  double mu() const { return mu_; }

 private:
  struct Word {
    std::uint64_t bits = 0;
    std::uint32_t rank = 0;  // set bits in the words before this one
  };
  double res_ = 1.0;
  double mu_ = 0.0;
  Eigen::Vector3i min_index_ = Eigen::Vector3i::Zero();
  Eigen::Vector3i dims_ = Eigen::Vector3i::Zero();
  std::vector<Word> words_;
  std::vector<Entry> entries_;  // per rank, plus an end sentinel
  std::vector<std::array<float, 3>> more_;
  std::vector<std::int32_t> cells_;  // per rank
};

// Everything reachability needs that depends on the hand and object but not on the
// pose, built once: per distinct fingertip radius r, a grid over the tip centres
// c = p - r n of the shell; per finger, which grid it uses and its coarse workspace
// dilated by the grid's cell radius.
struct ReachabilityIndex {
  std::vector<double> radii;
  std::vector<ShellIndex> centres;  // one per radius
  std::vector<int> finger_grid;     // per finger, index into centres
  std::vector<CoarseReach> fingers;       // cell level
  std::vector<ReachBits> voxels;          // point level
};
// mu: the friction coefficient the directional cones are made for. ComputeReachableSets
// with another mu gives the same result, without the cone shortcut.
ReachabilityIndex BuildReachabilityIndex(const hands::HandModel& hand, const hands::HandWorkspace& workspace,
                                         const objects::ObjectModel& object, double cell_size = 0.0075,
                                         double mu = 0.5);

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

struct ReachabilityResult {
  std::vector<FingerReach> fingers;  // indexed like HandModel::fingers()
  int candidates_tested = 0;         // points that survived the bounding-volume cull
};

// X_OP: the palm frame in the object frame. mu sets the directional limit 2 atan(mu).
// Reuses out's buffers across calls.
void ComputeReachableSets(const hands::HandModel& hand, const hands::HandWorkspace& workspace,
                          const objects::ObjectModel& object, const ReachabilityIndex& index,
                          const Eigen::Isometry3d& X_OP, double mu, ReachabilityResult& out);

}  // namespace graspmap::pipeline
