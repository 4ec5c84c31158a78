#pragma once
// The map's voxel grid (thesis eq. 4.5-4.6): the one home of its index, cell, centre and
// point-location rule, for the pipeline that builds maps, the store's readers and the
// server that serves them.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

namespace graspmap {

struct VoxelGrid {
  Eigen::Vector3i n = Eigen::Vector3i::Ones();
  Eigen::Vector3d p_min = Eigen::Vector3d::Zero();  // lower corner of voxel 0, object frame
  double resolution = 0.02;                          // r (m)
  std::int64_t num_voxels() const { return static_cast<std::int64_t>(n.x()) * n.y() * n.z(); }
  // Eq. 4.5: row-major, v = v0 n1 n2 + v1 n2 + v2.
  std::int64_t Index(const Eigen::Vector3i& v) const {
    return (static_cast<std::int64_t>(v.x()) * n.y() + v.y()) * n.z() + v.z();
  }
  Eigen::Vector3i Cell(std::int64_t v) const {  // eq. 4.6, the inverse of Index
    const auto n12 = static_cast<std::int64_t>(n.y()) * n.z();
    return {static_cast<int>(v / n12), static_cast<int>((v % n12) / n.z()), static_cast<int>(v % n.z())};
  }
  Eigen::Vector3d Center(std::int64_t v) const {
    return p_min + (Cell(v).cast<double>().array() + 0.5).matrix() * resolution;
  }
  // The voxel holding p_O, or -1 outside the grid (and for NaN).
  std::int64_t Find(const Eigen::Vector3d& p_O) const {
    const Eigen::Vector3d x = (p_O - p_min) / resolution;
    Eigen::Vector3i v;
    for (int a = 0; a < 3; ++a) {
      const double f = std::floor(x(a));
      if (!(f >= 0.0 && f < n(a))) return -1;
      v(a) = static_cast<int>(f);
    }
    return Index(v);
  }
};

// The per-voxel pose index of a map (its /voxels): valid_count[v] poses in voxel v
// (saturating at 65535) and the CSR offsets, voxel v's poses being rows
// first_pose[v] .. first_pose[v + 1] of poses sorted by voxel. Callers check the voxels.
inline void IndexPosesByVoxel(std::span<const std::uint32_t> voxel_of_pose, std::int64_t num_voxels,
                              std::vector<std::uint16_t>& valid_count, std::vector<std::uint32_t>& first_pose) {
  valid_count.assign(static_cast<std::size_t>(num_voxels), 0);
  first_pose.assign(static_cast<std::size_t>(num_voxels) + 1, 0);
  for (const std::uint32_t v : voxel_of_pose) {
    auto& c = valid_count[v];
    c = static_cast<std::uint16_t>(std::min(65535, c + 1));
    ++first_pose[static_cast<std::size_t>(v) + 1];
  }
  for (std::size_t v = 0; v < static_cast<std::size_t>(num_voxels); ++v) first_pose[v + 1] += first_pose[v];
}

}  // namespace graspmap
