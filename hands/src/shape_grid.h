#pragma once
// Grids over collision shapes, shared by the sphere covers (sphere_cover.h) and the link
// distance fields (link_field.h): exact signed depths of primitives, exact distances to a
// mesh near its surface, and a closed mesh's inside test.
#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "graspmap/core/mesh.h"

namespace graspmap::hands {

// Grid points o + (i, j, k) h over a box, with per-point depth bounds.
struct Grid {
  Eigen::Vector3d o;
  double h = 0.0;
  int n[3] = {1, 1, 1};
  std::size_t size() const { return static_cast<std::size_t>(n[0]) * n[1] * n[2]; }
  std::size_t Index(int i, int j, int k) const { return (static_cast<std::size_t>(i) * n[1] + j) * n[2] + k; }
  Eigen::Vector3d Point(int i, int j, int k) const { return o + h * Eigen::Vector3d(i, j, k); }
};

// The grid over [lo - margin, hi + margin]; throws Error naming `what` beyond max_points.
Grid MakeGrid(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double h, double margin, std::size_t max_points,
              const std::string& what);

// Signed depth of primitive shapes (positive inside), exact.
double BoxDepth(const Eigen::Vector3d& p, const Eigen::Vector3d& half);
double CylinderDepth(const Eigen::Vector3d& p, double radius, double half_length);

// Every edge shared by exactly two triangles.
bool Closed(const TriangleMesh& m);

// Inside test of a closed mesh at every grid point: ray parity along each axis, majority
// of the three (a grid line through a vertex or an edge can miscount on one axis).
std::vector<std::uint8_t> InsideByParity(const TriangleMesh& m, const Grid& g);

// Exact distance from every grid point within `band` of some triangle's bounding box to
// the mesh (+inf elsewhere).
std::vector<double> BandDistances(const TriangleMesh& m, const Grid& g, double band);

}  // namespace graspmap::hands
