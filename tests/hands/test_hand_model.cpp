// Hand loading: URDF features, sidecar fields, bundled hands, and every bad input named
// in the Foundation issue.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <numbers>

#include "graspmap/core/mesh.h"
#include "graspmap/hands/hand_model.h"
#include "synthetic.h"

namespace graspmap::hands {
namespace {

using ::testing::AllOf;
using ::testing::EndsWith;
using ::testing::HasSubstr;
using test::ErrorOf;

constexpr double kRoundoff = 1e-12;        // m: sums of a few exact decimals
constexpr double kAccumulated = 1e-9;      // values summed or converted through many steps (degrees, long chains)
constexpr double kUlp = 1e-15;             // one division or a normalisation of exact inputs

TEST(LoadHand, PlanarFeaturesAndPackageMesh) {
  const auto dir = test::FreshDir("hand_planar");
  const HandModel m = LoadHand(test::WritePlanarHand(dir));
  EXPECT_EQ(m.name(), "planar");
  EXPECT_EQ(m.num_dofs(), 2);
  ASSERT_EQ(m.fingers().size(), 1u);
  EXPECT_EQ(m.fingers()[0].dofs, (std::vector<int>{0, 1}));
  EXPECT_EQ(m.joints()[static_cast<std::size_t>(m.dof_joints()[0])].name, "j1");
  EXPECT_DOUBLE_EQ(m.joints()[static_cast<std::size_t>(m.FindJoint("j2"))].effort, 1.0);
  // package:// mesh resolved via the sidecar's package_path, scale honoured (2 cm cube).
  const Link& l2 = m.links()[static_cast<std::size_t>(m.FindLink("l2"))];
  ASSERT_EQ(l2.collisions.size(), 1u);
  EXPECT_EQ(l2.collisions[0].kind, CollisionShape::Kind::kMesh);
  const auto box = Bounds(*l2.collisions[0].mesh);
  EXPECT_NEAR(box.sizes().x(), 0.02, kRoundoff);
  EXPECT_TRUE(l2.collisions[0].fcl_geometry != nullptr);
  EXPECT_EQ(m.links()[static_cast<std::size_t>(m.FindLink("l1"))].collisions[0].kind, CollisionShape::Kind::kCylinder);
  EXPECT_EQ(m.content_hash().size(), 32u);
}

TEST(LoadHand, ContinuousPrismaticAndNestedMimic) {
  const auto dir = test::FreshDir("hand_mixed");
  const HandModel m = LoadHand(test::WriteMixedHand(dir));
  EXPECT_EQ(m.num_dofs(), 2);  // a and b; c and d are mimics
  const Joint& a = m.joints()[static_cast<std::size_t>(m.FindJoint("a"))];
  EXPECT_EQ(a.type, JointType::kContinuous);
  EXPECT_DOUBLE_EQ(a.lower, -std::numbers::pi);
  EXPECT_EQ(m.joints()[static_cast<std::size_t>(m.FindJoint("b"))].type, JointType::kPrismatic);
  const Joint& c = m.joints()[static_cast<std::size_t>(m.FindJoint("c"))];
  const Joint& d = m.joints()[static_cast<std::size_t>(m.FindJoint("d"))];
  EXPECT_EQ(c.dof, a.dof);
  EXPECT_DOUBLE_EQ(c.coeff, 2.0);
  EXPECT_DOUBLE_EQ(c.offset, 0.1);
  EXPECT_EQ(d.dof, a.dof);  // d = 0.5 c = 0.5 (2 a + 0.1)
  EXPECT_DOUBLE_EQ(d.coeff, 1.0);
  EXPECT_DOUBLE_EQ(d.offset, 0.05);
  Eigen::VectorXd q(2);
  q << 0.4, 0.05;
  const Eigen::VectorXd full = FullJointValues(m, q);
  EXPECT_DOUBLE_EQ(full[m.FindJoint("c")], 0.9);
  EXPECT_DOUBLE_EQ(full[m.FindJoint("d")], 0.45);
}

// A chain of 2,000 joints, each mimicking the one before (issue 22, item 6: such chains
// loaded in cubic time). The couplings compose along the chain; an overflowing product
// and a cycle are refused, naming the joints.
// A loop urdfdom lets through (fuzz_urdf): an error naming the link, not std::out_of_range.
TEST(LoadHand, KinematicLoopsAreRefusedNamingTheLink) {
  const auto dir = test::FreshDir("hands_loop");
  const auto sidecar = test::WritePlanarHand(dir);
  test::WriteFile(dir / "planar.urdf",
                  "<?xml version=\"1.0\"?>\n<robot name=\"c\">\n<link name=\"palm\"/><link name=\"a\"/><link name=\"b\"/>\n"
                  "<joint name=\"j0\" type=\"fixed\"><parent link=\"palm\"/><child link=\"tip\"/></joint>\n"
                  "<link name=\"tip\"/>\n"
                  "<joint name=\"j1\" type=\"fixed\"><parent link=\"b\"/><child link=\"a\"/></joint>\n"
                  "<joint name=\"j2\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint>\n</robot>\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadHand(sidecar); }),
              testing::AllOf(HasSubstr("planar.urdf: broken URDF: joint j1 connects link "), HasSubstr("which the root palm does not reach")));
}

// Issue 22 item 8: URDF size limits, checked before urdfdom parses anything.
TEST(LoadHand, OversizedUrdfsAreRefusedBeforeParsing) {
  const auto dir = test::FreshDir("hands_urdf_limits");
  const auto sidecar = test::WritePlanarHand(dir);
  std::string many = "<?xml version=\"1.0\"?>\n<robot name=\"many\">\n";
  for (int k = 0; k <= 10000; ++k) many += fmt::format("<link name=\"l{}\"/>\n", k);
  test::WriteFile(dir / "planar.urdf", many + "</robot>\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadHand(sidecar); }),
              HasSubstr("planar.urdf: URDF with 10001 links and 0 joints; the limit is 10000 of each"));
  test::WriteFile(dir / "planar.urdf", "<?xml version=\"1.0\"?>\n<!--" + std::string(std::size_t{65} << 20, 'x') + "-->\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadHand(sidecar); }), HasSubstr("planar.urdf: URDF of 68157470 bytes; the limit is 67108864 (64 MiB)"));
}

TEST(LoadHand, LongMimicChainsComposeAndBadOnesAreRefused) {
  const auto dir = test::FreshDir("hands_mimic_chain");
  // Joint k > 0 mimics joint k - 1 (with cycle, joint 0 mimics the last).
  auto chain = [](int n, std::string_view multiplier, bool cycle) {
    std::string u = "<?xml version=\"1.0\"?>\n<robot name=\"chain\">\n<link name=\"palm\"/>\n";
    for (int k = 0; k < n; ++k) u += fmt::format("<link name=\"l{}\"/>\n", k);
    for (int k = 0; k < n; ++k) {
      const std::string parent = k == 0 ? std::string("palm") : fmt::format("l{}", k - 1);
      u += fmt::format("<joint name=\"j{}\" type=\"revolute\"><parent link=\"{}\"/><child link=\"l{}\"/>"
                       "<origin xyz=\"0.001 0 0\"/><axis xyz=\"0 0 1\"/>"
                       "<limit lower=\"-1e9\" upper=\"1e9\" effort=\"1\" velocity=\"1\"/>",
                       k, parent, k);
      if (k > 0 || cycle)
        u += fmt::format("<mimic joint=\"j{}\" multiplier=\"{}\" offset=\"0.001\"/>", k > 0 ? k - 1 : n - 1, multiplier);
      u += "</joint>\n";
    }
    return u + "</robot>\n";
  };
  test::WriteFile(dir / "chain.toml",
                  "format = 1\nname = \"chain\"\nurdf = \"chain.urdf\"\npalm_link = \"palm\"\napproach_axis = [0, 0, 1]\n"
                  "[[fingers]]\nname = \"f\"\ntip_link = \"l5\"\nsphere_center = [0, 0, 0]\nsphere_radius = 0.005\n"
                  "pad_axis = [0, 0, 1]\npad_half_angle_deg = 45\n");
  test::WriteFile(dir / "chain.urdf", chain(2000, "1", false));
  const HandModel m = LoadHand(dir / "chain.toml");
  ASSERT_EQ(m.num_dofs(), 1);
  const Joint& last = m.joints()[static_cast<std::size_t>(m.FindJoint("j1999"))];
  EXPECT_EQ(last.dof, 0);
  EXPECT_EQ(last.coeff, 1.0);
  EXPECT_NEAR(last.offset, 1999 * 0.001, kAccumulated);
  // j1 = 1e200 q + ..., j2 = 1e200 j1 + ...: the product overflows at j2.
  test::WriteFile(dir / "chain.urdf", chain(2000, "1e200", false));
  EXPECT_THAT(test::ErrorOf([&] { LoadHand(dir / "chain.toml"); }),
              HasSubstr("joint j2: mimic multiplier 1e+200 and offset 0.001 through j1 give a non-finite coupling"));
  test::WriteFile(dir / "chain.urdf", chain(2000, "1", true));
  EXPECT_THAT(test::ErrorOf([&] { LoadHand(dir / "chain.toml"); }), HasSubstr("mimic cycle through"));
}

TEST(LoadHand, BundledHands) {
  struct Expect {
    const char* name;
    int dofs;
    int fingers;
  };
  for (const Expect& e : {Expect{"dlr_hit2_like", 15, 5}, Expect{"dlr2_like", 12, 4}, Expect{"allegro_hand_right", 16, 4},
                          Expect{"barrett_bh282", 4, 3}, Expect{"schunk_sdh", 7, 3}, Expect{"shadow_hand_right", 24, 5}}) {
    SCOPED_TRACE(e.name);
    const HandModel m = LoadHand(ResolveHandPath(e.name));
    EXPECT_EQ(m.num_dofs(), e.dofs);
    EXPECT_EQ(static_cast<int>(m.fingers().size()), e.fingers);
    for (int d : m.dof_joints()) EXPECT_GT(m.joints()[static_cast<std::size_t>(d)].effort, 0.0);
  }
}

TEST(LoadHand, ShadowHandLeavesTheWristOutAndFitsItsTipsToTheDistalMeshes) {
  const HandModel m = LoadHand(ResolveHandPath("shadow_hand_right"));
  const int wrj1 = m.joints()[static_cast<std::size_t>(m.FindJoint("WRJ1"))].dof;
  const int wrj2 = m.joints()[static_cast<std::size_t>(m.FindJoint("WRJ2"))].dof;
  constexpr double kFitTolerance = 1e-3;  // m: sphere against the mesh's tip and sides
  for (const Finger& f : m.fingers()) {
    SCOPED_TRACE(f.name);
    EXPECT_EQ(f.dofs.size(), f.name == "thumb" || f.name == "little" ? 5u : 4u);
    for (int d : f.dofs) EXPECT_TRUE(d != wrj1 && d != wrj2);
    const Link& tip = m.links()[static_cast<std::size_t>(f.tip_link)];
    ASSERT_EQ(tip.collisions.size(), 1u);
    ASSERT_TRUE(tip.collisions[0].mesh);
    Eigen::AlignedBox3d box;
    for (const auto& v : tip.collisions[0].mesh->vertices) box.extend(tip.collisions[0].X_LG * v);
    // The sphere ends where the mesh does, and stays within its sides.
    EXPECT_NEAR(f.p_LC.z() + f.radius, box.max().z(), kFitTolerance);
    EXPECT_LE(f.radius, 0.5 * (box.max() - box.min()).head<2>().minCoeff() + kFitTolerance);
    EXPECT_GE(f.radius, 0.5 * (box.max() - box.min()).head<2>().minCoeff() - 2 * kFitTolerance);
  }
}

TEST(LoadHand, DlrHit2LikeFollowsThePublishedFacts) {
  const HandModel m = LoadHand(ResolveHandPath("dlr_hit2_like"));
  const double deg = std::numbers::pi / 180.0;
  for (const Finger& f : m.fingers()) {
    SCOPED_TRACE(f.name);
    EXPECT_DOUBLE_EQ(f.radius, 0.011);
    ASSERT_EQ(f.dofs.size(), 3u);
    const auto& abd = m.joints()[static_cast<std::size_t>(m.FindJoint(f.name + "_abd"))];
    const auto& prox = m.joints()[static_cast<std::size_t>(m.FindJoint(f.name + "_prox"))];
    const auto& med = m.joints()[static_cast<std::size_t>(m.FindJoint(f.name + "_med"))];
    const auto& dist = m.joints()[static_cast<std::size_t>(m.FindJoint(f.name + "_dist"))];
    EXPECT_NEAR(abd.lower, -15 * deg, kAccumulated);
    EXPECT_NEAR(abd.upper, 15 * deg, kAccumulated);
    EXPECT_NEAR(prox.upper, 85 * deg, kAccumulated);
    EXPECT_NEAR(med.upper, 65 * deg, kAccumulated);
    EXPECT_EQ(dist.mimic_of, med.name);
    EXPECT_DOUBLE_EQ(dist.coeff, 1.0);
    EXPECT_NEAR(med.X_PJ.translation().norm(), 0.055, kRoundoff);
    EXPECT_NEAR(dist.X_PJ.translation().norm(), 0.025, kRoundoff);
    EXPECT_NEAR(f.p_LC.norm(), 0.025, kRoundoff);
    for (const auto* j : {&abd, &prox, &med}) EXPECT_DOUBLE_EQ(j->effort, 1.0);
  }
  EXPECT_TRUE(m.joints()[static_cast<std::size_t>(m.FindJoint("index_abd"))].X_PJ.translation().isApprox(Eigen::Vector3d(-0.0025, 0.0368, 0.1078)));
}

TEST(LoadHand, QOrderIsUrdfFileOrderAndMimicsAreCoupled) {
  // Finger 3's joint comes first in bh282.urdf; j21 mimics j11 and the distal joints
  // mimic the proximal ones with ratio 0.344.
  const HandModel m = LoadHand(ResolveHandPath("barrett_bh282"));
  std::vector<std::string> names;
  for (int j : m.dof_joints()) names.push_back(m.joints()[static_cast<std::size_t>(j)].name);
  EXPECT_EQ(names, (std::vector<std::string>{"bh_j32_joint", "bh_j11_joint", "bh_j12_joint", "bh_j22_joint"}));
  const Joint& j21 = m.joints()[static_cast<std::size_t>(m.FindJoint("bh_j21_joint"))];
  EXPECT_EQ(j21.dof, 1);
  EXPECT_NEAR(m.joints()[static_cast<std::size_t>(m.FindJoint("bh_j13_joint"))].coeff, 0.3442622950819672, kUlp);
  // Finger f2 depends on the shared spread joint.
  EXPECT_EQ(m.fingers()[static_cast<std::size_t>(m.FindFinger("f2"))].dofs, (std::vector<int>{1, 3}));
}

TEST(LoadHand, DaeAndStlMeshesAgree) {
  // bh282.urdf uses COLLADA, bh282_stl.urdf the same meshes as STL.
  const auto dir = test::FreshDir("hand_barrett_stl");
  const auto src = ResolveHandPath("barrett_bh282").parent_path();
  std::filesystem::copy(src, dir, std::filesystem::copy_options::recursive);
  std::string side = test::ReadFile(dir / "barrett_bh282.toml");
  side.replace(side.find("bh282.urdf"), 10, "bh282_stl.urdf");
  test::WriteFile(dir / "barrett_bh282.toml", side);
  const HandModel dae = LoadHand(src / "barrett_bh282.toml");
  const HandModel stl = LoadHand(dir / "barrett_bh282.toml");
  int meshes = 0;
  for (std::size_t l = 0; l < dae.links().size(); ++l) {
    for (std::size_t c = 0; c < dae.links()[l].collisions.size(); ++c) {
      const auto& a = dae.links()[l].collisions[c];
      const auto& b = stl.links()[l].collisions[c];
      if (a.kind != CollisionShape::Kind::kMesh) continue;
      ++meshes;
      EXPECT_TRUE(Bounds(*a.mesh).min().isApprox(Bounds(*b.mesh).min(), 1e-5)) << a.mesh_path;
      EXPECT_TRUE(Bounds(*a.mesh).max().isApprox(Bounds(*b.mesh).max(), 1e-5)) << a.mesh_path;
      EXPECT_EQ(a.mesh->triangles.size(), b.mesh->triangles.size()) << a.mesh_path;
    }
  }
  EXPECT_EQ(meshes, 10);
  EXPECT_NE(dae.content_hash(), stl.content_hash());
}

// ---- bad input: one clear line naming the file and the problem ----

TEST(LoadHandErrors, MissingSidecarAndUnknownBundledName) {
  EXPECT_THAT(ErrorOf([] { LoadHand("/nonexistent/hand.toml"); }), HasSubstr("/nonexistent/hand.toml: hand sidecar file not found"));
  EXPECT_THAT(ErrorOf([] { ResolveHandPath("no_such_hand"); }), HasSubstr("no_such_hand: not a bundled hand (allegro_hand_right"));
}

TEST(LoadHandErrors, MissingUrdf) {
  const auto dir = test::FreshDir("hand_err_missing_urdf");
  test::WritePlanarHand(dir);
  std::filesystem::remove(dir / "planar.urdf");
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }), HasSubstr("planar.urdf: URDF file not found"));
}

TEST(LoadHandErrors, BrokenUrdf) {
  const auto dir = test::FreshDir("hand_err_broken_urdf");
  test::WritePlanarHand(dir, "<robot name=\"x\">\n<link name=\"palm\">\n</robot>\n");
  const std::string e = ErrorOf([&] { LoadHand(dir / "planar.toml"); });
  EXPECT_THAT(e, HasSubstr("planar.urdf"));
  EXPECT_THAT(e, HasSubstr("broken URDF"));
  // Well-formed XML that urdfdom rejects (joint to a missing link).
  test::WritePlanarHand(dir, "<robot name=\"x\"><link name=\"palm\"/><joint name=\"j\" type=\"revolute\"><parent link=\"palm\"/><child link=\"ghost\"/><limit lower=\"0\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint></robot>");
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }), HasSubstr("broken URDF"));
  // A NaN in one collision element (issue 22, item 10): urdfdom drops the link's
  // collision elements and only logs it; the loader compares with the file and refuses.
  std::string urdf = test::PlanarUrdf();
  const std::string radius = "radius=\"0.01\"";
  urdf.replace(urdf.find(radius + " length"), radius.size(), "radius=\"nan\"");
  test::WritePlanarHand(dir, urdf);
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }),
              HasSubstr("planar.urdf: link l1: 1 <collision> elements in the file, but urdfdom read 0: radius [nan]"));
  urdf = test::PlanarUrdf();
  const std::string scale = "scale=\"0.01 0.01 0.01\"";
  urdf.replace(urdf.find(scale), scale.size(), "scale=\"nan 1 1\"");
  test::WritePlanarHand(dir, urdf);
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }),
              HasSubstr("planar.urdf: link l2: 1 <collision> elements in the file, but urdfdom read 0"));
}

TEST(LoadHandErrors, MissingMesh) {
  const auto dir = test::FreshDir("hand_err_missing_mesh");
  test::WritePlanarHand(dir);
  std::filesystem::remove(dir / "pkgs" / "testpkg" / "meshes" / "cube.obj");
  const std::string e = ErrorOf([&] { LoadHand(dir / "planar.toml"); });
  EXPECT_THAT(e, HasSubstr("planar.urdf: link l2: mesh package://testpkg/meshes/cube.obj not found"));
  std::string urdf = test::PlanarUrdf();
  urdf.replace(urdf.find("package://testpkg/meshes/cube.obj"), 33, "meshes/nothere.stl");
  test::WritePlanarHand(dir, urdf);
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }), HasSubstr("link l2: mesh file"));
}

TEST(LoadHandErrors, TipLinkThatDoesNotExist) {
  const auto dir = test::FreshDir("hand_err_tip");
  std::string side = test::PlanarSidecar();
  side.replace(side.find("tip_link = \"tip\""), 16, "tip_link = \"nolink\"");
  test::WritePlanarHand(dir, test::PlanarUrdf(), side);
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }), HasSubstr("tip_link = \"nolink\" in planar.toml [fingers.f]: no such link"));
  // A near miss gets the closest link name (issue 24).
  side = test::PlanarSidecar();
  side.replace(side.find("tip_link = \"tip\""), 16, "tip_link = \"l_2\"");
  test::WritePlanarHand(dir, test::PlanarUrdf(), side);
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }), EndsWith("no such link in " + (dir / "planar.urdf").string() + "; did you mean \"l2\"?"));
}

// A torque limit on a mimic joint is not used (only independent joints are limited):
// the model says so, naming the joint that carries the limit (issue 24).
TEST(LoadHand, MimicTorqueLimitIsAWarning) {
  const auto dir = test::FreshDir("hand_mimic_limit");
  test::WriteMixedHand(dir);
  EXPECT_TRUE(LoadHand(dir / "mixed.toml").warnings().empty());
  std::string side = test::ReadFile(dir / "mixed.toml");
  test::WriteFile(dir / "mixed.toml", side.replace(side.find("[[fingers]]"), 11, "[torque_limits]\nd = 0.7\nt = 1.0\n[[fingers]]"));
  const HandModel m = LoadHand(dir / "mixed.toml");
  ASSERT_EQ(m.warnings().size(), 2u);
  EXPECT_EQ(m.warnings()[0], "d = 0.7 in mixed.toml [torque_limits] is not used: d mimics a, and the limit is the independent joint's; "
                             "set a = <Nm> instead");
  EXPECT_EQ(m.warnings()[1], "t = 1 in mixed.toml [torque_limits] is not used: t is a fixed joint");
}

TEST(LoadHandErrors, NanInSidecar) {
  const auto dir = test::FreshDir("hand_err_nan");
  std::string side = test::PlanarSidecar();
  side.replace(side.find("sphere_radius = 0.01"), 20, "sphere_radius = nan");
  test::WritePlanarHand(dir, test::PlanarUrdf(), side);
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }), HasSubstr("sphere_radius = nan in planar.toml [fingers.f]; need a finite number"));
  side = test::PlanarSidecar();
  side.replace(side.find("pad_axis = [1, 0, 0]"), 20, "pad_axis = [1, nan, 0]");
  test::WritePlanarHand(dir, test::PlanarUrdf(), side);
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }), HasSubstr("pad_axis = nan in planar.toml"));
}

TEST(LoadHandErrors, SidecarSyntaxAndRanges) {
  const auto dir = test::FreshDir("hand_err_syntax");
  test::WritePlanarHand(dir, test::PlanarUrdf(), "name = \"x\nurdf = 3\n");
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }), HasSubstr("planar.toml:1:"));
  test::WritePlanarHand(dir, test::PlanarUrdf(), test::PlanarSidecar("", "[open]\nj2 = 3.0\n"));
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }), HasSubstr("j2 = 3 in planar.toml [open]; need -2.5..2.5"));
  test::WritePlanarHand(dir, test::PlanarUrdf(), test::PlanarSidecar("", "[torque_limits]\nj9 = 1.0\n"));
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }), HasSubstr("j9 in planar.toml [torque_limits]: no such joint"));
  // A huge axis keeps its direction (issue 22, item 11: it normalised to zero).
  std::string huge = test::PlanarSidecar();
  huge.replace(huge.find("approach_axis = [1, 0, 0]"), 25, "approach_axis = [1e308, 1e308, 0]");
  test::WritePlanarHand(dir, test::PlanarUrdf(), huge);
  EXPECT_NEAR(LoadHand(dir / "planar.toml").approach_axis_P().x(), std::sqrt(0.5), kUlp);
  // Unknown keys (issue 22, item 12): a misspelt table or finger field is refused.
  std::string typo = test::PlanarSidecar();
  typo.replace(typo.find("[[fingers]]"), 11, "[[fingersx]]");
  test::WritePlanarHand(dir, test::PlanarUrdf(), typo);
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }), HasSubstr("planar.toml: unknown key \"fingersx\" in the top level; known: "));
  test::WritePlanarHand(dir, test::PlanarUrdf(), test::PlanarSidecar("sphere_radiuss = 0.02\n"));
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }),
              HasSubstr("planar.toml: unknown key \"sphere_radiuss\" in [[fingers]] entry 0; known: name, tip_link"));
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }), EndsWith("; did you mean \"sphere_radius\"?"));
  // The misspelt table of issue 24: it fell back to the URDF efforts.
  test::WritePlanarHand(dir, test::PlanarUrdf(), test::PlanarSidecar("", "[torque_limit]\nj1 = 1.0\n"));
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }),
              AllOf(HasSubstr("planar.toml: unknown key \"torque_limit\" in the top level"), EndsWith("; did you mean \"torque_limits\"?")));
}

TEST(LoadHandErrors, ZeroEffortNeedsAnOverride) {
  const auto dir = test::FreshDir("hand_err_effort");
  std::string urdf = test::PlanarUrdf();
  urdf.replace(urdf.find("effort=\"2\""), 10, "effort=\"0\"");
  test::WritePlanarHand(dir, urdf);
  EXPECT_THAT(ErrorOf([&] { LoadHand(dir / "planar.toml"); }), HasSubstr("joint j1: effort = 0 and no override"));
  test::WritePlanarHand(dir, urdf, test::PlanarSidecar("", "[torque_limits]\ndefault = 0.7\n"));
  const HandModel m = LoadHand(dir / "planar.toml");
  EXPECT_DOUBLE_EQ(m.joints()[static_cast<std::size_t>(m.FindJoint("j1"))].effort, 0.7);
  EXPECT_DOUBLE_EQ(m.joints()[static_cast<std::size_t>(m.FindJoint("j2"))].effort, 1.0);  // kept: URDF value is valid
}

}  // namespace
}  // namespace graspmap::hands
