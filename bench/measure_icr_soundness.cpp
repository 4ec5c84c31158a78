// Not a Google Benchmark: how sound each ICR inclusion test is (issue 19). Random picks
// of one point per region are checked by two methods that do not use the regions' planes:
// the LP force-closure test (force_closure.h, GLPK) and epsilon of a fresh Qhull hull of
// the pick, against the regions' epsilon_min.
//
// Two sources of regions, each over 3 hands x 3 objects by default:
// - planner rICRs (Alg. 4 through PlanPose, reachable points of the shell) at random poses
//   of a map (r = 2 cm, 26 x 6 orientations), the same pose and seed for every test;
// - `graspmap icr` on the mesh vertices: random force-closure prototypes of 3-5 vertices,
//   mu 0.2 / 0.5 / 0.8, 5 or 7 cone edges, alpha 0.5.
//
//   measure_icr_soundness [--hands a,b,c] [--objects x,y,z] [--poses N] [--prototypes N]
//                         [--picks N] [--seed S]
//
// Prints per source and test: picks, force-closure share (LP), share with epsilon >=
// epsilon_min (hull), LP/hull disagreements, and the mean region size.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <fmt/format.h>

#include "graspmap/core/paths.h"
#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/workspace.h"
#include "graspmap/objects/object_model.h"
#include "graspmap/pipeline/force_closure.h"
#include "graspmap/pipeline/hull.h"
#include "graspmap/pipeline/icr.h"
#include "graspmap/pipeline/map.h"
#include "graspmap/pipeline/planner.h"
#include "grasp_ready.h"

using namespace graspmap;
using namespace graspmap::pipeline;

namespace {

// Relative slack of "epsilon >= epsilon_min" (the hull's offsets are rounded).
constexpr double kEpsMinRelTolerance = 1e-9;
constexpr InclusionTest kTests[] = {InclusionTest::kThesis, InclusionTest::kSearchZone, InclusionTest::kStrict};

struct Tally {
  long picks = 0, force_closure = 0, above_eps_min = 0, disagree = 0;
  long regions = 0, region_points = 0;
  void Add(const Tally& o) {
    picks += o.picks;
    force_closure += o.force_closure;
    above_eps_min += o.above_eps_min;
    disagree += o.disagree;
    regions += o.regions;
    region_points += o.region_points;
  }
};

struct Checker {
  ForceClosureScratch fc;
  HullScratch hs;
  WrenchHull hull;
  std::vector<Wrench> w;
  std::vector<int> owner;
  std::vector<Contact> grasp;

  // `picks` random picks of one point per region.
  void Pick(const ContactPoints& pts, const IcrResult& icr, const GraspParams& gp, int picks, std::mt19937_64& rng,
            Tally& t) {
    for (const auto& r : icr.regions) {
      ++t.regions;
      t.region_points += static_cast<long>(r.size());
    }
    grasp.resize(icr.regions.size());
    for (int k = 0; k < picks; ++k) {
      for (std::size_t i = 0; i < icr.regions.size(); ++i)
        grasp[i] = pts.contact(icr.regions[i][rng() % icr.regions[i].size()]);
      L1WrenchSet(grasp, gp, w, owner);
      const bool lp = TestForceClosure(w, fc) == ForceClosure::kForceClosure;
      ComputeHull(w, owner, hs, hull);
      const bool hull_fc = hull.status == HullStatus::kOk;
      ++t.picks;
      t.force_closure += lp;
      t.disagree += lp != hull_fc;
      t.above_eps_min += hull_fc && hull.epsilon >= icr.epsilon_min * (1.0 - kEpsMinRelTolerance);
    }
  }
};

using graspmap::bench::Split;

// A random pose of a map at r = 2 cm with 26 x 6 orientations (Alg. 8): a random voxel
// centre and orientation. Returns X_OP.
Eigen::Isometry3d MapLikePose(const MapGrid& grid, const std::vector<Eigen::Matrix3d>& orientations,
                              std::mt19937_64& rng) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = grid.Center(static_cast<std::int64_t>(rng() % static_cast<std::uint64_t>(grid.num_voxels())));
  X.linear() = orientations[rng() % orientations.size()];
  return X;
}

void PrintRow(const std::string& source, InclusionTest test, const Tally& t) {
  const double n = static_cast<double>(std::max(1L, t.picks));
  std::printf("| %s | %s | %ld | %.3f %% | %.3f %% | %ld | %.1f |\n", source.c_str(),
              std::string(InclusionTestName(test)).c_str(), t.picks, 100.0 * static_cast<double>(t.force_closure) / n,
              100.0 * static_cast<double>(t.above_eps_min) / n, t.disagree,
              static_cast<double>(t.region_points) / static_cast<double>(std::max(1L, t.regions)));
}

}  // namespace

int main(int argc, char** argv) {
  std::string hand_list = "dlr_hit2_like,allegro_hand_right,shadow_hand_right";
  std::string object_list = "ycb:005_tomato_soup_can,ycb:006_mustard_bottle,ycb:010_potted_meat_can";
  int poses_wanted = 24, prototypes_wanted = 72, picks = 50;
  std::uint64_t seed = 1;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--hands") hand_list = argv[i + 1];
    else if (flag == "--objects") object_list = argv[i + 1];
    else if (flag == "--poses") poses_wanted = std::atoi(argv[i + 1]);
    else if (flag == "--prototypes") prototypes_wanted = std::atoi(argv[i + 1]);
    else if (flag == "--picks") picks = std::atoi(argv[i + 1]);
    else if (flag == "--seed") seed = std::strtoull(argv[i + 1], nullptr, 10);
    else {
      std::fprintf(stderr, "unknown flag %s\n", flag.c_str());
      return 2;
    }
  }
  if ((argc - 1) % 2 != 0) {
    std::fprintf(stderr, "flags come in pairs: --flag value\n");
    return 2;
  }
  std::map<InclusionTest, Tally> planner_total, vertex_total;
  Checker check;
  std::vector<objects::ObjectModel> objects_;
  for (const auto& spec : Split(object_list)) objects_.push_back(objects::LoadObject(objects::ParseObjectSpec(spec)));

  std::printf("| source | test | picks | force closure (LP) | eps >= eps_min (hull) | LP/hull disagree | mean region |\n");
  std::printf("| --- | --- | --- | --- | --- | --- | --- |\n");
  // Planner rICRs.
  for (const auto& hand_name : Split(hand_list)) {
    const auto hand = hands::LoadHand(hands::ResolveHandPath(hand_name));
    const auto ws = hands::LoadOrBuildWorkspace(hand, {}, CacheDir()).workspace;
    const double l_hand = HandLength(hand, ws);
    const std::vector<Eigen::Matrix3d> orientations = MapOrientations(hand.approach_axis_P(), 26, 6);
    for (const auto& object : objects_) {
      const ReachabilityIndex index = BuildReachabilityIndex(hand, ws, object);
      const MapGrid grid = MakeMapGrid(object.bbox_O(), object.mass().com_O, l_hand, 0.02);
      const ContactPoints pts = PointsOf(object.shell());
      PlannerScratch sc;
      PlanResult res;
      std::mt19937_64 rng(seed);
      std::map<InclusionTest, Tally> pair;
      int found = 0, tried = 0;
      std::map<std::string, int> statuses;
      for (; tried < 300000 && found < poses_wanted; ++tried) {
        const Eigen::Isometry3d X_OP = MapLikePose(grid, orientations, rng);
        const std::uint64_t plan_seed = rng();
        // Every test must give regions at this pose (the initial grasp is the same).
        std::vector<IcrResult> icrs;
        for (const InclusionTest test : kTests) {
          PlannerParams params;
          params.icr.inclusion = test;
          params.check_goal_collision = false;  // the regions, not the goals, are measured here
          PlanPose(hand, ws, object, index, X_OP, params, plan_seed, sc, res);
          if (test == kTests[0]) ++statuses[std::string(PlanStatusName(res.status))];
          if (res.status != PlanStatus::kOk || res.icr.status != IcrStatus::kOk || res.fingers.size() < 2) break;
          icrs.push_back(res.icr);
        }
        if (icrs.size() != std::size(kTests)) continue;
        ++found;
        GraspParams gp;  // as PlanPose: torques about the CM
        gp.torque_reference_O = object.mass().com_O;
        for (std::size_t t = 0; t < icrs.size(); ++t) {
          std::mt19937_64 pick_rng(seed * 1000003u + static_cast<std::uint64_t>(found));
          check.Pick(pts, icrs[t], gp, picks, pick_rng, pair[kTests[t]]);
        }
      }
      std::string st;
      for (const auto& [name, count] : statuses) st += fmt::format(" {} {}", name, count);
      std::fprintf(stderr, "%s / %s: poses by status:%s\n", hand.name().c_str(), object.name().c_str(), st.c_str());
      for (const InclusionTest test : kTests) {
        planner_total[test].Add(pair[test]);
        PrintRow(fmt::format("plan {} / {} ({} poses of {})", hand.name(), object.name(), found, tried), test,
                 pair[test]);
      }
    }
  }
  // `graspmap icr` on the mesh vertices.
  for (const auto& object : objects_) {
    const objects::PointShell vertices = objects::VertexPoints(object.mesh());
    const ContactPoints pts = PointsOf(vertices);
    std::mt19937_64 rng(seed + 17);
    IcrScratch sc;
    IcrResult icr;
    std::map<InclusionTest, Tally> pair;
    int found = 0;
    const double mus[] = {0.2, 0.5, 0.8};
    const int edges[] = {5, 7};
    for (int tried = 0; tried < 200000 && found < prototypes_wanted; ++tried) {
      GraspParams gp;
      gp.mu = mus[found % 3];
      gp.cone_edges = edges[(found / 3) % 2];
      gp.torque_reference_O = object.mass().com_O;
      const int fingers = 3 + (found / 6) % 3;
      std::vector<int> init;
      while (static_cast<int>(init.size()) < fingers) {
        const int p = static_cast<int>(rng() % pts.size());
        if (std::find(init.begin(), init.end(), p) == init.end()) init.push_back(p);
      }
      std::vector<IcrResult> icrs;
      for (const InclusionTest test : kTests) {
        IcrParams ip;
        ip.inclusion = test;
        ComputeIcr(pts, init, gp, ip, sc, icr);
        if (icr.status != IcrStatus::kOk) break;
        icrs.push_back(icr);
      }
      if (icrs.size() != std::size(kTests)) continue;
      ++found;
      for (std::size_t t = 0; t < icrs.size(); ++t) {
        std::mt19937_64 pick_rng(seed * 1000033u + static_cast<std::uint64_t>(found));
        check.Pick(pts, icrs[t], gp, picks, pick_rng, pair[kTests[t]]);
      }
    }
    for (const InclusionTest test : kTests) {
      vertex_total[test].Add(pair[test]);
      PrintRow(fmt::format("icr vertices / {} ({} prototypes)", object.name(), found), test, pair[test]);
    }
  }
  for (const InclusionTest test : kTests) PrintRow("**all planner rICRs**", test, planner_total[test]);
  for (const InclusionTest test : kTests) PrintRow("**all icr on vertices**", test, vertex_total[test]);
  for (const InclusionTest test : kTests) {
    Tally all = planner_total[test];
    all.Add(vertex_total[test]);
    PrintRow("**both**", test, all);
  }
  return 0;
}
