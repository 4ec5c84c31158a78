#include "graspmap/core/inscribed_cylinder.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace graspmap {

CylinderAlongAxis InscribedCylinder(std::span<const Eigen::Vector3d> points, const Eigen::Vector3d& com,
                                    const Eigen::Vector3d& up_in) {
  CylinderAlongAxis cyl;
  cyl.up = up_in.normalized();
  struct Blocker {
    double rho, h;  // distance from the axis, height along it
  };
  std::vector<Blocker> blockers;
  blockers.reserve(points.size());
  double top = 0.0, bottom = 0.0;
  for (const auto& p : points) {
    const Eigen::Vector3d d = p - com;
    const double h = d.dot(cyl.up);
    blockers.push_back({(d - h * cyl.up).norm(), h});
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

std::vector<Eigen::Vector3d> SurfaceSamples(const TriangleMesh& mesh, double spacing) {
  std::vector<Eigen::Vector3d> out(mesh.vertices.begin(), mesh.vertices.end());
  for (const auto& t : mesh.triangles) {
    const Eigen::Vector3d& a = mesh.vertices[static_cast<std::size_t>(t[0])];
    const Eigen::Vector3d& b = mesh.vertices[static_cast<std::size_t>(t[1])];
    const Eigen::Vector3d& c = mesh.vertices[static_cast<std::size_t>(t[2])];
    const double edge = std::max({(b - a).norm(), (c - b).norm(), (a - c).norm()});
    const int n = std::min(1000, static_cast<int>(std::ceil(edge / spacing)));
    for (int i = 0; i <= n; ++i)
      for (int j = 0; i + j <= n; ++j) {
        if ((i == 0 && j == 0) || (i == n && j == 0) || (i == 0 && j == n)) continue;  // the vertices
        out.push_back(a + (b - a) * (static_cast<double>(i) / n) + (c - a) * (static_cast<double>(j) / n));
      }
  }
  return out;
}

}  // namespace graspmap
