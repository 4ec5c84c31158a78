// Primitive wrenches, the force-closure LP, the hull and epsilon (issue 3, items 1-3).
#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <numbers>

#include "graspmap/pipeline/force_closure.h"
#include "graspmap/pipeline/hull.h"
#include "grasp_cases.h"
#include "test_support.h"

namespace graspmap::pipeline {
namespace {

using graspmap::test::ErrorOf;
using testing::RandomGrasp;
using testing::SphereContact;

constexpr double kTight = 1e-12;
constexpr double kScaledTorque = 1e-10;  // torques divided by the torque scale (0.05 m): 20x the rounding
constexpr double kLpStrictness = 1e-9;   // the LP's optimum, to its own tolerance
constexpr double kHullRotation = 1e-9;   // relative: Qhull's epsilon of a rotated wrench set

// Both verdicts on one grasp: the LP test (with its strictness) and the hull.
struct Verdicts {
  ForceClosure lp = ForceClosure::kNotForceClosure;
  double strictness = 0.0;
  WrenchHull hull;
};
Verdicts Analyse(const std::vector<Contact>& contacts, const GraspParams& p) {
  static ForceClosureScratch fc;
  static HullScratch hs;
  std::vector<Wrench> w;
  std::vector<int> owner;
  L1WrenchSet(contacts, p, w, owner);
  Verdicts v;
  v.lp = TestForceClosure(w, fc, &v.strictness);
  ComputeHull(w, owner, hs, v.hull);
  return v;
}

TEST(Grasp, ContactFrameIsRightHandedAndEdgesHaveUnitNormalPart) {
  const Contact c = MakeContact({0.01, 0.02, 0.03}, Eigen::Vector3d(1, 2, -2).normalized());
  EXPECT_NEAR((c.s_O.cross(c.t_O) - c.n_O).norm(), 0.0, kTight);
  EXPECT_NEAR(c.s_O.dot(c.n_O), 0.0, kTight);
  GraspParams p;
  p.mu = 0.4;
  p.cone_edges = 7;
  std::vector<Wrench> w(7);
  PrimitiveWrenches(c, p, w);
  const Eigen::Vector3d r = c.p_O - p.torque_reference_O;
  for (int j = 0; j < 7; ++j) {
    const Eigen::Vector3d f = w[static_cast<std::size_t>(j)].head<3>();
    EXPECT_NEAR(f.dot(c.n_O), 1.0, kTight);                         // eq. 3.2: normal part 1
    EXPECT_NEAR((f - c.n_O).norm(), 0.4, kTight);                  // on the cone boundary
    EXPECT_NEAR((w[static_cast<std::size_t>(j)].tail<3>() - r.cross(f)).norm(), 0.0, kTight);
  }
  // Edge 0 is along s (f_j = n + mu (cos 2 pi j/m s + sin 2 pi j/m t)).
  EXPECT_NEAR((w[0].head<3>() - (c.n_O + 0.4 * c.s_O)).norm(), 0.0, kTight);
}

TEST(Grasp, GraspMatrixMapsContactForcesToWrenches) {
  GraspParams p;
  p.torque_reference_O = {0.01, -0.02, 0.0};
  p.torque_scale = 0.05;
  const Contact c = MakeContact({0.03, 0.01, -0.02}, Eigen::Vector3d(-1, 0.2, 0.1).normalized());
  const Matrix64 G = GraspMatrix(c, p);  // eq. 3.4
  const Eigen::Vector4d f(2.0, 0.3, -0.4, 0.01);
  const Eigen::Vector3d force = 2.0 * c.n_O + 0.3 * c.s_O - 0.4 * c.t_O;
  const Eigen::Vector3d torque = (c.p_O - p.torque_reference_O).cross(force) + 0.01 * c.n_O;
  const Wrench w = G * f;
  EXPECT_NEAR((w.head<3>() - force).norm(), 0.0, kTight);
  EXPECT_NEAR((w.tail<3>() - torque / 0.05).norm(), 0.0, kScaledTorque);
}

TEST(Grasp, BadParametersAndContactsAreNamed) {
  GraspParams p;
  p.cone_edges = 2;
  EXPECT_EQ(ErrorOf([&] { Validate(p, "job.toml [grasp]"); }), "cone_edges = 2 in job.toml [grasp]; need 3..64");
  p = {};
  p.mu = std::nan("");
  EXPECT_EQ(ErrorOf([&] { Validate(p); }), "mu = nan in grasp parameters; need 0..10");
  Contact c;
  c.n_O = {0, 0, 2};
  EXPECT_EQ(ErrorOf([&] { Validate(c, "contacts[1]"); }),
            "contacts[1]: n = [0, 0, 2] has norm 2; need a unit normal");
  EXPECT_EQ(ErrorOf([] { ParseContactModel("sticky"); }),
            "contact_model = \"sticky\"; need frictionless, point or soft");
}

// Analytic: two point contacts with friction can never resist a torque about the line
// through them, so an antipodal pair is rank deficient; soft fingers fix exactly that.
TEST(ForceClosure, AntipodalPairNeedsSoftFingers) {
  const std::vector<Contact> pair = {SphereContact({1, 0, 0}), SphereContact({-1, 0, 0})};
  GraspParams p;
  Verdicts v = Analyse(pair, p);
  EXPECT_EQ(v.lp, ForceClosure::kRankDeficient);
  EXPECT_EQ(v.hull.status, HullStatus::kDegenerate);
  p.contact_model = ContactModel::kSoftFinger;
  v = Analyse(pair, p);
  EXPECT_EQ(v.lp, ForceClosure::kForceClosure);
  EXPECT_EQ(v.hull.status, HullStatus::kOk);
  EXPECT_EQ(v.hull.facets.front().contacts & ~std::uint64_t{3}, 0u);
}

// Analytic: three fingers at 120 degrees on a sphere's equator. As a planar grasp with
// frictionless fingers it closes the object in its plane, but in 6-D its wrenches
// [n; 0] span only the two in-plane forces: not force closure. With friction the same
// contacts are force closure in 6-D, and by symmetry the uniform combination of all
// wrenches is zero, so the LP's strictness is exactly 1.
TEST(ForceClosure, PlanarThreeFingerGraspIsNotForceClosureIn6D) {
  std::vector<Contact> tri;
  for (int i = 0; i < 3; ++i) tri.push_back(SphereContact({std::cos(2 * std::numbers::pi * i / 3), std::sin(2 * std::numbers::pi * i / 3), 0}));
  GraspParams p;
  p.contact_model = ContactModel::kFrictionless;
  Verdicts v = Analyse(tri, p);
  EXPECT_EQ(v.lp, ForceClosure::kRankDeficient);
  EXPECT_EQ(v.hull.status, HullStatus::kDegenerate);
  p.contact_model = ContactModel::kPointWithFriction;
  v = Analyse(tri, p);
  EXPECT_EQ(v.lp, ForceClosure::kForceClosure);
  EXPECT_NEAR(v.strictness, 1.0, kLpStrictness);
  EXPECT_EQ(v.hull.status, HullStatus::kOk);
}

TEST(ForceClosure, DegenerateSetsAreNotForceClosure) {
  GraspParams p;
  // Two frictionless contacts: rank 2.
  p.contact_model = ContactModel::kFrictionless;
  Verdicts v = Analyse({SphereContact({1, 0, 0}), SphereContact({-1, 0, 0})}, p);
  EXPECT_EQ(v.lp, ForceClosure::kRankDeficient);
  EXPECT_EQ(v.hull.status, HullStatus::kDegenerate);
  // Coplanar contacts on a box face, all pushing the same way: every force has n_z > 0.
  p.contact_model = ContactModel::kPointWithFriction;
  std::vector<Contact> face;
  for (int i = 0; i < 4; ++i) face.push_back(MakeContact({0.01 * i, 0.02 * (i % 2), 0.0}, {0, 0, 1}));
  v = Analyse(face, p);
  EXPECT_NE(v.lp, ForceClosure::kForceClosure);
  EXPECT_NE(v.hull.status, HullStatus::kOk);
  EXPECT_EQ(v.hull.epsilon, 0.0);
  ForceClosureScratch fc;
  HullScratch hs;
  WrenchHull hull;
  std::vector<Wrench> w;
  // Empty and tiny sets.
  EXPECT_EQ(TestForceClosure({}, fc), ForceClosure::kRankDeficient);
  ComputeHull({}, {}, hs, hull);
  EXPECT_EQ(hull.status, HullStatus::kDegenerate);
  // Identical points.
  w.assign(12, Wrench::Ones());
  EXPECT_EQ(TestForceClosure(w, fc), ForceClosure::kRankDeficient);
  ComputeHull(w, {}, hs, hull);
  EXPECT_EQ(hull.status, HullStatus::kDegenerate);
}

// Analytic and symmetric: the regular tetrahedron of frictional contacts on a sphere. Any
// rotation of the whole grasp (torque reference at the centre) is an isometry of wrench
// space, so epsilon and the facet count do not change.
TEST(ForceClosure, RegularTetrahedronIsForceClosureAndRotationInvariant) {
  const std::vector<Eigen::Vector3d> dirs = {{1, 1, 1}, {1, -1, -1}, {-1, 1, -1}, {-1, -1, 1}};
  std::vector<Contact> tet;
  for (const auto& d : dirs) tet.push_back(SphereContact(d));
  GraspParams p;
  p.mu = 0.5;
  p.cone_edges = 8;
  ForceClosureScratch fc;
  HullScratch hs;
  WrenchHull hull, rotated_hull;
  std::vector<Wrench> w;
  std::vector<int> owner;
  L1WrenchSet(tet, p, w, owner);
  ASSERT_EQ(TestForceClosure(w, fc), ForceClosure::kForceClosure);
  ComputeHull(w, owner, hs, hull);
  ASSERT_EQ(hull.status, HullStatus::kOk);
  std::mt19937_64 rng(5);
  for (int k = 0; k < 5; ++k) {
    const Eigen::Matrix3d R = Eigen::Quaterniond::UnitRandom().toRotationMatrix();
    std::vector<Contact> rot;
    for (const auto& c : tet) rot.push_back(Contact{R * c.p_O, R * c.n_O, R * c.s_O, R * c.t_O});
    L1WrenchSet(rot, p, w, owner);
    ComputeHull(w, owner, hs, rotated_hull);
    ASSERT_EQ(rotated_hull.status, HullStatus::kOk);
    EXPECT_NEAR(rotated_hull.epsilon, hull.epsilon, kHullRotation * hull.epsilon);
    EXPECT_EQ(rotated_hull.facets.size(), hull.facets.size());
  }
  // Every contact spans some facet.
  std::uint64_t all = 0;
  for (const auto& f : hull.facets) all |= f.contacts;
  EXPECT_EQ(all, 0xFu);
}

TEST(ForceClosure, LpAgreesWithHullOn10000RandomGrasps) {
  std::mt19937_64 rng(20261213);
  ForceClosureScratch fc;
  HullScratch hs;
  WrenchHull hull;
  std::vector<Wrench> w;
  std::vector<int> owner;
  int disagreements = 0, shortcut_disagreements = 0, fc_count = 0;
  for (int k = 0; k < 10000; ++k) {
    GraspParams p;
    p.mu = std::vector<double>{0.2, 0.5, 0.8}[static_cast<std::size_t>(k % 3)];
    p.cone_edges = 4 + k % 6;
    p.contact_model = k % 10 == 9 ? ContactModel::kSoftFinger : ContactModel::kPointWithFriction;
    const int n = 2 + k % 4;
    L1WrenchSet(RandomGrasp(rng, n, 0.6), p, w, owner);
    const bool lp = TestForceClosure(w, fc) == ForceClosure::kForceClosure;
    // Asking for the strictness forces the LP past the projection shortcut.
    double strictness = 0.0;
    shortcut_disagreements += lp != (TestForceClosure(w, fc, &strictness) == ForceClosure::kForceClosure);
    ComputeHull(w, owner, hs, hull);
    const bool qh = hull.status == HullStatus::kOk;
    disagreements += lp != qh;
    fc_count += lp;
  }
  EXPECT_EQ(disagreements, 0);
  EXPECT_EQ(shortcut_disagreements, 0);
  // The mix must exercise both outcomes.
  EXPECT_GT(fc_count, 2000);
  EXPECT_LT(fc_count, 8000);
  RecordProperty("force_closure_share", fc_count / 100.0);
}

// Across the hull's boundary: with t* = L1RayDistance(W, u), the shifted set W - t u
// holds the origin inside for t < t* and outside for t > t*. The fast certificates
// (Wolfe's min-norm point, the projection rounds) and the LP (asked for its strictness)
// must both follow the crossing at t = t* (1 -+ kCrossing), on many random directions.
TEST(ForceClosure, ShortcutsAndLpFollowTheBoundaryCrossing) {
  constexpr double kCrossing = 1e-3;
  std::mt19937_64 rng(20261217);
  std::normal_distribution<double> gauss;
  ForceClosureScratch fc;
  std::vector<Wrench> w, shifted;
  std::vector<int> owner;
  int crossings = 0;
  for (int k = 0; k < 600; ++k) {
    GraspParams p;
    p.mu = std::vector<double>{0.3, 0.5, 0.9}[static_cast<std::size_t>(k % 3)];
    p.cone_edges = 4 + k % 5;
    L1WrenchSet(RandomGrasp(rng, 3 + k % 3, 0.6), p, w, owner);
    if (TestForceClosure(w, fc) != ForceClosure::kForceClosure) continue;
    Wrench u;
    for (int r = 0; r < 6; ++r) u(r) = gauss(rng);
    u.normalize();
    const double t_star = L1RayDistance(w, u, fc);
    ASSERT_GT(t_star, 0.0) << "grasp " << k;
    for (const double t : {t_star * (1.0 - kCrossing), t_star * (1.0 + kCrossing)}) {
      shifted = w;
      for (auto& x : shifted) x -= t * u;
      const ForceClosure expected = t < t_star ? ForceClosure::kForceClosure : ForceClosure::kNotForceClosure;
      double strictness = 0.0;
      EXPECT_EQ(TestForceClosure(shifted, fc), expected) << "grasp " << k << " t/t* " << t / t_star;
      EXPECT_EQ(TestForceClosure(shifted, fc, &strictness), expected) << "grasp " << k << " t/t* " << t / t_star;
    }
    ++crossings;
  }
  EXPECT_GT(crossings, 150);
}

// The separating direction TestForceClosure reports (the planner stops Alg. 10's picks
// when it separates every reachable point's wrenches): whenever one is given, it
// separates the set, the LP finds the set not force closure, and every subset of the set
// is not force closure either; it is zero for force-closure sets.
TEST(ForceClosure, SeparationCertificateHoldsForTheSetAndEverySubset) {
  std::mt19937_64 rng(20261217);
  ForceClosureScratch fc;
  std::vector<Wrench> w, sub;
  std::vector<int> owner;
  int certified = 0, force_closure = 0;
  for (int k = 0; k < 3000; ++k) {
    GraspParams p;
    p.mu = std::vector<double>{0.2, 0.5, 0.8}[static_cast<std::size_t>(k % 3)];
    p.cone_edges = 4 + k % 5;
    L1WrenchSet(RandomGrasp(rng, 3 + k % 4, 0.6), p, w, owner);
    Wrench v = Wrench::Constant(1.0);
    const ForceClosure r = TestForceClosure(w, fc, nullptr, &v);
    if (r == ForceClosure::kForceClosure) {
      ++force_closure;
      EXPECT_TRUE(v.isZero()) << "grasp " << k;
      continue;
    }
    if (v.isZero()) continue;
    ++certified;
    ASSERT_TRUE(Separates(w, v)) << "grasp " << k;
    double strictness = 1.0;
    EXPECT_EQ(TestForceClosure(w, fc, &strictness), ForceClosure::kNotForceClosure) << "grasp " << k;
    // A random half of the wrenches, padded to 7: still separated, never force closure.
    sub.clear();
    for (const auto& x : w)
      if (rng() % 2 == 0 || sub.size() + (w.size() - static_cast<std::size_t>(&x - w.data())) <= 7) sub.push_back(x);
    EXPECT_TRUE(Separates(sub, v)) << "grasp " << k;
    EXPECT_NE(TestForceClosure(sub, fc), ForceClosure::kForceClosure) << "grasp " << k;
  }
  EXPECT_GT(certified, 300);
  EXPECT_GT(force_closure, 300);
  // Not a certificate: a direction with one wrench on its plane, and the zero vector.
  const std::vector<Wrench> pair = {Wrench::Unit(0), Wrench::Unit(0) + Wrench::Unit(1)};
  EXPECT_TRUE(Separates(pair, Wrench::Unit(0)));
  EXPECT_FALSE(Separates(pair, Wrench::Unit(1)));
  EXPECT_FALSE(Separates(pair, Wrench::Zero()));
}

// The fast hull (Qhull Q0, pieces regrouped) against Qhull's merged defaults (issue 19):
// the same status, epsilon, facets (matched by normal), vertex sets and contacts, on
// random grasps and on degenerate ones (contacts sharing a face of a box, whose cone
// edges are coplanar with one another's).
TEST(Hull, FastRegroupedHullEqualsTheMergedDefaults) {
  constexpr double kNormalMatch = 1e-7;  // regrouped and merged normals agree to ~1e-9
  std::mt19937_64 rng(20261217);
  HullScratch hs;
  WrenchHull fast, merged;
  std::vector<Wrench> w;
  std::vector<int> owner;
  constexpr double kSupportTolerance = 1e-9;
  int compared = 0, force_closure = 0, coplanar_cases = 0, extra = 0;
  auto vertices = [](const WrenchHull& h, std::size_t f) {
    std::vector<int> v(h.facet_vertices.begin() + h.facet_vertex_begin[f], h.facet_vertices.begin() + h.facet_vertex_begin[f + 1]);
    std::sort(v.begin(), v.end());
    return v;
  };
  for (int k = 0; k < 1000; ++k) {
    GraspParams p;
    p.mu = std::vector<double>{0.2, 0.5, 0.8}[static_cast<std::size_t>(k % 3)];
    p.cone_edges = 4 + k % 6;
    p.contact_model = k % 10 == 9 ? ContactModel::kSoftFinger : ContactModel::kPointWithFriction;
    const int n = 2 + k % 4;
    std::vector<Contact> contacts = RandomGrasp(rng, n, 0.6);
    if (k % 4 == 3) {  // two contacts on one face of a 6 cm cube, the others on opposite faces
      std::uniform_real_distribution<double> u(-0.025, 0.025);
      contacts.clear();
      contacts.push_back(MakeContact({0.03, u(rng), u(rng)}, {-1, 0, 0}));
      contacts.push_back(MakeContact({0.03, u(rng), u(rng)}, {-1, 0, 0}));
      contacts.push_back(MakeContact({-0.03, u(rng), u(rng)}, {1, 0, 0}));
      if (n > 3) contacts.push_back(MakeContact({u(rng), 0.03, u(rng)}, {0, -1, 0}));
      if (n > 4) contacts.push_back(MakeContact({u(rng), -0.03, u(rng)}, {0, 1, 0}));
      ++coplanar_cases;
    }
    L1WrenchSet(contacts, p, w, owner);
    ComputeHull(w, owner, hs, fast, HullMethod::kFast);
    ComputeHull(w, owner, hs, merged, HullMethod::kMerged);
    ASSERT_EQ(fast.status, merged.status) << "case " << k;
    if (merged.status == HullStatus::kDegenerate) continue;
    ++compared;
    force_closure += merged.status == HullStatus::kOk;
    EXPECT_NEAR(fast.epsilon, merged.epsilon, kTight * std::max(1.0, merged.epsilon)) << "case " << k;
    // Every merged facet is a regrouped fast facet: same normal, vertices and contacts.
    std::vector<char> matched(fast.facets.size(), 0);
    for (std::size_t f = 0; f < merged.facets.size(); ++f) {
      std::size_t best = 0;
      double d = std::numeric_limits<double>::infinity();
      for (std::size_t g = 0; g < fast.facets.size(); ++g) {
        const double dg = (fast.facets[g].normal - merged.facets[f].normal).norm();
        if (dg < d) d = dg, best = g;
      }
      ASSERT_LT(d, kNormalMatch) << "case " << k << " facet " << f;
      matched[best] = 1;
      EXPECT_NEAR(fast.facets[best].offset, merged.facets[f].offset, kNormalMatch);
      EXPECT_EQ(fast.facets[best].contacts, merged.facets[f].contacts) << "case " << k << " facet " << f;
      EXPECT_EQ(vertices(fast, best), vertices(merged, f)) << "case " << k << " facet " << f;
    }
    // Extra fast facets occur where the input is degenerate: a plane through a lower-
    // dimensional face (its vertices span fewer than 5 dimensions), which Qhull's merging
    // folds away. Each must still support the hull, so that its constraint is implied by
    // the true facets at those vertices (pipeline/README.md, "Hull").
    for (std::size_t g = 0; g < fast.facets.size(); ++g) {
      if (matched[g]) continue;
      ++extra;
      double beyond = -std::numeric_limits<double>::infinity();
      for (const Wrench& x : w) beyond = std::max(beyond, fast.facets[g].normal.dot(x) - fast.facets[g].offset);
      EXPECT_LT(beyond, kSupportTolerance) << "case " << k << " extra facet " << g;
    }
  }
  EXPECT_GT(compared, 700);
  EXPECT_GT(force_closure, 150);
  EXPECT_GT(coplanar_cases, 200);
  EXPECT_LT(extra, compared / 20);  // rare: degenerate inputs only
  std::printf("%d hulls compared, %d extra fast facets\n", compared, extra);
}

// Cross-check: epsilon from the hull against the LP ray-shooting distance. Along the
// nearest facet's normal the LP finds exactly epsilon; along any direction it finds >= eps.
TEST(Epsilon, HullEpsilonMatchesLpRayDistance) {
  std::mt19937_64 rng(77);
  std::normal_distribution<double> g;
  ForceClosureScratch fc;
  HullScratch hs;
  WrenchHull hull;
  std::vector<Wrench> w;
  std::vector<int> owner;
  int checked = 0;
  double worst = 0.0;
  for (int k = 0; k < 2000 && checked < 200; ++k) {
    GraspParams p;
    p.mu = 0.5;
    p.cone_edges = 6;
    L1WrenchSet(RandomGrasp(rng, 3 + k % 3, 0.3), p, w, owner);
    ComputeHull(w, owner, hs, hull);
    if (hull.status != HullStatus::kOk) continue;
    const auto nearest = std::min_element(hull.facets.begin(), hull.facets.end(),
                                          [](const auto& a, const auto& b) { return a.offset < b.offset; });
    const double along = L1RayDistance(w, nearest->normal, fc);
    worst = std::max(worst, std::abs(along - hull.epsilon) / hull.epsilon);
    for (int j = 0; j < 5; ++j) {
      Wrench u;
      for (int r = 0; r < 6; ++r) u(r) = g(rng);
      EXPECT_GE(L1RayDistance(w, u.normalized(), fc), hull.epsilon * (1 - 1e-9));
    }
    ++checked;
  }
  EXPECT_EQ(checked, 200);
  EXPECT_LT(worst, 1e-7);
  RecordProperty("worst_relative_difference", std::to_string(worst));
}

}  // namespace
}  // namespace graspmap::pipeline
