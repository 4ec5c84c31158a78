// Grasp analysis benchmarks (issue 3), one thread. Targets on the 2-core CI machine:
// force closure (5 contacts, m = 6) <= 20 us; hull + epsilon <= 1.2 x raw Qhull; Alg. 5
// <= 0.1 ms; Alg. 6 with 3 rings <= 0.3 ms; Alg. 7 over regions of 8-18 points <= 3 ms.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <numbers>
#include <random>
#include <vector>

#include <Eigen/Geometry>

#include "graspmap/core/paths.h"
#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/workspace.h"
#include "graspmap/objects/object_model.h"
#include "graspmap/pipeline/force_closure.h"
#include "graspmap/pipeline/grasp.h"
#include "graspmap/pipeline/hull.h"
#include "graspmap/pipeline/icr.h"
#include "graspmap/pipeline/optimal_grasp.h"
#include "graspmap/pipeline/planner.h"
#include "graspmap/pipeline/ray_shooting.h"
#include "graspmap/pipeline/ray_shooting_lp.h"
#include "graspmap/pipeline/reachability.h"

namespace {

using namespace graspmap;
using namespace graspmap::pipeline;

constexpr int kSets = 64;

// n contacts at random points of an ellipsoid, normals inward and tilted up to 0.3 rad.
std::vector<Contact> RandomGrasp(std::mt19937_64& rng, int n) {
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const Eigen::Vector3d axes(0.05, 0.04, 0.06);
  std::vector<Contact> c;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d u = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    Eigen::Vector3d nn = -(u.array() / axes.array()).matrix().normalized();
    const Eigen::Vector3d axis = nn.cross(Eigen::Vector3d(g(rng), g(rng), g(rng))).normalized();
    nn = Eigen::AngleAxisd(0.3 * u01(rng), axis) * nn;
    c.push_back(MakeContact(axes.cwiseProduct(u), nn));
  }
  return c;
}

// kSets force-closure grasps of n contacts (or any grasps when fc_only is false).
std::vector<std::vector<Contact>> Grasps(int n, bool fc_only, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  ForceClosureScratch fc;
  std::vector<Wrench> w;
  std::vector<int> owner;
  std::vector<std::vector<Contact>> out;
  while (static_cast<int>(out.size()) < kSets) {
    auto c = RandomGrasp(rng, n);
    L1WrenchSet(c, GraspParams{}, w, owner);
    if (!fc_only || TestForceClosure(w, fc) == ForceClosure::kForceClosure) out.push_back(c);
  }
  return out;
}

std::vector<std::vector<Wrench>> WrenchSets(const std::vector<std::vector<Contact>>& grasps, std::vector<std::vector<int>>& owners) {
  std::vector<std::vector<Wrench>> sets(grasps.size());
  owners.resize(grasps.size());
  for (std::size_t k = 0; k < grasps.size(); ++k) L1WrenchSet(grasps[k], GraspParams{}, sets[k], owners[k]);
  return sets;
}

void BM_ForceClosure5x6(benchmark::State& state) {
  std::vector<std::vector<int>> owners;
  const auto sets = WrenchSets(Grasps(5, false, 1), owners);
  ForceClosureScratch scratch;
  std::size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(TestForceClosure(sets[i++ % kSets], scratch));
}
BENCHMARK(BM_ForceClosure5x6);

void BM_HullEpsilon5x6(benchmark::State& state) {
  std::vector<std::vector<int>> owners;
  const auto sets = WrenchSets(Grasps(5, true, 2), owners);
  HullScratch scratch;
  WrenchHull hull;
  std::size_t i = 0;
  for (auto _ : state) {
    const std::size_t k = i++ % kSets;
    ComputeHull(sets[k], owners[k], scratch, hull);
    benchmark::DoNotOptimize(hull.epsilon);
  }
}
BENCHMARK(BM_HullEpsilon5x6);

void BM_RawQhull5x6(benchmark::State& state) {
  std::vector<std::vector<int>> owners;
  const auto sets = WrenchSets(Grasps(5, true, 2), owners);
  HullScratch scratch;
  std::size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(RawQhullFacetCount(sets[i++ % kSets], scratch));
}
BENCHMARK(BM_RawQhull5x6);

Wrench RandomDirection(std::mt19937_64& rng) {
  std::normal_distribution<double> g;
  return GravityDirection({g(rng), g(rng), g(rng)});
}

void BM_Alg5UnitNormal4Fingers(benchmark::State& state) {
  const auto grasps = Grasps(4, true, 3);
  std::mt19937_64 rng(3);
  std::vector<Wrench> dirs;
  for (int k = 0; k < kSets; ++k) dirs.push_back(RandomDirection(rng));
  RayShootingScratch scratch;
  RayShootingResult res;
  std::size_t i = 0;
  double iterations = 0;
  for (auto _ : state) {
    const std::size_t k = i++ % kSets;
    ShootRayUnitNormal(grasps[k], GraspParams{}, dirs[k], {}, scratch, res);
    iterations += res.iterations;
  }
  state.counters["iterations"] = iterations / static_cast<double>(i);
}
BENCHMARK(BM_Alg5UnitNormal4Fingers);

std::vector<std::vector<FingerContact>> WithJacobians(const std::vector<std::vector<Contact>>& grasps, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  std::vector<std::vector<FingerContact>> out;
  for (const auto& grasp : grasps) {
    std::vector<FingerContact> f(grasp.size());
    for (std::size_t i = 0; i < grasp.size(); ++i) {
      f[i].contact = grasp[i];
      f[i].J_O.resize(3, 3);
      for (int a = 0; a < 9; ++a) f[i].J_O(a) = 0.05 * g(rng);
      f[i].tau_max = JointTorques::Constant(3, 1.0);
    }
    out.push_back(f);
  }
  return out;
}

void BM_Alg6TorqueLimited3Rings4Fingers(benchmark::State& state) {
  const auto grasps = WithJacobians(Grasps(4, true, 4), 4);
  std::mt19937_64 rng(4);
  std::vector<Wrench> dirs;
  for (int k = 0; k < kSets; ++k) dirs.push_back(RandomDirection(rng));
  RayShootingScratch scratch;
  RayShootingResult res;
  RayShootingParams rp;
  rp.rings = 3;
  std::size_t i = 0;
  double iterations = 0;
  for (auto _ : state) {
    const std::size_t k = i++ % kSets;
    ShootRayTorqueLimited(grasps[k], GraspParams{}, dirs[k], rp, scratch, res);
    iterations += res.iterations;
  }
  state.counters["iterations"] = iterations / static_cast<double>(i);
}
BENCHMARK(BM_Alg6TorqueLimited3Rings4Fingers);

void BM_Alg6ExactLp4Fingers(benchmark::State& state) {
  const auto grasps = WithJacobians(Grasps(4, true, 4), 4);
  std::mt19937_64 rng(4);
  std::vector<Wrench> dirs;
  for (int k = 0; k < kSets; ++k) dirs.push_back(RandomDirection(rng));
  std::size_t i = 0;
  for (auto _ : state) {
    const std::size_t k = i++ % kSets;
    benchmark::DoNotOptimize(
        MaxDisturbanceLp(grasps[k], GraspParams{}, dirs[k], 64, ConeLinearization::kCircumscribed, {}).t);
  }
}
BENCHMARK(BM_Alg6ExactLp4Fingers)->Unit(benchmark::kMillisecond);

// Alg. 7 over ICRs of four-finger grasps on the thesis cylinder, each region cut to a
// random size in 8..18, fingers modelled as 3-axis joints 6 cm out along the normal.
void BM_Alg7Regions8To18(benchmark::State& state) {
  const auto object = objects::LoadObject(objects::ParseObjectSpec("cylinder"));
  const auto& shell = object.shell();
  const ContactPoints pts = PointsOf(shell);
  auto nearest = [&](const Eigen::Vector3d& t) {
    int best = 0;
    for (std::size_t i = 0; i < shell.size(); ++i)
      if ((shell.p_O[i] - t).squaredNorm() < (shell.p_O[static_cast<std::size_t>(best)] - t).squaredNorm()) best = static_cast<int>(i);
    return best;
  };
  GraspParams gp;
  gp.torque_reference_O = object.mass().com_O;
  IcrParams ip;
  ip.alpha = 0.3;  // larger regions, so that 18 points are available
  IcrScratch isc;
  IcrResult icr;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::vector<std::vector<std::vector<FingerContact>>> cases;
  while (cases.size() < 16) {
    std::vector<int> init;
    const double a0 = 2 * std::numbers::pi * u01(rng);
    for (int i = 0; i < 3; ++i) {
      const double a = a0 + 2.1 * i;
      init.push_back(nearest({0.025 * std::cos(a), 0.025 * std::sin(a), 0.08 * (u01(rng) - 0.5)}));
    }
    init.push_back(nearest({0.0, 0.0, 0.06225}));
    ComputeIcr(pts, init, gp, ip, isc, icr);
    if (icr.status != IcrStatus::kOk) continue;
    bool big = true;
    for (const auto& r : icr.regions) big = big && r.size() >= 18;
    if (!big) continue;
    std::vector<std::vector<FingerContact>> regions;
    for (std::size_t i = 0; i < 4; ++i) {
      std::vector<int> r = icr.regions[i];
      std::shuffle(r.begin() + 1, r.end(), rng);
      r.resize(8 + rng() % 11);
      const Contact c0 = pts.contact(init[i]);
      const Eigen::Vector3d base = c0.p_O - 0.06 * c0.n_O;
      std::vector<FingerContact> region;
      for (const int k : r) {
        FingerContact f;
        f.contact = pts.contact(k);
        f.J_O.resize(3, 3);
        for (int a = 0; a < 3; ++a) f.J_O.col(a) = Eigen::Vector3d::Unit(a).cross(f.contact.p_O - base);
        f.tau_max = JointTorques::Constant(3, 1.0);
        region.push_back(f);
      }
      regions.push_back(region);
    }
    cases.push_back(regions);
  }
  const Wrench d = GravityDirection({0, 0, -1});
  OptimalGraspScratch sc;
  OptimalGraspResult res;
  std::size_t i = 0;
  double evaluations = 0;
  for (auto _ : state) {
    const auto& c = cases[i++ % cases.size()];
    std::vector<std::span<const FingerContact>> regions(c.begin(), c.end());
    FindOptimalGrasp(regions, gp, d, {}, {}, sc, res);
    evaluations += res.evaluations;
  }
  state.counters["evaluations"] = evaluations / static_cast<double>(i);
}
BENCHMARK(BM_Alg7Regions8To18)->Unit(benchmark::kMillisecond);

// ICRs on the YCB mustard bottle decimated to 5,000 triangles, its 2,503 vertices as
// candidates (`graspmap icr --points vertices --decimate 5000`). Prototypes: fingers at
// fixed vertices around the side and one on the cap. Manual time = region growth only;
// counters give hull and setup medians for the same calls.
struct IcrCase {
  objects::ObjectModel object;
  objects::PointShell points;
};
const IcrCase& Mustard() {
  static const IcrCase c = [] {
    objects::ObjectParams p;
    p.decimate_triangles = 5000;
    IcrCase out{objects::LoadObject(objects::ParseObjectSpec("ycb:006_mustard_bottle"), p), {}};
    out.points = objects::VertexPoints(out.object.mesh());
    return out;
  }();
  return c;
}

void BM_IcrGrowth(benchmark::State& state) {
  const auto& m = Mustard();
  const ContactPoints pts = PointsOf(m.points);
  // Chosen to be force closure down to mu 0.2 (four: random search, best epsilon).
  const std::vector<int> four = {821, 1119, 1274, 2399}, five = {1878, 341, 895, 1123, 560};
  const std::vector<int>& init = state.range(0) == 4 ? four : five;
  GraspParams gp;
  gp.mu = static_cast<double>(state.range(1)) / 10.0;
  gp.cone_edges = static_cast<int>(state.range(2));
  gp.torque_reference_O = m.object.mass().com_O;
  IcrParams ip;
  ip.inclusion = state.range(3) == 0 ? InclusionTest::kThesis : InclusionTest::kSearchZone;
  IcrScratch sc;
  IcrResult res;
  std::vector<double> hull, setup;
  for (auto _ : state) {
    ComputeIcr(pts, init, gp, ip, sc, res);
    if (res.status != IcrStatus::kOk) {
      state.SkipWithError("prototype not force closure");
      break;
    }
    state.SetIterationTime(res.growth_seconds);
    hull.push_back(res.hull_seconds);
    setup.push_back(res.setup_seconds);
  }
  if (hull.empty()) return;
  // A raw Qhull call on the same wrenches, as often, for the hull + setup ratio.
  std::vector<double> raw;
  HullScratch hs;
  for (std::size_t k = 0; k < hull.size(); ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    benchmark::DoNotOptimize(RawQhullFacetCount(sc.wrenches, hs));
    raw.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  std::vector<double> both(hull.size());
  for (std::size_t k = 0; k < hull.size(); ++k) both[k] = hull[k] + setup[k];
  for (auto* v : {&hull, &setup, &raw, &both}) std::sort(v->begin(), v->end());
  state.counters["hull_us"] = 1e6 * hull[hull.size() / 2];
  state.counters["setup_us"] = 1e6 * setup[setup.size() / 2];
  state.counters["raw_qhull_us"] = 1e6 * raw[raw.size() / 2];
  state.counters["hull_setup_over_raw"] = both[both.size() / 2] / raw[raw.size() / 2];
  std::size_t region = 0;
  for (const auto& r : res.regions) region += r.size();
  state.counters["region_points"] = static_cast<double>(region);
  state.counters["tested"] = res.tested_points;
  state.counters["planes_last"] = static_cast<double>(sc.planes.size());
  state.counters["zones_last"] = static_cast<double>(sc.zone_begin.empty() ? 0 : sc.zone_begin.size() - 1);
  state.counters["zone_entries_last"] = static_cast<double>(sc.zone_planes.size());
  state.counters["facets"] = static_cast<double>(res.facets);
}
BENCHMARK(BM_IcrGrowth)
    ->ArgsProduct({{4, 5}, {2, 5, 8}, {5, 7, 9}, {0, 1}})
    ->ArgNames({"fingers", "mu10", "edges", "zone"})  // zone 0: thesis test, 1: search-zone test
    ->Iterations(300)  // each iteration also builds the hull (ms), which manual time leaves out
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);

// Reachable sets (issue 4, item 1) for dlr_hit2_like (1 mm workspaces, cached) on the
// thesis cylinder with shells of about N = 3104 ... 18350 points (thesis Fig. 3.11), over
// 64 palm poses 5-15 cm out from the CM facing it.
void BM_ReachableSets(benchmark::State& state) {
  static const hands::HandModel hand = hands::LoadHand(hands::ResolveHandPath("dlr_hit2_like"));
  static const hands::HandWorkspace ws = hands::LoadOrBuildWorkspace(hand, {}, CacheDir()).workspace;
  const double spacing = 0.003 * std::sqrt(1619.0 / static_cast<double>(state.range(0)));
  objects::ObjectParams op;
  op.point_spacing = spacing;
  const auto object = objects::LoadObject(objects::ParseObjectSpec("cylinder"), op);
  const ReachabilityIndex index = BuildReachabilityIndex(hand, ws, object);
  std::mt19937_64 rng(7);
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::vector<Eigen::Isometry3d> poses;
  for (int k = 0; k < 64; ++k) {
    const Eigen::Vector3d u = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    X.linear() = Eigen::AngleAxisd(2 * std::numbers::pi * u01(rng), u).toRotationMatrix() *
                 Eigen::Quaterniond::FromTwoVectors(hand.approach_axis_P(), -u).toRotationMatrix();
    X.translation() = object.mass().com_O + (0.05 + 0.10 * u01(rng)) * u;
    poses.push_back(X);
  }
  ReachabilityScratch scratch;
  ReachabilityResult res;
  std::size_t i = 0;
  double reachable = 0, tested = 0;
  for (auto _ : state) {
    ComputeReachableSets(hand, ws, object, index, poses[i++ % poses.size()], 0.5, scratch, res);
    for (const auto& f : res.fingers) reachable += static_cast<double>(f.points.size());
    tested += res.candidates_tested;
  }
  state.counters["N"] = static_cast<double>(object.shell().size());
  state.counters["reachable_per_pose"] = reachable / static_cast<double>(i);
  state.counters["tested_per_pose"] = tested / static_cast<double>(i);
}
BENCHMARK(BM_ReachableSets)->Arg(3104)->Arg(4564)->Arg(6606)->Arg(10733)->Arg(18350)->Unit(benchmark::kMicrosecond);

// The single-pose planner (issue 4) for dlr_hit2_like (1 mm workspaces) on the thesis
// cylinder between thumb and fingers, shells of about N = 3104 and 10733 points, over
// the poses (fixed seed) that plan to ok. Counters: median milliseconds per step.
void BM_PlanPose(benchmark::State& state) {
  static const hands::HandModel hand = hands::LoadHand(hands::ResolveHandPath("dlr_hit2_like"));
  static const hands::HandWorkspace ws = hands::LoadOrBuildWorkspace(hand, {}, CacheDir()).workspace;
  objects::ObjectParams op;
  op.point_spacing = 0.003 * std::sqrt(1619.0 / static_cast<double>(state.range(0)));
  const auto object = objects::LoadObject(objects::ParseObjectSpec("cylinder"), op);
  const ReachabilityIndex index = BuildReachabilityIndex(hand, ws, object);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  PlannerScratch sc;
  PlanResult res;
  std::vector<Eigen::Isometry3d> poses;
  for (int k = 0; k < 3000 && poses.size() < 16; ++k) {
    Eigen::Isometry3d X_PO = Eigen::Isometry3d::Identity();
    X_PO.linear() = (Eigen::AngleAxisd(0.3 * (u01(rng) - 0.5), Eigen::Vector3d::UnitZ()) *
                     Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitX())).toRotationMatrix();
    X_PO.translation() = Eigen::Vector3d(0.04 + 0.02 * u01(rng), 0.01 * (u01(rng) - 0.5), 0.19 + 0.02 * u01(rng));
    PlanPose(hand, ws, object, index, X_PO.inverse(), {}, 1, sc, res);
    if (res.status == PlanStatus::kOk) poses.push_back(X_PO.inverse());
  }
  if (poses.empty()) {
    state.SkipWithError("no pose plans to ok");
    return;
  }
  std::vector<double> collision, reach, init, icr, goal, weight;
  std::size_t i = 0;
  for (auto _ : state) {
    PlanPose(hand, ws, object, index, poses[i++ % poses.size()], {}, 1, sc, res);
    collision.push_back(res.collision_seconds);
    reach.push_back(res.reach_seconds);
    init.push_back(res.init_seconds);
    icr.push_back(res.icr_seconds);
    goal.push_back(res.goal_seconds);
    weight.push_back(res.weight_seconds);
  }
  auto median_ms = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return 1e3 * v[v.size() / 2];
  };
  state.counters["N"] = static_cast<double>(object.shell().size());
  state.counters["poses"] = static_cast<double>(poses.size());
  state.counters["collision_ms"] = median_ms(collision);
  state.counters["reach_ms"] = median_ms(reach);
  state.counters["init_ms"] = median_ms(init);
  state.counters["ricr_ms"] = median_ms(icr);
  state.counters["goal_ms"] = median_ms(goal);
  state.counters["weight_ms"] = median_ms(weight);
}
BENCHMARK(BM_PlanPose)->Arg(3104)->Arg(10733)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
