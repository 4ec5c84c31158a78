#pragma once
// The map's voxel grid (thesis eq. 4.5-4.6): the one home of its index, cell, centre and
// point-location rule, for the pipeline that builds maps, the store's readers and the
// server that serves them.
#include <cmath>
#include <cstdint>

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

}  // namespace graspmap
