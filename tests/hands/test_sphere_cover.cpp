// Sphere covers of link geometry (issue 21): every point of the shape is in a sphere, no
// sphere reaches more than the overshoot beyond the shape; on boxes, cylinders, a closed
// mesh, an open mesh and every bundled hand.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <numbers>
#include <random>
#include <string>

#include "graspmap/core/mesh.h"
#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/sphere_cover.h"
#include "test_support.h"

namespace graspmap::hands {
namespace {

constexpr double kOvershoot = 0.003;
constexpr double kTol = 1e-9;  // rounding in the membership and distance checks
constexpr int kSamples = 20000;

Eigen::Isometry3d SomePose() {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  X.translation() = Eigen::Vector3d(0.01, -0.02, 0.03);
  return X;
}

bool Covered(const std::vector<CoverSphere>& spheres, const Eigen::Vector3d& p_L) {
  for (const auto& s : spheres)
    if ((p_L - s.c_L).norm() <= s.radius + kTol) return true;
  return false;
}

// Signed depth (positive inside) in the geometry frame, and points of the shape.
struct Shape {
  CollisionShape shape;
  std::function<double(const Eigen::Vector3d&)> depth;
  std::function<Eigen::Vector3d(std::mt19937_64&)> sample;  // a point of the shape (G frame)
};

// An icosphere of radius R: convex, so depth is the least face distance inside and the
// distance to the nearest triangle outside.
double MeshDepth(const TriangleMesh& m, const Eigen::Vector3d& p, bool solid) {
  double dist = std::numeric_limits<double>::infinity();
  bool inside = true;
  for (const auto& t : m.triangles) {
    const auto& a = m.vertices[static_cast<std::size_t>(t[0])];
    const auto& b = m.vertices[static_cast<std::size_t>(t[1])];
    const auto& c = m.vertices[static_cast<std::size_t>(t[2])];
    dist = std::min(dist, (ClosestPointOnTriangle(p, a, b, c) - p).norm());
    inside = inside && (b - a).cross(c - a).dot(p - a) <= 0.0;
  }
  return solid && inside ? dist : -dist;
}

Eigen::Vector3d OnTriangle(const TriangleMesh& m, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const auto& t = m.triangles[rng() % m.triangles.size()];
  double x = u(rng), y = u(rng);
  if (x + y > 1.0) x = 1.0 - x, y = 1.0 - y;
  const auto& a = m.vertices[static_cast<std::size_t>(t[0])];
  return a + x * (m.vertices[static_cast<std::size_t>(t[1])] - a) + y * (m.vertices[static_cast<std::size_t>(t[2])] - a);
}

void CheckCover(const Shape& s, bool expect_solid) {
  const ShapeCover cover = CoverShape(s.shape, SphereCoverParams{kOvershoot});
  EXPECT_EQ(cover.solid, expect_solid);
  ASSERT_FALSE(cover.spheres.empty());
  std::mt19937_64 rng(17);
  const Eigen::Isometry3d X_GL = s.shape.X_LG.inverse();
  int missed = 0;
  for (int n = 0; n < kSamples; ++n) missed += !Covered(cover.spheres, s.shape.X_LG * s.sample(rng));
  EXPECT_EQ(missed, 0);
  // The overshoot: points on every sphere's surface stay within it of the shape.
  std::normal_distribution<double> gauss;
  double worst = 0.0;
  for (const auto& sp : cover.spheres)
    for (int n = 0; n < 24; ++n) {
      const Eigen::Vector3d dir = Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)).normalized();
      worst = std::max(worst, -s.depth(X_GL * (sp.c_L + sp.radius * dir)));
    }
  EXPECT_LE(worst, kOvershoot + kTol);
  testing::Test::RecordProperty("spheres", static_cast<int>(cover.spheres.size()));
  testing::Test::RecordProperty("worst_overshoot_mm", std::to_string(1e3 * worst));
  std::printf("%zu spheres, worst overshoot %.3f mm\n", cover.spheres.size(), 1e3 * worst);
}

TEST(SphereCover, BoxIsCoveredWithinTheOvershoot) {
  Shape s;
  s.shape.kind = CollisionShape::Kind::kBox;
  s.shape.size = Eigen::Vector3d(0.1, 0.06, 0.02);
  s.shape.X_LG = SomePose();
  const Eigen::Vector3d half = 0.5 * s.shape.size;
  s.depth = [half](const Eigen::Vector3d& p) {
    const Eigen::Vector3d q = p.cwiseAbs() - half;
    return -(q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0));
  };
  const TriangleMesh surface = BoxMesh(s.shape.size);
  s.sample = [half, surface](std::mt19937_64& rng) {
    // Half the samples on the surface (where covers are tight), half inside.
    if (rng() % 2) return OnTriangle(surface, rng);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    return Eigen::Vector3d(u(rng) * half.x(), u(rng) * half.y(), u(rng) * half.z());
  };
  CheckCover(s, true);
}

TEST(SphereCover, CylinderIsCoveredWithinTheOvershoot) {
  Shape s;
  s.shape.kind = CollisionShape::Kind::kCylinder;
  s.shape.size = Eigen::Vector3d(0.009, 0.045, 0.0);
  s.shape.X_LG = SomePose();
  const double r = 0.009, hl = 0.0225;
  s.depth = [r, hl](const Eigen::Vector3d& p) {
    const Eigen::Vector2d d(std::hypot(p.x(), p.y()) - r, std::abs(p.z()) - hl);
    return -(std::min(std::max(d.x(), d.y()), 0.0) + d.cwiseMax(0.0).norm());
  };
  s.sample = [r, hl](std::mt19937_64& rng) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const double a = 2 * std::numbers::pi * u(rng);
    const int where = static_cast<int>(rng() % 3);  // side, cap, inside
    const double rho = where == 0 ? r : r * std::sqrt(u(rng));
    const double z = where == 1 ? (rng() % 2 ? hl : -hl) : hl * (2 * u(rng) - 1);
    return Eigen::Vector3d(rho * std::cos(a), rho * std::sin(a), z);
  };
  CheckCover(s, true);
}

TEST(SphereCover, ClosedMeshIsASolidAndAnOpenOneASurface) {
  TriangleMesh ball = UnitIcosphere(2);
  for (auto& v : ball.vertices) v *= 0.02;
  Shape s;
  s.shape.kind = CollisionShape::Kind::kMesh;
  s.shape.mesh_path = "ball.obj";
  s.shape.mesh = std::make_shared<TriangleMesh>(ball);
  s.shape.X_LG = SomePose();
  s.depth = [ball](const Eigen::Vector3d& p) { return MeshDepth(ball, p, true); };
  s.sample = [ball](std::mt19937_64& rng) {
    if (rng() % 2) return OnTriangle(ball, rng);
    std::uniform_real_distribution<double> u(-0.017, 0.017);  // inside the inscribed ball of the icosphere
    Eigen::Vector3d p;
    do p = Eigen::Vector3d(u(rng), u(rng), u(rng));
    while (p.norm() > 0.017);
    return p;
  };
  CheckCover(s, true);

  // Without a quarter of its triangles the mesh is open: covered as a surface.
  TriangleMesh cup = ball;
  cup.triangles.resize(cup.triangles.size() * 3 / 4);
  s.shape.mesh = std::make_shared<TriangleMesh>(cup);
  s.depth = [cup](const Eigen::Vector3d& p) { return MeshDepth(cup, p, false); };
  s.sample = [cup](std::mt19937_64& rng) { return OnTriangle(cup, rng); };
  CheckCover(s, false);
}

TEST(SphereCover, EveryBundledHandIsCovered) {
  for (const auto& name : BundledHandNames()) {
    SCOPED_TRACE(name);
    const HandModel hand = LoadHand(ResolveHandPath(name));
    const auto covers = CoverHand(hand, SphereCoverParams{kOvershoot});
    ASSERT_EQ(covers.size(), hand.links().size());
    std::size_t total = 0;
    for (std::size_t l = 0; l < covers.size(); ++l) {
      EXPECT_EQ(covers[l].empty(), hand.links()[l].collisions.empty()) << hand.links()[l].name;
      total += covers[l].size();
    }
    RecordProperty(name + "_spheres", static_cast<int>(total));
    std::printf("%s: %zu spheres over %zu links\n", name.c_str(), total, covers.size());
  }
  CollisionShape box;
  box.size = Eigen::Vector3d(0.1, 0.1, 0.1);
  EXPECT_THAT(test::ErrorOf([&] { CoverShape(box, SphereCoverParams{0.0}); }),
              testing::HasSubstr("overshoot = 0 in sphere cover parameters; need 0.0001..0.05 m"));
  EXPECT_THAT(test::ErrorOf([&] { CoverShape(box, SphereCoverParams{kOvershoot, 3}); }),
              testing::HasSubstr("box 0.1 x 0.1 x 0.1: the sphere cover needs more than 3 spheres; raise the overshoot"));
}

}  // namespace
}  // namespace graspmap::hands
