// The single-pose planner's speed as in thesis Fig. 3.11 and 3.12: median time per step
// over grasp-ready hand poses, for object point counts N, friction cone edges m and 4- or
// 5-finger grasps, one thread.
//
//   measure_planner [--hand dlr_hit2_like] [--objects cylinder,ycb:005_tomato_soup_can]
//                   [--n 3104,4564,6606,10733,18350] [--poses 16] [--repeats 3]
//
// Grasp-ready poses: the object's CM 4.5-5.5 cm palmar and 18-20 cm out from the palm,
// between thumb and fingers, the object turned at random (seed 1); kept when the 5-finger
// plan with m = 6 is ok. The same poses are then timed for every m and finger count (the
// 4-finger grasp leaves out the little finger). Prints a Markdown table.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "graspmap/core/paths.h"
#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/workspace.h"
#include "graspmap/objects/object_model.h"
#include "graspmap/pipeline/planner.h"
#include "grasp_ready.h"

using namespace graspmap;
using namespace graspmap::pipeline;

using graspmap::bench::GraspReadyPose;
using graspmap::bench::MedianMs;
using graspmap::bench::Split;

int main(int argc, char** argv) {
  std::string hand_name = "dlr_hit2_like", object_list = "cylinder,ycb:005_tomato_soup_can",
              n_list = "3104,4564,6606,10733,18350";
  int wanted = 16, repeats = 3;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--hand") hand_name = argv[i + 1];
    else if (flag == "--objects") object_list = argv[i + 1];
    else if (flag == "--n") n_list = argv[i + 1];
    else if (flag == "--poses") wanted = std::atoi(argv[i + 1]);
    else if (flag == "--repeats") repeats = std::atoi(argv[i + 1]);
    else {
      std::fprintf(stderr, "unknown flag %s\n", flag.c_str());
      return 2;
    }
  }
  const auto hand = hands::LoadHand(hands::ResolveHandPath(hand_name));
  const auto ws = hands::LoadOrBuildWorkspace(hand, {}, CacheDir()).workspace;
  const int nf = static_cast<int>(hand.fingers().size());
  std::printf("| object | N | fingers | m | poses | reach ms | init+rICR+goal ms | Alg. 6 ms | total ms |\n");
  std::printf("| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
  for (const auto& spec : Split(object_list)) {
    for (const auto& n_text : Split(n_list)) {
      const auto object = graspmap::bench::ObjectWithAbout(spec, std::atof(n_text.c_str()));
      const ReachabilityIndex index = BuildReachabilityIndex(hand, ws, object);
      PlannerScratch sc;
      PlanResult res;
      std::vector<Eigen::Isometry3d> poses;
      std::mt19937_64 rng(1);
      for (int k = 0; k < 20000 && static_cast<int>(poses.size()) < wanted; ++k) {
        const Eigen::Isometry3d X_OP = GraspReadyPose(object, rng);
        PlanPose(hand, ws, object, index, X_OP, {}, 1, sc, res);
        if (res.status == PlanStatus::kOk && static_cast<int>(res.fingers.size()) == nf) poses.push_back(X_OP);
      }
      for (const int fingers : {nf - 1, nf}) {
        for (int m = 3; m <= 6; ++m) {
          PlannerParams params;
          params.grasp.cone_edges = m;
          params.fingers = fingers == nf ? kAllFingers : (1u << fingers) - 1u;
          std::vector<double> reach, middle, weight, total;
          int ok = 0;
          for (int r = 0; r < repeats; ++r)
            for (const auto& X_OP : poses) {
              PlanPose(hand, ws, object, index, X_OP, params, 1, sc, res);
              if (res.status != PlanStatus::kOk) continue;
              ok += r == 0;
              reach.push_back(res.reach_seconds);
              middle.push_back(res.init_seconds + res.icr_seconds + res.goal_seconds);
              weight.push_back(res.weight_seconds);
              total.push_back(res.collision_seconds + res.reach_seconds + res.init_seconds + res.icr_seconds +
                              res.goal_seconds + res.weight_seconds);
            }
          std::printf("| %s | %zu | %d | %d | %d | %.3f | %.2f | %.3f | %.2f |\n", spec.c_str(), object.shell().size(),
                      fingers, m, ok, MedianMs(reach), MedianMs(middle), MedianMs(weight), MedianMs(total));
          std::fflush(stdout);
        }
      }
    }
  }
  return 0;
}
