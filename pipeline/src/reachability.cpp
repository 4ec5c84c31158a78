#include "graspmap/pipeline/reachability.h"

#include "reachability_tables.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <oneapi/tbb/parallel_for.h>

#include "graspmap/core/distance_transform.h"
#include "graspmap/core/error.h"

namespace graspmap::pipeline {

ShellIndex::ShellIndex(const std::vector<Eigen::Vector3d>& pts, const std::vector<Eigen::Vector3d>& normals, double cell_size)
    : cell_(cell_size) {
  Require(std::isfinite(cell_size) && cell_size > 0.0, "shell index cell size = {}; need > 0", cell_size);
  Require(normals.size() == pts.size(), "shell index: {} normals for {} points", normals.size(), pts.size());
  if (pts.empty()) return;
  Eigen::AlignedBox3d box;
  for (const auto& p : pts) box.extend(p);
  const Eigen::Vector3d origin = box.min();
  const Eigen::Vector3i dims = ((box.max() - box.min()) / cell_).array().floor().cast<int>().matrix() + Eigen::Vector3i::Ones();
  // Sort points by cell (stable, so points ascend within a cell), then keep non-empty cells.
  std::vector<std::pair<std::int64_t, int>> keyed(pts.size());
  for (std::size_t k = 0; k < pts.size(); ++k) {
    const Eigen::Vector3i v = ((pts[k] - origin) / cell_).array().floor().cast<int>().min(dims.array() - 1).matrix();
    keyed[k] = {(static_cast<std::int64_t>(v.x()) * dims.y() + v.y()) * dims.z() + v.z(), static_cast<int>(k)};
  }
  std::stable_sort(keyed.begin(), keyed.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
  auto pad = [&] {
    while (slot_point_.size() % 4 != 0) slot_point_.push_back(-1);
  };
  for (std::size_t k = 0; k < keyed.size(); ++k) {
    if (k == 0 || keyed[k].first != keyed[k - 1].first) {
      pad();
      cell_first_.push_back(static_cast<int>(slot_point_.size()));
      cell_count_.push_back(0);
    }
    slot_point_.push_back(keyed[k].second);
    ++cell_count_.back();
  }
  pad();
  cell_first_.push_back(static_cast<int>(slot_point_.size()));
  slot_coordinates_.assign(slot_point_.size(), Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
  point_quads_.assign(slot_point_.size() / 4, PointQuad{{kNaN, kNaN, kNaN, kNaN}, {kNaN, kNaN, kNaN, kNaN}, {kNaN, kNaN, kNaN, kNaN},
                                                        {kNaN, kNaN, kNaN, kNaN}, {kNaN, kNaN, kNaN, kNaN}, {kNaN, kNaN, kNaN, kNaN}});
  for (std::size_t e = 0; e < slot_point_.size(); ++e) {
    if (slot_point_[e] < 0) continue;
    const auto k = static_cast<std::size_t>(slot_point_[e]);
    slot_coordinates_[e] = pts[k];
    max_abs_ = max_abs_.cwiseMax(pts[k].cwiseAbs());
    auto& q = point_quads_[e / 4];
    const std::size_t l = e % 4;
    q.x[l] = static_cast<float>(pts[k].x());
    q.y[l] = static_cast<float>(pts[k].y());
    q.z[l] = static_cast<float>(pts[k].z());
    q.nx[l] = static_cast<float>(normals[k].x());
    q.ny[l] = static_cast<float>(normals[k].y());
    q.nz[l] = static_cast<float>(normals[k].z());
  }
  // Per cell: its centre (the middle of its points' box, which keeps the radius small)
  // and radius, and a cone bounding its normals (1e-3 rad of slack for float rounding).
  const std::size_t cells = cell_first_.size() - 1;
  const CellQuad spare{{kNaN, kNaN, kNaN, kNaN}, {kNaN, kNaN, kNaN, kNaN}, {kNaN, kNaN, kNaN, kNaN}, {0.0f, 0.0f, 0.0f, 0.0f}};
  quads_.assign((cells + 3) / 4, spare);
  cell_cones_.resize(cells);
  for (std::size_t c = 0; c < cells; ++c) {
    auto each = [&](auto&& f) {
      for (int e = cell_first_[c]; e < cell_first_[c + 1]; ++e)
        if (slot_point_[static_cast<std::size_t>(e)] >= 0) f(static_cast<std::size_t>(slot_point_[static_cast<std::size_t>(e)]));
    };
    Eigen::AlignedBox3d cell_box;
    each([&](std::size_t k) { cell_box.extend(pts[k]); });
    const Eigen::Vector3f centre = cell_box.center().cast<float>();
    double r = 0.0;
    each([&](std::size_t k) { r = std::max(r, (pts[k] - centre.cast<double>()).norm()); });
    auto& q = quads_[c / 4];
    q.x[c % 4] = centre.x();
    q.y[c % 4] = centre.y();
    q.z[c % 4] = centre.z();
    q.r[c % 4] = std::nextafter(static_cast<float>(r), std::numeric_limits<float>::infinity());
    max_radius_ = std::max(max_radius_, static_cast<double>(q.r[c % 4]));
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    each([&](std::size_t k) { sum += normals[k]; });
    const Eigen::Vector3d axis = sum.norm() > 1e-9 ? Eigen::Vector3d(sum.normalized()) : Eigen::Vector3d::UnitZ();
    double h = 0.0;
    each([&](std::size_t k) { h = std::max(h, std::acos(std::clamp(normals[k].normalized().dot(axis), -1.0, 1.0))); });
    h = sum.norm() > 1e-9 ? h + 1e-3 : std::numbers::pi;
    cell_cones_[c] = {static_cast<float>(axis.x()), static_cast<float>(axis.y()), static_cast<float>(axis.z()),
                      static_cast<float>(h), static_cast<float>(std::cos(h)), static_cast<float>(std::sin(h))};
  }
  for (std::size_t first = 0; first < quads_.size(); first += kQuadsPerGroup) {
    const std::size_t last = std::min(quads_.size(), first + kQuadsPerGroup);
    Eigen::AlignedBox3d box;
    for (std::size_t c = 4 * first; c < std::min(cells, 4 * last); ++c) {
      const auto& q = quads_[c / 4];
      box.extend(Eigen::Vector3d(q.x[c % 4], q.y[c % 4], q.z[c % 4]));
    }
    groups_.push_back({box.center(), 0.5 * box.sizes(), static_cast<int>(first), static_cast<int>(last)});
  }
}


namespace {

// Linear block order of a block grid, (i dims.y + j) dims.z + k: how the constructor
// below builds its tables before storing them in brick order.
struct LinearBlocks {
  Eigen::Vector3i dims;
  std::size_t operator()(int i, int j, int k) const { return static_cast<std::size_t>((i * dims.y() + j) * dims.z() + k); }
  std::size_t operator()(const Eigen::Vector3i& b) const { return (*this)(b.x(), b.y(), b.z()); }
  std::size_t size() const { return static_cast<std::size_t>(dims.cast<std::int64_t>().prod()); }
};

// The distance bytes: per block, the distance from its centre (voxel lo + 3i + 1, with
// lo = min_index - G) to the nearest reachable voxel centre, in units_per_metre, rounded
// down and one unit less for the rounding of the root. Squared distances in voxel units
// by one Felzenszwalb-Huttenlocher pass per axis (core), z first, each sampled at the
// block centres on the axes already done.
std::vector<std::uint8_t> BlockDistanceBytes(const hands::FingerWorkspace& fw, const std::vector<Eigen::Vector3i>& voxel, int G,
                                             const LinearBlocks& blocks, double units_per_metre) {
  constexpr float kInf = std::numeric_limits<float>::infinity();
  const Eigen::Vector3i n = fw.dims();
  const auto nx = static_cast<std::size_t>(n.x()), ny = static_cast<std::size_t>(n.y()), nz = static_cast<std::size_t>(n.z());
  const auto bx = static_cast<std::size_t>(blocks.dims.x()), by = static_cast<std::size_t>(blocks.dims.y()),
             bz = static_cast<std::size_t>(blocks.dims.z());
  std::vector<float> f0(nx * ny * nz, kInf);
  for (const Eigen::Vector3i& v : voxel)
    f0[(static_cast<std::size_t>(v.x()) * ny + static_cast<std::size_t>(v.y())) * nz + static_cast<std::size_t>(v.z())] = 0.0f;
  const int q0 = 1 - G;  // block 0's centre voxel, in workspace voxel coordinates
  DistanceTransformScratch scratch;
  std::vector<double> line, out;
  std::vector<float> g1(nx * ny * bz), g2(nx * by * bz), g3(blocks.size());
  // One line: n values from `in` every in_stride, sampled at m block centres (every third
  // voxel from q0) to `to` every to_stride. Float holds the squared distances exactly
  // (integers below 2^24).
  auto transform = [&](const float* in, std::size_t in_stride, std::size_t n, float* to, std::size_t to_stride, std::size_t m) {
    line.resize(n);
    out.resize(m);
    for (std::size_t t = 0; t < n; ++t) line[t] = in[t * in_stride];
    SquaredDistanceTransform1d(line, q0, 3, out, scratch);
    for (std::size_t t = 0; t < m; ++t) to[t * to_stride] = static_cast<float>(out[t]);
  };
  for (std::size_t i = 0; i < nx * ny; ++i) transform(f0.data() + i * nz, 1, nz, g1.data() + i * bz, 1, bz);
  for (std::size_t i = 0; i < nx; ++i)
    for (std::size_t k = 0; k < bz; ++k) transform(g1.data() + i * ny * bz + k, bz, ny, g2.data() + i * by * bz + k, bz, by);
  for (std::size_t j = 0; j < by; ++j)
    for (std::size_t k = 0; k < bz; ++k) transform(g2.data() + j * bz + k, by * bz, nx, g3.data() + j * bz + k, by * bz, bx);
  std::vector<std::uint8_t> distance(blocks.size());
  for (std::size_t b = 0; b < blocks.size(); ++b) {
    const double units = std::sqrt(g3[b]) * fw.resolution() * units_per_metre;
    distance[b] = static_cast<std::uint8_t>(std::clamp(std::floor(units) - 1.0, 0.0, 255.0));
  }
  return distance;
}

// Per block: the sum of its voxels' pad axes, their mean direction, and the largest
// angle h from the mean to one (-1 for a block without voxels).
struct BlockAxes {
  std::vector<Eigen::Vector3d> sum, axis;
  std::vector<double> h;
};

BlockAxes BlockPadAxes(const hands::FingerWorkspace& fw, const std::vector<Eigen::Vector3i>& voxel, int G, const LinearBlocks& blocks) {
  const std::size_t B = blocks.size();
  BlockAxes out{std::vector<Eigen::Vector3d>(B, Eigen::Vector3d::Zero()), std::vector<Eigen::Vector3d>(B, Eigen::Vector3d::UnitZ()),
                std::vector<double>(B, -1.0)};
  std::vector<std::size_t> cell_block(voxel.size());
  for (std::size_t cell = 0; cell < voxel.size(); ++cell) cell_block[cell] = blocks((voxel[cell] + Eigen::Vector3i::Constant(G)) / 3);
  // The stored axes as decoded (unit to float rounding, 1e-7; kFloatAxisAngle below
  // covers the angle that costs).
  auto axis_of = [&](int cell, int j) -> Eigen::Vector3d { return fw.PoseAxis(cell, j).cast<double>(); };
  for (int cell = 0; cell < fw.num_reachable(); ++cell)
    for (int j = 0; j < fw.NumPoses(cell); ++j) out.sum[cell_block[static_cast<std::size_t>(cell)]] += axis_of(cell, j);
  for (std::size_t b = 0; b < B; ++b)
    if (out.sum[b].norm() > 1e-9) out.axis[b] = out.sum[b].normalized();
  std::vector<double> least(B, 2.0);
  for (int cell = 0; cell < fw.num_reachable(); ++cell) {
    const std::size_t b = cell_block[static_cast<std::size_t>(cell)];
    for (int j = 0; j < fw.NumPoses(cell); ++j) least[b] = std::min(least[b], axis_of(cell, j).dot(out.axis[b]));
  }
  // An axis of length 1 + 1e-7 shrinks an angle by at most sqrt(2e-7) < 5e-4 rad.
  constexpr double kFloatAxisAngle = 5e-4;
  for (std::size_t b = 0; b < B; ++b)
    if (least[b] <= 1.5)
      out.h[b] = out.sum[b].norm() > 1e-9 ? std::acos(std::clamp(least[b], -1.0, 1.0)) + kFloatAxisAngle : std::numbers::pi;
  return out;
}

// Block offsets with a voxel centre within T voxels of a block's centre voxel: per axis,
// the nearest voxel centre of a block d away is 3|d| - 1 voxels from it.
std::vector<Eigen::Vector3i> NearBlockOffsets(double T) {
  const int R = static_cast<int>(std::ceil((T + 1.0) / 3.0));
  auto gap = [](int t) { return std::max(0, 3 * std::abs(t) - 1); };
  std::vector<Eigen::Vector3i> offsets;
  for (int a = -R; a <= R; ++a)
    for (int c = -R; c <= R; ++c)
      for (int d = -R; d <= R; ++d)
        if (double(gap(a)) * gap(a) + double(gap(c)) * gap(c) + double(gap(d)) * gap(d) <= T * T) offsets.emplace_back(a, c, d);
  return offsets;
}

}  // namespace

CoarseReach::CoarseReach(const hands::FingerWorkspace& fw, double margin, double L) {
  Require(std::isfinite(margin) && margin >= 0.0, "coarse workspace margin = {}; need a finite value >= 0", margin);
  const double res = fw.resolution();
  block_ = 3.0 * res;
  slack_ = static_cast<float>(0.5 * std::sqrt(3.0) * res + kFloatBudget);
  // The largest allowance a query gives, which the distance units must exceed at 250.
  const double reach = 0.5 * std::sqrt(3.0) * block_ + margin + slack_;
  units_per_metre_ = static_cast<float>(250.0 / reach);
  units_per_block_ = static_cast<float>(block_ * units_per_metre_);
  // Grow the voxel grid by G voxels, G res >= margin + slack: a point outside is further
  // than that from every reachable voxel centre. Block i spans voxels [lo + 3i, lo + 3i + 3).
  const int G = static_cast<int>(std::ceil((margin + slack_) / res)) + 1;
  const Eigen::Vector3i lo = fw.min_index() - Eigen::Vector3i::Constant(G);
  // Blocks cover the grown grid, ceil((n + 2 G) / 3), rounded up to whole bricks.
  dims_ = ((fw.dims().array() + 2 * G + 2) / 3 + 3) / 4 * 4;
  origin_ = lo.cast<double>() * res;
  const LinearBlocks linear{dims_};
  const std::size_t blocks = linear.size();
  distance_.assign(blocks, 255);
  cones_.assign(blocks, 0u);
  if (fw.num_reachable() == 0) return;
  std::vector<Eigen::Vector3i> voxel(static_cast<std::size_t>(fw.num_reachable()));
  fw.ForEachCell([&](int cell, const Eigen::Vector3i& v) { voxel[static_cast<std::size_t>(cell)] = v; });
  const std::vector<std::uint8_t> distance = BlockDistanceBytes(fw, voxel, G, linear, units_per_metre_);
  // Cones: per block the mean of its voxels' pad axes and the largest angle to one; then
  // per block a test may read, a cone covering the blocks with a voxel centre within
  // T = margin + slack + |x - c_b| (at most half the block diagonal) of its centre: the
  // voxels a point of an admitted cell may lie in.
  const BlockAxes ax = BlockPadAxes(fw, voxel, G, linear);
  const std::vector<Eigen::Vector3i> offsets = NearBlockOffsets((0.5 * std::sqrt(3.0) * block_ + margin + slack_) / res);
  const double read_limit = 0.5 * std::sqrt(3.0) * units_per_block_ + (margin + slack_) * units_per_metre_;
  std::vector<std::uint8_t> readable(blocks, 0);  // a query may admit the block
  for (int i = 0; i < dims_.x(); ++i)
    for (int j = 0; j < dims_.y(); ++j)
      for (int k = 0; k < dims_.z(); ++k) {
        const std::size_t b = linear(i, j, k);
        distance_[IndexOf(i, j, k)] = distance[b];
        readable[b] = distance[b] <= read_limit;
      }
  // Per readable block b, over the non-empty blocks m near it: the mean of their pad
  // axes, and the bound max angle(mean, axis_m) + max h_m of the union of their cones
  // (looser than max (angle + h_m) by less than the spread of h_m, and one acos per b).
  std::vector<Eigen::Vector3i> filled;
  for (int i = 0; i < dims_.x(); ++i)
    for (int j = 0; j < dims_.y(); ++j)
      for (int k = 0; k < dims_.z(); ++k)
        if (ax.h[linear(i, j, k)] >= 0.0) filled.emplace_back(i, j, k);
  auto each_pair = [&](auto&& f) {  // f(b, m) for readable b and non-empty m within T
    for (const auto& at : filled)
      for (const auto& o : offsets) {
        const Eigen::Vector3i t = at - o;
        if ((t.array() < 0).any() || (t.array() >= dims_.array()).any()) continue;
        const std::size_t b = linear(t);
        if (readable[b]) f(b, linear(at));
      }
  };
  std::vector<Eigen::Vector3d> mean(blocks, Eigen::Vector3d::Zero());
  each_pair([&](std::size_t b, std::size_t m) { mean[b] += ax.sum[m]; });
  for (auto& a : mean)
    if (a.norm() > 1e-9) a.normalize();
  std::vector<double> min_dot(blocks, 1.0), max_h(blocks, 0.0);
  each_pair([&](std::size_t b, std::size_t m) {
    min_dot[b] = std::min(min_dot[b], mean[b].dot(ax.axis[m]));
    max_h[b] = std::max(max_h[b], ax.h[m]);
  });
  for (int i = 0; i < dims_.x(); ++i)
    for (int j = 0; j < dims_.y(); ++j)
      for (int k = 0; k < dims_.z(); ++k) {
        const std::size_t b = linear(i, j, k);
        if (!readable[b] || !(mean[b].norm() > 0.5)) continue;  // the whole sphere (0)
        const double half = std::acos(std::clamp(min_dot[b], -1.0, 1.0)) + max_h[b];
        // 1e-3 rad of slack covers the float rounding of the test; kPadAxisAngle the
        // stored axes' rounding.
        cones_[IndexOf(i, j, k)] = PackedCone::Pack(mean[b], half + L + 1e-3 + kPadAxisAngle);  // 0 (whole sphere) from pi on
      }
}

Eigen::Vector3d CoarseReach::BlockCentre(std::size_t b) const {
  const Eigen::Vector3i bricks = dims_ / 4;
  const int in = static_cast<int>(b % 64);
  const std::size_t brick = b / 64;
  const int k = static_cast<int>(brick % static_cast<std::size_t>(bricks.z()));
  const std::size_t rest = brick / static_cast<std::size_t>(bricks.z());
  const int j = static_cast<int>(rest % static_cast<std::size_t>(bricks.y()));
  const int i = static_cast<int>(rest / static_cast<std::size_t>(bricks.y()));
  const Eigen::Vector3i v = 4 * Eigen::Vector3i(i, j, k) + Eigen::Vector3i(in / 16, in / 4 % 4, in % 4);
  return origin_ + (v.cast<double>().array() + 0.5).matrix() * block_;
}

namespace {
// Thesis 3.5.2: angle(n, pad axis) <= min(2 atan(mu), pad half-angle).
double DirectionalLimit(double mu, double pad_half_angle) { return std::min(2.0 * std::atan(mu), pad_half_angle); }

// Every cache line of [first, last).
template <class T>
void PrefetchLines(const T* first, const T* last) {
  for (const char *a = reinterpret_cast<const char*>(first), *b = reinterpret_cast<const char*>(last); a < b; a += 64)
    __builtin_prefetch(a);
}
}  // namespace

std::uint32_t PackedCone::Pack(const Eigen::Vector3d& axis, double half_angle) {
  if (!(half_angle < std::numbers::pi) || !(axis.norm() > 1e-9)) return 0;
  const Eigen::Vector3d a = axis.normalized();
  const double l1 = std::abs(a.x()) + std::abs(a.y()) + std::abs(a.z());
  double u = a.x() / l1, v = a.y() / l1;
  if (a.z() < 0.0) {
    const double fu = (1.0 - std::abs(v)) * (u >= 0.0 ? 1.0 : -1.0), fv = (1.0 - std::abs(u)) * (v >= 0.0 ? 1.0 : -1.0);
    u = fu;
    v = fv;
  }
  auto quantize = [](double x) { return static_cast<std::uint32_t>(std::clamp(std::lround((x + 1.0) * 0.5 * 2047.0), 0L, 2047L)); };
  const std::uint32_t packed = quantize(u) << 21 | quantize(v) << 10;
  // Widen by the angle between the axis and its decoded value.
  const Eigen::Vector3d decoded = Axis(packed).cast<double>().normalized();
  const double total = half_angle + std::acos(std::clamp(decoded.dot(a), -1.0, 1.0));
  const double q = std::ceil(total / kAngleStep);  // half-angle q * kAngleStep >= total
  return q >= 1023.0 ? 0u : packed | (1023u - static_cast<std::uint32_t>(q));
}

const std::array<float, 1024> PackedCone::kCos = [] {
  std::array<float, 1024> t{};
  t[0] = -2.0f;  // below any float dot product of unit vectors
  for (std::uint32_t s = 1; s < 1024; ++s) t[s] = static_cast<float>(std::cos((1023.0 - s) * kAngleStep) - 1e-5);
  return t;
}();

ReachBits::ReachBits(const hands::FingerWorkspace& fw, double mu, double L)
    : res_(fw.resolution()), mu_(mu), min_index_(fw.min_index()), dims_(fw.dims()) {
  bricks_ = (dims_.array() + 3) / 4;
  words_.assign(static_cast<std::size_t>(bricks_.cast<std::int64_t>().prod()), Word{});
  // Reachable voxels in key order: that order is the rank.
  std::vector<std::pair<std::size_t, int>> voxels;
  voxels.reserve(static_cast<std::size_t>(fw.num_reachable()));
  fw.ForEachCell([&](int cell, const Eigen::Vector3i& v) {
    const std::size_t i = KeyOf(v);
    words_[i >> 6].bits |= std::uint64_t{1} << (i & 63);
    voxels.emplace_back(i, cell);
  });
  // (The workspace's cells are in this brick order already.)
  if (!std::is_sorted(voxels.begin(), voxels.end())) std::sort(voxels.begin(), voxels.end());
  std::uint32_t rank = 0;
  for (auto& w : words_) {
    w.rank = rank;
    rank += static_cast<std::uint32_t>(std::popcount(w.bits));
  }
  auto stored = [&](int cell, int j) {
    const Eigen::Vector3f a = fw.PoseAxis(cell, j);
    return std::array<float, 3>{a.x(), a.y(), a.z()};
  };
  entries_.reserve(voxels.size() + 1);
  cells_.reserve(voxels.size());
  for (const auto& [i, cell] : voxels) {
    const int poses = fw.NumPoses(cell);
    entries_.push_back({poses == 0 ? std::array<float, 3>{0.0f, 0.0f, 0.0f} : stored(cell, 0), static_cast<std::uint32_t>(more_.size())});
    for (int j = 1; j < poses; ++j) more_.push_back(stored(cell, j));
    cells_.push_back(cell);
  }
  entries_.push_back({{0.0f, 0.0f, 0.0f}, static_cast<std::uint32_t>(more_.size())});
  if (L < 0.0) return;
  // Brick cones: the mean of the brick's pad axes and the largest angle to one, widened
  // by the axis's quantization error, L, 1e-3 rad for float rounding (as the coarse
  // cones) and the stored axes' rounding, so that a normal within L of any exact pad axis
  // of the brick passes.
  // The stored axes (entries, in rank order), normalised in double once.
  std::vector<Eigen::Vector3d> unit_axis;
  std::vector<std::uint32_t> first_axis(voxels.size() + 1, 0);
  unit_axis.reserve(fw.num_poses());
  auto unit = [](const std::array<float, 3>& a) { return Eigen::Vector3f(a[0], a[1], a[2]).cast<double>().normalized(); };
  for (std::size_t r = 0; r < voxels.size(); ++r) {
    first_axis[r] = static_cast<std::uint32_t>(unit_axis.size());
    if (fw.NumPoses(voxels[r].second) > 0) unit_axis.push_back(unit(entries_[r].axis));
    for (const auto& a : more_axes(static_cast<int>(r))) unit_axis.push_back(unit(a));
  }
  first_axis.back() = static_cast<std::uint32_t>(unit_axis.size());
  for (std::size_t first = 0; first < voxels.size();) {
    const std::size_t w = voxels[first].first >> 6;
    std::size_t last = first;
    while (last < voxels.size() && voxels[last].first >> 6 == w) ++last;
    const std::size_t begin = first;
    first = last;
    auto each_axis = [&](auto&& f) {
      for (std::uint32_t a = first_axis[begin]; a < first_axis[last]; ++a) f(unit_axis[a]);
    };
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    each_axis([&](const Eigen::Vector3d& a) { sum += a; });
    if (sum.norm() < 1e-9) continue;  // no cone
    const Eigen::Vector3d axis = sum.normalized();
    double least = 1.0;  // acos is decreasing: the largest angle is that of the least dot
    each_axis([&](const Eigen::Vector3d& a) { least = std::min(least, a.dot(axis)); });
    const double h = std::acos(std::clamp(least, -1.0, 1.0));
    words_[w].cone = PackedCone::Pack(axis, h + L + 1e-3 + kPadAxisAngle);
  }
}

ReachabilityIndex BuildReachabilityIndex(const hands::HandModel& hand, const hands::HandWorkspace& ws,
                                         const objects::ObjectModel& object, double cell_size, double mu) {
  Require(std::isfinite(mu) && mu >= 0.0, "reachability index mu = {}; need a finite value >= 0", mu);
  Require(ws.fingers.size() == hand.fingers().size(), "workspace has {} fingers but hand {} has {}", ws.fingers.size(),
          hand.name(), hand.fingers().size());
  auto index = std::make_shared<ReachabilityIndex::Tables>();
  const auto& shell = object.shell();
  for (std::size_t f = 0; f < ws.fingers.size(); ++f) {
    const double r = hand.fingers()[f].radius;
    int grid = -1;
    for (std::size_t g = 0; g < index->radii.size(); ++g)
      if (index->radii[g] == r) grid = static_cast<int>(g);
    if (grid < 0) {
      std::vector<Eigen::Vector3d> centres(shell.size());
      for (std::size_t k = 0; k < shell.size(); ++k) centres[k] = shell.p_O[k] - r * shell.n_O[k];
      grid = static_cast<int>(index->radii.size());
      index->radii.push_back(r);
      index->tip_centre_grids.emplace_back(centres, shell.n_O, cell_size);
    }
    index->finger_grid.push_back(grid);
  }
  // The per-finger tables are independent (and deterministic): one task per finger.
  index->coarse.resize(ws.fingers.size());
  index->bits.resize(ws.fingers.size());
  tbb::parallel_for(std::size_t{0}, ws.fingers.size(), [&](std::size_t f) {
    const double L = DirectionalLimit(mu, hand.fingers()[f].pad_half_angle);
    // Every tip centre of a grid cell lies within the grid's largest radius of the cell centre.
    index->coarse[f] = CoarseReach(ws.fingers[f], index->tip_centre_grids[static_cast<std::size_t>(index->finger_grid[f])].max_radius(), L);
    index->bits[f] = ReachBits(ws.fingers[f], mu, L);
  });
  return ReachabilityIndex(std::move(index));
}

namespace {

// The directional check (3.5.2) of a point with normal n_P (palm frame) whose tip centre
// lies in workspace cell `cell`, whose count stored (rounded) pad axes are axis(j): the
// pose of the best axis within the limit, the first of equals (pose order), or -1.
// Decided on the stored axes unless a dot product lies within their error of the limit or
// of another pose's; then on the exact axes, which forward kinematics of the pose's joint
// values gives (rarely needed), so that the result is the exact axes'.
template <class Axis>
int BestPose(const hands::Finger& finger, const hands::FingerWorkspace& fw, int cell, int count, Axis&& axis,
             const Eigen::Vector3f& n_P, float cos_limit, int& exact_tests) {
  constexpr float kDotSlack = hands::kPadAxisError * 1.01f + 1e-6f;
  auto dot = [&](const std::array<float, 3>& a) { return n_P.x() * a[0] + n_P.y() * a[1] + n_P.z() * a[2]; };
  float best = -2.0f, second = -2.0f;
  int best_pose = -1;
  bool unsure = false;
  for (int j = 0; j < count; ++j) {
    const float d = dot(axis(j));
    if (std::abs(d - cos_limit) <= kDotSlack) unsure = true;
    if (d < cos_limit) continue;
    if (d > best) {
      second = best;
      best = d;
      best_pose = j;
    } else {
      second = std::max(second, d);
    }
  }
  if (best_pose >= 0 && second >= cos_limit && best - second <= 2.0f * kDotSlack) unsure = true;
  if (!unsure) return best_pose;
  ++exact_tests;
  best = -2.0f;
  best_pose = -1;
  for (int j = 0; j < fw.NumPoses(cell); ++j) {
    const Eigen::Vector3f a = fw.ExactPoseAxis(finger, cell, j);
    const float d = n_P.x() * a.x() + n_P.y() * a.y() + n_P.z() * a.z();
    if (d >= cos_limit && d > best) {
      best = d;
      best_pose = j;
    }
  }
  return best_pose;
}

}  // namespace

ReachabilityIndex::ReachabilityIndex() : tables_(std::make_shared<const Tables>()) {}
ReachabilityIndex::ReachabilityIndex(std::shared_ptr<const Tables> tables) : tables_(std::move(tables)) {}
bool ReachabilityIndex::direct() const { return tables_->direct; }

ReachabilityScratch::ReachabilityScratch() : impl_(std::make_unique<Impl>()) {}
ReachabilityScratch::~ReachabilityScratch() = default;
ReachabilityScratch::ReachabilityScratch(ReachabilityScratch&&) noexcept = default;
ReachabilityScratch& ReachabilityScratch::operator=(ReachabilityScratch&&) noexcept = default;

ReachabilityIndex DirectReachabilityIndex(const hands::HandModel& hand) {
  auto index = std::make_shared<ReachabilityIndex::Tables>();
  index->direct = true;
  index->finger_grid.assign(hand.fingers().size(), -1);
  return ReachabilityIndex(std::move(index));
}

namespace {

// Every shell point of finger f, with the indexed path's arithmetic: the tip centre located
// by X_VO (LocateScaled's rule), the normal turned in float (DirectReachabilityIndex).
void DirectReach(const hands::Finger& finger, const hands::FingerWorkspace& fw, const objects::PointShell& shell,
                 const Eigen::Isometry3d& X_PO, const Eigen::Matrix3f& R_PO_f, float cos_limit, FingerReach& reach,
                 ReachabilityResult& out) {
  const Eigen::Affine3d X_VO = Eigen::Scaling(1.0 / fw.resolution()) * X_PO;
  const double r = finger.radius;
  for (std::size_t k = 0; k < shell.size(); ++k) {
    const Eigen::Vector3d c_O = shell.p_O[k] - r * shell.n_O[k];
    const int cell = fw.CellOfVoxel(FloorToInt((X_VO * c_O).eval()) - fw.min_index());
    if (cell < 0) continue;
    const Eigen::Vector3f n = shell.n_O[k].cast<float>();
    Eigen::Vector3f n_P;
    for (int i = 0; i < 3; ++i) n_P[i] = R_PO_f(i, 0) * n[0] + R_PO_f(i, 1) * n[1] + R_PO_f(i, 2) * n[2];
    std::array<float, 3> stored[hands::kMaxPosesPerVoxel];
    const int count = std::min(fw.NumPoses(cell), hands::kMaxPosesPerVoxel);
    for (int j = 0; j < count; ++j) {
      const Eigen::Vector3f a = fw.PoseAxis(cell, j);
      stored[j] = {a.x(), a.y(), a.z()};
    }
    const int best_pose = BestPose(finger, fw, cell, count, [&](int j) -> const std::array<float, 3>& { return stored[j]; }, n_P,
                                   cos_limit, out.exact_direction_tests);
    if (best_pose < 0) continue;
    reach.points.push_back({static_cast<int>(k), cell, best_pose});
    reach.mask[k] = 1;
  }
  out.candidates_tested += static_cast<int>(shell.size());
}

// One finger's indexed test (3.5.2 with the tables of reachability_tables.h). It runs in
// waves over all of the finger's candidates, each wave fetching what the next one reads:
// the planner calls this with a cold cache, and with one memory round trip (about 0.3 us
// here) per stage and cell the misses would be serialised.
struct IndexedReach {
  const hands::Finger& finger;
  const hands::FingerWorkspace& fw;
  const CoarseReach& coarse;
  const ReachBits& bits;
  const ShellIndex& grid;
  const Eigen::Isometry3d& X_PO;
  const Eigen::Matrix3f& R_PO_f;
  float cos_limit;
  bool use_cones;  // the tables' cones are for the index's mu only
  ReachabilityScratch::Impl& sc;
  FingerReach& reach;
  ReachabilityResult& out;

  void Run() {
    const Eigen::Matrix<float, 3, 4> M_BO = (coarse.block_from_P() * X_PO).matrix().topRows<3>().cast<float>();
    // The float cell test holds while its rounding stays within the index's budget
    // (coordinates within about 10 m). Beyond that only its in-grid test is kept, which
    // has a voxel of room (a cell that may hold a reachable point lies a voxel inside the
    // grown grid), and the cones go with the distance test.
    const double cell_error = FloatAffineError(M_BO, grid.max_abs()).norm() * coarse.block();
    Require(cell_error < fw.resolution(), "reachability: object coordinates up to {} m are too large for the float cell test",
            grid.max_abs().maxCoeff());
    const bool exact_cells = cell_error <= CoarseReach::kFloatBudget;
    const bool cones = use_cones && exact_cells;
    LocateCells(M_BO);
    FilterCells(exact_cells, cones);
    const int tested = LocatePoints(cones);
    const std::size_t kept = FilterPoints();
    // 6. The exact directional check.
    for (std::size_t k = 0; k < kept; ++k) TestDirection(sc.points[k].slot, static_cast<int>(sc.points[k].voxel_key_or_rank), sc.points[k].n_P);
    out.candidates_tested += tested;
    // Ascending point order, independent of the grid's visiting order.
    std::sort(reach.points.begin(), reach.points.end(),
              [](const ReachablePoint& a, const ReachablePoint& b) { return a.point < b.point; });
  }

  // 1. Cells in the grown workspace grid: their blocks' distance bounds are fetched. A run
  // of records is skipped when the box of its cell centres lies outside the grid along an
  // axis, with a margin of the float test's rounding (Locate4 then locates none of them).
  void LocateCells(const Eigen::Matrix<float, 3, 4>& M_BO) {
    sc.cells.clear();
    const auto& quads = grid.cell_quads();
    const Eigen::Matrix3d A_BO = M_BO.leftCols<3>().cast<double>();
    const Eigen::Vector3d t_BO = M_BO.col(3).cast<double>();
    const Eigen::Array3d grid_end = coarse.dims().cast<double>().array();
    const double group_margin = 4.0 * static_cast<double>(FloatAffineError(M_BO, grid.max_abs()).norm()) + 1e-3;
    for (const auto& g : grid.quad_groups()) {
      const Eigen::Array3d x = (A_BO * g.centre + t_BO).array();
      const Eigen::Array3d e = (A_BO.cwiseAbs() * g.half).array() + group_margin;
      if (((x + e) < 0.0).any() || ((x - e) >= grid_end).any()) continue;
      for (int i = g.first; i < g.last; ++i) {
        const auto& q = quads[static_cast<std::size_t>(i)];
        coarse.Locate4(M_BO, q.x.data(), q.y.data(), q.z.data(), q.r.data(), [&](int lane, const CoarseReach::Query& query) {
          coarse.Prefetch(query.block);  // (the last record's spare lanes are NaN and never located)
          sc.cells.push_back({4 * i + lane, query});
        });
      }
    }
  }

  // 2. Cells that may hold a reachable point by distance; their blocks' cones are fetched.
  // 3. Cells whose block cone admits their normals; their points' normals and tip centres
  // are fetched.
  void FilterCells(bool exact_cells, bool cones) {
    std::size_t kept = 0;
    for (const auto& c : sc.cells) {
      if (exact_cells && !coarse.MayReachAt(c.query)) continue;
      sc.cells[kept++] = c;
      coarse.PrefetchCone(c.query.block);
    }
    sc.cells.resize(kept);
    kept = 0;
    const auto& point_quads = grid.point_quads();
    for (const auto& c : sc.cells) {
      const NormalCone& nc = grid.cell_cone(c.cell);
      if (cones && !coarse.MayPassDirection(c.query.block, R_PO_f * Eigen::Vector3f(nc.x, nc.y, nc.z), nc)) continue;
      sc.cells[kept++] = c;
      PrefetchLines(point_quads.data() + grid.cell_first(c.cell) / 4, point_quads.data() + grid.cell_last(c.cell) / 4);
    }
    sc.cells.resize(kept);
  }

  // 4. The cells' points, four at a time: culled by their own normal against the block's
  // cone (in cache), then located in the voxel grid (c = p - r n, in voxel units by one
  // affine map; in float, and in double only within the float error of a voxel face); the
  // bit words are fetched. Returns the points tested.
  int LocatePoints(bool cones) {
    const auto& point_quads = grid.point_quads();
    const Eigen::Affine3d X_VO = Eigen::Scaling(1.0 / bits.resolution()) * X_PO;
    const Eigen::Matrix<float, 3, 4> M_VO =
        (Eigen::Translation3d(-bits.min_index().cast<double>()) * X_VO).matrix().topRows<3>().cast<float>();
    const Eigen::Vector3f eps = FloatAffineError(M_VO, grid.max_abs());
    sc.points.clear();
    int tested = 0;
    for (const auto& c : sc.cells) {
      const std::uint32_t block_cone = cones ? coarse.ConeAt(c.query.block) : 0u;
      const Eigen::Vector3f cone_axis = PackedCone::Axis(block_cone).normalized();
      const float cone_cos = PackedCone::CosHalfAngle(block_cone);
      const int first = grid.cell_first(c.cell), last = grid.cell_last(c.cell);
      tested += grid.cell_count(c.cell);
      for (int e0 = first; e0 < last; e0 += 4) {
        const auto& q = point_quads[static_cast<std::size_t>(e0 / 4)];
        const Float4 n[3] = {LoadFloat4(q.nx.data()), LoadFloat4(q.ny.data()), LoadFloat4(q.nz.data())};
        Float4 n_P[3];
        for (int i = 0; i < 3; ++i) n_P[i] = R_PO_f(i, 0) * n[0] + R_PO_f(i, 1) * n[1] + R_PO_f(i, 2) * n[2];
        const Int4 facing = n_P[0] * cone_axis.x() + n_P[1] * cone_axis.y() + n_P[2] * cone_axis.z() >= cone_cos;
        if (!(facing[0] | facing[1] | facing[2] | facing[3])) continue;  // (spare slots: NaN, never facing)
        auto push = [&](int lane, std::size_t key) {
          bits.PrefetchWord(key);
          sc.points.push_back({Eigen::Vector3f(n_P[0][lane], n_P[1][lane], n_P[2][lane]), e0 + lane, key});
        };
        bits.Locate4(M_VO, eps, q.x.data(), q.y.data(), q.z.data(), facing, push, [&](int lane) {
          const std::size_t key = bits.LocateScaled(X_VO * grid.slot_coordinates(e0 + lane));
          if (key != ReachBits::kOutside) push(lane, key);
        });
      }
    }
    return tested;
  }

  // 5. Points on a reachable voxel whose brick cone admits the normal, their voxel keys
  // replaced by ranks; their entries are fetched. Returns how many are kept (in front).
  std::size_t FilterPoints() {
    std::size_t kept = 0;
    for (const auto& pt : sc.points) {
      const int rank = bits.RankAt(pt.voxel_key_or_rank);
      if (rank < 0 || (use_cones && !bits.MayPassDirection(pt.voxel_key_or_rank, pt.n_P))) continue;
      bits.PrefetchEntry(rank);
      sc.points[kept++] = {pt.n_P, pt.slot, static_cast<std::size_t>(rank)};
    }
    return kept;
  }

  void TestDirection(int slot, int rank, const Eigen::Vector3f& n_P) {
    const ReachBits::Entry& entry = bits.entry(rank);
    const auto more = bits.more_axes(rank);
    const int cell = bits.cell(rank);
    const int best_pose = BestPose(finger, fw, cell, static_cast<int>(more.size()) + 1,
                                   [&](int j) -> const std::array<float, 3>& { return j == 0 ? entry.axis : more[static_cast<std::size_t>(j) - 1]; },
                                   n_P, cos_limit, out.exact_direction_tests);
    if (best_pose < 0) return;
    const int k = grid.slot_point(slot);
    reach.points.push_back({k, cell, best_pose});
    reach.mask[static_cast<std::size_t>(k)] = 1;
  }
};

}  // namespace

void ComputeReachableSets(const hands::HandModel& hand, const hands::HandWorkspace& ws, const objects::ObjectModel& object,
                          const ReachabilityIndex& handle, const Eigen::Isometry3d& X_OP, double mu,
                          ReachabilityScratch& scratch, ReachabilityResult& out) {
  const ReachabilityIndex::Tables& index = handle.tables();
  const auto& shell = object.shell();
  const int nf = static_cast<int>(hand.fingers().size());
  Require(static_cast<int>(ws.fingers.size()) == nf && (index.direct || static_cast<int>(index.coarse.size()) == nf),
          "workspace has {} fingers and the reachability index {}, but hand {} has {}", ws.fingers.size(),
          index.coarse.size(), hand.name(), nf);
  out.fingers.resize(static_cast<std::size_t>(nf));
  out.candidates_tested = 0;
  out.exact_direction_tests = 0;
  const Eigen::Isometry3d X_PO = X_OP.inverse();
  const Eigen::Matrix3f R_PO_f = X_PO.linear().cast<float>();
  for (int f = 0; f < nf; ++f) {
    const auto& finger = hand.fingers()[static_cast<std::size_t>(f)];
    const auto& fw = ws.fingers[static_cast<std::size_t>(f)];
    auto& reach = out.fingers[static_cast<std::size_t>(f)];
    if (reach.mask.size() != shell.size()) {
      reach.mask.assign(shell.size(), 0);
    } else {
      for (const auto& r : reach.points) reach.mask[static_cast<std::size_t>(r.point)] = 0;
    }
    reach.points.clear();
    if (fw.num_reachable() == 0) continue;
    // Directional check (3.5.2): angle(n, pad axis) <= min(2 atan(mu), pad half-angle).
    const float cos_limit = static_cast<float>(std::cos(DirectionalLimit(mu, finger.pad_half_angle)));
    if (index.direct) {
      DirectReach(finger, fw, shell, X_PO, R_PO_f, cos_limit, reach, out);
      continue;
    }
    const auto fi = static_cast<std::size_t>(f);
    IndexedReach{finger, fw, index.coarse[fi], index.bits[fi],
                 index.tip_centre_grids[static_cast<std::size_t>(index.finger_grid[fi])], X_PO, R_PO_f, cos_limit,
                 index.bits[fi].mu() == mu, scratch.impl(), reach, out}
        .Run();
  }
}

}  // namespace graspmap::pipeline
