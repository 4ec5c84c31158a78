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

// A cone of unit vectors in 32 bits: its axis octahedral-mapped (the sphere onto the
// square |u| + |v| <= 1, the lower half folded onto the corners) in 11 + 11 bits, and
// its half-angle rounded up to a multiple of pi / 1023 in 10 bits. Pack widens the
// half-angle by the axis's quantization error, so the packed cone holds every vector the
// exact one does, and less than 0.0075 rad more (tested). 0 is the whole sphere. Small
// enough that a finger's per-block cones take 64 KB.
struct PackedCone {
  static std::uint32_t Pack(const Eigen::Vector3d& axis, double half_angle);
  // The (not unit) axis.
  static Eigen::Vector3f Axis(std::uint32_t c) {
    float u = static_cast<float>(c >> 21) * kOctStep - 1.0f;
    float v = static_cast<float>((c >> 10) & 0x7ffu) * kOctStep - 1.0f;
    const float z = 1.0f - std::abs(u) - std::abs(v);
    const float t = std::max(-z, 0.0f);
    u += u >= 0.0f ? -t : t;
    v += v >= 0.0f ? -t : t;
    return {u, v, z};
  }
  // A lower bound of the cosine of the half-angle; -2 for the whole sphere, so that no
  // float dot product of (nearly) unit vectors falls below it.
  static float CosHalfAngle(std::uint32_t c) { return kCos[c & 0x3ffu]; }
  // Whether unit n may lie in the cone.
  static bool Holds(std::uint32_t c, const Eigen::Vector3f& n) {
    if ((c & 0x3ffu) == 0) return true;
    const Eigen::Vector3f a = Axis(c);
    return n.dot(a) >= CosHalfAngle(c) * a.norm();
  }
  static constexpr float kOctStep = 2.0f / 2047.0f;
  static constexpr double kAngleStep = M_PI / 1023.0;
  // Per code s: -2 for s = 0, else cos((1023 - s) * kAngleStep) less 1e-5 for the float
  // rounding of the test.
  static const std::array<float, 1024> kCos;
};

// A finger workspace at coarse resolution, dilated: a block is set when a point of it may
// lie within `margin` of a reachable voxel. With the centre grid's
// cell radius as margin, a cell whose centre falls in an unset block cannot hold a
// reachable point. One bit per block, and per block a packed cone (2 KB and 64 KB for a
// 15 cm workspace), so that the cell test mostly hits cache.
class CoarseReach {
 public:
  CoarseReach() = default;
  // L: the directional limit (3.5.2) the cones are widened by; < 0: no cones.
  CoarseReach(const hands::FingerWorkspace& fw, double block, double margin, double L = -1.0);
  static constexpr std::size_t kOutside = ~std::size_t{0};
  // The block holding p_P, or kOutside.
  std::size_t Locate(const Eigen::Vector3d& p_P) const { return LocateScaled(((p_P - origin_) / block_).eval()); }
  // The same for x = (p_P - origin) / block, which batched callers get from one affine
  // map, block_from_P() (it may differ from Locate in the last bit exactly on a block
  // face; the dilation's slack covers that).
  std::size_t LocateScaled(const Eigen::Vector3d& x) const {
    const Eigen::Vector3i v = FloorToInt(x);
    if ((v.array() < 0).any() || (v.array() >= dims_.array()).any()) return kOutside;
    return static_cast<std::size_t>((v.x() * dims_.y() + v.y()) * dims_.z() + v.z());
  }
  Eigen::Affine3d block_from_P() const { return Eigen::Scaling(1.0 / block_) * Eigen::Translation3d(-origin_); }
  // With cones, a block's cone word also says whether it is set (kUnset), so that a
  // cell's test reads one line.
  void Prefetch(std::size_t b) const {
    if (b == kOutside) return;
    if (cones_.empty())
      __builtin_prefetch(&set_[b >> 6]);
    else
      __builtin_prefetch(&cones_[b]);
  }
  bool MayReachAt(std::size_t b) const { return b != kOutside && (set_[b >> 6] >> (b & 63) & 1u); }
  // As MayReachAt, and false also when no pad axis stored near the block is within L of
  // any normal of the cone `normals` (axis n_P in P): angle(n_P, block axis) > h_block +
  // L + h_normals. Per block, the cone bounds the pad axes of the reachable voxels of
  // every block the dilation reaches, so that it holds for any tip centre MayReach admits.
  bool MayReachAt(std::size_t b, const Eigen::Vector3f& n_P, const NormalCone& normals) const {
    if (cones_.empty()) return MayReachAt(b);
    if (b == kOutside) return false;
    const std::uint32_t c = cones_[b];
    if (c == kUnset) return false;
    const float cos_b = PackedCone::CosHalfAngle(c);
    if (cos_b <= -normals.cos_h) return true;  // h_block + h_normals >= pi
    const float sin_b = std::sqrt(std::max(0.0f, 1.0f - cos_b * cos_b));
    const float limit = cos_b * normals.cos_h - sin_b * normals.sin_h;  // cos(h_block + h_normals)
    const Eigen::Vector3f a = PackedCone::Axis(c);
    return n_P.dot(a) >= limit * a.norm();
  }
  // Block b's packed cone of pad axes (widened by L; 0: none), for the blocks MayReachAt
  // admits. It bounds the pad axes at every tip centre MayReachAt(b) admits, so a single
  // normal outside it cannot pass at any of them.
  std::uint32_t ConeAt(std::size_t b) const { return cones_.empty() || b == kOutside ? 0u : cones_[b]; }
  bool MayReach(const Eigen::Vector3d& p_P) const { return MayReachAt(Locate(p_P)); }
  bool MayReach(const Eigen::Vector3d& p_P, const Eigen::Vector3f& n_P, const NormalCone& normals) const {
    return MayReachAt(Locate(p_P), n_P, normals);
  }
  bool has_cones() const { return !cones_.empty(); }

 private:
  double block_ = 1.0;
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  Eigen::Vector3i dims_ = Eigen::Vector3i::Zero();
  std::vector<std::uint64_t> set_;   // bit per block
  // PackedCone per block (h includes L), kUnset for unset blocks: a cone of half-angle 0
  // about -z, which Pack never gives for the half-angles here (>= 1e-3 rad).
  static constexpr std::uint32_t kUnset = 0xffffffffu;
  std::vector<std::uint32_t> cones_;
};

// The point-level lookup of a finger workspace. One 16-byte word per 4x4x4 brick of its
// voxels holds a bit per voxel, set for reachable voxels, the count of set bits before
// the word (so that the word gives a voxel's rank among the reachable voxels, in brick
// order) and a packed cone bounding the pad axes of the brick's poses, widened by the
// directional limit L: one cache line answers "reachable?" and rejects most points that
// fail the directional check (thesis 3.5.2). Bricks keep a surface patch's tip centres
// in few words. Per rank, the pad axis of the voxel's first stored pose is kept in a
// 16-byte entry (almost every voxel holds one pose), so that the exact directional
// check costs one more line, instead of the workspace's dense cell table, its pose
// offsets and its 44-byte poses. The few further poses of a voxel are in an overflow
// array; the workspace cell is looked up only for a point that passes.
class ReachBits {
 public:
  ReachBits() = default;
  // mu: the friction coefficient the brick cones are made for, L = the directional limit
  // at mu (ComputeReachableSets uses the cones only at this mu).
  ReachBits(const hands::FingerWorkspace& fw, double mu, double L);
  static constexpr std::size_t kOutside = ~std::size_t{0};
  // Key of the voxel holding p_P (the voxel rule of FingerWorkspace::FindCell): brick
  // index * 64 + bit, or kOutside.
  std::size_t Locate(const Eigen::Vector3d& p_P) const { return LocateScaled((p_P / res_).eval()); }
  // The same for x = p_P / resolution, which batched callers get from one affine map
  // (no division per point; it may differ from Locate in the last bit of a coordinate
  // exactly on a voxel face, which no real point is).
  std::size_t LocateScaled(const Eigen::Vector3d& x) const {
    const Eigen::Vector3i v = FloorToInt(x) - min_index_;
    if ((v.array() < 0).any() || (v.array() >= dims_.array()).any()) return kOutside;
    return KeyOf(v);
  }
  double resolution() const { return res_; }
  // Rank of the voxel of key i among the reachable voxels, or -1 (also for kOutside).
  int RankAt(std::size_t i) const {
    if (i == kOutside) return -1;
    const Word& w = words_[i >> 6];
    const std::uint64_t bit = std::uint64_t{1} << (i & 63);
    if (!(w.bits & bit)) return -1;
    return static_cast<int>(w.rank) + std::popcount(w.bits & (bit - 1));
  }
  // False when no pad axis of the brick of key i (a reachable voxel's key) is within L
  // of the unit normal n_P, by the brick cone; true also without cones.
  bool MayPassDirection(std::size_t i, const Eigen::Vector3f& n_P) const { return PackedCone::Holds(words_[i >> 6].cone, n_P); }
  int Find(const Eigen::Vector3d& p_P) const { return RankAt(Locate(p_P)); }
  // Batched callers fetch ahead: the word of key i, the entry of a rank.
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
    std::uint32_t cone = 0;  // PackedCone of the brick's pad axes, widened by L
  };
  std::size_t KeyOf(const Eigen::Vector3i& v) const {
    const Eigen::Vector3i b = v.array() / 4;  // v >= 0
    const std::size_t brick = static_cast<std::size_t>((static_cast<std::int64_t>(b.x()) * bricks_.y() + b.y()) * bricks_.z() + b.z());
    return brick * 64 + static_cast<std::size_t>(((v.x() & 3) * 4 + (v.y() & 3)) * 4 + (v.z() & 3));
  }
  double res_ = 1.0;
  double mu_ = 0.0;
  Eigen::Vector3i min_index_ = Eigen::Vector3i::Zero();
  Eigen::Vector3i dims_ = Eigen::Vector3i::Zero();
  Eigen::Vector3i bricks_ = Eigen::Vector3i::Zero();  // ceil(dims / 4)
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

// ComputeReachableSets's working buffers, kept with its result so that calls reuse them.
struct ReachabilityScratch {
  struct Cell {
    int first, last;         // its points in the shell grid
    std::size_t block;       // coarse block of its centre
    const NormalCone* cone;  // of its normals
  };
  struct Point {
    Eigen::Vector3f n_P;
    int e;            // index in the shell grid's order
    std::size_t key;  // voxel key, then rank
  };
  std::vector<Cell> cells;
  std::vector<Point> points;
};

struct ReachabilityResult {
  std::vector<FingerReach> fingers;  // indexed like HandModel::fingers()
  int candidates_tested = 0;         // points that survived the bounding-volume cull
  ReachabilityScratch scratch;
};

// X_OP: the palm frame in the object frame. mu sets the directional limit 2 atan(mu).
// Reuses out's buffers across calls.
void ComputeReachableSets(const hands::HandModel& hand, const hands::HandWorkspace& workspace,
                          const objects::ObjectModel& object, const ReachabilityIndex& index,
                          const Eigen::Isometry3d& X_OP, double mu, ReachabilityResult& out);

}  // namespace graspmap::pipeline
