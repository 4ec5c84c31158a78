// Finger workspace construction (thesis 3.4.2) by low-discrepancy joint-space sampling.
#include "graspmap/hands/workspace.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>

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
  Require(p.initial_samples >= 1024, "workspace initial_samples = {}; need >= 1024", p.initial_samples);
  Require(p.max_samples >= 1024, "workspace max_samples = {}; need >= 1024", p.max_samples);
  // Sample indices are stored in 31 bits (PackedPose::source).
  Require(p.max_samples <= (std::uint64_t{1} << 31), "workspace max_samples = {}; need <= 2^31", p.max_samples);
  Require(p.fixed_samples <= (std::uint64_t{1} << 31), "workspace fixed_samples = {}; need <= 2^31", p.fixed_samples);
  Require(p.max_refine_rounds >= 0 && p.max_refine_rounds <= 100000, "workspace max_refine_rounds = {}; need 0..100000",
          p.max_refine_rounds);
  Require(p.max_poses_per_voxel >= 1 && p.max_poses_per_voxel <= kMaxPosesPerVoxel,
          "workspace max_poses_per_voxel = {}; need 1..{}", p.max_poses_per_voxel, kMaxPosesPerVoxel);
  Require(std::isfinite(p.pose_merge_angle_deg) && p.pose_merge_angle_deg > 0 && p.pose_merge_angle_deg <= 180,
          "workspace pose_merge_angle_deg = {}; need 0..180", p.pose_merge_angle_deg);
  Require(std::isfinite(p.distance_field_resolution) && p.distance_field_resolution >= 2e-4 && p.distance_field_resolution <= 0.02,
          "workspace distance_field_resolution = {}; need 0.0002..0.02 m", p.distance_field_resolution);
  Require(std::isfinite(p.distance_field_margin) && p.distance_field_margin >= 0 && p.distance_field_margin <= 0.2,
          "workspace distance_field_margin = {}; need 0..0.2 m", p.distance_field_margin);
}

std::size_t FingerWorkspace::bytes() const {
  return words_.size() * sizeof(Word) + pose_begin_.size() * sizeof(std::uint32_t) + poses_.size() * sizeof(PackedPose) +
         refined_q_.size() * sizeof(float);
}

Eigen::Vector3i FingerWorkspace::CellVoxel(int cell) const {
  Require(cell >= 0 && cell < num_reachable(), "workspace cell {} out of range (0..{})", cell, num_reachable() - 1);
  // The last brick whose rank is <= cell holds it; then the (cell - rank)-th set bit.
  const auto it = std::upper_bound(words_.begin(), words_.end(), static_cast<std::uint32_t>(cell),
                                   [](std::uint32_t c, const Word& w) { return c < w.rank; });
  // (An empty brick shares its rank with the next one, so the last such brick is not empty.)
  const std::size_t b = static_cast<std::size_t>(it - words_.begin()) - 1;
  std::uint64_t bits = words_[b].bits;
  for (std::uint32_t skip = static_cast<std::uint32_t>(cell) - words_[b].rank; skip > 0; --skip) bits &= bits - 1;
  return VoxelOfKey((b << 6) + static_cast<std::size_t>(std::countr_zero(bits)));
}

std::uint32_t EncodeUnitVector(const Eigen::Vector3f& v) {
  const double l1 = std::abs(double(v.x())) + std::abs(double(v.y())) + std::abs(double(v.z()));
  double u = l1 > 0 ? v.x() / l1 : 0.0, w = l1 > 0 ? v.y() / l1 : 0.0;
  if (v.z() < 0) {  // fold the lower half onto the corners
    const double fu = (1.0 - std::abs(w)) * (u >= 0 ? 1.0 : -1.0), fw = (1.0 - std::abs(u)) * (w >= 0 ? 1.0 : -1.0);
    u = fu;
    w = fw;
  }
  auto quantise = [](double x) { return static_cast<std::uint32_t>(std::lround((std::clamp(x, -1.0, 1.0) + 1.0) * 32767.5)); };
  return (quantise(u) << 16) | quantise(w);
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

// A kept pose while building: its source (an R-sequence index, or kRefinedSource | an
// index into the refined configurations), distance and pad axis.
constexpr std::uint64_t kRefinedSource = std::uint64_t{1} << 63;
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

FingerQ SampleQ(int dofs, const std::array<double, kMaxFingerDofs>& alpha, const std::array<double, kMaxFingerDofs>& lower,
                const std::array<double, kMaxFingerDofs>& range, std::uint64_t n) {
  FingerQ q(dofs);
  for (int d = 0; d < dofs; ++d) {
    const double x = 0.5 + static_cast<double>(n) * alpha[static_cast<std::size_t>(d)];
    q[d] = lower[static_cast<std::size_t>(d)] + range[static_cast<std::size_t>(d)] * (x - std::floor(x));
  }
  return q;
}

}  // namespace

FingerQ FingerWorkspace::PoseQ(int cell, int j) const {
  const PackedPose& pose = Pose(cell, j);
  FingerQ q(dofs_);
  if (pose.source & PackedPose::kRefined) {
    const float* v = refined_q_.data() + static_cast<std::size_t>(pose.source & ~PackedPose::kRefined) * static_cast<std::size_t>(dofs_);
    for (int d = 0; d < dofs_; ++d) q[d] = v[d];
  } else {
    const FingerQ x = SampleQ(dofs_, alpha_, lower_, range_, pose.source);
    for (int d = 0; d < dofs_; ++d) q[d] = static_cast<float>(x[d]);  // stored as float before
  }
  return q;
}

Eigen::Vector3f FingerWorkspace::ExactPoseAxis(const Finger& finger, int cell, int j) const {
  const PackedPose& pose = Pose(cell, j);
  // The sampler's own input: the double sample, or the refined configuration (float).
  const FingerQ q = (pose.source & PackedPose::kRefined) ? PoseQ(cell, j) : SampleQ(dofs_, alpha_, lower_, range_, pose.source);
  FingertipState state;
  FingertipKinematics(finger, q, state);
  return state.pad_axis_P.cast<float>();
}

class WorkspaceBuilder {
 public:
  static constexpr std::uint64_t kBatch = 1u << 20;
  static constexpr std::uint64_t kChunk = 1u << 13;
  static constexpr int kSlabs = 64;
  static constexpr std::int64_t kMaxGridCells = std::int64_t{1} << 28;
  // Damped least-squares steps per refinement target, and their damping (m).
  static constexpr int kRefineSteps = 2;
  static constexpr double kRefineDamping = 1e-3;

  // The build of one finger's workspace (BuildFinger): the build grid around the finger's
  // reach, the slabs of kept poses, and the refined configurations. Sampling rounds and
  // boundary refinement add to them; BuildFinger then packs them into the workspace.
  class FingerBuild {
   public:
    using CellList = std::vector<std::pair<std::int32_t, std::pair<int, std::int32_t>>>;

    FingerBuild(const Finger& finger, const WorkspaceParams& params, const FingerWorkspace& ws)
        : finger_(finger), k_(ws.dofs_), res_(params.resolution), max_slots_(params.max_poses_per_voxel),
          merge_cos_(static_cast<float>(std::cos(params.pose_merge_angle_deg * std::numbers::pi / 180.0))), alpha_(ws.alpha_),
          lower_(ws.lower_), range_(ws.range_), slabs_(kSlabs) {
      // The ball that bounds the tip around the first moving joint, whose origin does not
      // depend on q.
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
      g_lo_ = ((centre.array() - reach) / res_).floor().cast<int>() - 1;
      const Eigen::Vector3i g_hi = ((centre.array() + reach) / res_).floor().cast<int>() + 1;
      g_dims_ = g_hi - g_lo_ + Eigen::Vector3i::Ones();
      const std::int64_t g_cells = g_dims_.cast<std::int64_t>().prod();
      Require(g_cells <= kMaxGridCells, "finger {}: workspace build grid of {} voxels at resolution {} m is too large; need <= {} (use a coarser resolution)",
              finger.name, g_cells, res_, kMaxGridCells);
      grid_.assign(static_cast<std::size_t>(g_cells), -1);
      slab_width_ = std::max(1, (g_dims_.x() + kSlabs - 1) / kSlabs);
      yz_ = static_cast<std::int64_t>(g_dims_.y()) * g_dims_.z();
      bucket_begin_.resize(kSlabs + 1);
    }

    // R-sequence samples [begin, end), merged into the slabs.
    void Sample(std::uint64_t begin, std::uint64_t end) {
      records_.resize(end - begin);
      const std::uint64_t chunks = (end - begin + kChunk - 1) / kChunk;
      tbb::parallel_for(tbb::blocked_range<std::uint64_t>(0, chunks), [&](const tbb::blocked_range<std::uint64_t>& r) {
        FingertipState state;
        for (std::uint64_t c = r.begin(); c != r.end(); ++c) {
          const std::uint64_t lo = begin + c * kChunk, hi = std::min(end, lo + kChunk);
          for (std::uint64_t n = lo; n < hi; ++n) Record(SampleQ(k_, alpha_, lower_, range_, n), state, records_[n - begin]);
        }
      });
      Merge([&](std::uint32_t i) { return begin + i; });
    }
    // Samples in rounds that double until a round adds less than the tolerance or the cap.
    void SampleUntilConverged(const WorkspaceParams& params, FingerWorkspace& ws) {
      std::uint64_t done = 0;
      std::uint64_t target = std::min(params.initial_samples, params.max_samples);
      std::size_t before = 0;
      while (true) {
        for (std::uint64_t b = done; b < target; b += kBatch) Sample(b, std::min(target, b + kBatch));
        ++ws.rounds;
        const std::size_t now = NumCells();
        ws.last_round_growth = now == 0 ? 1.0 : static_cast<double>(now - before) / static_cast<double>(now);
        done = target;
        // Round 1 only seeds the comparison.
        ws.converged = ws.rounds > 1 && ws.last_round_growth < params.convergence_tolerance;
        if (ws.converged || target >= params.max_samples) break;
        before = now;
        target = std::min(params.max_samples, target * 2);
      }
      ws.samples = done;
    }
    // Boundary refinement (the cap came first): uniform joint samples reach voxels near the
    // workspace boundary, where the tip's joint-space preimage is thin, slowly. Each round
    // takes every reached voxel with an unreached face neighbour in the grid and steps each
    // of its poses toward that neighbour's centre (damped least squares, in the joint
    // limits); the configurations are merged like samples. Rounds stop by the same rule.
    void RefineBoundary(const WorkspaceParams& params, FingerWorkspace& ws) {
      while (!ws.converged && ws.refine_rounds < params.max_refine_rounds) {
        // Cells in build-voxel order, with their open faces and offsets of their tasks.
        const CellList cells = SortedCells(slabs_);
        std::vector<int> open(cells.size());
        tbb::parallel_for(std::size_t{0}, cells.size(), [&](std::size_t c) { open[c] = EmptyFaces(cells[c].first); });
        std::vector<std::uint64_t> task_begin(cells.size() + 1, 0);
        for (std::size_t c = 0; c < cells.size(); ++c) {
          const Slab& slab = slabs_[static_cast<std::size_t>(cells[c].second.first)];
          task_begin[c + 1] = task_begin[c] + static_cast<std::uint64_t>(std::popcount(static_cast<unsigned>(open[c]))) *
                                                  slab.count[static_cast<std::size_t>(cells[c].second.second)];
        }
        const std::uint64_t tasks = task_begin.back();
        if (tasks == 0) {
          ws.converged = true;
          break;
        }
        Require(refined_.size() / static_cast<std::size_t>(k_) + tasks < PackedPose::kRefined,
                "finger {}: workspace refinement needs more than 2^31 configurations", finger_.name);
        const std::size_t base = refined_.size() / static_cast<std::size_t>(k_);
        refined_.resize(refined_.size() + tasks * static_cast<std::uint64_t>(k_));
        records_.resize(tasks);
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells.size(), 256), [&](const tbb::blocked_range<std::size_t>& r) {
          FingertipState state;
          FingerJacobian J;
          for (std::size_t c = r.begin(); c != r.end(); ++c) StepTowardsOpenFaces(cells[c], open[c], base + task_begin[c], task_begin[c], state, J);
        });
        const std::size_t was = NumCells();
        Merge([&](std::uint32_t i) { return kRefinedSource | (base + i); });
        ws.refine_samples += tasks;
        ++ws.rounds;
        ++ws.refine_rounds;
        const std::size_t now = NumCells();
        ws.last_round_growth = static_cast<double>(now - was) / static_cast<double>(now);
        ws.converged = ws.last_round_growth < params.convergence_tolerance;
        CompactRefined(slabs_, max_slots_, k_, refined_);
      }
    }
    void FreeRecords() { records_ = {}; }

    // Build-grid voxel (i, j, k) of a linear index.
    Eigen::Vector3i Unpack(std::int64_t v) const {
      return Eigen::Vector3i(static_cast<int>(v / yz_), static_cast<int>((v % yz_) / g_dims_.z()), static_cast<int>(v % g_dims_.z()));
    }
    const Eigen::Vector3i& g_lo() const { return g_lo_; }
    const std::vector<Slab>& slabs() const { return slabs_; }
    const std::vector<float>& refined() const { return refined_; }
    int max_slots() const { return max_slots_; }

   private:
    // One sample's record: its voxel in the build grid, distance to the voxel centre, axis.
    void Record(const FingerQ& q, FingertipState& state, SampleRecord& rec) const {
      FingertipKinematics(finger_, q, state);
      const Eigen::Vector3d g = state.p_PC / res_;
      const Eigen::Vector3i v = g.array().floor().cast<int>();
      const Eigen::Vector3i local = v - g_lo_;
      if (!state.mimic_within_limits || (local.array() < 0).any() || (local.array() >= g_dims_.array()).any()) {
        rec.voxel = -1;
        return;
      }
      rec.voxel = static_cast<std::int32_t>((static_cast<std::int64_t>(local.x()) * g_dims_.y() + local.y()) * g_dims_.z() + local.z());
      rec.d2 = static_cast<float>((g - v.cast<double>() - Eigen::Vector3d::Constant(0.5)).squaredNorm());
      const Eigen::Vector3f a = state.pad_axis_P.cast<float>();
      rec.axis = {a.x(), a.y(), a.z()};
    }

    // Merges the records (sample source_of(i) for record i) into the slabs: per voxel, one
    // slot per cluster of pad axes, each keeping its sample nearest the voxel centre.
    template <class SourceOf>
    void Merge(SourceOf&& source_of) {
      // Stable bucketing of the batch by slab.
      auto slab_of = [&](const SampleRecord& rec) { return static_cast<int>(rec.voxel / yz_) / slab_width_; };
      std::fill(bucket_begin_.begin(), bucket_begin_.end(), 0u);
      for (const auto& rec : records_) {
        if (rec.voxel >= 0) ++bucket_begin_[static_cast<std::size_t>(slab_of(rec)) + 1];
      }
      for (int b = 0; b < kSlabs; ++b) bucket_begin_[static_cast<std::size_t>(b) + 1] += bucket_begin_[static_cast<std::size_t>(b)];
      order_.resize(bucket_begin_[kSlabs]);
      std::vector<std::uint32_t> fill(bucket_begin_.begin(), bucket_begin_.end() - 1);
      for (std::uint32_t i = 0; i < records_.size(); ++i) {
        if (records_[i].voxel >= 0) order_[fill[static_cast<std::size_t>(slab_of(records_[i]))]++] = i;
      }
      tbb::parallel_for(0, kSlabs, [&](int b) {
        Slab& slab = slabs_[static_cast<std::size_t>(b)];
        for (std::uint32_t o = bucket_begin_[static_cast<std::size_t>(b)]; o < bucket_begin_[static_cast<std::size_t>(b) + 1]; ++o) {
          const std::uint32_t i = order_[o];
          const SampleRecord& rec = records_[i];
          std::int32_t& cell = grid_[static_cast<std::size_t>(rec.voxel)];
          if (cell < 0) {
            cell = static_cast<std::int32_t>(slab.voxel.size());
            slab.voxel.push_back(rec.voxel);
            slab.count.push_back(0);
            slab.slots.resize(slab.slots.size() + static_cast<std::size_t>(max_slots_));
          }
          Slot* slots = slab.slots.data() + static_cast<std::size_t>(cell) * static_cast<std::size_t>(max_slots_);
          std::uint8_t& count = slab.count[static_cast<std::size_t>(cell)];
          const std::uint64_t n = source_of(i);
          int match = -1;
          for (int s = 0; s < count; ++s) {
            const auto& a = slots[s].axis;
            if (a[0] * rec.axis[0] + a[1] * rec.axis[1] + a[2] * rec.axis[2] >= merge_cos_) {
              match = s;
              break;
            }
          }
          if (match >= 0) {
            if (rec.d2 < slots[match].d2) slots[match] = Slot{n, rec.d2, rec.axis};
          } else if (count < max_slots_) {
            slots[count++] = Slot{n, rec.d2, rec.axis};
          }
        }
      });
    }

    std::size_t NumCells() const {
      std::size_t total = 0;
      for (const auto& slab : slabs_) total += slab.voxel.size();
      return total;
    }
    FingerQ SlotQ(const Slot& slot) const {
      if (slot.sample & kRefinedSource) {
        FingerQ q(k_);
        const float* v = refined_.data() + static_cast<std::size_t>(slot.sample & ~kRefinedSource) * static_cast<std::size_t>(k_);
        for (int d = 0; d < k_; ++d) q[d] = v[d];
        return q;
      }
      return SampleQ(k_, alpha_, lower_, range_, slot.sample);
    }
    // The build voxel's faces (bits, kFaces order) whose neighbour in the grid is unreached.
    int EmptyFaces(std::int32_t voxel) const {
      const Eigen::Vector3i v = Unpack(voxel);
      int mask = 0;
      for (int f = 0; f < 6; ++f) {
        const Eigen::Vector3i nb = v + kFaces[static_cast<std::size_t>(f)];
        if ((nb.array() < 0).any() || (nb.array() >= g_dims_.array()).any()) continue;
        if (grid_[static_cast<std::size_t>((static_cast<std::int64_t>(nb.x()) * g_dims_.y() + nb.y()) * g_dims_.z() + nb.z())] < 0) mask |= 1 << f;
      }
      return mask;
    }
    // Each pose of a cell stepped toward each open face neighbour's centre: configurations
    // base + t.. into refined_, records t.. into records_.
    void StepTowardsOpenFaces(const CellList::value_type& cell, int open, std::size_t refined_at, std::uint64_t t, FingertipState& state,
                              FingerJacobian& J) {
      const Slab& slab = slabs_[static_cast<std::size_t>(cell.second.first)];
      const auto local = static_cast<std::size_t>(cell.second.second);
      const Slot* slots = slab.slots.data() + local * static_cast<std::size_t>(max_slots_);
      const Eigen::Vector3i v = Unpack(cell.first);
      for (int s = 0; s < slab.count[local]; ++s) {
        for (int f = 0; f < 6; ++f) {
          if (!(open & (1 << f))) continue;
          const Eigen::Vector3d target = ((v + kFaces[static_cast<std::size_t>(f)] + g_lo_).cast<double>().array() + 0.5).matrix() * res_;
          FingerQ q = SlotQ(slots[s]);
          for (int step = 0; step < kRefineSteps; ++step) {
            FingertipKinematics(finger_, q, state, &J);
            const Eigen::Matrix3d A = J * J.transpose() + kRefineDamping * kRefineDamping * Eigen::Matrix3d::Identity();
            const FingerQ dq = J.transpose() * A.ldlt().solve(target - state.p_PC);
            for (int d = 0; d < k_; ++d) {
              const auto du = static_cast<std::size_t>(d);
              q[d] = std::clamp(q[d] + dq[d], lower_[du], lower_[du] + range_[du]);
            }
          }
          // Stored as float: the record is made from the float values.
          float* out = refined_.data() + refined_at * static_cast<std::size_t>(k_);
          for (int d = 0; d < k_; ++d) {
            out[d] = static_cast<float>(q[d]);
            q[d] = out[d];
          }
          Record(q, state, records_[t]);
          ++refined_at;
          ++t;
        }
      }
    }

    static inline const std::array<Eigen::Vector3i, 6> kFaces = {Eigen::Vector3i(1, 0, 0), Eigen::Vector3i(-1, 0, 0), Eigen::Vector3i(0, 1, 0),
                                                                Eigen::Vector3i(0, -1, 0), Eigen::Vector3i(0, 0, 1), Eigen::Vector3i(0, 0, -1)};
    const Finger& finger_;
    const int k_;
    const double res_;
    const int max_slots_;
    const float merge_cos_;
    const std::array<double, kMaxFingerDofs> alpha_, lower_, range_;
    Eigen::Vector3i g_lo_, g_dims_;
    std::vector<std::int32_t> grid_;  // slab-local cell index per build voxel, -1 if unreached
    int slab_width_ = 1;
    std::int64_t yz_ = 1;
    std::vector<Slab> slabs_;
    std::vector<float> refined_;  // k values per refined configuration, while building
    std::vector<SampleRecord> records_;
    std::vector<std::uint32_t> bucket_begin_, order_;
  };

  static FingerWorkspace BuildFinger(const HandModel& model, const Finger& finger, const WorkspaceParams& params) {
    const int k = static_cast<int>(finger.dofs.size());
    FingerWorkspace ws;
    ws.resolution_ = params.resolution;
    ws.dofs_ = k;
    {
      const RSequence seq(k);
      ws.alpha_ = seq.alpha;
    }
    for (int d = 0; d < k; ++d) {
      const Joint& joint = model.joints()[static_cast<std::size_t>(model.dof_joints()[static_cast<std::size_t>(finger.dofs[static_cast<std::size_t>(d)])])];
      ws.lower_[static_cast<std::size_t>(d)] = joint.lower;
      ws.range_[static_cast<std::size_t>(d)] = joint.upper - joint.lower;
    }
    FingerBuild b(finger, params, ws);
    if (params.fixed_samples > 0) {
      for (std::uint64_t s = 0; s < params.fixed_samples; s += kBatch) b.Sample(s, std::min(params.fixed_samples, s + kBatch));
      ws.samples = params.fixed_samples;
      ws.rounds = 1;
    } else {
      b.SampleUntilConverged(params, ws);
      b.RefineBoundary(params, ws);
    }
    b.FreeRecords();
    Pack(b, k, ws);
    return ws;
  }

  // The compact grid over the reachable voxels' bounds, cells in brick order, and their
  // poses nearest the voxel centre first.
  static void Pack(const FingerBuild& b, int k, FingerWorkspace& ws) {
    const std::vector<Slab>& slabs = b.slabs();
    const int max_slots = b.max_slots();
    const std::vector<float>& refined = b.refined();
    const FingerBuild::CellList cells = SortedCells(slabs);
    Eigen::Vector3i lo = Eigen::Vector3i::Constant(INT32_MAX), hi = Eigen::Vector3i::Constant(INT32_MIN);
    for (const auto& c : cells) {
      const Eigen::Vector3i v = b.Unpack(c.first);
      lo = lo.cwiseMin(v);
      hi = hi.cwiseMax(v);
    }
    if (cells.empty()) {
      lo.setZero();
      hi = Eigen::Vector3i::Constant(-1);
    }
    ws.min_index_ = lo + b.g_lo();
    ws.dims_ = hi - lo + Eigen::Vector3i::Ones();
    ws.bricks_ = (ws.dims_.array() + 3) / 4;
    std::vector<FingerWorkspace::Word> words(static_cast<std::size_t>(ws.bricks_.cast<std::int64_t>().prod()));
    std::vector<std::pair<std::size_t, std::size_t>> keyed(cells.size());  // brick key, index into cells
    for (std::size_t c = 0; c < cells.size(); ++c) keyed[c] = {ws.BrickKey(b.Unpack(cells[c].first) - lo), c};
    std::sort(keyed.begin(), keyed.end());
    for (const auto& [key, c] : keyed) words[key >> 6].bits |= std::uint64_t{1} << (key & 63);
    std::uint32_t rank = 0;
    for (auto& w : words) {
      w.rank = rank;
      rank += static_cast<std::uint32_t>(std::popcount(w.bits));
    }
    std::vector<std::uint32_t> pose_begin;
    std::vector<PackedPose> poses;
    std::vector<float> refined_q;
    pose_begin.reserve(cells.size() + 1);
    pose_begin.push_back(0);
    std::vector<Slot> sorted(static_cast<std::size_t>(max_slots));
    for (const auto& [key, c] : keyed) {
      const auto& where = cells[c].second;
      const Slab& slab = slabs[static_cast<std::size_t>(where.first)];
      const int count = slab.count[static_cast<std::size_t>(where.second)];
      const Slot* slots = slab.slots.data() + static_cast<std::size_t>(where.second) * static_cast<std::size_t>(max_slots);
      std::copy(slots, slots + count, sorted.begin());
      std::sort(sorted.begin(), sorted.begin() + count,
                [](const Slot& a, const Slot& b) { return a.d2 < b.d2 || (a.d2 == b.d2 && a.sample < b.sample); });
      for (int s = 0; s < count; ++s) {
        const Slot& slot = sorted[static_cast<std::size_t>(s)];
        PackedPose pose;
        pose.axis = EncodeUnitVector(Eigen::Vector3f(slot.axis[0], slot.axis[1], slot.axis[2]));
        if (slot.sample & kRefinedSource) {
          pose.source = PackedPose::kRefined | static_cast<std::uint32_t>(refined_q.size() / static_cast<std::size_t>(k));
          const float* v = refined.data() + static_cast<std::size_t>(slot.sample & ~kRefinedSource) * static_cast<std::size_t>(k);
          refined_q.insert(refined_q.end(), v, v + k);
        } else {
          pose.source = static_cast<std::uint32_t>(slot.sample);
        }
        poses.push_back(pose);
      }
      pose_begin.push_back(static_cast<std::uint32_t>(poses.size()));
    }
    if (cells.empty()) pose_begin.clear();
    ws.words_ = SharedArray<FingerWorkspace::Word>(std::move(words));
    ws.pose_begin_ = SharedArray<std::uint32_t>(std::move(pose_begin));
    ws.poses_ = SharedArray<PackedPose>(std::move(poses));
    ws.refined_q_ = SharedArray<float>(std::move(refined_q));
  }

  // Every cell of the slabs as (build voxel, (slab, local index)), by build voxel.
  static std::vector<std::pair<std::int32_t, std::pair<int, std::int32_t>>> SortedCells(const std::vector<Slab>& slabs) {
    std::vector<std::pair<std::int32_t, std::pair<int, std::int32_t>>> cells;
    std::size_t total = 0;
    for (const auto& slab : slabs) total += slab.voxel.size();
    cells.reserve(total);
    for (int b = 0; b < static_cast<int>(slabs.size()); ++b) {
      const Slab& slab = slabs[static_cast<std::size_t>(b)];
      for (std::size_t c = 0; c < slab.voxel.size(); ++c) cells.push_back({slab.voxel[c], {b, static_cast<std::int32_t>(c)}});
    }
    std::sort(cells.begin(), cells.end());
    return cells;
  }

  // Keeps only the refined configurations that slots still hold, renumbered in their old
  // order (so that ties between equal distances still break the same way).
  static void CompactRefined(std::vector<Slab>& slabs, int max_slots, int k, std::vector<float>& refined) {
    std::vector<std::uint64_t> used;
    for (const auto& slab : slabs)
      for (std::size_t c = 0; c < slab.voxel.size(); ++c)
        for (int s = 0; s < slab.count[c]; ++s) {
          const Slot& slot = slab.slots[c * static_cast<std::size_t>(max_slots) + static_cast<std::size_t>(s)];
          if (slot.sample & kRefinedSource) used.push_back(slot.sample & ~kRefinedSource);
        }
    std::sort(used.begin(), used.end());
    used.erase(std::unique(used.begin(), used.end()), used.end());
    std::vector<float> kept(used.size() * static_cast<std::size_t>(k));
    for (std::size_t i = 0; i < used.size(); ++i)
      std::copy_n(refined.data() + used[i] * static_cast<std::size_t>(k), k, kept.data() + i * static_cast<std::size_t>(k));
    refined = std::move(kept);
    for (auto& slab : slabs)
      for (std::size_t c = 0; c < slab.voxel.size(); ++c)
        for (int s = 0; s < slab.count[c]; ++s) {
          Slot& slot = slab.slots[c * static_cast<std::size_t>(max_slots) + static_cast<std::size_t>(s)];
          if (!(slot.sample & kRefinedSource)) continue;
          const auto it = std::lower_bound(used.begin(), used.end(), slot.sample & ~kRefinedSource);
          slot.sample = kRefinedSource | static_cast<std::uint64_t>(it - used.begin());
        }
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
    std::vector<float> values(static_cast<std::size_t>(total), 0.0f);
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
            values[static_cast<std::size_t>((i * field.dims_.y() + j) * field.dims_.z() + kk)] = static_cast<float>(d);
          }
        }
      }
    });
    field.values_ = SharedArray<float>(std::move(values));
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

std::vector<std::string> ConvergenceWarnings(const HandModel& model, const HandWorkspace& ws) {
  std::vector<std::string> out;
  if (ws.params.fixed_samples > 0) return out;
  for (std::size_t f = 0; f < ws.fingers.size() && f < model.fingers().size(); ++f) {
    const FingerWorkspace& fw = ws.fingers[f];
    if (fw.converged) continue;
    out.push_back(fmt::format(
        "workspace of {}, finger {}: not converged; the last round added {:.2f} % new voxels (the rule is < {:.2f} %) after "
        "{} samples and {} refinement rounds; raise --max-samples or --refine-rounds",
        model.name(), model.fingers()[f].name, 100.0 * fw.last_round_growth, 100.0 * ws.params.convergence_tolerance, fw.samples,
        fw.refine_rounds));
  }
  return out;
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
