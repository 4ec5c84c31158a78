// Objects: mass properties against closed forms, point shell spacing and inward normals,
// neighbour graph, inscribed cylinder, repair and refusal of bad meshes, formats.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <numbers>

#include <fcl/fcl.h>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nanoflann.hpp>

#include "graspmap/objects/object_model.h"
#include "test_support.h"

namespace graspmap::objects {
namespace {

using ::testing::HasSubstr;
constexpr double kPi = std::numbers::pi;
constexpr double kExactTol = 1e-10;  // relative, exact polyhedral formulas
// Relative tessellation error of the primitives: a 256-gon loses (2 pi / n)^2 / 6 of a
// circle's area; the level-5 icosphere about 1.6e-3 of the sphere's volume.
constexpr double kCylinderTessTol = 1.1e-4;
constexpr double kSphereTessTol = 2.5e-3;
constexpr double kRoundoff = 1e-12;      // m, m^3 or kg m^2: double arithmetic on exact values
constexpr double kStoredDecimal = 1e-9;  // a value given as a decimal (the primitive's 0.1245 / 2)
constexpr double kAssimpFloat = 1e-9;    // m^3: assimp reads vertices in single precision
constexpr double kSpacingShare = 0.2;    // the shell spacing rule: within +-20 % of d
constexpr double kPackingShare = 0.01;   // the point count against hexagonal packing
constexpr double kTessellationRadius = 1e-4;  // m: the cylinder's inscribed radius on its 64-gon
constexpr double kYcbVolume = 0.1;       // cm^3: SOURCE.md gives one decimal
constexpr double kYcbCom = 1e-5;         // m: SOURCE.md gives five decimals

ObjectSource Spec(const std::string& s) { return ParseObjectSpec(s); }

TEST(MassProperties, CylinderAgainstPolygonPrismAndClosedForm) {
  ObjectSource src = Spec("cylinder");  // thesis cylinder, r 0.025, h 0.1245
  const TriangleMesh mesh = MakePrimitiveMesh(src);
  const MassProperties m = ComputeMassProperties(mesh, 1000.0);
  const double r = 0.025, h = 0.1245, n = src.tessellation;
  const double prism = 0.5 * n * r * r * std::sin(2 * kPi / n) * h;
  EXPECT_NEAR(m.volume / prism, 1.0, kExactTol);
  EXPECT_NEAR(m.volume / (kPi * r * r * h), 1.0, kCylinderTessTol);
  EXPECT_NEAR(m.com_O.norm(), 0.0, kRoundoff);
  const double mass = m.mass;
  EXPECT_NEAR(m.inertia_com(2, 2) / (0.5 * mass * r * r), 1.0, 2 * kCylinderTessTol);
  EXPECT_NEAR(m.inertia_com(0, 0) / (mass * (3 * r * r + h * h) / 12), 1.0, 2 * kCylinderTessTol);
  EXPECT_NEAR(m.inertia_com(0, 1), 0.0, kRoundoff);
}

TEST(MassProperties, BoxIsExact) {
  ObjectSource src = Spec("box:x=0.05,y=0.08,z=0.12");
  const MassProperties m = ComputeMassProperties(MakePrimitiveMesh(src), 500.0);
  const double a = 0.05, b = 0.08, c = 0.12, V = a * b * c;
  EXPECT_NEAR(m.volume / V, 1.0, kExactTol);
  EXPECT_NEAR(m.mass / (500.0 * V), 1.0, kExactTol);
  EXPECT_NEAR(m.inertia_com(0, 0) / (m.mass * (b * b + c * c) / 12), 1.0, kExactTol);
  EXPECT_NEAR(m.inertia_com(1, 1) / (m.mass * (a * a + c * c) / 12), 1.0, kExactTol);
  EXPECT_NEAR(m.inertia_com(2, 2) / (m.mass * (a * a + b * b) / 12), 1.0, kExactTol);
}

TEST(MassProperties, OffsetBoxMovesTheCmNotTheInertia) {
  TriangleMesh mesh = MakePrimitiveMesh(Spec("box:x=0.05,y=0.08,z=0.12"));
  for (auto& v : mesh.vertices) v += Eigen::Vector3d(0.3, -0.2, 0.1);
  const MassProperties m = ComputeMassProperties(mesh, 500.0);
  EXPECT_NEAR((m.com_O - Eigen::Vector3d(0.3, -0.2, 0.1)).norm(), 0.0, kRoundoff);
  EXPECT_NEAR(m.inertia_com(2, 2) / (m.mass * (0.05 * 0.05 + 0.08 * 0.08) / 12), 1.0, kExactTol);
}

TEST(MassProperties, SphereAndEllipsoid) {
  const MassProperties s = ComputeMassProperties(MakePrimitiveMesh(Spec("sphere:r=0.04")), 1000.0);
  EXPECT_NEAR(s.volume / (4.0 / 3 * kPi * std::pow(0.04, 3)), 1.0, kSphereTessTol);
  EXPECT_NEAR(s.inertia_com(1, 1) / (0.4 * s.mass * 0.04 * 0.04), 1.0, 2 * kSphereTessTol);
  const MassProperties e = ComputeMassProperties(MakePrimitiveMesh(Spec("ellipsoid:a=0.03,b=0.02,c=0.05")), 1000.0);
  EXPECT_NEAR(e.volume / (4.0 / 3 * kPi * 0.03 * 0.02 * 0.05), 1.0, kSphereTessTol);
  EXPECT_NEAR(e.inertia_com(2, 2) / (e.mass * (0.03 * 0.03 + 0.02 * 0.02) / 5), 1.0, 2 * kSphereTessTol);
}

struct Cloud {
  const std::vector<Eigen::Vector3d>* pts;
  std::size_t kdtree_get_point_count() const { return pts->size(); }
  double kdtree_get_pt(std::size_t i, std::size_t d) const { return (*pts)[i][static_cast<Eigen::Index>(d)]; }
  template <class B>
  bool kdtree_get_bbox(B&) const { return false; }
};

std::vector<double> NearestNeighbourDistances(const std::vector<Eigen::Vector3d>& pts) {
  Cloud cloud{&pts};
  nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Cloud>, Cloud, 3> tree(3, cloud);
  tree.buildIndex();
  std::vector<double> out;
  for (const auto& p : pts) {
    unsigned idx[2];
    double d2[2];
    tree.knnSearch(p.data(), 2, idx, d2);
    out.push_back(std::sqrt(d2[1]));
  }
  std::sort(out.begin(), out.end());
  return out;
}

void CheckShell(const ObjectModel& obj) {
  SCOPED_TRACE(obj.name());
  const PointShell& shell = obj.shell();
  const double d = shell.spacing;
  ASSERT_GT(shell.size(), 100u);
  // Spacing: the nearest-neighbour distance is d within +-20 % for the median and for
  // at least 90 % of the points.
  const auto nn = NearestNeighbourDistances(shell.p_O);
  const double median = nn[nn.size() / 2];
  EXPECT_NEAR(median / d, 1.0, kSpacingShare);
  const auto within = std::count_if(nn.begin(), nn.end(), [&](double x) { return std::abs(x / d - 1.0) <= kSpacingShare; });
  EXPECT_GE(static_cast<double>(within) / nn.size(), 0.9) << "median " << median / d << " p5 " << nn[nn.size() / 20] / d
                                                           << " p95 " << nn[nn.size() * 19 / 20] / d;
  // The count is that of hexagonal packing at d / 0.733 (see SamplePointShell).
  EXPECT_NEAR(shell.size() / (obj.surface_area() / (std::sqrt(3.0) / 2 * std::pow(d / 0.733, 2))), 1.0, kPackingShare);
  int bad_inside = 0, isolated = 0;
  for (std::size_t i = 0; i < shell.size(); ++i) {
    const auto &n = shell.n_O[i], &s = shell.s_O[i], &t = shell.t_O[i];
    ASSERT_NEAR(n.norm(), 1.0, 1e-12);
    ASSERT_NEAR(s.norm(), 1.0, 1e-12);
    ASSERT_NEAR(s.dot(n), 0.0, 1e-12);
    ASSERT_NEAR((s.cross(t) - n).norm(), 0.0, 1e-12);  // n = s x t (thesis 3.2)
    // Inward: 1 mm along n is inside, 1 mm against it outside.
    bad_inside += obj.IsInside(shell.p_O[i] + 0.001 * n) ? 0 : 1;
    bad_inside += obj.IsInside(shell.p_O[i] - 0.001 * n) ? 1 : 0;
    isolated += shell.neighbor_begin[i + 1] == shell.neighbor_begin[i] ? 1 : 0;
    // Symmetric neighbour graph within 1.5 d (3 d for the nearest-point link of a gap).
    for (int k = shell.neighbor_begin[i]; k < shell.neighbor_begin[i + 1]; ++k) {
      const auto j = static_cast<std::size_t>(shell.neighbors[static_cast<std::size_t>(k)]);
      ASSERT_LE((shell.p_O[i] - shell.p_O[j]).norm(), 3.0 * d + 1e-12);
      const auto jb = shell.neighbors.begin() + shell.neighbor_begin[j], je = shell.neighbors.begin() + shell.neighbor_begin[j + 1];
      ASSERT_TRUE(std::find(jb, je, static_cast<int>(i)) != je) << i << " -> " << j << " not symmetric";
    }
  }
  EXPECT_EQ(bad_inside, 0);
  EXPECT_EQ(isolated, 0);
}

TEST(PointShell, PrimitivesAndYcb) {
  CheckShell(LoadObject(Spec("cylinder")));
  CheckShell(LoadObject(Spec("box:x=0.06,y=0.04,z=0.1")));
  CheckShell(LoadObject(Spec("ellipsoid")));
  ObjectParams fine;
  fine.point_spacing = 0.002;
  CheckShell(LoadObject(Spec("ycb:006_mustard_bottle"), fine));
}

TEST(PointShell, SeededAndReproducible) {
  ObjectParams p;
  const auto a = LoadObject(Spec("cylinder"), p);
  const auto b = LoadObject(Spec("cylinder"), p);
  p.seed = 2;
  const auto c = LoadObject(Spec("cylinder"), p);
  EXPECT_EQ(a.shell().p_O, b.shell().p_O);
  EXPECT_NE(a.shell().p_O, c.shell().p_O);
  EXPECT_EQ(a.content_hash(), b.content_hash());
  EXPECT_NE(a.content_hash(), c.content_hash());
}

TEST(InscribedCylinder, CylinderBoxAndSphere) {
  const auto cyl = LoadObject(Spec("cylinder"));
  const double d = cyl.shell().spacing;
  EXPECT_NEAR(cyl.inscribed_cylinder().r_c, 0.025, kTessellationRadius);
  EXPECT_NEAR(cyl.inscribed_cylinder().h_t, 0.1245 / 2, kStoredDecimal);
  EXPECT_NEAR(cyl.inscribed_cylinder().h_b, 0.1245 / 2, kStoredDecimal);
  EXPECT_TRUE(cyl.bbox_O().sizes().isApprox(Eigen::Vector3d(0.05, 0.05, 0.1245), kStoredDecimal));
  const auto box = LoadObject(Spec("box:x=0.04,y=0.06,z=0.1"));
  EXPECT_NEAR(box.inscribed_cylinder().r_c, 0.02, d);
  EXPECT_NEAR(box.inscribed_cylinder().h_t + box.inscribed_cylinder().h_b, 0.1, kStoredDecimal);
  // Max-volume cylinder in a sphere of radius R: r = R sqrt(2/3), half height R / sqrt(3).
  const auto sph = LoadObject(Spec("sphere:r=0.04"));
  EXPECT_NEAR(sph.inscribed_cylinder().r_c, 0.04 * std::sqrt(2.0 / 3.0), d);
  EXPECT_NEAR(sph.inscribed_cylinder().h_t, 0.04 / std::sqrt(3.0), d);
  // Gravity along +x: the axis turns with it.
  ObjectParams side;
  side.gravity_O = Eigen::Vector3d(1, 0, 0);
  const auto lying = LoadObject(Spec("cylinder"), side);
  // The line of gravity crosses the disc of radius R: a cylinder around it of half height
  // H has radius sqrt(R^2 - H^2); max volume at H = R / sqrt(3).
  EXPECT_NEAR(lying.inscribed_cylinder().h_t, 0.025 / std::sqrt(3.0), d);
  EXPECT_NEAR(lying.inscribed_cylinder().r_c, 0.025 * std::sqrt(2.0 / 3.0), d);
  EXPECT_TRUE(lying.inscribed_cylinder().up_O.isApprox(Eigen::Vector3d(-1, 0, 0)));
}

TEST(ObjectModel, YcbMustardMatchesItsSource) {
  const auto obj = LoadObject(Spec("ycb:006_mustard_bottle"));
  // SOURCE.md: 612.0 cm^3, CM (-0.01505, -0.02311, 0.07504), YCB mass 0.603 kg.
  EXPECT_NEAR(obj.mass().volume * 1e6, 612.0, kYcbVolume);
  EXPECT_NEAR((obj.mass().com_O - Eigen::Vector3d(-0.01505, -0.02311, 0.07504)).norm(), 0.0, kYcbCom);
  EXPECT_DOUBLE_EQ(obj.mass().mass, 0.603);
  EXPECT_TRUE(obj.mass().mass_overridden);
  EXPECT_TRUE(obj.report().watertight);
  EXPECT_TRUE(obj.IsInside(obj.mass().com_O));
}

TEST(ObjectModel, MassAndComOverrides) {
  ObjectParams p;
  p.mass = 2.0;
  p.com_O = Eigen::Vector3d(0.0, 0.0, 0.01);
  const auto obj = LoadObject(Spec("cylinder"), p);
  EXPECT_DOUBLE_EQ(obj.mass().mass, 2.0);
  EXPECT_TRUE(obj.mass().com_O.isApprox(Eigen::Vector3d(0, 0, 0.01)));
  // Parallel axis: about the new CM, Ixx drops by m d^2.
  ObjectParams mass_only;
  mass_only.mass = 2.0;
  const auto base = LoadObject(Spec("cylinder"), mass_only);
  EXPECT_NEAR(base.mass().inertia_com(0, 0) - obj.mass().inertia_com(0, 0), 2.0 * 0.01 * 0.01, kRoundoff);
}

TEST(ObjectModel, CollisionBvhAndInsideTest) {
  const auto obj = LoadObject(Spec("cylinder"));
  fcl::CollisionObjectd body(obj.collision_geometry());
  auto probe = std::make_shared<fcl::Sphered>(0.005);
  fcl::CollisionObjectd ball(probe, Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.028, 0, 0));
  fcl::CollisionRequestd req;
  fcl::CollisionResultd res;
  fcl::collide(&body, &ball, req, res);
  EXPECT_TRUE(res.isCollision());
  ball.setTranslation(Eigen::Vector3d(0.032, 0, 0));
  res.clear();
  fcl::collide(&body, &ball, req, res);
  EXPECT_FALSE(res.isCollision());
  EXPECT_TRUE(obj.IsInside(Eigen::Vector3d(0.024, 0, 0.06)));
  EXPECT_FALSE(obj.IsInside(Eigen::Vector3d(0.026, 0, 0)));
  EXPECT_FALSE(obj.IsInside(Eigen::Vector3d(0, 0, 0.063)));
}

// TransformObject moves every part of the model rigidly: points, frames, mass properties,
// the inscribed cylinder, the BVH and the inside test.
// A primitive keeps the exact shape its mesh tessellates, which moves with the object; a
// mesh object, or a decimated primitive, has none.
TEST(ObjectModel, PrimitivesKeepTheirExactShape) {
  constexpr double kTol = 1e-12;
  const auto cyl = LoadObject(Spec("cylinder:r=0.03,h=0.1"));
  EXPECT_EQ(cyl.primitive().kind, PrimitiveKind::kCylinder);
  EXPECT_LT((cyl.primitive().semi_extents - Eigen::Vector3d(0.03, 0.03, 0.05)).norm(), kTol);
  EXPECT_TRUE(cyl.primitive().X_OS.isApprox(Eigen::Isometry3d::Identity()));
  // Every mesh vertex lies on the exact surface: on the side or on a cap.
  for (const auto& v : cyl.mesh().vertices) {
    const double side = std::abs(std::hypot(v.x(), v.y()) - 0.03), cap = std::abs(std::abs(v.z()) - 0.05);
    EXPECT_LT(std::min(side, cap), kTol) << v.transpose();
  }
  EXPECT_LT((LoadObject(Spec("box:x=0.02,y=0.04,z=0.06")).primitive().semi_extents - Eigen::Vector3d(0.01, 0.02, 0.03)).norm(), kTol);
  EXPECT_LT((LoadObject(Spec("sphere:r=0.05")).primitive().semi_extents - Eigen::Vector3d::Constant(0.05)).norm(), kTol);
  EXPECT_EQ(LoadObject(Spec("ellipsoid:a=0.03,b=0.02,c=0.05")).primitive().kind, PrimitiveKind::kEllipsoid);
  EXPECT_EQ(LoadObject(Spec("ycb:006_mustard_bottle")).primitive().kind, PrimitiveKind::kNone);
  ObjectParams decimated;
  decimated.decimate_triangles = 100;
  EXPECT_EQ(LoadObject(Spec("cylinder"), decimated).primitive().kind, PrimitiveKind::kNone);
  Eigen::Isometry3d X_NO = Eigen::Isometry3d::Identity();
  X_NO.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, -1).normalized()).toRotationMatrix();
  X_NO.translation() = Eigen::Vector3d(0.1, -0.2, 0.3);
  const auto moved = TransformObject(cyl, X_NO);
  EXPECT_EQ(moved.primitive().kind, PrimitiveKind::kCylinder);
  EXPECT_TRUE(moved.primitive().X_OS.isApprox(X_NO, kTol));
  EXPECT_TRUE(TransformObject(moved, X_NO.inverse()).primitive().X_OS.isApprox(Eigen::Isometry3d::Identity(), kTol));
}

TEST(ObjectModel, TransformObjectMovesEverything) {
  constexpr double kTol = 1e-12;
  const auto obj = LoadObject(Spec("ycb:006_mustard_bottle"));
  Eigen::Isometry3d X_NO = Eigen::Isometry3d::Identity();
  X_NO.linear() = Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.3, -1, 2).normalized()).toRotationMatrix();
  X_NO.translation() = Eigen::Vector3d(0.4, 0.2, -0.7);
  const auto moved = TransformObject(obj, X_NO);
  ASSERT_EQ(moved.shell().size(), obj.shell().size());
  for (std::size_t k = 0; k < obj.shell().size(); k += 97) {
    EXPECT_LT((X_NO * obj.shell().p_O[k] - moved.shell().p_O[k]).norm(), kTol);
    EXPECT_LT((X_NO.linear() * obj.shell().n_O[k] - moved.shell().n_O[k]).norm(), kTol);
    EXPECT_LT((X_NO.linear() * obj.shell().s_O[k] - moved.shell().s_O[k]).norm(), kTol);
  }
  EXPECT_EQ(moved.shell().neighbors, obj.shell().neighbors);
  EXPECT_LT((X_NO * obj.mass().com_O - moved.mass().com_O).norm(), kTol);
  EXPECT_NEAR(moved.mass().mass, obj.mass().mass, kTol);
  EXPECT_LT((X_NO.linear() * obj.mass().inertia_com * X_NO.linear().transpose() - moved.mass().inertia_com).norm(), kTol);
  EXPECT_LT((X_NO.linear() * obj.inscribed_cylinder().up_O - moved.inscribed_cylinder().up_O).norm(), kTol);
  EXPECT_EQ(moved.inscribed_cylinder().r_c, obj.inscribed_cylinder().r_c);
  EXPECT_NE(moved.content_hash(), obj.content_hash());
  // Inside test and BVH: a point just inside and one just outside along an inward normal.
  const std::size_t k = obj.shell().size() / 2;
  const Eigen::Vector3d in_O = obj.shell().p_O[k] + 0.002 * obj.shell().n_O[k];
  const Eigen::Vector3d out_O = obj.shell().p_O[k] - 0.002 * obj.shell().n_O[k];
  ASSERT_TRUE(obj.IsInside(in_O));
  ASSERT_FALSE(obj.IsInside(out_O));
  EXPECT_TRUE(moved.IsInside(X_NO * in_O));
  EXPECT_FALSE(moved.IsInside(X_NO * out_O));
  fcl::CollisionObjectd body(moved.collision_geometry());
  fcl::CollisionObjectd ball(std::make_shared<fcl::Sphered>(0.001), Eigen::Matrix3d::Identity(), X_NO * in_O);
  fcl::CollisionRequestd req;
  fcl::CollisionResultd res;
  fcl::collide(&body, &ball, req, res);
  EXPECT_FALSE(res.isCollision());  // 2 mm inside, a 1 mm ball touches no triangle
  ball.setTranslation(X_NO * obj.shell().p_O[k]);
  res.clear();
  fcl::collide(&body, &ball, req, res);
  EXPECT_TRUE(res.isCollision());
  Eigen::Isometry3d sheared = X_NO;
  sheared.linear()(0, 1) += 0.1;
  EXPECT_THAT(test::ErrorOf([&] { TransformObject(obj, sheared); }), HasSubstr("not a finite rigid transform"));
}

// ---- mesh formats, repair and refusal ----

const char* kCube = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n";
const char* kFaces[12] = {"1 4 3", "1 3 2", "5 6 7", "5 7 8", "1 2 6", "1 6 5", "4 8 7", "4 7 3", "1 5 8", "1 8 4", "2 3 7", "2 7 6"};

std::string CubeObj(double scale, int skip_face = -1, int flip_face = -1) {
  std::string s;
  for (int i = 0; i < 8; ++i) {
    const double x = (i == 1 || i == 2 || i == 5 || i == 6) ? scale : 0, y = (i == 2 || i == 3 || i == 6 || i == 7) ? scale : 0, z = i >= 4 ? scale : 0;
    s += fmt::format("v {} {} {}\n", x, y, z);
  }
  for (int f = 0; f < 12; ++f) {
    if (f == skip_face) continue;
    std::string face = kFaces[f];
    if (f == flip_face) std::reverse(face.begin(), face.end());
    s += "f " + face + "\n";
  }
  return s;
}

TEST(MeshRepair, FlippedFaceAndInsideOutAreOriented) {
  const auto dir = test::FreshDir("obj_repair");
  test::WriteFile(dir / "flip.obj", CubeObj(0.1, -1, 4));
  const auto a = LoadObject(Spec((dir / "flip.obj").string()));
  EXPECT_NEAR(a.mass().volume, 1e-3, kAssimpFloat);
  // All faces reversed: the whole mesh is inside out.
  std::string all = CubeObj(0.1);
  std::string out;
  for (std::size_t p = 0, q; p < all.size(); p = q + 1) {
    q = all.find('\n', p);
    std::string line = all.substr(p, q - p);
    if (line[0] == 'f') std::reverse(line.begin() + 2, line.end());
    out += line + "\n";
  }
  test::WriteFile(dir / "inside_out.obj", out);
  const auto b = LoadObject(Spec((dir / "inside_out.obj").string()));
  EXPECT_TRUE(b.report().reoriented);
  EXPECT_NEAR(b.mass().volume, 1e-3, kAssimpFloat);
  EXPECT_TRUE(b.IsInside(Eigen::Vector3d(0.05, 0.05, 0.05)));
}

TEST(MeshRepair, FormatsAgree) {
  const auto dir = test::FreshDir("obj_formats");
  const TriangleMesh cube = MakePrimitiveMesh(Spec("box:x=0.1,y=0.1,z=0.1"));
  std::string off = "OFF\n8 12 0\n", ply = "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\nelement face 12\nproperty list uchar int vertex_indices\nend_header\n";
  std::string stl = "solid cube\n";
  for (const auto& v : cube.vertices) {
    off += fmt::format("{} {} {}\n", v.x(), v.y(), v.z());
    ply += fmt::format("{} {} {}\n", v.x(), v.y(), v.z());
  }
  for (const auto& t : cube.triangles) {
    off += fmt::format("3 {} {} {}\n", t[0], t[1], t[2]);
    ply += fmt::format("3 {} {} {}\n", t[0], t[1], t[2]);
    stl += "facet normal 0 0 0\nouter loop\n";
    for (int k = 0; k < 3; ++k) {
      const auto& v = cube.vertices[static_cast<std::size_t>(t[static_cast<std::size_t>(k)])];
      stl += fmt::format("vertex {} {} {}\n", v.x(), v.y(), v.z());
    }
    stl += "endloop\nendfacet\n";
  }
  stl += "endsolid cube\n";
  test::WriteFile(dir / "c.off", off);
  test::WriteFile(dir / "c.ply", ply);
  test::WriteFile(dir / "c.stl", stl);
  for (const char* f : {"c.off", "c.ply", "c.stl"}) {
    const auto obj = LoadObject(Spec((dir / f).string()));
    EXPECT_NEAR(obj.mass().volume, 1e-3, kAssimpFloat) << f;
    EXPECT_EQ(obj.report().triangles, 12) << f;
  }
}

// `--points vertices` ids (issue 19): vertex k is the file's k-th vertex record. An OBJ
// cube with every corner written three times (one copy per face group, in a scrambled
// order) and one vertex on no face: the copies map to one point, the loose vertex to -1.
TEST(FileVertexOrder, ObjWithDuplicatedVerticesKeepsTheFileIds) {
  const auto dir = test::FreshDir("obj_vertex_order");
  const double h = 0.1;
  auto corner = [&](int i) {
    return Eigen::Vector3d((i == 1 || i == 2 || i == 5 || i == 6) ? h : 0, (i == 2 || i == 3 || i == 6 || i == 7) ? h : 0,
                           i >= 4 ? h : 0);
  };
  // File record r holds corner order[r % 8]; faces use copy (face / 4) of each corner.
  const int order[8] = {6, 0, 3, 5, 1, 7, 2, 4};
  int record_of[3][8];
  std::string obj;
  std::vector<Eigen::Vector3d> written;
  for (int copy = 0; copy < 3; ++copy)
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3d v = corner(order[k]);
      obj += fmt::format("v {} {} {}\n", v.x(), v.y(), v.z());
      record_of[copy][order[k]] = static_cast<int>(written.size());
      written.push_back(v);
    }
  obj += "v 0.05 0.05 0.5\n";  // on no face
  written.emplace_back(0.05, 0.05, 0.5);
  for (int f = 0; f < 12; ++f) {
    int a, b, c;
    std::sscanf(kFaces[f], "%d %d %d", &a, &b, &c);
    const int copy = f / 4;
    obj += fmt::format("f {} {} {}\n", record_of[copy][a - 1] + 1, record_of[copy][b - 1] + 1, record_of[copy][c - 1] + 1);
  }
  test::WriteFile(dir / "dup.obj", obj);
  const std::vector<Eigen::Vector3d> file = ReadFileVertices(dir / "dup.obj");
  ASSERT_EQ(file.size(), written.size());
  for (std::size_t k = 0; k < file.size(); ++k) EXPECT_EQ(file[k], written[k]) << k;

  const auto object = LoadObject(Spec((dir / "dup.obj").string()));
  const PointShell pts = VertexPoints(object.mesh());
  ASSERT_EQ(pts.size(), 8u);  // the loaded mesh joins the copies
  const std::vector<int> map = FileVertexPoints(object, pts);
  ASSERT_EQ(map.size(), written.size());
  int kept_index = 0;
  for (std::size_t k = 0; k + 1 < map.size(); ++k) {
    ASSERT_GE(map[k], 0) << k;
    EXPECT_LT((pts.p_O[static_cast<std::size_t>(map[k])] - written[k]).norm(), 1e-7) << k;
    kept_index += map[k] == static_cast<int>(k);
  }
  EXPECT_LT(kept_index, 8);  // the loaded order is not the file's (what the ids must undo)
  for (int copy = 1; copy < 3; ++copy)
    for (int c = 0; c < 8; ++c) EXPECT_EQ(map[static_cast<std::size_t>(record_of[copy][c])], map[static_cast<std::size_t>(record_of[0][c])]);
  EXPECT_EQ(map.back(), -1);

  // The same cube as binary PLY with an extra per-vertex property, and as OFF.
  std::string ply = "ply\nformat binary_little_endian 1.0\nelement vertex 8\nproperty float x\nproperty uchar red\n"
                    "property float y\nproperty float z\nelement face 12\nproperty list uchar int vertex_indices\nend_header\n";
  std::string off = "OFF\n8 12 0\n";
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3f v = corner(order[k]).cast<float>();
    const unsigned char red = 7;
    ply.append(reinterpret_cast<const char*>(&v.x()), 4);
    ply.append(reinterpret_cast<const char*>(&red), 1);
    ply.append(reinterpret_cast<const char*>(&v.y()), 4);
    ply.append(reinterpret_cast<const char*>(&v.z()), 4);
    off += fmt::format("{} {} {}\n", v.x(), v.y(), v.z());
  }
  int local[8];
  for (int k = 0; k < 8; ++k) local[order[k]] = k;
  for (int f = 0; f < 12; ++f) {
    int a, b, c;
    std::sscanf(kFaces[f], "%d %d %d", &a, &b, &c);
    const unsigned char three = 3;
    const std::int32_t ids[3] = {local[a - 1], local[b - 1], local[c - 1]};
    ply.append(reinterpret_cast<const char*>(&three), 1);
    ply.append(reinterpret_cast<const char*>(ids), 12);
    off += fmt::format("3 {} {} {}\n", ids[0], ids[1], ids[2]);
  }
  test::WriteFile(dir / "cube.ply", ply);
  test::WriteFile(dir / "cube.off", off);
  for (const char* name : {"cube.ply", "cube.off"}) {
    const auto v = ReadFileVertices(dir / name);
    ASSERT_EQ(v.size(), 8u) << name;
    for (int k = 0; k < 8; ++k) EXPECT_LT((v[static_cast<std::size_t>(k)] - corner(order[k])).norm(), 1e-7) << name << " " << k;
    const auto o = LoadObject(Spec((dir / name).string()));
    const auto m = FileVertexPoints(o, VertexPoints(o.mesh()));
    EXPECT_EQ(std::count(m.begin(), m.end(), -1), 0) << name;
  }

  // Refusals name the file and the value.
  test::WriteFile(dir / "bad.obj", "v 0 0\n");
  EXPECT_THAT(test::ErrorOf([&] { ReadFileVertices(dir / "bad.obj"); }),
              HasSubstr("bad.obj:1: vertex line \"v 0 0\" needs x y z"));
  test::WriteFile(dir / "huge.off", "OFF\n4000000000 1 0\n0 0 0\n");
  EXPECT_THAT(test::ErrorOf([&] { ReadFileVertices(dir / "huge.off"); }),
              HasSubstr("huge.off: header claims 4000000000 vertices but the file has only"));
  test::WriteFile(dir / "c.stl", "solid c\nendsolid c\n");
  EXPECT_THAT(test::ErrorOf([&] { ReadFileVertices(dir / "c.stl"); }),
              HasSubstr("c.stl: vertex ids in file order are read from OBJ, OFF and PLY files only, not .stl files"));
  EXPECT_THAT(test::ErrorOf([&] { FileVertexPoints(LoadObject(Spec("cylinder")), {}); }),
              HasSubstr("object cylinder is a primitive: its vertices have no file order"));
}

TEST(MeshErrors, OpenEmptyAndMissing) {
  const auto dir = test::FreshDir("obj_errors");
  test::WriteFile(dir / "open.obj", CubeObj(0.1, 3));
  // A cube missing half a face: a hole of 341 mm around, over the 10 % limit (17.3 mm).
  EXPECT_THAT(test::ErrorOf([&] { LoadObject(Spec((dir / "open.obj").string())); }),
              HasSubstr("open.obj: open mesh: 1 holes larger than 10 % of the bbox diagonal (17.3 mm around) cannot be filled; "
                        "the largest is 341 mm around (3 border edges)"));
  test::WriteFile(dir / "points.obj", kCube);
  EXPECT_THAT(test::ErrorOf([&] { LoadObject(Spec((dir / "points.obj").string())); }), HasSubstr("points.obj"));
  EXPECT_THAT(test::ErrorOf([&] { LoadObject(Spec((dir / "none.stl").string())); }), HasSubstr("none.stl: object file not found"));
  test::WriteFile(dir / "flat.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 3 2\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadObject(Spec((dir / "flat.obj").string())); }), HasSubstr("flat.obj"));
  // Sidecars (issue 22, item 12): a misspelt key and an unknown format are refused.
  test::WriteFile(dir / "cube.obj", CubeObj(0.1));
  test::WriteFile(dir / "cube.toml", "format = 1\nmesh = \"cube.obj\"\nmas = 5.0\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadObject(Spec((dir / "cube.toml").string())); }),
              HasSubstr("cube.toml: unknown key \"mas\" in the object sidecar; known: format, name, mesh, mass, com, scale; did you mean \"mass\"?"));
  // A missing mesh names the sidecar, the mesh as written and where it was looked for.
  test::WriteFile(dir / "sugar.toml", "mesh = \"sugar.obj\"\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadObject(Spec((dir / "sugar.toml").string())); }),
              HasSubstr((dir / "sugar.toml").string() + ": mesh = \"sugar.obj\": " + (dir / "sugar.obj").string() + " not found"));
  test::WriteFile(dir / "cube.toml", "format = 9\nmesh = \"cube.obj\"\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadObject(Spec((dir / "cube.toml").string())); }), HasSubstr("format in cube.toml must be 1"));
  test::WriteFile(dir / "cube.toml", "format = 1\nmesh = \"cube.obj\"\nmass = 5.0\n");
  EXPECT_DOUBLE_EQ(LoadObject(Spec((dir / "cube.toml").string())).mass().mass, 5.0);
}

TEST(ObjectSpec, ParsingAndErrors) {
  const auto c = Spec("cylinder:r=0.03,h=0.2");
  EXPECT_EQ(c.primitive, PrimitiveKind::kCylinder);
  EXPECT_DOUBLE_EQ(c.radius, 0.03);
  EXPECT_DOUBLE_EQ(c.height, 0.2);
  EXPECT_THAT(test::ErrorOf([] { Spec("cylinder:r=abc"); }), HasSubstr("object spec cylinder:r=abc: r = abc is not a finite number"));
  EXPECT_THAT(test::ErrorOf([] { Spec("box:r=1"); }), HasSubstr("unknown key r for box"));
  EXPECT_THAT(test::ErrorOf([] { Spec("ycb:nothing"); }), HasSubstr("ycb:nothing: no such bundled object (have: cylinder"));
  EXPECT_THAT(test::ErrorOf([] { MakePrimitiveMesh(Spec("cylinder:r=-1")); }), HasSubstr("radius = -1"));
  ObjectParams p;
  p.point_spacing = 0.0;
  EXPECT_THAT(test::ErrorOf([&] { LoadObject(Spec("cylinder"), p); }), HasSubstr("point_spacing = 0; need 0.0001..0.1 m"));
}

// A scan with a missing triangle (issue 24) is closed by CGAL's hole filling: the patch
// is reported, and volume and area come back to the whole sphere's within the area of
// the missing triangles.
TEST(MeshRepair, SmallHolesAreFilledAndReported) {
  const auto dir = test::FreshDir("objects_holes");
  const TriangleMesh sphere = MakePrimitiveMesh(Spec("sphere"));
  ASSERT_GT(sphere.triangles.size(), 1000u);
  std::string obj;
  for (const auto& v : sphere.vertices) obj += fmt::format("v {:.17g} {:.17g} {:.17g}\n", v.x(), v.y(), v.z());
  for (std::size_t t = 0; t < sphere.triangles.size(); ++t)
    if (t != 10 && t != 500)  // two holes of one triangle each
      obj += fmt::format("f {} {} {}\n", sphere.triangles[t][0] + 1, sphere.triangles[t][1] + 1, sphere.triangles[t][2] + 1);
  test::WriteFile(dir / "scan.obj", obj);
  const ObjectModel whole = LoadObject(Spec("sphere"));
  const ObjectModel m = LoadObject(Spec((dir / "scan.obj").string()));
  EXPECT_EQ(m.report().filled_holes, 2);
  EXPECT_TRUE(m.report().watertight);
  EXPECT_THAT(fmt::format("{}", fmt::join(m.report().notes, "; ")), HasSubstr("filled 2 holes with"));
  constexpr double kPatchTolerance = 1e-3;  // relative: a faired patch of one triangle's size
  EXPECT_NEAR(m.mass().volume, whole.mass().volume, kPatchTolerance * whole.mass().volume);
  EXPECT_NEAR(m.surface_area(), whole.surface_area(), kPatchTolerance * whole.surface_area());
}

// Mesh names (issue 24): a generic file name takes the first non-generic folder's.
TEST(ObjectSpec, MeshNamesSkipGenericFileAndFolderNames) {
  EXPECT_EQ(Spec("/data/ycb/004_sugar_box/google_16k/textured.obj").name, "004_sugar_box");
  EXPECT_EQ(Spec("scans/mug/model.ply").name, "mug");
  EXPECT_EQ(Spec("scans/mug/Mesh.STL").name, "mug");
  EXPECT_EQ(Spec("/data/sugar.obj").name, "sugar");
  EXPECT_EQ(Spec("/textured.obj").name, "textured");  // nothing better above it
}

// A mesh in millimetres is refused with its size in metres and the fix; --scale reads it.
TEST(ObjectModel, MillimetreMeshNeedsItsScale) {
  const auto dir = test::FreshDir("objects_scale");
  test::WriteFile(dir / "cube_mm.obj", CubeObj(60.0));  // a 6 cm cube written in mm
  EXPECT_THAT(test::ErrorOf([&] { LoadObject(Spec((dir / "cube_mm.obj").string())); }),
              HasSubstr("cube_mm.obj: the mesh's bounding box is 60 x 60 x 60 m; meshes are read in metres and a graspable "
                        "object is at most 3 m: give its unit, e.g. --scale 0.001"));
  ObjectParams p;
  p.scale = 0.001;
  const ObjectModel m = LoadObject(Spec((dir / "cube_mm.obj").string()), p);
  EXPECT_NEAR(m.bbox_O().sizes().x(), 0.06, kRoundoff);
  EXPECT_NEAR(m.mass().volume, 0.06 * 0.06 * 0.06, kRoundoff);
  test::WriteFile(dir / "cube.toml", "mesh = \"cube_mm.obj\"\nscale = 0.001\n");  // or in its sidecar
  EXPECT_NEAR(LoadObject(Spec((dir / "cube.toml").string())).bbox_O().sizes().y(), 0.06, kRoundoff);
  ObjectParams twice;
  twice.scale = 0.002;
  EXPECT_NE(LoadObject(Spec((dir / "cube.toml").string())).content_hash(),
            LoadObject(Spec((dir / "cube_mm.obj").string()), twice).content_hash());
  p.scale = 0.0;
  EXPECT_THAT(test::ErrorOf([&] { LoadObject(Spec("cylinder"), p); }), HasSubstr("scale = 0; need 1e-06..1000"));
  p.scale = 2.0;
  EXPECT_THAT(test::ErrorOf([&] { LoadObject(Spec("cylinder"), p); }), HasSubstr("scale = 2 applies to mesh files"));
}

}  // namespace
}  // namespace graspmap::objects
