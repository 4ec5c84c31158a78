#include "graspmap/store/map_stats.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <numbers>

#include "graspmap/core/error.h"

namespace graspmap::store {

Distribution Describe(std::vector<double> v, int bins) {
  Distribution d;
  d.count = static_cast<std::int64_t>(v.size());
  d.histogram.assign(static_cast<std::size_t>(std::max(1, bins)), 0);
  if (v.empty()) return d;
  std::sort(v.begin(), v.end());
  d.min = v.front();
  d.max = v.back();
  double sum = 0.0;
  for (const double x : v) sum += x;
  d.mean = sum / static_cast<double>(v.size());
  double ss = 0.0;
  for (const double x : v) ss += (x - d.mean) * (x - d.mean);
  d.std = std::sqrt(ss / static_cast<double>(v.size()));  // population std, as the thesis's "mean (std)"
  auto q = [&](double p) { return v[static_cast<std::size_t>(p * static_cast<double>(v.size() - 1) + 0.5)]; };
  d.p10 = q(0.1);
  d.p50 = q(0.5);
  d.p90 = q(0.9);
  const double span = d.max - d.min;
  for (const double x : v) {
    int b = span > 0.0 ? static_cast<int>((x - d.min) / span * bins) : 0;
    b = std::clamp(b, 0, bins - 1);
    ++d.histogram[static_cast<std::size_t>(b)];
  }
  return d;
}

std::array<double, 3> ApproachDirection(int k_z, int d) {
  Require(k_z >= 14 && (k_z - 2) % 12 == 0, "k_z = {}; need 12 * rings + 2", k_z);
  Require(d >= 0 && d < k_z, "direction {} of {}", d, k_z);
  const int rings = (k_z - 2) / 12;
  if (d == 0) return {0.0, 0.0, 1.0};
  if (d == k_z - 1) return {0.0, 0.0, -1.0};
  const int ring = (d - 1) / 12 + 1, lon = (d - 1) % 12;
  const double theta = std::numbers::pi * ring / (rings + 1), phi = 2.0 * std::numbers::pi * lon / 12.0;
  return {std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta)};
}

MapSummary Summarize(const MapData& m) {
  MapSummary s;
  const auto& a = m.attrs;
  s.resolution = m.resolution;
  s.voxels = m.num_voxels();
  s.k_z = a.k_z;
  s.k_xy = a.k_xy;
  s.poses_per_voxel = static_cast<std::int64_t>(a.k_z) * a.k_xy;
  s.potential = m.stats.potential;
  s.valid = m.stats.valid;
  s.stats = m.stats;
  double sum = 0.0, ss = 0.0;
  for (const auto c : m.valid_count) {
    if (c == 0) continue;
    ++s.voxels_with_valid;
    s.max_valid_per_voxel = std::max<int>(s.max_valid_per_voxel, c);
    sum += c;
  }
  if (s.voxels_with_valid > 0) {
    s.mean_valid_per_voxel = sum / static_cast<double>(s.voxels_with_valid);
    for (const auto c : m.valid_count)
      if (c > 0) ss += (c - s.mean_valid_per_voxel) * (c - s.mean_valid_per_voxel);
    s.std_valid_per_voxel = std::sqrt(ss / static_cast<double>(s.voxels_with_valid));
  }
  const std::size_t P = m.num_poses(), F = static_cast<std::size_t>(m.num_fingers);
  std::vector<double> eps(P), region(P), weight(P), fingers(P);
  for (std::size_t i = 0; i < P; ++i) {
    eps[i] = m.epsilon[i];
    weight[i] = m.max_weight[i];
    double r = 0.0;
    for (std::size_t f = 0; f < F; ++f) r += m.region_size[i * F + f];
    region[i] = r;
    fingers[i] = std::popcount(static_cast<unsigned>(m.finger_mask[i]));
  }
  s.epsilon = Describe(eps);
  s.region_size = Describe(region);
  s.max_weight = Describe(weight);
  if (m.has_safe_weight()) s.safe_weight = Describe(std::vector<double>(m.safe_weight.begin(), m.safe_weight.end()));
  s.fingers = Describe(fingers, static_cast<int>(std::max<std::size_t>(1, F)));
  const bool grid_directions = a.k_z >= 14 && (a.k_z - 2) % 12 == 0 && a.k_xy >= 1;
  if (grid_directions) {
    s.valid_per_direction.assign(static_cast<std::size_t>(a.k_z), 0);
    for (int d = 0; d < a.k_z; ++d) s.directions.push_back(ApproachDirection(a.k_z, d));
    for (std::size_t i = 0; i < P; ++i) ++s.valid_per_direction[m.orientation[i] / static_cast<std::size_t>(a.k_xy)];
  }
  return s;
}

}  // namespace graspmap::store
