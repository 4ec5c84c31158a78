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
  set_.assign(static_cast<std::size_t>(dims_.prod()), 0);
  // Mark each reachable voxel's block, then dilate by R = ceil(margin / block) blocks
  // along each axis (separable, with prefix sums): a block within margin of a reachable
  // voxel in every coordinate is set, which is conservative for the Euclidean margin.
  for (int cell = 0; cell < fw.num_reachable(); ++cell) {
    const Eigen::Vector3i v = ((fw.CellCenter(cell) - origin_) / block_).array().floor().cast<int>().matrix();
    set_[static_cast<std::size_t>((v.x() * dims_.y() + v.y()) * dims_.z() + v.z())] = 1;
  }
  // A voxel's points lie within res/2 of its centre (per coordinate), so a point within
  // margin of the voxel is within margin + res/2 of the centre's block: R blocks.
  const int R = static_cast<int>(std::ceil((margin + 0.5 * fw.resolution()) / block_));
  std::vector<int> prefix;
  for (int axis = 0; axis < 3; ++axis) {
    const int len = dims_(axis);
    const int stride = axis == 0 ? dims_.y() * dims_.z() : axis == 1 ? dims_.z() : 1;
    std::vector<std::uint8_t> next(set_.size(), 0);
    prefix.assign(static_cast<std::size_t>(len) + 1, 0);
    for (int i = 0; i < dims_.x(); ++i)
      for (int j = 0; j < dims_.y(); ++j)
        for (int k = 0; k < dims_.z(); ++k) {
          const Eigen::Vector3i at(i, j, k);
          if (at(axis) != 0) continue;  // one line per (other two coordinates)
          const int base = (i * dims_.y() + j) * dims_.z() + k;
          for (int t = 0; t < len; ++t) prefix[static_cast<std::size_t>(t) + 1] = prefix[static_cast<std::size_t>(t)] + set_[static_cast<std::size_t>(base + t * stride)];
          for (int t = 0; t < len; ++t) {
            const int lo_t = std::max(0, t - R), hi_t = std::min(len, t + R + 1);
            next[static_cast<std::size_t>(base + t * stride)] = prefix[static_cast<std::size_t>(hi_t)] > prefix[static_cast<std::size_t>(lo_t)];
          }
        }
    set_.swap(next);
  }
  if (L < 0.0) return;
  // Direction cones: per block the mean of its voxels' pad axes and the largest angle to
  // one; then per set block, a cone covering the cones of every block within R along each
  // axis (the blocks whose voxels a tip centre admitted by the block may lie in).
  const auto blocks = set_.size();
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
  cones_.assign(blocks, NormalCone{});
  for (int i = 0; i < dims_.x(); ++i)
    for (int j = 0; j < dims_.y(); ++j)
      for (int k = 0; k < dims_.z(); ++k) {
        const std::size_t b = static_cast<std::size_t>((i * dims_.y() + j) * dims_.z() + k);
        if (!set_[b]) continue;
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
        const double total = std::min(M_PI, half + L + 1e-3);
        cones_[b] = {static_cast<float>(mean.x()), static_cast<float>(mean.y()), static_cast<float>(mean.z()),
                     static_cast<float>(total), static_cast<float>(std::cos(total)), static_cast<float>(std::sin(total))};
      }
}

namespace {
// Thesis 3.5.2: angle(n, pad axis) <= min(2 atan(mu), pad half-angle).
double DirectionalLimit(double mu, double pad_half_angle) { return std::min(2.0 * std::atan(mu), pad_half_angle); }
}  // namespace

ReachBits::ReachBits(const hands::FingerWorkspace& fw, double mu)
    : res_(fw.resolution()), mu_(mu), min_index_(fw.min_index()), dims_(fw.dims()) {
  words_.assign((static_cast<std::size_t>(fw.num_grid_voxels()) + 63) / 64, Word{});
  // Reachable voxels in grid order: that order is the rank.
  std::vector<std::pair<std::size_t, int>> voxels;
  voxels.reserve(static_cast<std::size_t>(fw.num_reachable()));
  for (int cell = 0; cell < fw.num_reachable(); ++cell) {
    const Eigen::Vector3i v = FloorToInt((fw.CellCenter(cell) / res_).eval()) - min_index_;
    const std::size_t i = static_cast<std::size_t>((static_cast<std::int64_t>(v.x()) * dims_.y() + v.y()) * dims_.z() + v.z());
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
    index.voxels.emplace_back(ws.fingers[f], mu);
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
    // A cell's points in batches, in three passes, so that the memory reads of a batch
    // (bit words, then entries) are in flight together instead of one dependent miss
    // after another: the planner calls this with a cold cache.
    constexpr int kBatch = 32;
    // O to workspace voxel units: X_PO scaled by 1 / resolution.
    const Eigen::Affine3d X_VO = Eigen::Scaling(1.0 / bits.resolution()) * X_PO;
    std::array<std::size_t, kBatch> voxel;
    std::array<int, kBatch> rank;
    std::array<Eigen::Vector3f, kBatch> normal;
    // block_cone: the coarse block's cone of pad axes (nullptr: none), which rejects a
    // point by its own normal before any of its memory is read.
    auto test_points = [&](int first, int last, const NormalCone* block_cone) {
      for (int e0 = first; e0 < last; e0 += kBatch) {
        const int n = std::min(kBatch, last - e0);
        for (int k = 0; k < n; ++k) {
          const auto u = static_cast<std::size_t>(k);
          normal[u] = R_PO_f * grouped_n[static_cast<std::size_t>(e0 + k)];
          if (block_cone && normal[u].x() * block_cone->x + normal[u].y() * block_cone->y + normal[u].z() * block_cone->z < block_cone->cos_h) {
            voxel[u] = ReachBits::kOutside;
            continue;
          }
          voxel[u] = bits.LocateScaled(X_VO * grouped_c[static_cast<std::size_t>(e0 + k)]);  // c = p - r n
          bits.PrefetchWord(voxel[u]);
        }
        for (int k = 0; k < n; ++k) {
          rank[static_cast<std::size_t>(k)] = bits.RankAt(voxel[static_cast<std::size_t>(k)]);
          bits.PrefetchEntry(rank[static_cast<std::size_t>(k)]);
        }
        for (int k = 0; k < n; ++k)
          if (rank[static_cast<std::size_t>(k)] >= 0) test_direction(e0 + k, rank[static_cast<std::size_t>(k)], normal[static_cast<std::size_t>(k)]);
        tested += n;
      }
    };
    // Cells in batches too: their coarse blocks are fetched together, then tested for
    // position and direction at once (the cones are for the index's mu only).
    struct Cell {
      int first, last;
      const NormalCone* cone;
      Eigen::Vector3f n_P;
      std::size_t block;
    };
    std::array<Cell, kBatch> cells;
    int pending = 0;
    auto flush = [&] {
      for (int k = 0; k < pending; ++k) coarse.Prefetch(cells[static_cast<std::size_t>(k)].block);
      for (int k = 0; k < pending; ++k) {
        const Cell& c = cells[static_cast<std::size_t>(k)];
        if (use_cones ? coarse.MayReachAt(c.block, c.n_P, *c.cone) : coarse.MayReachAt(c.block))
          test_points(c.first, c.last, use_cones ? coarse.ConeAt(c.block) : nullptr);
      }
      pending = 0;
    };
    grid.ForEachCellNear(box_O.min(), box_O.max(), [&](const Eigen::Vector3d& centre_O, int first, int last, const NormalCone& nc) {
      cells[static_cast<std::size_t>(pending++)] = {first, last, &nc, R_PO_f * Eigen::Vector3f(nc.x, nc.y, nc.z), coarse.Locate(X_PO * centre_O)};
      if (pending == kBatch) flush();
    });
    flush();
    out.candidates_tested += tested;
    // Ascending point order, independent of the grid's visiting order.
    std::sort(reach.points.begin(), reach.points.end(),
              [](const ReachablePoint& a, const ReachablePoint& b) { return a.point < b.point; });
  }
}

}  // namespace graspmap::pipeline
