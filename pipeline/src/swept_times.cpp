#include "swept_times.h"

#include <algorithm>
#include <cmath>

#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/parallel_for.h>

#include "graspmap/core/error.h"

namespace graspmap::pipeline {

SweptTimes::SweptTimes(const hands::Finger& finger, std::span<const MovingLink> links, const hands::FingerQ& q0,
                       const hands::FingerQ& dq, double s_end, double stop_distance, double h,
                       const Eigen::AlignedBox3d& region, std::span<const std::pair<Eigen::Vector3d, double>> balls) {
  s_end_ = s_end;
  h_ = h;
  inv_h_ = 1.0 / h;
  scale_ = s_end > 0.0 ? s_end / (kNever - 1) : 0.0;
  if (links.empty() || region.isEmpty() || s_end <= 0.0) return;
  // A cell counts as reached when a link comes within stop_distance of a point of the
  // cell: within the threshold of its centre.
  const double thr = stop_distance + 0.5 * std::sqrt(3.0) * h;
  origin_ = region.min();
  Eigen::Vector3i n;
  for (int a = 0; a < 3; ++a) {
    n[a] = std::max(1, static_cast<int>(std::ceil(region.sizes()[a] * inv_h_)));
    nb_[a] = (n[a] + kBlock - 1) / kBlock;
  }
  const double blocks = static_cast<double>(nb_.x()) * nb_.y() * nb_.z();
  Require(blocks <= 4e6, "finger {}: a swept-time grid of {:.0f} blocks at {} m; too many", finger.name, blocks, h);
  const std::size_t nblocks = static_cast<std::size_t>(blocks);
  // Blocks some ball may reach: only their cells are computed.
  std::vector<std::uint8_t> wanted(nblocks, 0);
  const double bh = kBlock * h;
  for (const auto& [c, r] : balls) {
    Eigen::Vector3i lo, hi;
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::clamp(static_cast<int>(std::floor((c[a] - r - thr - origin_[a]) / bh)), 0, nb_[a] - 1);
      hi[a] = std::clamp(static_cast<int>(std::floor((c[a] + r + thr - origin_[a]) / bh)), 0, nb_[a] - 1);
    }
    for (int i = lo.x(); i <= hi.x(); ++i)
      for (int j = lo.y(); j <= hi.y(); ++j)
        for (int k = lo.z(); k <= hi.z(); ++k)
          wanted[(static_cast<std::size_t>(i) * nb_.y() + j) * nb_.z() + k] = 1;
  }
  // The path sampled finely enough for the per-cell advancement below (any sample at or
  // before the safe point may be used, so the samples only cost steps, not soundness).
  double b_max = 0.0;
  for (const auto& l : links) b_max = std::max(b_max, l.rate);
  const int samples = std::clamp(static_cast<int>(std::ceil(b_max * s_end / (0.25 * h))) + 1, 2, 1 << 16);
  const double ds = s_end / (samples - 1);
  std::vector<std::vector<Eigen::Isometry3d>> X_LP(links.size(), std::vector<Eigen::Isometry3d>(static_cast<std::size_t>(samples)));
  {
    std::vector<Eigen::Isometry3d> X_PL(finger.chain.size());
    for (int k = 0; k < samples; ++k) {
      const hands::FingerQ q = q0 + (ds * k) * dq;
      hands::FingerChainPoses(finger, q, X_PL);
      for (std::size_t l = 0; l < links.size(); ++l)
        X_LP[l][static_cast<std::size_t>(k)] = X_PL[static_cast<std::size_t>(links[l].step)].inverse();
    }
  }
  // Per cell and link, conservative advancement along the sampled path: from sample j,
  // the link cannot come within thr before s_j + (d_j - thr) / rate; the next sample is
  // the last one before that. When no whole sample can be skipped, that bound is the value.
  constexpr int kCells = kBlock * kBlock * kBlock;
  std::vector<std::uint16_t> block_values(nblocks * kCells, kNever);
  oneapi::tbb::parallel_for(oneapi::tbb::blocked_range<std::size_t>(0, nblocks), [&](const oneapi::tbb::blocked_range<std::size_t>& r) {
    for (std::size_t b = r.begin(); b != r.end(); ++b) {
      if (!wanted[b]) continue;
      const int bi = static_cast<int>(b / (static_cast<std::size_t>(nb_.y()) * nb_.z()));
      const int bj = static_cast<int>((b / static_cast<std::size_t>(nb_.z())) % static_cast<std::size_t>(nb_.y()));
      const int bk = static_cast<int>(b % static_cast<std::size_t>(nb_.z()));
      for (int c = 0; c < kCells; ++c) {
        const Eigen::Vector3i cell(bi * kBlock + c / (kBlock * kBlock), bj * kBlock + (c / kBlock) % kBlock, bk * kBlock + c % kBlock);
        if (cell.x() >= n.x() || cell.y() >= n.y() || cell.z() >= n.z()) continue;
        const Eigen::Vector3d p = origin_ + h * (cell.cast<double>().array() + 0.5).matrix();
        double first = std::numeric_limits<double>::infinity();
        for (std::size_t l = 0; l < links.size(); ++l) {
          const double rate = links[l].rate;
          int j = 0;
          while (j < samples) {
            const double s_j = ds * j;
            if (s_j >= first) break;
            const double d = links[l].field->Distance(X_LP[l][static_cast<std::size_t>(j)] * p) - thr;
            if (rate <= 0.0) {
              if (d <= 0.0) first = std::min(first, s_j);
              break;
            }
            const double safe = s_j + std::max(d, 0.0) / rate;
            const int next = static_cast<int>(std::floor(safe / ds));
            if (next <= j) {
              first = std::min(first, safe);
              break;
            }
            j = next;
          }
        }
        if (first <= s_end) block_values[b * kCells + static_cast<std::size_t>(c)] = static_cast<std::uint16_t>(
                                                                        std::min<double>(kNever - 1, std::floor(first / scale_)));
      }
    }
  });
  block_.assign(nblocks, -1);
  block_min_.assign(nblocks, kNever);
  for (std::size_t b = 0; b < nblocks; ++b) {
    const auto begin = block_values.begin() + static_cast<std::ptrdiff_t>(b * kCells);
    const std::uint16_t m = *std::min_element(begin, begin + kCells);
    if (m == kNever) continue;
    block_min_[b] = m;
    block_[b] = static_cast<std::int32_t>(values_.size() / kCells);
    values_.insert(values_.end(), begin, begin + kCells);
  }
  levels_.push_back({nb_, block_min_});
  while (levels_.back().n.maxCoeff() > 1) {
    const Level& fine = levels_.back();
    Level coarse;
    coarse.n = (fine.n.array() + 1) / 2;
    coarse.min.assign(static_cast<std::size_t>(coarse.n.prod()), kNever);
    for (int i = 0; i < fine.n.x(); ++i)
      for (int j = 0; j < fine.n.y(); ++j)
        for (int k = 0; k < fine.n.z(); ++k) {
          auto& m = coarse.min[(static_cast<std::size_t>(i / 2) * coarse.n.y() + j / 2) * coarse.n.z() + k / 2];
          m = std::min(m, fine.min[(static_cast<std::size_t>(i) * fine.n.y() + j) * fine.n.z() + k]);
        }
    levels_.push_back(std::move(coarse));
  }
}

std::uint16_t SweptTimes::Cell(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d u = (p - origin_) * inv_h_;
  if (!(u.x() >= 0.0 && u.y() >= 0.0 && u.z() >= 0.0)) return kNever;
  const int i = static_cast<int>(u.x()), j = static_cast<int>(u.y()), k = static_cast<int>(u.z());
  const int bi = i / kBlock, bj = j / kBlock, bk = k / kBlock;
  if (bi >= nb_.x() || bj >= nb_.y() || bk >= nb_.z()) return kNever;
  const std::int32_t b = block_[(static_cast<std::size_t>(bi) * nb_.y() + bj) * nb_.z() + bk];
  if (b < 0) return kNever;
  return values_[static_cast<std::size_t>(b) * kBlock * kBlock * kBlock +
                 static_cast<std::size_t>(((i % kBlock) * kBlock + j % kBlock) * kBlock + k % kBlock)];
}

std::uint16_t SweptTimes::Ball(const Eigen::Vector3d& c, double r) const {
  if (values_.empty()) return kNever;
  // The level whose cells are at least the ball's diameter: its box meets at most 2 of
  // them per axis.
  double cell = kBlock * h_;
  std::size_t level = 0;
  while (level + 1 < levels_.size() && cell < 2.0 * r) {
    cell *= 2.0;
    ++level;
  }
  const Level& L = levels_[level];
  Eigen::Vector3i lo, hi;
  for (int a = 0; a < 3; ++a) {
    const double l = (c[a] - r - origin_[a]) / cell, u = (c[a] + r - origin_[a]) / cell;
    if (u < 0.0 || l >= L.n[a]) return kNever;
    lo[a] = std::max(0, static_cast<int>(std::floor(l)));
    hi[a] = std::min(L.n[a] - 1, static_cast<int>(std::floor(u)));
  }
  std::uint16_t m = kNever;
  for (int i = lo.x(); i <= hi.x(); ++i)
    for (int j = lo.y(); j <= hi.y(); ++j)
      for (int k = lo.z(); k <= hi.z(); ++k) m = std::min(m, L.min[(static_cast<std::size_t>(i) * L.n.y() + j) * L.n.z() + k]);
  return m;
}

}  // namespace graspmap::pipeline
