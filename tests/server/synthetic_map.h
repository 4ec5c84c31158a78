#pragma once
// The synthetic map of the server tests (test_engine.cpp computes its lambdas by hand).
#include <cmath>
#include <numbers>

#include <Eigen/Geometry>

#include "graspmap/store/map_file.h"

namespace graspmap::server {

inline Eigen::Quaterniond Rx(double a) { return Eigen::Quaterniond(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX())); }
inline Eigen::Quaterniond Rz(double a) { return Eigen::Quaterniond(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ())); }

// A 3 x 3 x 3 grid of 0.1 m voxels centred on the CM at the origin, gravity -z, an
// inscribed cylinder r_c = 0.02, h_t = h_b = 0.05. Orientations: 0 = Rx(90) (approach axis
// -y), 1 = identity (+z), 2 = Rx(90) Rz(90) (approach -y, rolled 90 degrees). Poses:
//   row 0: voxel 10 (the -y neighbour), orientation 0 - off the approach line below
//   row 1: voxel 16 (the +y neighbour), orientation 0, eps 0.2, regions 10 + 10, 5 N
//   row 2: voxel 16, orientation 1, eps 0.1, regions 30 + 0, 10 N
//   row 3: voxel 16, orientation 2, eps 0.2, regions 10 + 10, 5 N
inline store::MapData SyntheticMap() {
  store::MapData m;
  m.attrs.hand_name = "test_hand";
  m.attrs.object_name = "test_object";
  m.attrs.finger_names = {"a", "b"};
  m.attrs.joint_names = {"j"};
  m.attrs.k_z = 14;
  m.attrs.k_xy = 1;
  m.attrs.resolution = 0.1;
  m.attrs.mu = 0.5;
  m.attrs.alpha = 0.5;
  m.attrs.cone_edges = 6;
  m.attrs.object_mass = 0.1;
  m.attrs.approach_axis_P = std::array<double, 3>{0.0, 0.0, 1.0};
  m.n = {3, 3, 3};
  m.p_min = {-0.15, -0.15, -0.15};
  m.resolution = 0.1;
  const Eigen::Quaterniond qs[3] = {Rx(std::numbers::pi / 2), Eigen::Quaterniond::Identity(), Rx(std::numbers::pi / 2) * Rz(std::numbers::pi / 2)};
  for (int o = 0; o < 14; ++o) {
    const Eigen::Quaterniond q = qs[std::min(o, 2)];
    m.orientations.insert(m.orientations.end(), {float(q.w()), float(q.x()), float(q.y()), float(q.z())});
  }
  m.num_fingers = 2;
  m.num_joints = 1;
  struct Row {
    std::uint32_t voxel;
    std::uint16_t orientation;
    float eps, weight;
    std::uint16_t za, zb;
  };
  for (const Row& r : {Row{10, 0, 0.3f, 8.0f, 40, 40}, Row{16, 0, 0.2f, 5.0f, 10, 10}, Row{16, 1, 0.1f, 10.0f, 30, 0},
                       Row{16, 2, 0.2f, 5.0f, 10, 10}}) {
    m.voxel.push_back(r.voxel);
    m.orientation.push_back(r.orientation);
    m.epsilon.push_back(r.eps);
    m.max_weight.push_back(r.weight);
    m.region_size.insert(m.region_size.end(), {r.za, r.zb});
    m.q_goal.push_back(0.1f);
    m.contact_p.insert(m.contact_p.end(), 6, 0.0f);
    m.contact_n.insert(m.contact_n.end(), {0.0f, 0.0f, 1.0f, 0.0f, 0.0f, -1.0f});
    m.finger_mask.push_back(3);
  }
  m.valid_count.assign(27, 0);
  m.valid_count[10] = 1;
  m.valid_count[16] = 3;
  m.first_pose.assign(28, 0);
  for (std::size_t v = 0; v < 27; ++v) m.first_pose[v + 1] = m.first_pose[v] + m.valid_count[v];
  // Nearest valid voxel: 10 or 16 by distance (ties to 16), -1 for valid voxels.
  m.nearest_valid.assign(27, -1);
  for (int v = 0; v < 27; ++v) {
    if (m.valid_count[static_cast<std::size_t>(v)]) continue;
    const int y = (v / 3) % 3;
    m.nearest_valid[static_cast<std::size_t>(v)] = y == 0 ? 10 : 16;
  }
  m.stats = {27 * 14, 0, 27 * 14 - 4, 0, 0, 4};
  store::ObjectGeometry o;
  o.vertices = {0, 0, 0, 0.01f, 0, 0, 0, 0.01f, 0};
  o.triangles = {0, 1, 2};
  o.cylinder = {Eigen::Vector3d::UnitZ(), 0.02, 0.05, 0.05};
  m.object = o;
  store::FillSingleContactColumns(m);
  return m;
}

}  // namespace graspmap::server
