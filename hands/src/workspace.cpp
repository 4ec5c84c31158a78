// Finger workspace construction (thesis 3.4.2) by low-discrepancy joint-space sampling.
#include "graspmap/hands/workspace.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <fcl/fcl.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "graspmap/core/error.h"
#include "graspmap/hands/kinematics.h"

namespace graspmap::hands {

void Validate(const WorkspaceParams& p) {
  Require(std::isfinite(p.resolution) && p.resolution >= 1e-4 && p.resolution <= 0.05,
          "workspace resolution = {}; need 0.0001..0.05 m", p.resolution);
  Require(std::isfinite(p.convergence_tolerance) && p.convergence_tolerance > 0 && p.convergence_tolerance < 1,
          "workspace convergence_tolerance = {}; need 0 < tol < 1", p.convergence_tolerance);
  Require(p.initial_samples >= 1024 && p.initial_samples <= p.max_samples,
          "workspace initial_samples = {}; need 1024..max_samples ({})", p.initial_samples, p.max_samples);
  Require(p.max_samples <= (std::uint64_t{1} << 34), "workspace max_samples = {}; need <= 2^34", p.max_samples);
  Require(p.max_poses_per_voxel >= 1 && p.max_poses_per_voxel <= 16,
          "workspace max_poses_per_voxel = {}; need 1..16", p.max_poses_per_voxel);
  Require(std::isfinite(p.pose_merge_angle_deg) && p.pose_merge_angle_deg > 0 && p.pose_merge_angle_deg <= 180,
          "workspace pose_merge_angle_deg = {}; need 0..180", p.pose_merge_angle_deg);
  Require(std::isfinite(p.distance_field_resolution) && p.distance_field_resolution >= 2e-4 && p.distance_field_resolution <= 0.02,
          "workspace distance_field_resolution = {}; need 0.0002..0.02 m", p.distance_field_resolution);
  Require(std::isfinite(p.distance_field_margin) && p.distance_field_margin >= 0 && p.distance_field_margin <= 0.2,
          "workspace distance_field_margin = {}; need 0..0.2 m", p.distance_field_margin);
}

std::size_t FingerWorkspace::bytes() const {
  return cell_of_voxel_.size() * sizeof(std::int32_t) + cell_voxel_.size() * sizeof(std::int32_t) +
         pose_begin_.size() * sizeof(std::uint32_t) + poses_.size() * sizeof(VoxelPose);
}

Eigen::Vector3d FingerWorkspace::CellCenter(int cell) const {
  std::int64_t v = cell_voxel_[static_cast<std::size_t>(cell)];
  const int k = static_cast<int>(v % dims_.z());
  v /= dims_.z();
  const int j = static_cast<int>(v % dims_.y());
  const int i = static_cast<int>(v / dims_.y());
  return ((Eigen::Vector3i(i, j, k) + min_index_).cast<double>().array() + 0.5).matrix() * resolution_;
}

std::size_t HandWorkspace::bytes() const {
  std::size_t total = 0;
  for (const auto& f : fingers) total += f.bytes();
  for (const auto& d : tip_fields) total += d.bytes();
  return total;
}

double TipDistanceField::Distance(const Eigen::Vector3d& p_T) const {
  const Eigen::Vector3d g = (p_T - origin_T_) / resolution_;
  const Eigen::Vector3i base = g.array().floor().cast<int>();
  if ((base.array() < 0).any() || (base.array() + 1 >= dims_.array()).any()) {
    return std::max(0.0, (p_T - sphere_center_T_).norm() - sphere_radius_);
  }
  const Eigen::Vector3d f = g - base.cast<double>();
  auto at = [&](int i, int j, int k) {
    return static_cast<double>(values_[static_cast<std::size_t>((static_cast<std::int64_t>(i) * dims_.y() + j) * dims_.z() + k)]);
  };
  double d = 0.0;
  for (int c = 0; c < 8; ++c) {
    const int di = (c >> 2) & 1, dj = (c >> 1) & 1, dk = c & 1;
    const double w = (di ? f.x() : 1 - f.x()) * (dj ? f.y() : 1 - f.y()) * (dk ? f.z() : 1 - f.z());
    d += w * at(base.x() + di, base.y() + dj, base.z() + dk);
  }
  return d;
}

namespace {

// Roberts' R_d low-discrepancy sequence: u_n = frac(0.5 + n alpha), alpha_i = g^-(i+1),
// g the positive root of x^(d+1) = x + 1. Index-addressable, so any chunk of samples can
// be generated independently and results do not depend on the thread count.
struct RSequence {
  explicit RSequence(int dims) : dims(dims) {
    double g = 2.0;
    for (int it = 0; it < 64; ++it) g = std::pow(1.0 + g, 1.0 / (dims + 1));
    double a = 1.0;
    for (int i = 0; i < dims; ++i) {
      a /= g;
      alpha[static_cast<std::size_t>(i)] = a;
    }
  }
  double operator()(std::uint64_t n, int i) const {
    const double x = 0.5 + static_cast<double>(n) * alpha[static_cast<std::size_t>(i)];
    return x - std::floor(x);
  }
  int dims;
  std::array<double, kMaxFingerDofs> alpha{};
};

struct SampleRecord {
  std::int32_t voxel = 0;  // linear index into the build grid; -1 for a rejected sample
  float d2 = 0.0f;         // squared distance (in voxels) of the tip centre to the voxel centre
  std::array<float, 3> axis{};
};

struct Slot {
  std::uint64_t sample = 0;
  float d2 = 0.0f;
  std::array<float, 3> axis{};
};

// Cells of one slab of the build grid (a range of x indices). Slabs are merged in
// parallel; within a slab records are taken in sample order, so the result does not
// depend on the thread count.
struct Slab {
  std::vector<std::int32_t> voxel;  // build-grid voxel of each cell
  std::vector<std::uint8_t> count;
  std::vector<Slot> slots;  // max_slots per cell
};

FingerQ SampleQ(const Finger& finger, const RSequence& seq, const FingerQ& lower, const FingerQ& range, std::uint64_t n) {
  FingerQ q(static_cast<Eigen::Index>(finger.dofs.size()));
  for (Eigen::Index d = 0; d < q.size(); ++d) q[d] = lower[d] + range[d] * seq(n, static_cast<int>(d));
  return q;
}

}  // namespace

class WorkspaceBuilder {
 public:
  static constexpr std::uint64_t kBatch = 1u << 20;
  static constexpr std::uint64_t kChunk = 1u << 13;
  static constexpr int kSlabs = 64;
  static constexpr std::int64_t kMaxGridCells = std::int64_t{1} << 28;

  static FingerWorkspace BuildFinger(const HandModel& model, const Finger& finger, const WorkspaceParams& params) {
    const int k = static_cast<int>(finger.dofs.size());
    const RSequence seq(k);
    FingerQ lower(k), range(k);
    for (int d = 0; d < k; ++d) {
      const Joint& joint = model.joints()[static_cast<std::size_t>(model.dof_joints()[static_cast<std::size_t>(finger.dofs[static_cast<std::size_t>(d)])])];
      lower[d] = joint.lower;
      range[d] = joint.upper - joint.lower;
    }
    const double res = params.resolution;
    const int max_slots = params.max_poses_per_voxel;
    const float merge_cos = static_cast<float>(std::cos(params.pose_merge_angle_deg * M_PI / 180.0));

    // Build grid: the ball that bounds the tip around the first moving joint, whose origin
    // does not depend on q.
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    std::size_t first = 0;
    for (; first < finger.chain.size(); ++first) {
      X = X * finger.chain[first].X_PJ;
      if (finger.chain[first].type != JointType::kFixed) break;
    }
    double reach = finger.p_LC.norm();
    for (std::size_t i = first + 1; i < finger.chain.size(); ++i) reach += finger.chain[i].X_PJ.translation().norm();
    for (std::size_t i = first; i < finger.chain.size(); ++i) {
      if (finger.chain[i].type == JointType::kPrismatic) reach += std::max(std::abs(finger.chain[i].lower), std::abs(finger.chain[i].upper));
    }
    const Eigen::Vector3d centre = X.translation();
    const Eigen::Vector3i g_lo = ((centre.array() - reach) / res).floor().cast<int>() - 1;
    const Eigen::Vector3i g_hi = ((centre.array() + reach) / res).floor().cast<int>() + 1;
    const Eigen::Vector3i g_dims = g_hi - g_lo + Eigen::Vector3i::Ones();
    const std::int64_t g_cells = g_dims.cast<std::int64_t>().prod();
    Require(g_cells <= kMaxGridCells, "finger {}: workspace build grid of {} voxels at resolution {} m is too large; need <= {} (use a coarser resolution)",
            finger.name, g_cells, res, kMaxGridCells);
    std::vector<std::int32_t> grid(static_cast<std::size_t>(g_cells), -1);  // slab-local cell index
    const int slab_width = std::max(1, (g_dims.x() + kSlabs - 1) / kSlabs);
    std::vector<Slab> slabs(kSlabs);

    std::vector<SampleRecord> records;
    std::vector<std::uint32_t> bucket_begin(kSlabs + 1);
    std::vector<std::uint32_t> order;

    auto run = [&](std::uint64_t begin, std::uint64_t end) {
      records.resize(end - begin);
      const std::uint64_t chunks = (end - begin + kChunk - 1) / kChunk;
      tbb::parallel_for(tbb::blocked_range<std::uint64_t>(0, chunks), [&](const tbb::blocked_range<std::uint64_t>& r) {
        FingertipState state;
        for (std::uint64_t c = r.begin(); c != r.end(); ++c) {
          const std::uint64_t lo = begin + c * kChunk, hi = std::min(end, lo + kChunk);
          for (std::uint64_t n = lo; n < hi; ++n) {
            FingertipKinematics(finger, SampleQ(finger, seq, lower, range, n), state);
            SampleRecord& rec = records[n - begin];
            const Eigen::Vector3d g = state.p_PC / res;
            const Eigen::Vector3i v = g.array().floor().cast<int>();
            const Eigen::Vector3i local = v - g_lo;
            if (!state.mimic_within_limits || (local.array() < 0).any() || (local.array() >= g_dims.array()).any()) {
              rec.voxel = -1;
              continue;
            }
            rec.voxel = static_cast<std::int32_t>((static_cast<std::int64_t>(local.x()) * g_dims.y() + local.y()) * g_dims.z() + local.z());
            rec.d2 = static_cast<float>((g - v.cast<double>() - Eigen::Vector3d::Constant(0.5)).squaredNorm());
            const Eigen::Vector3f a = state.pad_axis_P.cast<float>();
            rec.axis = {a.x(), a.y(), a.z()};
          }
        }
      });
      // Stable bucketing of the batch by slab.
      const std::int64_t yz = static_cast<std::int64_t>(g_dims.y()) * g_dims.z();
      auto slab_of = [&](const SampleRecord& rec) { return static_cast<int>(rec.voxel / yz) / slab_width; };
      std::fill(bucket_begin.begin(), bucket_begin.end(), 0u);
      for (const auto& rec : records) {
        if (rec.voxel >= 0) ++bucket_begin[static_cast<std::size_t>(slab_of(rec)) + 1];
      }
      for (int b = 0; b < kSlabs; ++b) bucket_begin[static_cast<std::size_t>(b) + 1] += bucket_begin[static_cast<std::size_t>(b)];
      order.resize(bucket_begin[kSlabs]);
      std::vector<std::uint32_t> fill(bucket_begin.begin(), bucket_begin.end() - 1);
      for (std::uint32_t i = 0; i < records.size(); ++i) {
        if (records[i].voxel >= 0) order[fill[static_cast<std::size_t>(slab_of(records[i]))]++] = i;
      }
      tbb::parallel_for(0, kSlabs, [&](int b) {
        Slab& slab = slabs[static_cast<std::size_t>(b)];
        for (std::uint32_t o = bucket_begin[static_cast<std::size_t>(b)]; o < bucket_begin[static_cast<std::size_t>(b) + 1]; ++o) {
          const std::uint32_t i = order[o];
          const SampleRecord& rec = records[i];
          std::int32_t& cell = grid[static_cast<std::size_t>(rec.voxel)];
          if (cell < 0) {
            cell = static_cast<std::int32_t>(slab.voxel.size());
            slab.voxel.push_back(rec.voxel);
            slab.count.push_back(0);
            slab.slots.resize(slab.slots.size() + static_cast<std::size_t>(max_slots));
          }
          Slot* slots = slab.slots.data() + static_cast<std::size_t>(cell) * static_cast<std::size_t>(max_slots);
          std::uint8_t& count = slab.count[static_cast<std::size_t>(cell)];
          const std::uint64_t n = begin + i;
          int match = -1;
          for (int s = 0; s < count; ++s) {
            const auto& a = slots[s].axis;
            if (a[0] * rec.axis[0] + a[1] * rec.axis[1] + a[2] * rec.axis[2] >= merge_cos) {
              match = s;
              break;
            }
          }
          if (match >= 0) {
            if (rec.d2 < slots[match].d2) slots[match] = Slot{n, rec.d2, rec.axis};
          } else if (count < max_slots) {
            slots[count++] = Slot{n, rec.d2, rec.axis};
          }
        }
      });
    };
    auto num_cells = [&] {
      std::size_t total = 0;
      for (const auto& slab : slabs) total += slab.voxel.size();
      return total;
    };

    FingerWorkspace ws;
    ws.resolution_ = res;
    if (params.fixed_samples > 0) {
      for (std::uint64_t b = 0; b < params.fixed_samples; b += kBatch) run(b, std::min(params.fixed_samples, b + kBatch));
      ws.samples = params.fixed_samples;
      ws.rounds = 1;
    } else {
      std::uint64_t done = 0;
      std::uint64_t target = params.initial_samples;
      std::size_t before = 0;
      while (true) {
        for (std::uint64_t b = done; b < target; b += kBatch) run(b, std::min(target, b + kBatch));
        ++ws.rounds;
        const std::size_t now = num_cells();
        ws.last_round_growth = now == 0 ? 1.0 : static_cast<double>(now - before) / static_cast<double>(now);
        done = target;
        // Round 1 only seeds the comparison.
        if ((ws.rounds > 1 && ws.last_round_growth < params.convergence_tolerance) || target >= params.max_samples) break;
        before = now;
        target = std::min(params.max_samples, target * 2);
      }
      ws.samples = done;
    }
    records = {};

    // Compact grid over the reachable voxels' bounds, cells in grid order (canonical).
    std::vector<std::pair<std::int32_t, std::pair<int, std::int32_t>>> cells;  // build voxel -> (slab, local)
    cells.reserve(num_cells());
    for (int b = 0; b < kSlabs; ++b) {
      const Slab& slab = slabs[static_cast<std::size_t>(b)];
      for (std::size_t c = 0; c < slab.voxel.size(); ++c) cells.push_back({slab.voxel[c], {b, static_cast<std::int32_t>(c)}});
    }
    std::sort(cells.begin(), cells.end());
    auto unpack = [&](std::int32_t v) {
      const std::int64_t yz = static_cast<std::int64_t>(g_dims.y()) * g_dims.z();
      return Eigen::Vector3i(static_cast<int>(v / yz), static_cast<int>((v % yz) / g_dims.z()), static_cast<int>(v % g_dims.z()));
    };
    Eigen::Vector3i lo = Eigen::Vector3i::Constant(INT32_MAX), hi = Eigen::Vector3i::Constant(INT32_MIN);
    for (const auto& c : cells) {
      const Eigen::Vector3i v = unpack(c.first);
      lo = lo.cwiseMin(v);
      hi = hi.cwiseMax(v);
    }
    if (cells.empty()) {
      lo.setZero();
      hi = Eigen::Vector3i::Constant(-1);
    }
    ws.min_index_ = lo + g_lo;
    ws.dims_ = hi - lo + Eigen::Vector3i::Ones();
    ws.cell_of_voxel_.assign(static_cast<std::size_t>(ws.dims_.cast<std::int64_t>().prod()), -1);
    ws.pose_begin_.reserve(cells.size() + 1);
    ws.pose_begin_.push_back(0);
    std::vector<Slot> sorted(static_cast<std::size_t>(max_slots));
    for (const auto& [build_voxel, where] : cells) {
      const Eigen::Vector3i v = unpack(build_voxel) - lo;
      const std::int64_t linear = (static_cast<std::int64_t>(v.x()) * ws.dims_.y() + v.y()) * ws.dims_.z() + v.z();
      ws.cell_of_voxel_[static_cast<std::size_t>(linear)] = static_cast<std::int32_t>(ws.cell_voxel_.size());
      ws.cell_voxel_.push_back(static_cast<std::int32_t>(linear));
      const Slab& slab = slabs[static_cast<std::size_t>(where.first)];
      const int count = slab.count[static_cast<std::size_t>(where.second)];
      const Slot* slots = slab.slots.data() + static_cast<std::size_t>(where.second) * static_cast<std::size_t>(max_slots);
      std::copy(slots, slots + count, sorted.begin());
      std::sort(sorted.begin(), sorted.begin() + count,
                [](const Slot& a, const Slot& b) { return a.d2 < b.d2 || (a.d2 == b.d2 && a.sample < b.sample); });
      for (int s = 0; s < count; ++s) {
        VoxelPose pose;
        const FingerQ q = SampleQ(finger, seq, lower, range, sorted[static_cast<std::size_t>(s)].sample);
        for (int d = 0; d < k; ++d) pose.q[static_cast<std::size_t>(d)] = static_cast<float>(q[d]);
        pose.pad_axis_P = sorted[static_cast<std::size_t>(s)].axis;
        ws.poses_.push_back(pose);
      }
      ws.pose_begin_.push_back(static_cast<std::uint32_t>(ws.poses_.size()));
    }
    return ws;
  }

  static TipDistanceField BuildTipField(const HandModel& model, const Finger& finger, const WorkspaceParams& params) {
    TipDistanceField field;
    field.resolution_ = params.distance_field_resolution;
    field.sphere_center_T_ = finger.p_LC;
    field.sphere_radius_ = finger.radius;
    const Link& link = model.links()[static_cast<std::size_t>(finger.tip_link)];
    Eigen::AlignedBox3d box(finger.p_LC - Eigen::Vector3d::Constant(finger.radius),
                            finger.p_LC + Eigen::Vector3d::Constant(finger.radius));
    std::vector<fcl::CollisionObjectd> objects;
    for (const auto& shape : link.collisions) {
      if (!shape.fcl_geometry) continue;
      objects.emplace_back(shape.fcl_geometry, shape.X_LG);
      objects.back().computeAABB();
      const auto& aabb = objects.back().getAABB();
      box.extend(aabb.min_);
      box.extend(aabb.max_);
    }
    const double m = params.distance_field_margin;
    field.origin_T_ = box.min() - Eigen::Vector3d::Constant(m);
    field.dims_ = (((box.max() - box.min()).array() + 2 * m) / field.resolution_).ceil().cast<int>() + 1;
    const std::int64_t total = field.dims_.cast<std::int64_t>().prod();
    field.values_.assign(static_cast<std::size_t>(total), 0.0f);
    auto probe = std::make_shared<fcl::Sphered>(1e-7);
    tbb::parallel_for(tbb::blocked_range<std::int64_t>(0, field.dims_.x()), [&](const tbb::blocked_range<std::int64_t>& r) {
      fcl::CollisionObjectd point(probe);
      for (std::int64_t i = r.begin(); i != r.end(); ++i) {
        for (int j = 0; j < field.dims_.y(); ++j) {
          for (int kk = 0; kk < field.dims_.z(); ++kk) {
            const Eigen::Vector3d p = field.origin_T_ + field.resolution_ * Eigen::Vector3d(static_cast<double>(i), j, kk);
            double d = std::max(0.0, (p - finger.p_LC).norm() - finger.radius);
            for (const auto& obj : objects) {
              if (d == 0.0) break;
              point.setTranslation(p);
              point.computeAABB();
              fcl::DistanceRequestd request;
              fcl::DistanceResultd result;
              fcl::distance(&point, &obj, request, result);
              d = std::min(d, std::max(0.0, result.min_distance));
            }
            field.values_[static_cast<std::size_t>((i * field.dims_.y() + j) * field.dims_.z() + kk)] = static_cast<float>(d);
          }
        }
      }
    });
    return field;
  }
};

FingerWorkspace BuildFingerWorkspace(const HandModel& model, int finger, const WorkspaceParams& params) {
  Validate(params);
  Require(finger >= 0 && finger < static_cast<int>(model.fingers().size()), "finger index {} out of range (hand {} has {})", finger,
          model.name(), model.fingers().size());
  return WorkspaceBuilder::BuildFinger(model, model.fingers()[static_cast<std::size_t>(finger)], params);
}

TipDistanceField BuildTipDistanceField(const HandModel& model, int finger, const WorkspaceParams& params) {
  Validate(params);
  Require(finger >= 0 && finger < static_cast<int>(model.fingers().size()), "finger index {} out of range (hand {} has {})", finger,
          model.name(), model.fingers().size());
  return WorkspaceBuilder::BuildTipField(model, model.fingers()[static_cast<std::size_t>(finger)], params);
}

HandWorkspace BuildWorkspace(const HandModel& model, const WorkspaceParams& params) {
  Validate(params);
  const auto start = std::chrono::steady_clock::now();
  HandWorkspace ws;
  ws.hand_name = model.name();
  ws.hand_hash = model.content_hash();
  ws.params = params;
  for (const Finger& finger : model.fingers()) {
    ws.fingers.push_back(WorkspaceBuilder::BuildFinger(model, finger, params));
    ws.tip_fields.push_back(WorkspaceBuilder::BuildTipField(model, finger, params));
  }
  ws.build_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return ws;
}

}  // namespace graspmap::hands
