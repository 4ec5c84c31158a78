#include "graspmap/pipeline/reachability.h"

#include <algorithm>
#include <cmath>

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
  points_.reserve(pts.size());
  for (std::size_t k = 0; k < keyed.size(); ++k) {
    if (k == 0 || keyed[k].first != keyed[k - 1].first) {
      std::int64_t c = keyed[k].first;
      const int z = static_cast<int>(c % dims.z());
      c /= dims.z();
      const int y = static_cast<int>(c % dims.y());
      const int x = static_cast<int>(c / dims.y());
      centres_.push_back(origin + (Eigen::Vector3d(x, y, z).array() + 0.5).matrix() * cell_);
      cell_first_.push_back(static_cast<int>(points_.size()));
    }
    points_.push_back(keyed[k].second);
  }
  cell_first_.push_back(static_cast<int>(points_.size()));
  grouped_points_.reserve(points_.size());
  grouped_normals_.reserve(points_.size());
  for (const int k : points_) {
    grouped_points_.push_back(pts[static_cast<std::size_t>(k)]);
    grouped_normals_.push_back(normals[static_cast<std::size_t>(k)].cast<float>());
  }
  // Per cell, a cone bounding its points' normals (1e-3 rad of slack for float rounding).
  cell_cones_.resize(centres_.size());
  for (std::size_t c = 0; c < centres_.size(); ++c) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (int e = cell_first_[c]; e < cell_first_[c + 1]; ++e) sum += normals[static_cast<std::size_t>(points_[static_cast<std::size_t>(e)])];
    const Eigen::Vector3d axis = sum.norm() > 1e-9 ? Eigen::Vector3d(sum.normalized()) : Eigen::Vector3d::UnitZ();
    double h = 0.0;
    for (int e = cell_first_[c]; e < cell_first_[c + 1]; ++e)
      h = std::max(h, std::acos(std::clamp(normals[static_cast<std::size_t>(points_[static_cast<std::size_t>(e)])].normalized().dot(axis), -1.0, 1.0)));
    h = sum.norm() > 1e-9 ? h + 1e-3 : M_PI;
    cell_cones_[c] = {static_cast<float>(axis.x()), static_cast<float>(axis.y()), static_cast<float>(axis.z()),
                      static_cast<float>(h), static_cast<float>(std::cos(h)), static_cast<float>(std::sin(h))};
  }
}

CoarseReach::CoarseReach(const hands::FingerWorkspace& fw, double block, double margin, double L) : block_(block) {
  if (fw.num_reachable() == 0) return;
  // Blocks cover the workspace grid grown by the margin on every side.
  const Eigen::Vector3d lo = fw.min_index().cast<double>() * fw.resolution() - Eigen::Vector3d::Constant(margin);
  const Eigen::Vector3d hi = (fw.min_index() + fw.dims()).cast<double>() * fw.resolution() + Eigen::Vector3d::Constant(margin);
  origin_ = lo;
  dims_ = ((hi - lo) / block_).array().ceil().cast<int>().matrix();
  std::vector<std::uint8_t> set(static_cast<std::size_t>(dims_.prod()), 0);
  // Mark each reachable voxel's block, then dilate by R = ceil(margin / block) blocks
  // along each axis (separable, with prefix sums): a block within margin of a reachable
  // voxel in every coordinate is set, which is conservative for the Euclidean margin.
  for (int cell = 0; cell < fw.num_reachable(); ++cell) {
    const Eigen::Vector3i v = ((fw.CellCenter(cell) - origin_) / block_).array().floor().cast<int>().matrix();
    set[static_cast<std::size_t>((v.x() * dims_.y() + v.y()) * dims_.z() + v.z())] = 1;
  }
  // A voxel's points lie within res/2 of its centre (per coordinate), so a point within
  // margin of the voxel is within margin + res/2 of the centre's block: R blocks.
  const int R = static_cast<int>(std::ceil((margin + 0.5 * fw.resolution()) / block_));
  std::vector<int> prefix;
  for (int axis = 0; axis < 3; ++axis) {
    const int len = dims_(axis);
    const int stride = axis == 0 ? dims_.y() * dims_.z() : axis == 1 ? dims_.z() : 1;
    std::vector<std::uint8_t> next(set.size(), 0);
    prefix.assign(static_cast<std::size_t>(len) + 1, 0);
    for (int i = 0; i < dims_.x(); ++i)
      for (int j = 0; j < dims_.y(); ++j)
        for (int k = 0; k < dims_.z(); ++k) {
          const Eigen::Vector3i at(i, j, k);
          if (at(axis) != 0) continue;  // one line per (other two coordinates)
          const int base = (i * dims_.y() + j) * dims_.z() + k;
          for (int t = 0; t < len; ++t) prefix[static_cast<std::size_t>(t) + 1] = prefix[static_cast<std::size_t>(t)] + set[static_cast<std::size_t>(base + t * stride)];
          for (int t = 0; t < len; ++t) {
            const int lo_t = std::max(0, t - R), hi_t = std::min(len, t + R + 1);
            next[static_cast<std::size_t>(base + t * stride)] = prefix[static_cast<std::size_t>(hi_t)] > prefix[static_cast<std::size_t>(lo_t)];
          }
        }
    set.swap(next);
  }
  set_.assign((set.size() + 63) / 64, 0);
  for (std::size_t b = 0; b < set.size(); ++b) set_[b >> 6] |= std::uint64_t{set[b]} << (b & 63);
  if (L < 0.0) return;
  // Direction cones: per block the mean of its voxels' pad axes and the largest angle to
  // one; then per set block, a cone covering the cones of every block within R along each
  // axis (the blocks whose voxels a tip centre admitted by the block may lie in).
  const auto blocks = set.size();
  std::vector<Eigen::Vector3d> sum(blocks, Eigen::Vector3d::Zero());
  auto block_of = [&](int cell) {
    const Eigen::Vector3i v = ((fw.CellCenter(cell) - origin_) / block_).array().floor().cast<int>().matrix();
    return static_cast<std::size_t>((v.x() * dims_.y() + v.y()) * dims_.z() + v.z());
  };
  auto axis_of = [](const auto& pose) {
    return Eigen::Vector3f(pose.pad_axis_P[0], pose.pad_axis_P[1], pose.pad_axis_P[2]).cast<double>().normalized();
  };
  for (int cell = 0; cell < fw.num_reachable(); ++cell)
    for (const auto& pose : fw.Poses(cell)) sum[block_of(cell)] += axis_of(pose);
  std::vector<Eigen::Vector3d> axis(blocks, Eigen::Vector3d::UnitZ());
  std::vector<double> h(blocks, -1.0);  // -1: no voxel
  for (std::size_t b = 0; b < blocks; ++b)
    if (sum[b].norm() > 1e-9) axis[b] = sum[b].normalized();
  for (int cell = 0; cell < fw.num_reachable(); ++cell) {
    const std::size_t b = block_of(cell);
    for (const auto& pose : fw.Poses(cell)) {
      const double a = sum[b].norm() > 1e-9 ? std::acos(std::clamp(axis_of(pose).dot(axis[b]), -1.0, 1.0)) : M_PI;
      h[b] = std::max(h[b], a);
    }
  }
  cones_.assign(blocks, kUnset);
  for (int i = 0; i < dims_.x(); ++i)
    for (int j = 0; j < dims_.y(); ++j)
      for (int k = 0; k < dims_.z(); ++k) {
        const std::size_t b = static_cast<std::size_t>((i * dims_.y() + j) * dims_.z() + k);
        if (!set[b]) continue;
        Eigen::Vector3d mean = Eigen::Vector3d::Zero();
        auto each = [&](auto&& f) {
          for (int a = std::max(0, i - R); a <= std::min(dims_.x() - 1, i + R); ++a)
            for (int c = std::max(0, j - R); c <= std::min(dims_.y() - 1, j + R); ++c)
              for (int d = std::max(0, k - R); d <= std::min(dims_.z() - 1, k + R); ++d) {
                const std::size_t n = static_cast<std::size_t>((a * dims_.y() + c) * dims_.z() + d);
                if (h[n] >= 0.0) f(n);
              }
        };
        each([&](std::size_t n) { mean += sum[n]; });
        double half = M_PI;
        if (mean.norm() > 1e-9) {
          mean.normalize();
          half = 0.0;
          each([&](std::size_t n) { half = std::max(half, std::acos(std::clamp(mean.dot(axis[n]), -1.0, 1.0)) + h[n]); });
        }
        // 1e-3 rad of slack covers the float rounding of the test.
        const double total = half + L + 1e-3;
        cones_[b] = PackedCone::Pack(mean, total);  // 0 (whole sphere) from pi on
        Require(cones_[b] != kUnset, "coarse workspace: block cone {} packs to the unset code", total);
      }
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
  if (!(half_angle < M_PI) || !(axis.norm() > 1e-9)) return 0;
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
  for (int cell = 0; cell < fw.num_reachable(); ++cell) {
    const std::size_t i = KeyOf(FloorToInt((fw.CellCenter(cell) / res_).eval()) - min_index_);
    words_[i >> 6].bits |= std::uint64_t{1} << (i & 63);
    voxels.emplace_back(i, cell);
  }
  std::sort(voxels.begin(), voxels.end());
  std::uint32_t rank = 0;
  for (auto& w : words_) {
    w.rank = rank;
    rank += static_cast<std::uint32_t>(std::popcount(w.bits));
  }
  entries_.reserve(voxels.size() + 1);
  cells_.reserve(voxels.size());
  for (const auto& [i, cell] : voxels) {
    const auto poses = fw.Poses(cell);
    entries_.push_back({poses.empty() ? std::array<float, 3>{0.0f, 0.0f, 0.0f} : poses[0].pad_axis_P,
                        static_cast<std::uint32_t>(more_.size())});
    for (std::size_t j = 1; j < poses.size(); ++j) more_.push_back(poses[j].pad_axis_P);
    cells_.push_back(cell);
  }
  entries_.push_back({{0.0f, 0.0f, 0.0f}, static_cast<std::uint32_t>(more_.size())});
  if (L < 0.0) return;
  // Brick cones: the mean of the brick's pad axes and the largest angle to one, widened
  // by the axis's quantization error, L and 1e-3 rad for float rounding (as the coarse
  // cones), so that a normal within L of any pad axis of the brick passes.
  auto axis_of = [](const std::array<float, 3>& a) { return Eigen::Vector3f(a[0], a[1], a[2]).cast<double>().normalized(); };
  for (std::size_t first = 0; first < voxels.size();) {
    const std::size_t w = voxels[first].first >> 6;
    std::size_t last = first;
    while (last < voxels.size() && voxels[last].first >> 6 == w) ++last;
    const std::size_t begin = first;
    first = last;
    auto each_axis = [&](auto&& f) {
      for (std::size_t k = begin; k < last; ++k)
        for (const auto& pose : fw.Poses(voxels[k].second)) f(axis_of(pose.pad_axis_P));
    };
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    each_axis([&](const Eigen::Vector3d& a) { sum += a; });
    if (sum.norm() < 1e-9) continue;  // no cone
    const Eigen::Vector3d axis = sum.normalized();
    double h = 0.0;
    each_axis([&](const Eigen::Vector3d& a) { h = std::max(h, std::acos(std::clamp(a.dot(axis), -1.0, 1.0))); });
    words_[w].cone = PackedCone::Pack(axis, h + L + 1e-3);
  }
}

ReachabilityIndex BuildReachabilityIndex(const hands::HandModel& hand, const hands::HandWorkspace& ws,
                                         const objects::ObjectModel& object, double cell_size, double mu) {
  Require(std::isfinite(mu) && mu >= 0.0, "reachability index mu = {}; need a finite value >= 0", mu);
  Require(ws.fingers.size() == hand.fingers().size(), "workspace has {} fingers but hand {} has {}", ws.fingers.size(),
          hand.name(), hand.fingers().size());
  ReachabilityIndex index;
  const auto& shell = object.shell();
  for (std::size_t f = 0; f < ws.fingers.size(); ++f) {
    const double r = hand.fingers()[f].radius;
    int grid = -1;
    for (std::size_t g = 0; g < index.radii.size(); ++g)
      if (index.radii[g] == r) grid = static_cast<int>(g);
    if (grid < 0) {
      std::vector<Eigen::Vector3d> centres(shell.size());
      for (std::size_t k = 0; k < shell.size(); ++k) centres[k] = shell.p_O[k] - r * shell.n_O[k];
      grid = static_cast<int>(index.radii.size());
      index.radii.push_back(r);
      index.centres.emplace_back(centres, shell.n_O, cell_size);
    }
    index.finger_grid.push_back(grid);
    // Every tip centre of a grid cell lies within its cell radius of the cell centre.
    index.fingers.emplace_back(ws.fingers[f], 0.5 * cell_size, index.centres[static_cast<std::size_t>(grid)].cell_radius(),
                               DirectionalLimit(mu, hand.fingers()[f].pad_half_angle));
    index.voxels.emplace_back(ws.fingers[f], mu, DirectionalLimit(mu, hand.fingers()[f].pad_half_angle));
  }
  return index;
}

void ComputeReachableSets(const hands::HandModel& hand, const hands::HandWorkspace& ws, const objects::ObjectModel& object,
                          const ReachabilityIndex& index, const Eigen::Isometry3d& X_OP, double mu,
                          ReachabilityResult& out) {
  const auto& shell = object.shell();
  const int nf = static_cast<int>(hand.fingers().size());
  Require(static_cast<int>(ws.fingers.size()) == nf && static_cast<int>(index.fingers.size()) == nf,
          "workspace has {} fingers and the reachability index {}, but hand {} has {}", ws.fingers.size(),
          index.fingers.size(), hand.name(), nf);
  out.fingers.resize(static_cast<std::size_t>(nf));
  out.candidates_tested = 0;
  const Eigen::Isometry3d X_PO = X_OP.inverse();
  const Eigen::Matrix3d R_PO = X_PO.linear();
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
    // Bounding-volume cull: the workspace grid box in P, moved into O; the grid holds the
    // tip centres c = p - r n, which is what the box bounds.
    const Eigen::Vector3d lo_P = fw.min_index().cast<double>() * fw.resolution();
    const Eigen::Vector3d hi_P = (fw.min_index() + fw.dims()).cast<double>() * fw.resolution();
    Eigen::AlignedBox3d box_O;
    for (int corner = 0; corner < 8; ++corner) {
      const Eigen::Vector3d c((corner & 1) ? hi_P.x() : lo_P.x(), (corner & 2) ? hi_P.y() : lo_P.y(),
                              (corner & 4) ? hi_P.z() : lo_P.z());
      box_O.extend(X_OP * c);
    }
    // Directional check (3.5.2): angle(n, pad axis) <= min(2 atan(mu), pad half-angle).
    const float cos_limit = static_cast<float>(std::cos(DirectionalLimit(mu, finger.pad_half_angle)));
    int tested = 0;
    const auto& coarse = index.fingers[static_cast<std::size_t>(f)];
    const auto& bits = index.voxels[static_cast<std::size_t>(f)];
    const bool use_cones = bits.mu() == mu;
    const ShellIndex& grid = index.centres[static_cast<std::size_t>(index.finger_grid[static_cast<std::size_t>(f)])];
    const auto& cell_points = grid.points();
    const auto& grouped_c = grid.grouped_points();
    const auto& grouped_n = grid.grouped_normals();
    const Eigen::Matrix3f R_PO_f = R_PO.cast<float>();
    // The directional check of a point whose tip centre is in the voxel of `rank`: the
    // best stored pad axis within the limit, the first of equals (pose order).
    auto test_direction = [&](int e, int rank, const Eigen::Vector3f& n_P) {
      auto dot = [&](const std::array<float, 3>& a) { return n_P.x() * a[0] + n_P.y() * a[1] + n_P.z() * a[2]; };
      const ReachBits::Entry& entry = bits.entry(rank);
      float best = -2.0f;
      int best_pose = -1;
      if (const float d = dot(entry.axis); d >= cos_limit) {
        best = d;
        best_pose = 0;
      }
      const auto more = bits.more_axes(rank);
      for (std::size_t j = 0; j < more.size(); ++j) {
        const float d = dot(more[j]);
        if (d >= cos_limit && d > best) {
          best = d;
          best_pose = static_cast<int>(j) + 1;
        }
      }
      if (best_pose < 0) return;
      const int k = cell_points[static_cast<std::size_t>(e)];
      reach.points.push_back({k, bits.cell(rank), best_pose});
      reach.mask[static_cast<std::size_t>(k)] = 1;
    };
    // The test runs in waves over all of the finger's candidates, each wave fetching what
    // the next one reads: the planner calls this with a cold cache, and with one memory
    // round trip (about 0.3 us here) per stage and cell the misses would be serialised.
    // 1. Cells near the box: their coarse blocks (bit and cone) are fetched.
    auto& sc = out.scratch;
    sc.cells.clear();
    const Eigen::Affine3d X_BO = coarse.block_from_P() * X_PO;  // O to coarse block units
    grid.ForEachCellNear(box_O.min(), box_O.max(), [&](const Eigen::Vector3d& centre_O, int first, int last, const NormalCone& nc) {
      const std::size_t block = coarse.LocateScaled(X_BO * centre_O);
      coarse.Prefetch(block);
      sc.cells.push_back({first, last, block, &nc});
    });
    // 2. Cells whose block may reach them, by position and direction (the cones are for
    // the index's mu only); their points' normals and tip centres are fetched.
    std::size_t kept = 0;
    for (const auto& c : sc.cells) {
      const bool pass = use_cones ? coarse.MayReachAt(c.block, R_PO_f * Eigen::Vector3f(c.cone->x, c.cone->y, c.cone->z), *c.cone)
                                  : coarse.MayReachAt(c.block);
      if (!pass) continue;
      sc.cells[kept++] = c;
      PrefetchLines(grouped_n.data() + c.first, grouped_n.data() + c.last);
      PrefetchLines(grouped_c.data() + c.first, grouped_c.data() + c.last);
    }
    sc.cells.resize(kept);
    // 3. Their points: culled by their own normal against the block's cone (in cache),
    // then located in the voxel grid (c = p - r n, in voxel units by one affine map);
    // the bit words are fetched.
    const Eigen::Affine3d X_VO = Eigen::Scaling(1.0 / bits.resolution()) * X_PO;
    sc.points.clear();
    for (const auto& c : sc.cells) {
      const std::uint32_t block_cone = use_cones ? coarse.ConeAt(c.block) : 0u;
      const Eigen::Vector3f cone_axis = PackedCone::Axis(block_cone).normalized();
      const float cone_cos = PackedCone::CosHalfAngle(block_cone);
      tested += c.last - c.first;
      for (int e = c.first; e < c.last; ++e) {
        const Eigen::Vector3f n_P = R_PO_f * grouped_n[static_cast<std::size_t>(e)];
        if (n_P.dot(cone_axis) < cone_cos) continue;
        const std::size_t key = bits.LocateScaled(X_VO * grouped_c[static_cast<std::size_t>(e)]);
        if (key == ReachBits::kOutside) continue;
        bits.PrefetchWord(key);
        sc.points.push_back({n_P, e, key});
      }
    }
    // 4. Points on a reachable voxel whose brick cone admits the normal; their entries
    // are fetched.
    kept = 0;
    for (const auto& pt : sc.points) {
      const int rank = bits.RankAt(pt.key);
      if (rank < 0 || (use_cones && !bits.MayPassDirection(pt.key, pt.n_P))) continue;
      bits.PrefetchEntry(rank);
      sc.points[kept++] = {pt.n_P, pt.e, static_cast<std::size_t>(rank)};
    }
    // 5. The exact directional check.
    for (std::size_t k = 0; k < kept; ++k)
      test_direction(sc.points[k].e, static_cast<int>(sc.points[k].key), sc.points[k].n_P);
    out.candidates_tested += tested;
    // Ascending point order, independent of the grid's visiting order.
    std::sort(reach.points.begin(), reach.points.end(),
              [](const ReachablePoint& a, const ReachablePoint& b) { return a.point < b.point; });
  }
}

}  // namespace graspmap::pipeline
