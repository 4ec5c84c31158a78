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
#include "shape_grid.h"

namespace graspmap::hands {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Reach of every grid point (the radius its sphere may have), -inf where the point's
// cell ball cannot meet the shape (it needs no covering and is no candidate).
std::vector<double> MeshReach(const TriangleMesh& m, const Grid& g, double overshoot, bool& solid) {
  const double hr = 0.5 * std::sqrt(3.0) * g.h;  // cell ball radius
  const double band = 2.0 * g.h;
  // Exact distance to the surface within `band` of some triangle.
  const std::vector<double> u = BandDistances(m, g, band);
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
