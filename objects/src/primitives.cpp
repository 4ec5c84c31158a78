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

TriangleMesh Box(const Eigen::Vector3d& size) { return BoxMesh(size); }

TriangleMesh Ellipsoid(const Eigen::Vector3d& semi, int levels) {
  TriangleMesh m = UnitIcosphere(levels);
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
