#include "graspmap/hands/link_field.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>

#include "graspmap/core/distance_transform.h"
#include "graspmap/core/error.h"
#include "graspmap/core/mesh.h"
#include "shape_grid.h"

namespace graspmap::hands {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr std::size_t kMaxFieldPoints = 50'000'000;

// The corners of a shape's bounding box in its own frame.
std::vector<Eigen::Vector3d> ShapeCorners(const CollisionShape& s) {
  Eigen::Vector3d half = Eigen::Vector3d::Zero();
  switch (s.kind) {
    case CollisionShape::Kind::kBox: half = 0.5 * s.size; break;
    case CollisionShape::Kind::kCylinder: half = Eigen::Vector3d(s.size.x(), s.size.x(), 0.5 * s.size.y()); break;
    case CollisionShape::Kind::kSphere: half = Eigen::Vector3d::Constant(s.size.x()); break;
    case CollisionShape::Kind::kMesh: {
      std::vector<Eigen::Vector3d> v;
      if (s.mesh)
        for (const auto& t : s.mesh->triangles)
          for (const int i : t) v.push_back(s.mesh->vertices[static_cast<std::size_t>(i)]);
      return v;
    }
  }
  std::vector<Eigen::Vector3d> corners;
  for (int c = 0; c < 8; ++c) corners.emplace_back(c & 1 ? half.x() : -half.x(), c & 2 ? half.y() : -half.y(), c & 4 ? half.z() : -half.z());
  return corners;
}

constexpr double kMaxOpenEdgeShare = 0.02;

// The share of edges not shared by exactly two triangles.
double OpenEdgeShare(const TriangleMesh& m) {
  std::map<std::pair<int, int>, int> edges;
  for (const auto& t : m.triangles)
    for (int e = 0; e < 3; ++e) {
      const int a = t[static_cast<std::size_t>(e)], b = t[static_cast<std::size_t>((e + 1) % 3)];
      ++edges[{std::min(a, b), std::max(a, b)}];
    }
  std::size_t open = 0;
  for (const auto& [edge, count] : edges) open += count != 2 ? 1 : 0;
  return edges.empty() ? 0.0 : static_cast<double>(open) / static_cast<double>(edges.size());
}

// The generalized winding number of p: the triangles' signed solid angles over 4 pi (1
// inside a closed outward mesh, 0 outside, about 1/2 on it; graceful with holes).
double WindingNumber(const TriangleMesh& m, const Eigen::Vector3d& p) {
  double w = 0.0;
  for (const auto& t : m.triangles) {
    const Eigen::Vector3d a = m.vertices[static_cast<std::size_t>(t[0])] - p;
    const Eigen::Vector3d b = m.vertices[static_cast<std::size_t>(t[1])] - p;
    const Eigen::Vector3d c = m.vertices[static_cast<std::size_t>(t[2])] - p;
    const double la = a.norm(), lb = b.norm(), lc = c.norm();
    w += 2.0 * std::atan2(a.dot(b.cross(c)), la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb);
  }
  return w / (4.0 * std::numbers::pi);
}

// Signed distances of a mesh (link frame) at every grid point: exact within `band`,
// signed by parity when (nearly) closed and by the winding number otherwise; lower
// bounds beyond the band (see the header).
void MeshDistances(const TriangleMesh& m, const Grid& g, std::vector<double>& values) {
  const double band = 1.5 * g.h;
  const double hr = 0.5 * std::sqrt(3.0) * g.h;
  const std::vector<double> u = BandDistances(m, g, band);
  // Parity needs a closed surface; a few open edges (a mesh exported with small holes)
  // only miscount rays through the holes, which the region vote below overrules. A
  // surface with more holes is signed by its generalized winding number (Jacobson et al.
  // 2013) near it, and per region further out.
  const double open_share = OpenEdgeShare(m);
  const bool closed = open_share <= kMaxOpenEdgeShare;
  std::vector<std::uint8_t> inside(g.size(), 0);
  if (closed) {
    inside = InsideByParity(m, g);
  } else {
    for (std::size_t s = 0; s < g.size(); ++s)
      if (u[s] <= band) {
        const std::size_t k = s % static_cast<std::size_t>(g.n[2]);
        const std::size_t j = (s / static_cast<std::size_t>(g.n[2])) % static_cast<std::size_t>(g.n[1]);
        const std::size_t i = s / (static_cast<std::size_t>(g.n[2]) * g.n[1]);
        inside[s] = WindingNumber(m, g.Point(static_cast<int>(i), static_cast<int>(j), static_cast<int>(k))) > 0.5 ? 1 : 0;
      }
  }
  {
    // Beyond the band the sign cannot change between neighbours: each connected region of
    // such points (6-neighbours) takes the sign most of its parity tests give, which
    // overrules a ray that miscounted on two axes.
    std::vector<int> region(g.size(), -1);
    std::vector<std::size_t> queue;
    for (std::size_t seed = 0; seed < g.size(); ++seed) {
      if (u[seed] <= band || region[seed] >= 0) continue;
      queue.assign(1, seed);
      region[seed] = static_cast<int>(seed);
      std::size_t votes = 0;
      if (!closed) votes = WindingNumber(m, g.Point(static_cast<int>(seed / (static_cast<std::size_t>(g.n[2]) * g.n[1])),
                                                    static_cast<int>((seed / static_cast<std::size_t>(g.n[2])) % static_cast<std::size_t>(g.n[1])),
                                                    static_cast<int>(seed % static_cast<std::size_t>(g.n[2])))) > 0.5;
      for (std::size_t head = 0; head < queue.size(); ++head) {
        const std::size_t s = queue[head];
        if (closed) votes += inside[s];
        const int k = static_cast<int>(s % static_cast<std::size_t>(g.n[2]));
        const int j = static_cast<int>((s / static_cast<std::size_t>(g.n[2])) % static_cast<std::size_t>(g.n[1]));
        const int i = static_cast<int>(s / (static_cast<std::size_t>(g.n[2]) * g.n[1]));
        const int nb[6][3] = {{i - 1, j, k}, {i + 1, j, k}, {i, j - 1, k}, {i, j + 1, k}, {i, j, k - 1}, {i, j, k + 1}};
        for (const auto& c : nb) {
          if (c[0] < 0 || c[1] < 0 || c[2] < 0 || c[0] >= g.n[0] || c[1] >= g.n[1] || c[2] >= g.n[2]) continue;
          const std::size_t t = g.Index(c[0], c[1], c[2]);
          if (u[t] <= band || region[t] >= 0) continue;
          region[t] = static_cast<int>(seed);
          queue.push_back(t);
        }
      }
      const std::uint8_t sign = closed ? (2 * votes > queue.size() ? 1 : 0) : static_cast<std::uint8_t>(votes);
      for (const std::size_t s : queue) inside[s] = sign;
    }
  }
  std::vector<double> dt(g.size());
  for (std::size_t s = 0; s < g.size(); ++s) dt[s] = u[s] <= hr ? 0.0 : kInf;
  DistanceTransformScratch scratch;
  SquaredDistanceTransform3d(dt, g.n, scratch);
  for (std::size_t s = 0; s < g.size(); ++s) {
    double d = 0.0;
    if (u[s] <= band) {
      d = inside[s] ? -u[s] : u[s];
    } else {
      const double lower = std::max(band, g.h * std::sqrt(dt[s]) - hr);
      d = inside[s] ? -lower : lower;
    }
    values[s] = std::min(values[s], d);
  }
}

}  // namespace

LinkDistanceField BuildLinkDistanceField(const Link& link, double h, double margin) {
  Require(std::isfinite(h) && h >= 1e-4 && h <= 0.01, "link {}: distance field resolution {}; need 0.0001..0.01 m", link.name, h);
  Require(std::isfinite(margin) && margin >= h && margin <= 0.1, "link {}: distance field margin {}; need {}..0.1 m", link.name,
          margin, h);
  LinkDistanceField f;
  Eigen::AlignedBox3d box;
  double radius = 0.0;
  std::vector<Eigen::Vector3d> points;
  for (const auto& s : link.collisions)
    for (const Eigen::Vector3d& c : ShapeCorners(s)) points.push_back(s.X_LG * c);
  if (points.empty()) return f;
  for (const auto& p : points) {
    box.extend(p);
    radius = std::max(radius, p.norm());
  }
  f.geometry_box_ = box;
  f.radius_about_origin_ = radius;
  f.sphere_center_ = box.center();
  for (const auto& p : points) f.sphere_radius_ = std::max(f.sphere_radius_, (p - f.sphere_center_).norm());
  // The grid is shifted off the geometry's box by an irrational share of a cell, so that
  // no grid plane holds the flat faces that bound a mesh: rays along such a plane graze
  // the face and miscount its parity on two axes at once.
  constexpr double kShift = 0.3819660112501051;  // 2 - golden ratio
  const Grid g = MakeGrid(box.min() - Eigen::Vector3d::Constant(kShift * h), box.max(), h, margin, kMaxFieldPoints,
                          "link " + link.name + " distance field");
  std::vector<double> values(g.size(), kInf);
  for (const auto& s : link.collisions) {
    const Eigen::Isometry3d X_GL = s.X_LG.inverse();
    auto primitive = [&](auto depth) {
      for (int i = 0; i < g.n[0]; ++i)
        for (int j = 0; j < g.n[1]; ++j)
          for (int k = 0; k < g.n[2]; ++k) {
            double& v = values[g.Index(i, j, k)];
            v = std::min(v, -depth(X_GL * g.Point(i, j, k)));
          }
    };
    switch (s.kind) {
      case CollisionShape::Kind::kBox: primitive([&](const Eigen::Vector3d& p) { return BoxDepth(p, 0.5 * s.size); }); break;
      case CollisionShape::Kind::kCylinder:
        primitive([&](const Eigen::Vector3d& p) { return CylinderDepth(p, s.size.x(), 0.5 * s.size.y()); });
        break;
      case CollisionShape::Kind::kSphere: primitive([&](const Eigen::Vector3d& p) { return s.size.x() - p.norm(); }); break;
      case CollisionShape::Kind::kMesh: {
        if (!s.mesh || s.mesh->empty()) break;
        TriangleMesh m = *s.mesh;
        for (auto& v : m.vertices) v = s.X_LG * v;
        MeshDistances(m, g, values);
        break;
      }
    }
  }
  f.origin_ = g.o;
  f.n_ = Eigen::Vector3i(g.n[0], g.n[1], g.n[2]);
  f.h_ = h;
  f.inv_h_ = 1.0 / h;
  f.margin_ = margin;
  f.box_ = Eigen::AlignedBox3d(g.o, g.Point(g.n[0] - 1, g.n[1] - 1, g.n[2] - 1));
  f.values_.resize(values.size());
  for (std::size_t s = 0; s < values.size(); ++s) f.values_[s] = static_cast<float>(values[s]);
  return f;
}

double LinkDistanceField::Distance(const Eigen::Vector3d& p) const {
  Eigen::Vector3d unused;
  return Distance(p, unused);
}

double LinkDistanceField::Distance(const Eigen::Vector3d& p, Eigen::Vector3d& gradient) const {
  const Eigen::Vector3d u = (p - origin_) * inv_h_;
  if (!(u.x() >= 0.0 && u.y() >= 0.0 && u.z() >= 0.0 && u.x() <= n_.x() - 1 && u.y() <= n_.y() - 1 && u.z() <= n_.z() - 1)) {
    // Outside the grid, whose box holds the geometry's box grown by the margin: the
    // distance to the geometry is at least sqrt(d_box^2 + margin^2), and at least the
    // distance to its bounding sphere.
    const Eigen::Vector3d q = p.cwiseMax(box_.min()).cwiseMin(box_.max());
    const double out = (p - q).norm();
    const double from_box = std::sqrt(out * out + margin_ * margin_);
    const double from_sphere = (p - sphere_center_).norm() - sphere_radius_;
    gradient = from_sphere > from_box ? (p - sphere_center_).normalized() : (p - q) / std::max(out, 1e-300);
    return std::max(from_box, from_sphere);
  }
  const int i = std::min(static_cast<int>(u.x()), n_.x() - 2);
  const int j = std::min(static_cast<int>(u.y()), n_.y() - 2);
  const int k = std::min(static_cast<int>(u.z()), n_.z() - 2);
  const double fx = u.x() - i, fy = u.y() - j, fz = u.z() - k;
  const std::size_t s1 = static_cast<std::size_t>(n_.z()), s0 = s1 * static_cast<std::size_t>(n_.y());
  const float* v = values_.data() + static_cast<std::size_t>(i) * s0 + static_cast<std::size_t>(j) * s1 + static_cast<std::size_t>(k);
  const double c000 = v[0], c001 = v[1], c010 = v[s1], c011 = v[s1 + 1];
  const double c100 = v[s0], c101 = v[s0 + 1], c110 = v[s0 + s1], c111 = v[s0 + s1 + 1];
  const double c00 = c000 + (c001 - c000) * fz, c01 = c010 + (c011 - c010) * fz;
  const double c10 = c100 + (c101 - c100) * fz, c11 = c110 + (c111 - c110) * fz;
  const double c0 = c00 + (c01 - c00) * fy, c1 = c10 + (c11 - c10) * fy;
  gradient.x() = (c1 - c0) * inv_h_;
  gradient.y() = ((c01 - c00) + ((c11 - c10) - (c01 - c00)) * fx) * inv_h_;
  const double d00 = c001 - c000, d01 = c011 - c010, d10 = c101 - c100, d11 = c111 - c110;
  const double d0 = d00 + (d01 - d00) * fy, d1 = d10 + (d11 - d10) * fy;
  gradient.z() = (d0 + (d1 - d0) * fx) * inv_h_;
  return c0 + (c1 - c0) * fx;
}

}  // namespace graspmap::hands
