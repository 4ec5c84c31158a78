#include "graspmap/hands/sphere_cover.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <utility>

#include "graspmap/core/distance_transform.h"
#include "graspmap/core/error.h"
#include "graspmap/core/mesh.h"

namespace graspmap::hands {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Grid points o + (i, j, k) h over a box, with per-point depth bounds.
struct Grid {
  Eigen::Vector3d o;
  double h = 0.0;
  int n[3] = {1, 1, 1};
  std::size_t size() const { return static_cast<std::size_t>(n[0]) * n[1] * n[2]; }
  std::size_t Index(int i, int j, int k) const { return (static_cast<std::size_t>(i) * n[1] + j) * n[2] + k; }
  Eigen::Vector3d Point(int i, int j, int k) const { return o + h * Eigen::Vector3d(i, j, k); }
};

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
  Require(points <= static_cast<double>(max_points), "{}: a sphere cover grid of {:.0f} points at {} m; the limit is {}", what,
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

// Reach of every grid point (the radius its sphere may have), -inf where the point's
// cell ball cannot meet the shape (it needs no covering and is no candidate).
std::vector<double> MeshReach(const TriangleMesh& m, const Grid& g, double overshoot, bool& solid) {
  const double hr = 0.5 * std::sqrt(3.0) * g.h;  // cell ball radius
  const double band = 2.0 * g.h;
  // Exact distance to the surface within `band` of some triangle.
  std::vector<double> u(g.size(), kInf);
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
  solid = Closed(m);
  std::vector<double> reach(g.size(), -kInf);
  if (!solid) {
    // A surface: points within hr of it, each reaching overshoot - u.
    for (std::size_t s = 0; s < g.size(); ++s)
      if (u[s] <= hr) reach[s] = overshoot - u[s];
    return reach;
  }
  const std::vector<std::uint8_t> inside = InsideByParity(m, g);
  // Depth inside, away from the band: the distance to the nearest seed (points within hr
  // of the surface) less hr bounds it from below.
  std::vector<double> dt(g.size());
  for (std::size_t s = 0; s < g.size(); ++s) dt[s] = u[s] <= hr ? 0.0 : kInf;
  DistanceTransformScratch scratch;
  SquaredDistanceTransform3d(dt, g.n, scratch);
  for (std::size_t s = 0; s < g.size(); ++s) {
    if (inside[s]) {
      const double depth = u[s] <= band ? u[s] : std::max(0.0, g.h * std::sqrt(dt[s]) - hr);
      reach[s] = overshoot + depth;
    } else if (u[s] <= hr) {
      reach[s] = overshoot - u[s];
    }
  }
  return reach;
}

// The greedy cover over the grid's points (see the header). Uncovered points are taken
// outermost first (smallest reach), and each gets the deepest candidate whose sphere holds
// its cell ball, found by climbing (the deeper the centre, the more of the nearby boundary
// its sphere holds).
std::vector<Eigen::Vector3d> Greedy(const Grid& g, const std::vector<double>& reach, std::vector<double>& radii, int cap,
                                    const std::string& what) {
  const double hr = 0.5 * std::sqrt(3.0) * g.h;
  std::vector<std::size_t> order;
  for (std::size_t s = 0; s < g.size(); ++s)
    if (reach[s] > -kInf) order.push_back(s);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) { return reach[x] < reach[y]; });
  std::vector<std::uint8_t> covered(g.size(), 0);
  std::vector<Eigen::Vector3d> centres;
  radii.clear();
  auto unpack = [&](std::size_t s) {
    const int k = static_cast<int>(s % static_cast<std::size_t>(g.n[2]));
    const int j = static_cast<int>((s / static_cast<std::size_t>(g.n[2])) % static_cast<std::size_t>(g.n[1]));
    const int i = static_cast<int>(s / (static_cast<std::size_t>(g.n[2]) * g.n[1]));
    return std::array<int, 3>{i, j, k};
  };
  auto for_cube = [&](const std::array<int, 3>& c, int span, auto&& f) {
    for (int i = std::max(0, c[0] - span); i <= std::min(g.n[0] - 1, c[0] + span); ++i)
      for (int j = std::max(0, c[1] - span); j <= std::min(g.n[1] - 1, c[1] + span); ++j)
        for (int k = std::max(0, c[2] - span); k <= std::min(g.n[2] - 1, c[2] + span); ++k) f(i, j, k);
  };
  for (const std::size_t s : order) {
    if (covered[s]) continue;
    Require(reach[s] >= hr * (1.0 - 1e-12), "{}: sphere cover point with reach {} below its cell ball {}", what, reach[s], hr);
    Require(static_cast<int>(centres.size()) < cap, "{}: the sphere cover needs more than {} spheres; raise the overshoot",
            what, cap);
    const auto si = unpack(s);
    const Eigen::Vector3d p = g.Point(si[0], si[1], si[2]);
    // Climb from s to deeper neighbours (ties: the nearer to s) while the sphere still
    // holds s's cell ball.
    std::size_t best = s;
    for (bool moved = true; moved;) {
      moved = false;
      const auto bi = unpack(best);
      std::size_t next = best;
      double next_d = (g.Point(bi[0], bi[1], bi[2]) - p).norm();
      for_cube(bi, 1, [&](int i, int j, int k) {
        const std::size_t t = g.Index(i, j, k);
        if (reach[t] == -kInf) return;
        const double d = (g.Point(i, j, k) - p).norm();
        if (d + hr > reach[t]) return;
        if (reach[t] > reach[next] || (reach[t] == reach[next] && d < next_d)) next = t, next_d = d;
      });
      if (next != best && reach[next] > reach[best]) best = next, moved = true;
    }
    const auto bi = unpack(best);
    const Eigen::Vector3d c = g.Point(bi[0], bi[1], bi[2]);
    const double r = reach[best];
    centres.push_back(c);
    radii.push_back(r);
    for_cube(bi, static_cast<int>(std::floor((r - hr) / g.h)) + 1, [&](int i, int j, int k) {
      const std::size_t t = g.Index(i, j, k);
      if (!covered[t] && reach[t] > -kInf && (g.Point(i, j, k) - c).norm() + hr <= r) covered[t] = 1;
    });
  }
  return centres;
}

}  // namespace

void Validate(const SphereCoverParams& p, std::string_view where) {
  Require(std::isfinite(p.overshoot) && p.overshoot >= 1e-4 && p.overshoot <= 0.05, "overshoot = {} in {}; need 0.0001..0.05 m",
          p.overshoot, where);
  Require(p.max_spheres_per_shape >= 1, "max_spheres_per_shape = {} in {}; need >= 1", p.max_spheres_per_shape, where);
}

ShapeCover CoverShape(const CollisionShape& shape, const SphereCoverParams& params) {
  Validate(params, "sphere cover parameters");
  ShapeCover cover;
  if (shape.kind == CollisionShape::Kind::kSphere) {
    cover.spheres.push_back({shape.X_LG.translation(), shape.size.x()});
    return cover;
  }
  // h = overshoot / (2 sqrt(3)): the cell ball (radius overshoot / 4) then leaves half the
  // overshoot as slack, so that a sphere from deep inside can hold many boundary points'
  // balls (at overshoot / sqrt(3), the least that works, each boundary point needed a
  // sphere of its own: 1,752 spheres for a 10 x 6 x 2 cm box against 3,023 at that spacing).
  const double h = params.overshoot / (2.0 * std::sqrt(3.0));
  const double hr = 0.5 * std::sqrt(3.0) * h;
  constexpr std::size_t kMaxGridPoints = 40'000'000;
  Grid g;
  std::vector<double> reach;
  std::string what;
  auto primitive = [&](const Eigen::Vector3d& half, auto depth) {
    g = MakeGrid(-half, half, h, 2 * h, kMaxGridPoints, what);
    reach.assign(g.size(), -kInf);
    for (int i = 0; i < g.n[0]; ++i)
      for (int j = 0; j < g.n[1]; ++j)
        for (int k = 0; k < g.n[2]; ++k) {
          const double d = depth(g.Point(i, j, k));
          if (d >= -hr) reach[g.Index(i, j, k)] = params.overshoot + d;
        }
  };
  switch (shape.kind) {
    case CollisionShape::Kind::kBox: {
      what = fmt::format("box {} x {} x {}", shape.size.x(), shape.size.y(), shape.size.z());
      const Eigen::Vector3d half = 0.5 * shape.size;
      primitive(half, [&](const Eigen::Vector3d& p) { return BoxDepth(p, half); });
      break;
    }
    case CollisionShape::Kind::kCylinder: {
      what = fmt::format("cylinder r = {}, length {}", shape.size.x(), shape.size.y());
      const double r = shape.size.x(), hl = 0.5 * shape.size.y();
      primitive(Eigen::Vector3d(r, r, hl), [&](const Eigen::Vector3d& p) { return CylinderDepth(p, r, hl); });
      break;
    }
    case CollisionShape::Kind::kMesh: {
      what = "mesh " + shape.mesh_path.string();
      Require(shape.mesh && !shape.mesh->empty(), "{}: no triangles to cover", what);
      const Eigen::AlignedBox3d box = Bounds(*shape.mesh);
      g = MakeGrid(box.min(), box.max(), h, 3 * h, kMaxGridPoints, what);
      reach = MeshReach(*shape.mesh, g, params.overshoot, cover.solid);
      break;
    }
    case CollisionShape::Kind::kSphere: break;
  }
  std::vector<double> radii;
  const auto centres = Greedy(g, reach, radii, params.max_spheres_per_shape, what);
  for (std::size_t s = 0; s < centres.size(); ++s) cover.spheres.push_back({shape.X_LG * centres[s], radii[s]});
  return cover;
}

std::vector<std::vector<CoverSphere>> CoverHand(const HandModel& hand, const SphereCoverParams& params) {
  std::vector<std::vector<CoverSphere>> out(hand.links().size());
  for (std::size_t l = 0; l < hand.links().size(); ++l)
    for (const auto& shape : hand.links()[l].collisions) {
      const ShapeCover c = CoverShape(shape, params);
      out[l].insert(out[l].end(), c.spheres.begin(), c.spheres.end());
    }
  return out;
}

}  // namespace graspmap::hands
