// Foundation benchmarks: the workspace build target (all 5 dlr_hit2_like fingers at
// 1 mm in <= 60 s on 2 cores), fingertip kinematics, voxel lookups, point shells.
#include <benchmark/benchmark.h>

#include <random>

#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/kinematics.h"
#include "graspmap/hands/workspace.h"
#include "graspmap/objects/object_model.h"

namespace {

using namespace graspmap;

const hands::HandModel& Dlr() {
  static const hands::HandModel model = hands::LoadHand(hands::ResolveHandPath("dlr_hit2_like"));
  return model;
}

void BM_WorkspaceDlrHit2All5Fingers1mm(benchmark::State& state) {
  hands::WorkspaceParams p;
  for (auto _ : state) {
    const auto ws = hands::BuildWorkspace(Dlr(), p);
    state.counters["voxels_index"] = ws.fingers[1].num_reachable();
    state.counters["samples_per_finger"] = static_cast<double>(ws.fingers[1].samples);
    benchmark::DoNotOptimize(ws.bytes());
  }
}
BENCHMARK(BM_WorkspaceDlrHit2All5Fingers1mm)->Unit(benchmark::kSecond)->Iterations(1);

void BM_FingertipKinematicsWithJacobian(benchmark::State& state) {
  const auto& f = Dlr().fingers()[1];
  hands::FingerQ q(3);
  q << 0.1, 0.5, 0.4;
  hands::FingertipState s;
  hands::FingerJacobian J;
  for (auto _ : state) {
    q[1] += 1e-9;
    hands::FingertipKinematics(f, q, s, &J);
    benchmark::DoNotOptimize(J.data());
  }
}
BENCHMARK(BM_FingertipKinematicsWithJacobian);

void BM_WorkspaceFindCell(benchmark::State& state) {
  hands::WorkspaceParams p;
  p.resolution = 0.002;
  static const auto ws = hands::BuildFingerWorkspace(Dlr(), 1, p);
  std::mt19937_64 rng(1);
  std::vector<Eigen::Vector3d> pts(4096);
  for (auto& x : pts) x = ws.CellCenter(static_cast<int>(rng() % static_cast<unsigned>(ws.num_reachable()))) + Eigen::Vector3d(0.0004, -0.0003, 0.0002);
  std::size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(ws.FindCell(pts[i++ & 4095]));
}
BENCHMARK(BM_WorkspaceFindCell);

void BM_LoadObjectYcbMustard(benchmark::State& state) {
  const auto src = objects::ParseObjectSpec("ycb:006_mustard_bottle");
  for (auto _ : state) benchmark::DoNotOptimize(objects::LoadObject(src).shell().size());
}
BENCHMARK(BM_LoadObjectYcbMustard)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
