// Primitive meshes made by code, centred at their CM, faces outward (counter-clockwise).
#include <cmath>
#include <map>
#include <numbers>

#include "graspmap/core/error.h"
#include "graspmap/objects/object_model.h"

namespace graspmap::objects {
namespace {

TriangleMesh Cylinder(double r, double h, int n) {
  TriangleMesh m;
  for (int ring = 0; ring < 2; ++ring) {
    const double z = ring == 0 ? -h / 2 : h / 2;
    for (int i = 0; i < n; ++i) {
      const double a = 2 * std::numbers::pi * i / n;
      m.vertices.emplace_back(r * std::cos(a), r * std::sin(a), z);
    }
  }
  const int bottom = static_cast<int>(m.vertices.size());
  m.vertices.emplace_back(0, 0, -h / 2);
  const int top = bottom + 1;
  m.vertices.emplace_back(0, 0, h / 2);
  for (int i = 0; i < n; ++i) {
    const int j = (i + 1) % n;
    m.triangles.push_back({i, j, n + j});
    m.triangles.push_back({i, n + j, n + i});
    m.triangles.push_back({bottom, j, i});
    m.triangles.push_back({top, n + i, n + j});
  }
  return m;
}

TriangleMesh Box(const Eigen::Vector3d& size) {
  TriangleMesh m;
  const Eigen::Vector3d h = size / 2;
  for (int i = 0; i < 8; ++i) m.vertices.emplace_back(i & 1 ? h.x() : -h.x(), i & 2 ? h.y() : -h.y(), i & 4 ? h.z() : -h.z());
  // Faces as quads (outward), split in two.
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    m.triangles.push_back({q[0], q[1], q[2]});
    m.triangles.push_back({q[0], q[2], q[3]});
  }
  return m;
}

TriangleMesh Ellipsoid(const Eigen::Vector3d& semi, int levels) {
  // Icosphere: subdivide an icosahedron, project to the unit sphere, scale.
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  TriangleMesh m;
  m.vertices = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  for (auto& v : m.vertices) v.normalize();
  m.triangles = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                 {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                 {3, 8, 9},  {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      auto [it, inserted] = mid.try_emplace(key, static_cast<int>(m.vertices.size()));
      if (inserted) m.vertices.push_back((m.vertices[static_cast<std::size_t>(a)] + m.vertices[static_cast<std::size_t>(b)]).normalized());
      return it->second;
    };
    std::vector<std::array<int, 3>> next;
    next.reserve(m.triangles.size() * 4);
    for (const auto& f : m.triangles) {
      const int a = midpoint(f[0], f[1]), b = midpoint(f[1], f[2]), c = midpoint(f[2], f[0]);
      next.push_back({f[0], a, c});
      next.push_back({f[1], b, a});
      next.push_back({f[2], c, b});
      next.push_back({a, b, c});
    }
    m.triangles = std::move(next);
  }
  for (auto& v : m.vertices) v = v.cwiseProduct(semi);
  return m;
}

}  // namespace

TriangleMesh MakePrimitiveMesh(const ObjectSource& s) {
  auto positive = [](double v, const char* what) {
    Require(std::isfinite(v) && v > 0.0 && v < 10.0, "{} = {}; need 0 < {} < 10 m", what, v, what);
  };
  Require(s.tessellation >= 8 && s.tessellation <= 4096, "tessellation = {}; need 8..4096", s.tessellation);
  switch (s.primitive) {
    case PrimitiveKind::kCylinder:
      positive(s.radius, "radius");
      positive(s.height, "height");
      return Cylinder(s.radius, s.height, s.tessellation);
    case PrimitiveKind::kBox:
      for (int i = 0; i < 3; ++i) positive(s.box_size[i], "box size");
      return Box(s.box_size);
    case PrimitiveKind::kSphere:
      positive(s.radius, "radius");
      return Ellipsoid(Eigen::Vector3d::Constant(s.radius), std::clamp(static_cast<int>(std::lround(std::log2(s.tessellation / 8.0))), 1, 6));
    case PrimitiveKind::kEllipsoid:
      for (int i = 0; i < 3; ++i) positive(s.semi_axes[i], "semi-axis");
      return Ellipsoid(s.semi_axes, std::clamp(static_cast<int>(std::lround(std::log2(s.tessellation / 8.0))), 1, 6));
    case PrimitiveKind::kNone: break;
  }
  Fail("MakePrimitiveMesh: source {} is not a primitive", s.name);
}

}  // namespace graspmap::objects
