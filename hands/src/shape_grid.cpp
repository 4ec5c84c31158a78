#include "shape_grid.h"

#include <cmath>
#include <limits>
#include <map>
#include <utility>

#include "graspmap/core/error.h"

namespace graspmap::hands {


Grid MakeGrid(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double h, double margin, std::size_t max_points,
              const std::string& what) {
  Grid g;
  g.h = h;
  g.o = lo - Eigen::Vector3d::Constant(margin);
  double points = 1.0;
  for (int a = 0; a < 3; ++a) {
    g.n[a] = static_cast<int>(std::ceil((hi[a] - lo[a] + 2 * margin) / h)) + 1;
    points *= g.n[a];
  }
  Require(points <= static_cast<double>(max_points), "{}: a grid of {:.0f} points at {} m; the limit is {}", what,
          points, h, max_points);
  return g;
}

// Signed depth of primitive shapes (positive inside), exact.
double BoxDepth(const Eigen::Vector3d& p, const Eigen::Vector3d& half) {
  const Eigen::Vector3d q = p.cwiseAbs() - half;
  const double outside = q.cwiseMax(0.0).norm();
  const double inside = std::min(q.maxCoeff(), 0.0);
  return -(outside + inside);
}

double CylinderDepth(const Eigen::Vector3d& p, double radius, double half_length) {
  const Eigen::Vector2d d(std::hypot(p.x(), p.y()) - radius, std::abs(p.z()) - half_length);
  return -(std::min(std::max(d.x(), d.y()), 0.0) + d.cwiseMax(0.0).norm());
}

bool Closed(const TriangleMesh& m) {
  std::map<std::pair<int, int>, int> edges;
  for (const auto& t : m.triangles)
    for (int e = 0; e < 3; ++e) {
      const int a = t[static_cast<std::size_t>(e)], b = t[static_cast<std::size_t>((e + 1) % 3)];
      ++edges[{std::min(a, b), std::max(a, b)}];
    }
  return std::all_of(edges.begin(), edges.end(), [](const auto& e) { return e.second == 2; });
}

// Inside test of a closed mesh at every grid point: ray parity along each axis, majority
// of the three (a grid line through a vertex or an edge can miscount on one axis).
std::vector<std::uint8_t> InsideByParity(const TriangleMesh& m, const Grid& g) {
  std::vector<std::uint8_t> votes(g.size(), 0);
  for (int axis = 0; axis < 3; ++axis) {
    const int a = (axis + 1) % 3, b = (axis + 2) % 3;
    // Crossings of each grid line (index i along a, j along b) with the mesh, as
    // coordinates along the axis.
    std::vector<std::vector<double>> hits(static_cast<std::size_t>(g.n[a]) * g.n[b]);
    for (const auto& t : m.triangles) {
      const Eigen::Vector3d& p0 = m.vertices[static_cast<std::size_t>(t[0])];
      const Eigen::Vector3d& p1 = m.vertices[static_cast<std::size_t>(t[1])];
      const Eigen::Vector3d& p2 = m.vertices[static_cast<std::size_t>(t[2])];
      const double lo_a = std::min({p0[a], p1[a], p2[a]}), hi_a = std::max({p0[a], p1[a], p2[a]});
      const double lo_b = std::min({p0[b], p1[b], p2[b]}), hi_b = std::max({p0[b], p1[b], p2[b]});
      const int i0 = std::max(0, static_cast<int>(std::ceil((lo_a - g.o[a]) / g.h)));
      const int i1 = std::min(g.n[a] - 1, static_cast<int>(std::floor((hi_a - g.o[a]) / g.h)));
      const int j0 = std::max(0, static_cast<int>(std::ceil((lo_b - g.o[b]) / g.h)));
      const int j1 = std::min(g.n[b] - 1, static_cast<int>(std::floor((hi_b - g.o[b]) / g.h)));
      // 2-D barycentrics in the (a, b) plane.
      const double x0 = p0[a], y0 = p0[b], x1 = p1[a], y1 = p1[b], x2 = p2[a], y2 = p2[b];
      const double det = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
      if (std::abs(det) < 1e-300) continue;  // edge-on to the axis
      for (int i = i0; i <= i1; ++i)
        for (int j = j0; j <= j1; ++j) {
          const double x = g.o[a] + i * g.h, y = g.o[b] + j * g.h;
          const double l1 = ((x - x0) * (y2 - y0) - (x2 - x0) * (y - y0)) / det;
          const double l2 = ((x1 - x0) * (y - y0) - (x - x0) * (y1 - y0)) / det;
          const double l0 = 1.0 - l1 - l2;
          if (l0 < 0.0 || l1 < 0.0 || l2 < 0.0) continue;
          hits[static_cast<std::size_t>(i) * g.n[b] + j].push_back(l0 * p0[axis] + l1 * p1[axis] + l2 * p2[axis]);
        }
    }
    for (int i = 0; i < g.n[a]; ++i)
      for (int j = 0; j < g.n[b]; ++j) {
        auto& h = hits[static_cast<std::size_t>(i) * g.n[b] + j];
        if (h.empty()) continue;
        std::sort(h.begin(), h.end());
        std::size_t next = 0;
        for (int q = 0; q < g.n[axis]; ++q) {
          const double x = g.o[axis] + q * g.h;
          while (next < h.size() && h[next] < x) ++next;
          if (next % 2 == 1) {
            int idx[3];
            idx[axis] = q;
            idx[a] = i;
            idx[b] = j;
            ++votes[g.Index(idx[0], idx[1], idx[2])];
          }
        }
      }
  }
  for (auto& v : votes) v = v >= 2 ? 1 : 0;
  return votes;
}

std::vector<double> BandDistances(const TriangleMesh& m, const Grid& g, double band) {
  std::vector<double> u(g.size(), std::numeric_limits<double>::infinity());
  for (const auto& t : m.triangles) {
    const Eigen::Vector3d& p0 = m.vertices[static_cast<std::size_t>(t[0])];
    const Eigen::Vector3d& p1 = m.vertices[static_cast<std::size_t>(t[1])];
    const Eigen::Vector3d& p2 = m.vertices[static_cast<std::size_t>(t[2])];
    const Eigen::Vector3d lo = p0.cwiseMin(p1).cwiseMin(p2) - Eigen::Vector3d::Constant(band);
    const Eigen::Vector3d hi = p0.cwiseMax(p1).cwiseMax(p2) + Eigen::Vector3d::Constant(band);
    int r0[3], r1[3];
    for (int a = 0; a < 3; ++a) {
      r0[a] = std::max(0, static_cast<int>(std::ceil((lo[a] - g.o[a]) / g.h)));
      r1[a] = std::min(g.n[a] - 1, static_cast<int>(std::floor((hi[a] - g.o[a]) / g.h)));
    }
    for (int i = r0[0]; i <= r1[0]; ++i)
      for (int j = r0[1]; j <= r1[1]; ++j)
        for (int k = r0[2]; k <= r1[2]; ++k) {
          const Eigen::Vector3d p = g.Point(i, j, k);
          double& d = u[g.Index(i, j, k)];
          d = std::min(d, (ClosestPointOnTriangle(p, p0, p1, p2) - p).norm());
        }
  }
  return u;
}

}  // namespace graspmap::hands
