// graspmap hand init's sidecars and hand check's contact-geometry measures: support
// functions against sampled surfaces, a URDF sphere recovered exactly, every bundled URDF
// drafted into a sidecar that loads with the bundled fingers, palm and methods, and the
// fitted spheres checked against the tip links' sampled surfaces.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <fstream>
#include <numbers>
#include <random>
#include <set>

#include "graspmap/hands/hand_init.h"
#include "graspmap/hands/hand_model.h"
#include "synthetic.h"

namespace graspmap::hands {
namespace {

using ::testing::HasSubstr;
using test::ErrorOf;

constexpr double kExact = 1e-9;      // m: closed forms and vertex maxima
constexpr double kSampled = 1e-9;    // m: sampled surface points never beyond the support
constexpr double kFitRecovery = 2e-5;  // m: a sphere recovered by the compass search (1 um steps)

// Points on a shape's surface in the link frame (an independent sampling).
std::vector<Eigen::Vector3d> SurfaceSamples(const CollisionShape& s, std::mt19937_64& rng, int count) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Eigen::Vector3d> out;
  auto unit = [&] {
    const double z = 2.0 * u(rng) - 1.0, phi = 2.0 * std::numbers::pi * u(rng), r = std::sqrt(1.0 - z * z);
    return Eigen::Vector3d(r * std::cos(phi), r * std::sin(phi), z);
  };
  switch (s.kind) {
    case CollisionShape::Kind::kSphere:
      for (int i = 0; i < count; ++i) out.push_back(s.X_LG * (s.size.x() * unit()));
      break;
    case CollisionShape::Kind::kBox:
      for (int i = 0; i < count; ++i) {
        Eigen::Vector3d p(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
        p[i % 3] = (i / 3) % 2 ? 0.5 : -0.5;  // on a face
        out.push_back(s.X_LG * p.cwiseProduct(s.size));
      }
      break;
    case CollisionShape::Kind::kCylinder:
      for (int i = 0; i < count; ++i) {
        const double phi = 2.0 * std::numbers::pi * u(rng);
        const double rr = i % 2 ? s.size.x() : s.size.x() * std::sqrt(u(rng));
        const double z = i % 2 ? (u(rng) - 0.5) * s.size.y() : (i % 4 == 0 ? 0.5 : -0.5) * s.size.y();
        out.push_back(s.X_LG * Eigen::Vector3d(rr * std::cos(phi), rr * std::sin(phi), z));
      }
      break;
    case CollisionShape::Kind::kMesh:
      for (const auto& t : s.mesh->triangles)
        for (int i = 0; i < 4; ++i) {
          double a = u(rng), b = u(rng);
          if (a + b > 1.0) a = 1.0 - a, b = 1.0 - b;
          const auto& v = s.mesh->vertices;
          out.push_back(s.X_LG * (v[static_cast<std::size_t>(t[0])] + a * (v[static_cast<std::size_t>(t[1])] - v[static_cast<std::size_t>(t[0])]) +
                                  b * (v[static_cast<std::size_t>(t[2])] - v[static_cast<std::size_t>(t[0])])));
        }
      break;
  }
  return out;
}

TEST(HandInit, SupportOfPrimitivesIsTheirSurfacesMaximum) {
  Link link;
  CollisionShape box, sphere, cylinder;
  box.kind = CollisionShape::Kind::kBox;
  box.size = {0.02, 0.04, 0.01};
  box.X_LG.linear() = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  box.X_LG.translation() = Eigen::Vector3d(0.01, 0.0, 0.03);
  sphere.kind = CollisionShape::Kind::kSphere;
  sphere.size = {0.008, 0, 0};
  sphere.X_LG.translation() = Eigen::Vector3d(0.0, 0.02, 0.05);
  cylinder.kind = CollisionShape::Kind::kCylinder;
  cylinder.size = {0.006, 0.05, 0};
  cylinder.X_LG.linear() = Eigen::AngleAxisd(1.1, Eigen::Vector3d::UnitY()).toRotationMatrix();
  link.collisions = {box, sphere, cylinder};
  std::mt19937_64 rng(7);
  std::vector<Eigen::Vector3d> points;
  for (const auto& s : link.collisions)
    for (const auto& p : SurfaceSamples(s, rng, 20000)) points.push_back(p);
  // Closed form: a box's support is at a corner.
  const Eigen::Vector3d n = Eigen::Vector3d(0.3, -0.5, 0.8).normalized();
  Link only_box;
  only_box.collisions = {box};
  double corner = -1.0;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d p(c & 1 ? 0.5 : -0.5, c & 2 ? 0.5 : -0.5, c & 4 ? 0.5 : -0.5);
    corner = std::max(corner, (box.X_LG * p.cwiseProduct(box.size)).dot(n));
  }
  EXPECT_NEAR(LinkSupport(only_box, n), corner, kExact);
  constexpr double kSamplingGap = 1e-3;  // m: 20,000 samples per shape come this close to the maximum
  for (const auto& d : ConeDirections(Eigen::Vector3d(0.2, 0.1, 1.0), 1.5, 64)) {
    double m = -1.0;
    for (const auto& p : points) m = std::max(m, p.dot(d));
    EXPECT_LE(m, LinkSupport(link, d) + kSampled);
    EXPECT_GE(m, LinkSupport(link, d) - kSamplingGap);
  }
  Link empty;
  EXPECT_EQ(LinkSupport(empty, n), -std::numeric_limits<double>::infinity());
}

TEST(HandInit, ConeDirectionsStayInTheirCone) {
  const Eigen::Vector3d axis = Eigen::Vector3d(1, -2, 0.5).normalized();
  const auto dirs = ConeDirections(axis, 0.6, 300);
  ASSERT_EQ(dirs.size(), 300u);
  double widest = 0.0;
  for (const auto& d : dirs) {
    EXPECT_NEAR(d.norm(), 1.0, kExact);
    widest = std::max(widest, std::acos(std::clamp(d.dot(axis), -1.0, 1.0)));
  }
  EXPECT_LE(widest, 0.6 + kExact);
  EXPECT_GT(widest, 0.58);  // they fill the cone
}

// A URDF sphere at the tip is recovered exactly (Allegro's tips are collision spheres).
TEST(HandInit, FitRecoversASphericalTip) {
  Link tip;
  CollisionShape s;
  s.kind = CollisionShape::Kind::kSphere;
  s.size = {0.012, 0, 0};
  s.X_LG.translation() = Eigen::Vector3d(0.003, -0.002, 0.04);
  CollisionShape body;  // the finger's body behind it, outside the pad's core
  body.kind = CollisionShape::Kind::kCylinder;
  body.size = {0.01, 0.04, 0};
  body.X_LG.translation() = Eigen::Vector3d(0.003, -0.002, 0.02);
  tip.collisions = {s, body};
  const SphereFit fit = FitFingertipSphere(tip, Eigen::Vector3d(0.6, 0, 0.8), 70.0 * std::numbers::pi / 180.0, Eigen::Vector3d::Zero());
  EXPECT_TRUE(fit.fitted);
  EXPECT_LT((fit.p_LC - s.X_LG.translation()).norm(), kFitRecovery);
  EXPECT_NEAR(fit.radius, 0.012, kFitRecovery);
}

std::filesystem::path BundledUrdf(const HandModel& bundled) { return bundled.urdf_path(); }

// Every bundled URDF drafts into a sidecar that loads, with the bundled hand's palm, tip
// links and methods, and whose aiming fingers' spheres hold their tip links over the
// pad's core (an independently sampled surface).
TEST(HandInit, EveryBundledUrdfDraftsALoadableSidecarWithTheBundledFingers) {
  const auto dir = test::FreshDir("hand_init_bundled");
  std::mt19937_64 rng(11);
  for (const auto& name : BundledHandNames()) {
    SCOPED_TRACE(name);
    const HandModel bundled = LoadHand(ResolveHandPath(name));
    const auto sidecar = dir / (name + ".toml");
    const SidecarDraft d = DraftSidecar(BundledUrdf(bundled), sidecar);
    {
      std::ofstream out(sidecar);
      out << d.text;
    }
    const HandModel drafted = LoadHand(sidecar);
    EXPECT_EQ(d.palm_link, bundled.links()[static_cast<std::size_t>(bundled.palm_link())].name);
    EXPECT_LT((drafted.approach_axis_P() - bundled.approach_axis_P()).norm(), kExact);
    ASSERT_EQ(drafted.fingers().size(), bundled.fingers().size());
    std::set<std::string> tips_bundled, tips_drafted;
    for (const auto& f : bundled.fingers()) tips_bundled.insert(bundled.links()[static_cast<std::size_t>(f.tip_link)].name);
    for (const auto& f : drafted.fingers()) tips_drafted.insert(drafted.links()[static_cast<std::size_t>(f.tip_link)].name);
    EXPECT_EQ(tips_drafted, tips_bundled);
    for (const auto& f : drafted.fingers()) {
      const std::string tip = drafted.links()[static_cast<std::size_t>(f.tip_link)].name;
      const auto& b = *std::find_if(bundled.fingers().begin(), bundled.fingers().end(),
                                    [&](const Finger& x) { return bundled.links()[static_cast<std::size_t>(x.tip_link)].name == tip; });
      EXPECT_EQ(f.method, b.method) << tip;
      if (f.method != GraspMethod::kIcr) continue;
      // The sampled tip-link surface never lies beyond the sphere along the core's directions.
      const Link& link = drafted.links()[static_cast<std::size_t>(f.tip_link)];
      std::vector<Eigen::Vector3d> pts;
      for (const auto& s : link.collisions)
        for (const auto& p : SurfaceSamples(s, rng, 4000)) pts.push_back(p);
      const double core = kPadCoreHalfAngleDeg * std::numbers::pi / 180.0;
      for (const auto& n : ConeDirections(f.pad_axis_L, core, 64)) {
        double m = -1.0;
        for (const auto& p : pts) m = std::max(m, p.dot(n));
        EXPECT_LE(m, f.p_LC.dot(n) + f.radius + kSampled) << tip;
      }
      const ContactGeometryCheck c = CheckContactGeometry(drafted, f);
      EXPECT_LE(c.reach_beyond, kExact) << tip;
      constexpr double kCloseFit = 1e-3;  // m: median gap of a fitted fingertip (Shadow's meshes: 0.5-0.6 mm)
      EXPECT_LE(c.gap_median, kCloseFit) << tip;
    }
  }
}

TEST(HandInit, ErrorsNameTheCause) {
  const auto dir = test::FreshDir("hand_init_errors");
  test::WriteFile(dir / "rigid.urdf", R"(<?xml version="1.0"?>
<robot name="rigid"><link name="a"/><link name="b"/>
<joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint></robot>
)");
  EXPECT_THAT(ErrorOf([&] { DraftSidecar(dir / "rigid.urdf", dir / "rigid.toml"); }),
              HasSubstr("rigid.urdf: no movable joint (revolute, continuous or prismatic); a hand needs fingers that move"));
  EXPECT_THAT(ErrorOf([&] { DraftSidecar(dir / "none.urdf", dir / "none.toml"); }), HasSubstr("none.urdf: URDF file not found"));
  test::WritePlanarHand(dir);
  SidecarDraftOptions o;
  o.palm_link = "nolink";
  o.package_paths = {dir / "pkgs"};
  EXPECT_THAT(ErrorOf([&] { DraftSidecar(dir / "planar.urdf", dir / "p.toml", o); }), HasSubstr("--palm nolink: no such link in"));
  // The planar 2R finger drafts (its package:// mesh under a root given): one finger of
  // both joints from the root.
  SidecarDraftOptions with_package;
  with_package.package_paths = {dir / "pkgs"};
  const SidecarDraft d = DraftSidecar(dir / "planar.urdf", dir / "p.toml", with_package);
  EXPECT_EQ(d.package_path.front(), "pkgs");
  ASSERT_EQ(d.fingers.size(), 1u);
  EXPECT_EQ(d.fingers[0].joints, (std::vector<std::string>{"j1", "j2"}));
}

}  // namespace
}  // namespace graspmap::hands
