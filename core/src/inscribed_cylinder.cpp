#include "graspmap/core/inscribed_cylinder.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

namespace graspmap {

GravityCylinder InscribedCylinder(std::span<const Eigen::Vector3d> points, const Eigen::Vector3d& com,
                                    const Eigen::Vector3d& up_in) {
  GravityCylinder cyl;
  cyl.up_O = up_in.normalized();
  struct Blocker {
    double rho, h;  // distance from the axis, height along it
  };
  std::vector<Blocker> blockers;
  blockers.reserve(points.size());
  double top = 0.0, bottom = 0.0;
  for (const auto& p : points) {
    const Eigen::Vector3d d = p - com;
    const double h = d.dot(cyl.up_O);
    blockers.push_back({(d - h * cyl.up_O).norm(), h});
    top = std::max(top, h);
    bottom = std::max(bottom, -h);
  }
  std::sort(blockers.begin(), blockers.end(), [](const Blocker& a, const Blocker& b) { return a.rho < b.rho; });
  // Radius r admits the height interval bounded by the blockers with rho < r.
  double z_hi = top, z_lo = bottom, best = -1.0;
  for (const auto& b : blockers) {
    const double r = b.rho;
    const double volume = r * r * (z_hi + z_lo);
    if (r > 0.0 && volume > best) {
      best = volume;
      cyl.r_c = r;
      cyl.h_t = z_hi;
      cyl.h_b = z_lo;
    }
    if (b.h >= 0) z_hi = std::min(z_hi, b.h);
    if (b.h <= 0) z_lo = std::min(z_lo, -b.h);
  }
  return cyl;
}

// Rows parallel to each triangle's longest edge, `spacing` apart, each sampled at
// `spacing`: about area / spacing^2 points per triangle. (A grid of ceil(longest edge /
// spacing)^2 / 2 points, as before, put 800 points on a 12 cm x 4 mm sliver of a
// primitive's side and 512,000 on the thesis cylinder's display mesh: 12 MB of a 40 MB
// server.)
std::vector<Eigen::Vector3d> SurfaceSamples(const TriangleMesh& mesh, double spacing) {
  std::vector<Eigen::Vector3d> out(mesh.vertices.begin(), mesh.vertices.end());
  for (const auto& t : mesh.triangles) {
    std::array<Eigen::Vector3d, 3> v = {mesh.vertices[static_cast<std::size_t>(t[0])], mesh.vertices[static_cast<std::size_t>(t[1])],
                                        mesh.vertices[static_cast<std::size_t>(t[2])]};
    // p q: the longest edge; r: the opposite vertex.
    double best = -1.0;
    int e = 0;
    for (int k = 0; k < 3; ++k) {
      const double len = (v[static_cast<std::size_t>((k + 1) % 3)] - v[static_cast<std::size_t>(k)]).norm();
      if (len > best) best = len, e = k;
    }
    const Eigen::Vector3d p = v[static_cast<std::size_t>(e)], q = v[static_cast<std::size_t>((e + 1) % 3)],
                          r = v[static_cast<std::size_t>((e + 2) % 3)];
    const double base = (q - p).norm();
    const double height = base > 0.0 ? (q - p).cross(r - p).norm() / base : 0.0;
    const int rows = std::min(1000, std::max(1, static_cast<int>(std::ceil(height / spacing))));
    for (int i = 0; i <= rows; ++i) {
      const double f = static_cast<double>(i) / rows;
      const Eigen::Vector3d a = p + (r - p) * f, b = q + (r - q) * f;
      const int n = std::min(1000, std::max(1, static_cast<int>(std::ceil((b - a).norm() / spacing))));
      for (int j = 0; j <= n; ++j) {
        if ((i == 0 && (j == 0 || j == n)) || i == rows) continue;  // the vertices
        out.push_back(a + (b - a) * (static_cast<double>(j) / n));
      }
    }
  }
  return out;
}

}  // namespace graspmap
