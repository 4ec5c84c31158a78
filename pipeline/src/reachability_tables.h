#pragma once
// The tables behind ReachabilityIndex and the buffers behind ReachabilityScratch: the
// batched float tests, brick keys, packed cones and float error budgets of
// ComputeReachableSets (reachability.cpp), private to the pipeline and its tests.
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <numbers>
#include <span>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "graspmap/pipeline/reachability.h"

namespace graspmap::pipeline {

// floor(x) as int for |x| < 2^31, without a libm call (the baseline x86-64 target has no
// SSE4.1 round instruction, so std::floor is a function call in the hot loops here).
inline int FloorToInt(double x) {
  const int i = static_cast<int>(x);
  return i - (static_cast<double>(i) > x);
}
inline Eigen::Vector3i FloorToInt(const Eigen::Vector3d& x) { return {FloorToInt(x.x()), FloorToInt(x.y()), FloorToInt(x.z())}; }

// Four lanes for the batched tests (GCC/Clang vector extensions: SSE2 on x86-64).
using Float4 = float __attribute__((vector_size(16)));
using Int4 = std::int32_t __attribute__((vector_size(16)));
inline Float4 LoadFloat4(const float* p) {
  Float4 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

// The key of cell (i, j, k) >= 0 of a grid stored in 4x4x4 bricks of 64 (bricks_y and
// bricks_z bricks along y and z): brick * 64 + its place in the brick. For int, or for
// Int4 lanes.
template <class I>
I BrickKey(const I& i, const I& j, const I& k, int bricks_y, int bricks_z) {
  return ((((i >> 2) * bricks_y + (j >> 2)) * bricks_z + (k >> 2)) << 6) + ((i & 3) << 4) + ((j & 3) << 2) + (k & 3);
}

// A bound of the float rounding error of M [c; 1], per row, for |c| <= max_abs per axis:
// at most 7 units of rounding (2^-24) of the sum of the terms' magnitudes, and 2^-18 of
// that sum leaves room.
inline Eigen::Vector3f FloatAffineError(const Eigen::Matrix<float, 3, 4>& M, const Eigen::Vector3d& max_abs) {
  return ((M.leftCols<3>().cwiseAbs().cast<double>() * max_abs + M.col(3).cwiseAbs().cast<double>()) * std::ldexp(1.0, -18))
      .cast<float>();
}

// The angle the workspace's stored pad axes may lie from the exact ones (the cones
// widen by it).
inline constexpr double kPadAxisAngle = 2.0 * hands::kPadAxisError;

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
  // The largest radius of a cell's points about its centre (at most half the diagonal).
  double max_radius() const { return max_radius_; }
  // The largest |coordinate| of any point, per axis (for float error bounds).
  const Eigen::Vector3d& max_abs() const { return max_abs_; }
  // The non-empty cells c, four to a record (cell c is lane c % 4 of record c / 4; spare
  // lanes are NaN, which no test admits). A cell's centre is the middle of its points'
  // bounding box in float, and they lie within radius r of it (rounded up).
  struct CellQuad {
    alignas(16) std::array<float, 4> x, y, z, r;
  };
  // Points are kept in slots, cell by cell, each cell padded to whole records of four
  // (spare slots: point -1, NaN coordinates): per slot the point, its coordinates in
  // double, and per record the coordinates and normals in float, so that a cell streams
  // from memory and four points are tested at once.
  struct PointQuad {
    alignas(16) std::array<float, 4> x, y, z, nx, ny, nz;
  };
  int num_cells() const { return static_cast<int>(cell_cones_.size()); }
  const std::vector<CellQuad>& cell_quads() const { return quads_; }
  // Cell c's slots [cell_first(c), cell_last(c)), multiples of 4.
  int cell_first(int c) const { return cell_first_[static_cast<std::size_t>(c)]; }
  int cell_last(int c) const { return cell_first_[static_cast<std::size_t>(c) + 1]; }
  // A cone bounding the normals of cell c's points.
  const NormalCone& cell_cone(int c) const { return cell_cones_[static_cast<std::size_t>(c)]; }
  int cell_count(int c) const { return cell_count_[static_cast<std::size_t>(c)]; }  // its points
  int slot_point(int e) const { return slot_point_[static_cast<std::size_t>(e)]; }
  const Eigen::Vector3d& slot_coordinates(int e) const { return slot_coordinates_[static_cast<std::size_t>(e)]; }
  const std::vector<PointQuad>& point_quads() const { return point_quads_; }  // slots 4q .. 4q + 3
  // Runs of kQuadsPerGroup consecutive cell records with the box of their cell centres
  // (centre and half-extents, in double): a finger's grid test skips a run whose box
  // lies outside the grid, which is most of the object for most fingers of a pose.
  static constexpr int kQuadsPerGroup = 4;
  struct QuadGroup {
    Eigen::Vector3d centre = Eigen::Vector3d::Zero(), half = Eigen::Vector3d::Zero();
    int first = 0, last = 0;  // records [first, last)
  };
  const std::vector<QuadGroup>& quad_groups() const { return groups_; }

 private:
  double cell_ = 0.0;
  double max_radius_ = 0.0;
  Eigen::Vector3d max_abs_ = Eigen::Vector3d::Zero();
  std::vector<int> slot_point_;
  std::vector<Eigen::Vector3d> slot_coordinates_;
  std::vector<PointQuad> point_quads_;
  std::vector<CellQuad> quads_;
  std::vector<QuadGroup> groups_;
  std::vector<int> cell_first_;           // non-empty cell c holds slots [first[c], first[c+1])
  std::vector<int> cell_count_;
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
  static constexpr double kAngleStep = std::numbers::pi / 1023.0;
  // Per code s: -2 for s = 0, else cos((1023 - s) * kAngleStep) less 1e-5 for the float
  // rounding of the test.
  static const std::array<float, 1024> kCos;
};

// A finger workspace at block level, for the cell test: blocks of 3x3x3 voxels aligned
// with the voxel lattice (so that a block's centre is a voxel centre), over the voxel
// grid grown by `margin`. Per block, a lower bound of the distance d from its centre c_b
// to the nearest reachable voxel centre (an exact Euclidean distance transform, rounded
// down in steps of 1/250 of the largest distance a test compares with), and a packed cone
// bounding the pad axes of the reachable voxels near the block, widened by the
// directional limit L.
// A grid cell whose points lie within r of its centre x can hold a reachable point only
// if a reachable voxel centre lies within r + res sqrt(3) / 2 of x; d is 1-Lipschitz, so
// d(x) >= d(c_b) - |x - c_b| rejects a cell from one byte (a line holds 64 blocks).
class CoarseReach {
 public:
  CoarseReach() = default;
  // margin: the largest cell radius r the tests use; L: the directional limit (3.5.2).
  CoarseReach(const hands::FingerWorkspace& fw, double margin, double L);
  static constexpr std::size_t kOutside = ~std::size_t{0};
  // Block units: x = block_from_P() * p_P.
  Eigen::Affine3d block_from_P() const { return Eigen::Scaling(1.0 / block_) * Eigen::Translation3d(-origin_); }
  // Rounding the cell test allows for (m): coordinates within about 10 m.
  static constexpr double kFloatBudget = 1e-5;
  double block() const { return block_; }  // edge (m)
  const Eigen::Vector3i& dims() const { return dims_; }  // in blocks
  // A cell located in the grid: its centre's block, and in the units of the stored
  // bounds r + res sqrt(3) / 2 + kFloatBudget and |x - c_b|^2.
  struct Query {
    std::size_t block = kOutside;
    float radius = 0.0f;
    float offset2 = 0.0f;
  };
  // Calls f(lane, query) for each of the four cells with centres p and radii r (lanes of
  // a ShellIndex::CellQuad) whose centre x = M [p; 1] lies in the grid. M is
  // block_from_P() X_PO in float; the tests hold while the length of x's rounding error
  // (FloatAffineError) stays within kFloatBudget, which the slack includes.
  template <class F>
  void Locate4(const Eigen::Matrix<float, 3, 4>& M, const float* px, const float* py, const float* pz, const float* r,
               F&& f) const {
    using F4 = Float4;
    using I4 = Int4;
    const F4 p[3] = {LoadFloat4(px), LoadFloat4(py), LoadFloat4(pz)};
    F4 x[3];
    I4 inside = {-1, -1, -1, -1};
    for (int i = 0; i < 3; ++i) {
      x[i] = M(i, 0) * p[0] + M(i, 1) * p[1] + M(i, 2) * p[2] + M(i, 3);
      inside &= (x[i] >= 0.0f) & (x[i] < static_cast<float>(dims_(i)));
    }
    if (!(inside[0] | inside[1] | inside[2] | inside[3])) return;
    // Inside, x >= 0, so truncation is floor; outside lanes convert 0.
    I4 v[3];
    F4 offset2 = {};
    for (int i = 0; i < 3; ++i) {
      v[i] = __builtin_convertvector(inside ? x[i] : F4{}, I4);
      const F4 o = (x[i] - __builtin_convertvector(v[i], F4) - 0.5f) * units_per_block_;
      offset2 += o * o;
    }
    const I4 block = BrickKey(v[0], v[1], v[2], dims_.y() / 4, dims_.z() / 4);
    const F4 radius = (LoadFloat4(r) + slack_) * units_per_metre_;
    for (int l = 0; l < 4; ++l)
      if (inside[l]) f(l, Query{static_cast<std::size_t>(block[l]), radius[l], offset2[l]});
  }
  void Prefetch(std::size_t b) const {
    if (b != kOutside) __builtin_prefetch(&distance_[b]);
  }
  // Whether a cell Locate4 found may hold a reachable point, by distance: the bound of
  // d(c_b) <= |x - c_b| + radius, without a root. (Outside the grown grid, where Locate4
  // finds none, every point is more than the margin from a reachable voxel centre.)
  bool MayReachAt(const Query& q) const {
    const float excess = static_cast<float>(distance_[q.block]) - q.radius;
    return excess <= 0.0f || excess * excess <= q.offset2;
  }
  void PrefetchCone(std::size_t b) const { __builtin_prefetch(&cones_[b]); }
  // For a block MayReachAt admitted: false when no pad axis stored near the block is
  // within L of any normal of the cone `normals` (axis n_P in P): angle(n_P, block axis)
  // > h_block + h_normals (h_block includes L).
  bool MayPassDirection(std::size_t b, const Eigen::Vector3f& n_P, const NormalCone& normals) const {
    const std::uint32_t c = cones_[b];
    const float cos_b = PackedCone::CosHalfAngle(c);
    if (cos_b <= -normals.cos_h) return true;  // h_block + h_normals >= pi
    const float sin_b = std::sqrt(std::max(0.0f, 1.0f - cos_b * cos_b));
    const float limit = cos_b * normals.cos_h - sin_b * normals.sin_h;  // cos(h_block + h_normals)
    const Eigen::Vector3f a = PackedCone::Axis(c);
    return n_P.dot(a) >= limit * a.norm();
  }
  // Block b's packed cone (0: the whole sphere), for the blocks MayReachAt admits. It
  // bounds the pad axes of every reachable voxel a point of an admitted cell may lie in,
  // so a single normal outside it cannot pass at any of them.
  std::uint32_t ConeAt(std::size_t b) const { return cones_[b]; }
  // The stored bound of block b, and its step, in metres (for tests).
  double DistanceBound(std::size_t b) const { return distance_[b] / static_cast<double>(units_per_metre_); }
  double distance_step() const { return 1.0 / static_cast<double>(units_per_metre_); }
  Eigen::Vector3d BlockCentre(std::size_t b) const;  // palm frame

 private:
  // Blocks are stored in 4x4x4 bricks, 64 distance bytes to a cache line, so that the
  // cells of a surface patch share few lines; dims_ is a multiple of 4.
  std::size_t IndexOf(int i, int j, int k) const { return static_cast<std::size_t>(BrickKey(i, j, k, dims_.y() / 4, dims_.z() / 4)); }
  double block_ = 1.0;                                   // edge (m): 3 voxels
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();     // corner of block 0 (P)
  Eigen::Vector3i dims_ = Eigen::Vector3i::Zero();
  float units_per_metre_ = 1.0f, units_per_block_ = 1.0f, slack_ = 0.0f;
  std::vector<std::uint8_t> distance_;  // per block, the bound in units (255: that or more)
  std::vector<std::uint32_t> cones_;    // per block, PackedCone (h includes L)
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
  // Key of the voxel holding p_P (the voxel rule of FingerWorkspace::FindCell: brick
  // index * 64 + bit, or kOutside) for x = p_P / resolution, which batched callers get
  // from one affine map (no division per point).
  std::size_t LocateScaled(const Eigen::Vector3d& x) const {
    const Eigen::Vector3i v = FloorToInt(x) - min_index_;
    if ((v.array() < 0).any() || (v.array() >= dims_.array()).any()) return kOutside;
    return KeyOf(v);
  }
  // LocateScaled for four points at once, in float: x = M [c; 1] with M = X_VO less
  // min_index (voxel units, float) for the tip centres c of a ShellIndex::PointQuad,
  // lanes `test` only. A lane whose coordinates all lie more than eps (a bound of the
  // float error, per axis) from every voxel face gets f(lane, key) when it is in the
  // grid; one within eps of a face gets near(lane), for the caller to locate in double,
  // so that the result is LocateScaled's exactly.
  template <class F, class G>
  void Locate4(const Eigen::Matrix<float, 3, 4>& M, const Eigen::Vector3f& eps, const float* cx, const float* cy,
               const float* cz, Int4 test, F&& f, G&& near) const {
    const Float4 c[3] = {LoadFloat4(cx), LoadFloat4(cy), LoadFloat4(cz)};
    Int4 out = {0, 0, 0, 0}, close = {0, 0, 0, 0}, v[3];
    for (int i = 0; i < 3; ++i) {
      const Float4 x = M(i, 0) * c[0] + M(i, 1) * c[1] + M(i, 2) * c[2] + M(i, 3);
      out |= (x <= -eps(i)) | (x >= static_cast<float>(dims_(i)) + eps(i));
      // Converted only where small (and not NaN): x in (-eps, dims + eps).
      v[i] = __builtin_convertvector((out | ~test) ? Float4{} : x, Int4);
      const Float4 frac = x - __builtin_convertvector(v[i], Float4);
      close |= (frac < eps(i)) | (frac > 1.0f - eps(i));
    }
    const Int4 decided = test & ~out & ~close, undecided = test & ~out & close;
    // In decided lanes x > eps, so truncation is floor, and v < dims.
    const Int4 key = BrickKey(v[0], v[1], v[2], bricks_.y(), bricks_.z());
    for (int l = 0; l < 4; ++l) {
      if (decided[l]) f(l, static_cast<std::size_t>(key[l]));
      else if (undecided[l]) near(l);
    }
  }
  const Eigen::Vector3i& min_index() const { return min_index_; }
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
  std::size_t KeyOf(const Eigen::Vector3i& v) const {  // v >= 0
    return static_cast<std::size_t>(BrickKey(v.x(), v.y(), v.z(), bricks_.y(), bricks_.z()));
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
// c = p - r n of the shell; per finger, which grid it uses, its coarse workspace dilated
// by the grid's cell radius (cell level) and its voxel bits (point level).
struct ReachabilityIndex::Tables {
  std::vector<double> radii;
  std::vector<ShellIndex> tip_centre_grids;  // one per radius
  std::vector<int> finger_grid;              // per finger, index into tip_centre_grids
  std::vector<CoarseReach> coarse;           // per finger: the cell-level test
  std::vector<ReachBits> bits;               // per finger: the point-level lookup
  bool direct = false;                       // no tables: every shell point is tested (DirectReachabilityIndex)
};

struct ReachabilityScratch::Impl {
  struct Cell {
    int cell;                  // in the shell grid
    CoarseReach::Query query;  // coarse block of its centre, and the distance test's terms
  };
  struct Point {
    Eigen::Vector3f n_P;
    int slot;              // its slot in the shell grid
    std::size_t voxel_key_or_rank;  // its voxel's brick key (ReachBits), then, once found reachable, its rank
  };
  std::vector<Cell> cells;
  std::vector<Point> points;
};

}  // namespace graspmap::pipeline
