// Reachable sets psi_i (issue 4, item 1): every reachable point is reachable by FK, the
// bounding-volume cull changes nothing, and far poses reach nothing.
#include <gtest/gtest.h>

#include <limits>
#include <numbers>
#include <random>

#include "graspmap/hands/kinematics.h"
#include "hand_cases.h"
#include "graspmap/pipeline/reachability.h"
#include "reachability_tables.h"  // the private tables, tested directly
#include "object_cases.h"

namespace graspmap::pipeline {
namespace {

using testing::Cylinder;

constexpr double kMu = 0.5;
constexpr double kAngleTolerance = 1e-5;  // pad axes are stored as float

const hands::HandModel& Hand() { return testing::DlrHand(); }
const hands::HandWorkspace& Workspace() { return testing::DlrWorkspace(); }

// Palm poses around the object: approach axis towards the CM from 2-12 cm off its
// surface, random roll; fixed seed.
std::vector<Eigen::Isometry3d> PosesAround(int count, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::vector<Eigen::Isometry3d> out;
  for (int k = 0; k < count; ++k) {
    const Eigen::Vector3d u = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    const Eigen::Matrix3d R_align = Eigen::Quaterniond::FromTwoVectors(Hand().approach_axis_P(), -u).toRotationMatrix();
    X.linear() = Eigen::AngleAxisd(2 * std::numbers::pi * u01(rng), u).toRotationMatrix() * R_align;
    X.translation() = Cylinder().mass().com_O + (0.05 + 0.10 * u01(rng)) * u;
    out.push_back(X);
  }
  return out;
}

TEST(Reachability, EveryReachablePointIsReachedByItsStoredPose) {
  const ReachabilityIndex index = BuildReachabilityIndex(Hand(), Workspace(), Cylinder());
  ReachabilityScratch scratch;
  ReachabilityResult res;
  int poses_with_points = 0;
  long checked = 0;
  const auto& shell = Cylinder().shell();
  for (const auto& X_OP : PosesAround(60, 1)) {
    ComputeReachableSets(Hand(), Workspace(), Cylinder(), index, X_OP, kMu, scratch, res);
    bool any = false;
    for (std::size_t f = 0; f < res.fingers.size(); ++f) {
      const auto& finger = Hand().fingers()[f];
      const auto& fw = Workspace().fingers[f];
      const double cos_limit = std::cos(std::min(2 * std::atan(kMu), finger.pad_half_angle));
      int previous = -1;
      for (const auto& rp : res.fingers[f].points) {
        any = true;
        EXPECT_GT(rp.point, previous);  // ascending
        previous = rp.point;
        EXPECT_EQ(res.fingers[f].mask[static_cast<std::size_t>(rp.point)], 1);
        const hands::FingerQ q = fw.PoseQ(rp.cell, rp.pose);
        hands::FingertipState st;
        hands::FingertipKinematics(finger, q, st);
        const auto pp = static_cast<std::size_t>(rp.point);
        const Eigen::Vector3d c_O = shell.p_O[pp] - finger.radius * shell.n_O[pp];
        // Within one voxel (its diagonal) of the tip centre, and the pad faces n.
        EXPECT_LE((X_OP * st.p_PC - c_O).norm(), std::sqrt(3.0) * fw.resolution() + 1e-9);
        EXPECT_GE((X_OP.linear() * st.pad_axis_P).dot(shell.n_O[pp]), cos_limit - kAngleTolerance);
        ++checked;
      }
    }
    poses_with_points += any;
  }
  EXPECT_GT(poses_with_points, 10);
  EXPECT_GT(checked, 1000);
}

// The reference: every shell point, every finger, no culling at all.
std::vector<std::vector<ReachablePoint>> BruteForce(const Eigen::Isometry3d& X_OP, double mu = kMu,
                                                    const hands::HandModel& hand = Hand(),
                                                    const hands::HandWorkspace& ws = Workspace()) {
  const auto& shell = Cylinder().shell();
  std::vector<std::vector<ReachablePoint>> out(hand.fingers().size());
  const Eigen::Isometry3d X_PO = X_OP.inverse();
  for (std::size_t f = 0; f < out.size(); ++f) {
    const auto& finger = hand.fingers()[f];
    const auto& fw = ws.fingers[f];
    const float cos_limit = static_cast<float>(std::cos(std::min(2 * std::atan(mu), finger.pad_half_angle)));
    for (std::size_t k = 0; k < shell.size(); ++k) {
      const int cell = fw.FindCell(X_PO * (shell.p_O[k] - finger.radius * shell.n_O[k]));
      if (cell < 0) continue;
      const Eigen::Vector3f n_P = (X_PO.linear() * shell.n_O[k]).cast<float>();
      int best = -1;
      float best_dot = -2.0f;
      // The exact pad axes (forward kinematics of each pose), not the stored rounded ones.
      for (int j = 0; j < fw.NumPoses(cell); ++j) {
        const Eigen::Vector3f a = fw.ExactPoseAxis(finger, cell, j);
        const float d = n_P.x() * a.x() + n_P.y() * a.y() + n_P.z() * a.z();
        if (d >= cos_limit && d > best_dot) {
          best_dot = d;
          best = static_cast<int>(j);
        }
      }
      if (best >= 0) out[f].push_back({static_cast<int>(k), cell, best});
    }
  }
  return out;
}

// Culling (grid cells, coarse workspace, voxel bits, pad-axis cones) against the brute
// force, point by point: with the index's mu (cones used), with a mu the index was not
// made for (cones skipped), and with an index made for that mu.
class CullingChangesNothing : public ::testing::TestWithParam<std::pair<double, double>> {};

TEST_P(CullingChangesNothing, AgainstBruteForce) {
  const auto [index_mu, mu] = GetParam();
  const ReachabilityIndex index = BuildReachabilityIndex(Hand(), Workspace(), Cylinder(), kReachCellSize, index_mu);
  const ReachabilityIndex direct = DirectReachabilityIndex(Hand());
  ReachabilityScratch scratch;
  ReachabilityResult res, res_direct;
  long reachable = 0;
  for (const auto& X_OP : PosesAround(40, 2)) {
    ComputeReachableSets(Hand(), Workspace(), Cylinder(), index, X_OP, mu, scratch, res);
    ComputeReachableSets(Hand(), Workspace(), Cylinder(), direct, X_OP, mu, scratch, res_direct);
    const auto ref = BruteForce(X_OP, mu);
    EXPECT_LT(res.candidates_tested, static_cast<int>(Cylinder().shell().size() * ref.size()));
    for (std::size_t f = 0; f < ref.size(); ++f) {
      ASSERT_EQ(res.fingers[f].points.size(), ref[f].size()) << "finger " << f;
      ASSERT_EQ(res_direct.fingers[f].points.size(), ref[f].size()) << "finger " << f << " (direct)";
      for (std::size_t k = 0; k < ref[f].size(); ++k) {
        EXPECT_EQ(res.fingers[f].points[k].point, ref[f][k].point);
        EXPECT_EQ(res.fingers[f].points[k].cell, ref[f][k].cell);
        EXPECT_EQ(res.fingers[f].points[k].pose, ref[f][k].pose);
        EXPECT_EQ(res_direct.fingers[f].points[k].point, ref[f][k].point);
        EXPECT_EQ(res_direct.fingers[f].points[k].cell, ref[f][k].cell);
        EXPECT_EQ(res_direct.fingers[f].points[k].pose, ref[f][k].pose);
      }
      EXPECT_EQ(res_direct.fingers[f].mask, res.fingers[f].mask);
      reachable += static_cast<long>(ref[f].size());
    }
  }
  EXPECT_GT(reachable, 200);  // the poses reach enough points for the comparison to mean something
}

// The stored pad axes are rounded (8-byte poses); the directional check decides on them
// and falls back to the exact axes near the limit or a tie. On a redundant hand, whose
// voxels keep several poses, the sets are the exact axes' brute force, point for point,
// and the fallback is rare.
TEST(Reachability, RoundedAxesGiveTheExactAxesSets) {
  const hands::HandModel hand = hands::LoadHand(hands::ResolveHandPath("allegro_hand_right"));
  hands::WorkspaceParams p;
  p.resolution = 0.003;
  p.fixed_samples = 1u << 20;
  const hands::HandWorkspace ws = hands::BuildWorkspace(hand, p);
  const ReachabilityIndex index = BuildReachabilityIndex(hand, ws, Cylinder(), kReachCellSize, kMu);
  const ReachabilityIndex direct = DirectReachabilityIndex(hand);
  ReachabilityScratch scratch;
  ReachabilityResult res, res_direct;
  long reachable = 0, exact = 0, several = 0;
  for (const auto& X_OP : PosesAround(200, 3)) {
    ComputeReachableSets(hand, ws, Cylinder(), index, X_OP, kMu, scratch, res);
    ComputeReachableSets(hand, ws, Cylinder(), direct, X_OP, kMu, scratch, res_direct);
    const auto ref = BruteForce(X_OP, kMu, hand, ws);
    for (std::size_t f = 0; f < ref.size(); ++f) {
      ASSERT_EQ(res.fingers[f].points.size(), ref[f].size()) << "finger " << f;
      ASSERT_EQ(res_direct.fingers[f].points.size(), ref[f].size()) << "finger " << f << " (direct)";
      for (std::size_t k = 0; k < ref[f].size(); ++k) {
        EXPECT_EQ(res.fingers[f].points[k].point, ref[f][k].point);
        EXPECT_EQ(res.fingers[f].points[k].pose, ref[f][k].pose);
        EXPECT_EQ(res_direct.fingers[f].points[k].point, ref[f][k].point);
        EXPECT_EQ(res_direct.fingers[f].points[k].pose, ref[f][k].pose);
        several += ws.fingers[f].NumPoses(ref[f][k].cell) > 1;
      }
      reachable += static_cast<long>(ref[f].size());
    }
    exact += res.exact_direction_tests;
  }
  EXPECT_GT(reachable, 2000);
  EXPECT_GT(several, reachable / 4);  // most points have a choice of poses
  EXPECT_GT(exact, 0);                // the fallback ran ...
  EXPECT_LT(exact, reachable / 50) << exact << " of " << reachable;  // ... rarely
}

INSTANTIATE_TEST_SUITE_P(Reachability, CullingChangesNothing,
                         ::testing::Values(std::pair{kMu, kMu}, std::pair{kMu, 0.3}, std::pair{0.3, 0.3}));

// Far from the origin (25 m), the float cell test's rounding exceeds its budget, so the
// pose skips the distance and cone tests; the sets are still those of the object and
// palm moved back (rigid transform of both), point for point.
TEST(Reachability, FarFromTheOriginGivesTheSameSets) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(2, 1, -1).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(25.0, -12.0, 8.0);
  const objects::ObjectModel moved = objects::TransformObject(Cylinder(), T);
  const ReachabilityIndex index = BuildReachabilityIndex(Hand(), Workspace(), Cylinder());
  const ReachabilityIndex moved_index = BuildReachabilityIndex(Hand(), Workspace(), moved);
  ReachabilityScratch scratch;
  ReachabilityResult a, b;
  long reachable = 0;
  for (const auto& X_OP : PosesAround(20, 4)) {
    ComputeReachableSets(Hand(), Workspace(), Cylinder(), index, X_OP, kMu, scratch, a);
    ComputeReachableSets(Hand(), Workspace(), moved, moved_index, T * X_OP, kMu, scratch, b);
    for (std::size_t f = 0; f < a.fingers.size(); ++f) {
      ASSERT_EQ(a.fingers[f].points.size(), b.fingers[f].points.size()) << "finger " << f;
      for (std::size_t k = 0; k < a.fingers[f].points.size(); ++k) {
        EXPECT_EQ(a.fingers[f].points[k].point, b.fingers[f].points[k].point);
        EXPECT_EQ(a.fingers[f].points[k].cell, b.fingers[f].points[k].cell);
        EXPECT_EQ(a.fingers[f].points[k].pose, b.fingers[f].points[k].pose);
      }
      reachable += static_cast<long>(a.fingers[f].points.size());
    }
  }
  EXPECT_GT(reachable, 100);
}

TEST(Reachability, FarPoseReachesNothingAndMasksReset) {
  const ReachabilityIndex index = BuildReachabilityIndex(Hand(), Workspace(), Cylinder());
  ReachabilityScratch scratch;
  ReachabilityResult res;
  ComputeReachableSets(Hand(), Workspace(), Cylinder(), index, PosesAround(1, 3)[0], kMu, scratch, res);
  Eigen::Isometry3d far = Eigen::Isometry3d::Identity();
  far.translation() = Eigen::Vector3d(1.0, 0.0, 0.0);
  ComputeReachableSets(Hand(), Workspace(), Cylinder(), index, far, kMu, scratch, res);
  for (const auto& f : res.fingers) {
    EXPECT_TRUE(f.points.empty());
    EXPECT_EQ(std::count(f.mask.begin(), f.mask.end(), 1), 0);
  }
  EXPECT_EQ(res.candidates_tested, 0);
}

// The shell grid's cells: every point lies within its cell's radius of the cell centre
// (both in float, as the cell test uses them), and no radius exceeds max_radius() or half
// the cell diagonal. Every point has one slot, in float beside its double coordinates;
// spare slots pad each cell to whole records and are NaN.
TEST(ShellIndex, CellsHoldTheirPointsWithinTheirRadius) {
  constexpr double kCell = 0.0075;
  const auto& shell = Cylinder().shell();
  const ShellIndex grid(shell.p_O, shell.n_O, kCell);
  ASSERT_GT(grid.num_cells(), 10);
  ASSERT_EQ(grid.cell_quads().size(), static_cast<std::size_t>(grid.num_cells() + 3) / 4);
  std::vector<int> seen(shell.size(), 0);
  for (int c = 0; c < grid.num_cells(); ++c) {
    const auto& q = grid.cell_quads()[static_cast<std::size_t>(c / 4)];
    const auto l = static_cast<std::size_t>(c % 4);
    const Eigen::Vector3d centre = Eigen::Vector3f(q.x[l], q.y[l], q.z[l]).cast<double>();
    EXPECT_LE(q.r[l], grid.max_radius());
    EXPECT_LE(q.r[l], 0.5 * std::sqrt(3.0) * kCell + 1e-9);
    ASSERT_EQ(grid.cell_first(c) % 4, 0);
    ASSERT_EQ(grid.cell_last(c) % 4, 0);
    int count = 0;
    for (int e = grid.cell_first(c); e < grid.cell_last(c); ++e) {
      const auto& pq = grid.point_quads()[static_cast<std::size_t>(e / 4)];
      const auto lane = static_cast<std::size_t>(e % 4);
      const int k = grid.slot_point(e);
      if (k < 0) {
        EXPECT_TRUE(std::isnan(pq.x[lane]) && std::isnan(pq.nx[lane])) << "slot " << e;
        continue;
      }
      ++count;
      ++seen[static_cast<std::size_t>(k)];
      EXPECT_EQ(grid.slot_coordinates(e), shell.p_O[static_cast<std::size_t>(k)]);
      EXPECT_EQ(pq.x[lane], static_cast<float>(shell.p_O[static_cast<std::size_t>(k)].x()));
      EXPECT_EQ(pq.nz[lane], static_cast<float>(shell.n_O[static_cast<std::size_t>(k)].z()));
      EXPECT_LE((grid.slot_coordinates(e) - centre).norm(), q.r[l]) << "cell " << c;
    }
    EXPECT_EQ(count, grid.cell_count(c));
    EXPECT_GT(count, grid.cell_last(c) - grid.cell_first(c) - 4);
  }
  EXPECT_EQ(std::count(seen.begin(), seen.end(), 1), static_cast<long>(shell.size()));
}

// The four-point float locate against the double one (LocateScaled): every lane it
// decides has LocateScaled's key (or is outside when that is), and it leaves to the double
// path the lanes within its error bound of a voxel face, which it must for points put
// within 1e-5 voxel of one, and few others. Random poses and points; fixed seed.
TEST(ReachBits, FloatLocateAgreesWithDoubleOrDefers) {
  const auto& fw = Workspace().fingers[1];
  const ReachBits bits(fw, kMu, 0.9);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const double res = fw.resolution();
  const Eigen::Vector3d lo = fw.min_index().cast<double>() * res, hi = (fw.min_index() + fw.dims()).cast<double>() * res;
  long decided = 0, deferred = 0, at_face = 0;
  for (int pose = 0; pose < 50; ++pose) {
    Eigen::Isometry3d X_PO = Eigen::Isometry3d::Identity();
    X_PO.linear() = Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized().toRotationMatrix();
    X_PO.translation() = Eigen::Vector3d(g(rng), g(rng), g(rng)) * 0.1;
    const Eigen::Affine3d X_VO = Eigen::Scaling(1.0 / res) * X_PO;
    const Eigen::Matrix<float, 3, 4> M = (Eigen::Translation3d(-bits.min_index().cast<double>()) * X_VO).matrix().topRows<3>().cast<float>();
    // Points in the grid box (grown by 5 mm), a quarter of them moved onto a voxel face.
    std::vector<Eigen::Vector3d> c_O(400);
    for (std::size_t k = 0; k < c_O.size(); ++k) {
      Eigen::Vector3d x_P = lo - Eigen::Vector3d::Constant(0.005) +
                            (hi - lo + Eigen::Vector3d::Constant(0.01)).cwiseProduct(Eigen::Vector3d(u01(rng), u01(rng), u01(rng)));
      if (k % 4 == 0) x_P.x() = (std::round(x_P.x() / res) + 1e-5 * (u01(rng) - 0.5)) * res;
      c_O[k] = X_PO.inverse() * x_P;
    }
    Eigen::Vector3d max_abs = Eigen::Vector3d::Zero();
    for (const auto& c : c_O) max_abs = max_abs.cwiseMax(c.cwiseAbs());
    const Eigen::Vector3f eps = FloatAffineError(M, max_abs);
    for (std::size_t k0 = 0; k0 < c_O.size(); k0 += 4) {
      std::array<float, 4> x{}, y{}, z{};
      for (std::size_t l = 0; l < 4; ++l) {
        x[l] = static_cast<float>(c_O[k0 + l].x());
        y[l] = static_cast<float>(c_O[k0 + l].y());
        z[l] = static_cast<float>(c_O[k0 + l].z());
      }
      std::array<int, 4> got{0, 0, 0, 0};  // 1 decided, 2 deferred
      std::array<std::size_t, 4> key{};
      bits.Locate4(M, eps, x.data(), y.data(), z.data(), Int4{-1, -1, -1, -1},
                   [&](int l, std::size_t k) { got[static_cast<std::size_t>(l)] = 1, key[static_cast<std::size_t>(l)] = k; },
                   [&](int l) { got[static_cast<std::size_t>(l)] = 2; });
      for (std::size_t l = 0; l < 4; ++l) {
        const std::size_t ref = bits.LocateScaled(X_VO * c_O[k0 + l]);
        if (got[l] == 1) {
          EXPECT_EQ(key[l], ref) << "pose " << pose << ", point " << k0 + l;
          ++decided;
        } else if (got[l] == 2) {
          ++deferred;
        } else {
          EXPECT_EQ(ref, ReachBits::kOutside) << "pose " << pose << ", point " << k0 + l;
        }
        if ((k0 + l) % 4 == 0 && ref != ReachBits::kOutside) {
          EXPECT_EQ(got[l], 2) << "a point on a face, pose " << pose;
          ++at_face;
        }
      }
    }
  }
  EXPECT_GT(decided, 5000);
  EXPECT_GT(at_face, 1000);
  EXPECT_LT(deferred, at_face + decided / 100);  // besides the face points, under 1 %
}

// The cell test's distance bounds (an exact Euclidean distance transform at the block
// centres) against brute force over the reachable voxel centres: never above the true
// distance, and less than two steps below it. A cell of radius r whose centre is within
// r + res sqrt(3) / 2 of a reachable voxel centre always passes; one further than that
// plus the block diagonal and two steps never does. Random centres in the workspace grid
// grown by 15 mm, random radii up to the margin; fixed seed.
TEST(CoarseReach, DistanceBoundsAreTightAndTheCellTestSound) {
  constexpr double kMargin = 0.0065, kL = 0.9;
  const auto& fw = Workspace().fingers[1];
  const CoarseReach coarse(fw, kMargin, kL);
  std::vector<Eigen::Vector3d> centres(static_cast<std::size_t>(fw.num_reachable()));
  for (int c = 0; c < fw.num_reachable(); ++c) centres[static_cast<std::size_t>(c)] = fw.CellCenter(c);
  auto nearest = [&](const Eigen::Vector3d& y) {
    double d = std::numeric_limits<double>::infinity();
    for (const auto& c : centres) d = std::min(d, (y - c).norm());
    return d;
  };
  const double res = fw.resolution(), step = coarse.distance_step();
  const double slack = 0.5 * std::sqrt(3.0) * res + CoarseReach::kFloatBudget;
  const Eigen::Vector3d lo = fw.min_index().cast<double>() * res - Eigen::Vector3d::Constant(0.015);
  const Eigen::Vector3d hi = (fw.min_index() + fw.dims()).cast<double>() * res + Eigen::Vector3d::Constant(0.015);
  const Eigen::Matrix<float, 3, 4> M = coarse.block_from_P().matrix().topRows<3>().cast<float>();
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  int passed = 0, rejected = 0, outside = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const Eigen::Vector3d x = lo + (hi - lo).cwiseProduct(Eigen::Vector3d(u01(rng), u01(rng), u01(rng)));
    const float r = static_cast<float>(kMargin * u01(rng));
    const std::array<float, 4> px{float(x.x()), float(x.x()), float(x.x()), float(x.x())};
    const std::array<float, 4> py{float(x.y()), float(x.y()), float(x.y()), float(x.y())};
    const std::array<float, 4> pz{float(x.z()), float(x.z()), float(x.z()), float(x.z())};
    const std::array<float, 4> pr{r, r, r, r};
    CoarseReach::Query query;
    coarse.Locate4(M, px.data(), py.data(), pz.data(), pr.data(), [&](int lane, const CoarseReach::Query& q) {
      if (lane == 0) query = q;
    });
    const double d = nearest(x);
    if (query.block == CoarseReach::kOutside) {
      EXPECT_GT(d, kMargin + slack) << "x = " << x.transpose();
      ++outside;
      continue;
    }
    const double d_block = nearest(coarse.BlockCentre(query.block));
    EXPECT_LE(coarse.DistanceBound(query.block), d_block + 1e-12);
    if (d_block < 254 * step) {
      EXPECT_GE(coarse.DistanceBound(query.block), d_block - 2 * step);
    }
    const bool pass = coarse.MayReachAt(query);
    if (d <= r + slack) {
      EXPECT_TRUE(pass) << "x = " << x.transpose() << ", r = " << r << ", d = " << d;
    } else if (d > r + slack + std::sqrt(3.0) * 3 * res + 2 * step) {
      EXPECT_FALSE(pass) << "x = " << x.transpose() << ", d = " << d;
    }
    (pass ? passed : rejected) += 1;
  }
  // Every branch was exercised.
  EXPECT_GT(passed, 20);
  EXPECT_GT(rejected, 20);
  EXPECT_GT(outside, 5);
}

// The packed cone (32 bits) holds every unit vector of the exact cone it packs, with a
// quantization loss of at most kPackedLoss: vectors just inside the half-angle pass,
// vectors kPackedLoss beyond it fail. Random axes over the whole sphere (the octahedral
// fold of the lower half included) and half-angles from 0 to 3 rad; fixed seed.
TEST(PackedCone, HoldsItsConeAndLittleMore) {
  constexpr double kPackedLoss = 0.0075;  // rad: a pi / 1023 step and twice the 11-bit axis error
  std::mt19937_64 rng(7);
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  int outside_checked = 0;
  for (int trial = 0; trial < 20000; ++trial) {
    const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    const double h = 3.0 * u01(rng);
    const std::uint32_t c = PackedCone::Pack(axis, h);
    ASSERT_NE(c & 0x3ffu, 0u) << "h = " << h;  // below pi - loss it is a real cone
    // A vector at angle a from the axis, in a random direction around it.
    const Eigen::Vector3d side = axis.cross(Eigen::Vector3d(g(rng), g(rng), g(rng))).normalized();
    auto at = [&](double a) { return Eigen::Vector3f((std::cos(a) * axis + std::sin(a) * side).cast<float>()); };
    EXPECT_TRUE(PackedCone::Holds(c, at(h * u01(rng)))) << "h = " << h;
    EXPECT_TRUE(PackedCone::Holds(c, at(h))) << "h = " << h;
    if (h + kPackedLoss < std::numbers::pi) {
      EXPECT_FALSE(PackedCone::Holds(c, at(h + kPackedLoss))) << "h = " << h;
      ++outside_checked;
    }
  }
  EXPECT_GT(outside_checked, 19000);
  // Half-angle pi or more, or no axis: the whole sphere.
  EXPECT_EQ(PackedCone::Pack(Eigen::Vector3d::UnitZ(), std::numbers::pi), 0u);
  EXPECT_EQ(PackedCone::Pack(Eigen::Vector3d::Zero(), 0.1), 0u);
  EXPECT_TRUE(PackedCone::Holds(0u, Eigen::Vector3f(0.0f, 0.0f, -1.0f)));
  // The whole sphere's bound lies below the dot product of a slightly long float normal
  // and the decoded axis opposite it.
  EXPECT_LT(PackedCone::CosHalfAngle(0u), Eigen::Vector3f(0.0f, 0.0f, 1.0000002f).dot(PackedCone::Axis(0u).normalized()));
}

}  // namespace
}  // namespace graspmap::pipeline
