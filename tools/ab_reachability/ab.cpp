// Reachability before and after a change, in one process: the old code is compiled in
// namespace graspmap::pipeline_old, the new (the working tree) in pipeline_new, and the
// two are timed alternately per pose, each call after a full plan of another pose (so
// the index is as cold as in the planner). The machine's speed drifts within minutes;
// in one process both sides see the same drift. Built and run by
// tools/ab_reachability.sh, which also checks that both give the same sets.
//
//   ab [objects] [N list] [repeats]   (defaults: cylinder,ycb:005_tomato_soup_can 18350 8)
#include <algorithm>
#include <chrono>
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
#include "reach_new.h"
#include "reach_old.h"

using namespace graspmap;
using namespace graspmap::pipeline;
using graspmap::bench::GraspReadyPose;
using graspmap::bench::MedianMs;
using graspmap::bench::Split;

namespace {

template <class A, class B>
bool SameSets(const A& a, const B& b) {
  if (a.fingers.size() != b.fingers.size()) return false;
  for (std::size_t f = 0; f < a.fingers.size(); ++f) {
    if (a.fingers[f].points.size() != b.fingers[f].points.size()) return false;
    for (std::size_t k = 0; k < a.fingers[f].points.size(); ++k) {
      const auto &x = a.fingers[f].points[k], &y = b.fingers[f].points[k];
      if (x.point != y.point || x.cell != y.cell || x.pose != y.pose) return false;
    }
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string object_list = argc > 1 ? argv[1] : "cylinder,ycb:005_tomato_soup_can";
  const std::string n_list = argc > 2 ? argv[2] : "18350";
  const int repeats = argc > 3 ? std::atoi(argv[3]) : 8;
  const auto hand = hands::LoadHand(hands::ResolveHandPath("dlr_hit2_like"));
  const auto ws = hands::LoadOrBuildWorkspace(hand, {}, CacheDir()).workspace;
  const int nf = static_cast<int>(hand.fingers().size());
  int failures = 0;
  for (const auto& spec : Split(object_list)) {
    for (const auto& n_text : Split(n_list)) {
      const auto object = graspmap::bench::ObjectWithAbout(spec, std::atof(n_text.c_str()));
      const ReachabilityIndex index = BuildReachabilityIndex(hand, ws, object);
      const auto old_index = pipeline_old::BuildReachabilityIndex(hand, ws, object);
      const auto new_index = pipeline_new::BuildReachabilityIndex(hand, ws, object);
      PlannerScratch sc;
      PlanResult res;
      std::vector<Eigen::Isometry3d> poses;
      std::mt19937_64 rng(1);
      for (int k = 0; k < 20000 && poses.size() < 16; ++k) {
        const Eigen::Isometry3d X_OP = GraspReadyPose(object, rng);
        PlanPose(hand, ws, object, index, X_OP, {}, 1, sc, res);
        if (res.status == PlanStatus::kOk && static_cast<int>(res.fingers.size()) == nf) poses.push_back(X_OP);
      }
      pipeline_old::ReachabilityResult ro;
      pipeline_new::ReachabilityResult rn;
      std::vector<double> t[2], ratio;
      int differ = 0;
      for (int r = 0; r < repeats; ++r)
        for (std::size_t i = 0; i < poses.size(); ++i) {
          double pair[2];
          for (int v = 0; v < 2; ++v) {
            const int which = (v + r + static_cast<int>(i)) % 2;
            PlanPose(hand, ws, object, index, poses[(i + 1) % poses.size()], {}, 1, sc, res);
            const auto a = std::chrono::steady_clock::now();
            if (which == 0)
              pipeline_old::ComputeReachableSets(hand, ws, object, old_index, poses[i], 0.5, ro);
            else
              pipeline_new::ComputeReachableSets(hand, ws, object, new_index, poses[i], 0.5, rn);
            pair[which] = std::chrono::duration<double>(std::chrono::steady_clock::now() - a).count();
            t[which].push_back(pair[which]);
          }
          ratio.push_back(pair[1] / pair[0]);
          differ += !SameSets(ro, rn);
        }
      std::sort(ratio.begin(), ratio.end());
      std::printf("%s N=%zu: old %.3f ms, new %.3f ms (medians); new/old per pair, median %.3f; %zu pairs; "
                  "poses whose sets differ: %d\n",
                  spec.c_str(), object.shell().size(), MedianMs(t[0]), MedianMs(t[1]), ratio[ratio.size() / 2],
                  ratio.size(), differ);
      failures += differ;
    }
  }
  return failures == 0 ? 0 : 1;
}
