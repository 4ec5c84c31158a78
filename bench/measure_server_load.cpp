// Load time and memory of a served map (issue 7 targets: a 1 M-pose map loads in <= 2 s;
// memory <= 1.5 x its uncompressed pose data). Writes a synthetic map of P poses with the
// shape of a real one (5 fingers, 15 joints, 122 x 12 orientations, a 51^3 grid), then
// loads it into a MapRegistry R times: median time, and the resident memory it adds.
//   ./build/bench/measure_server_load [P=1000000] [R=5]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <string>

#include "graspmap/server/engine.h"

namespace {

long RssKb() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return 0;
}

graspmap::store::MapData Synthetic(std::size_t P) {
  using namespace graspmap;
  store::MapData m;
  auto& a = m.attrs;
  a.hand_name = "bench_hand";
  a.object_name = "bench_object";
  a.finger_names = {"thumb", "index", "middle", "ring", "little"};
  for (int j = 0; j < 15; ++j) {
    char name[8];
    std::snprintf(name, sizeof(name), "j%d", j);  // not "j" + to_string: GCC 12 -Wrestrict false positive
    a.joint_names.push_back(name);
  }
  a.k_z = 122;
  a.k_xy = 12;
  a.resolution = 0.01;
  a.mu = 0.5;
  a.alpha = 0.5;
  a.cone_edges = 6;
  a.object_mass = 0.3;
  a.approach_axis_P = std::array<double, 3>{0.0, 0.0, 1.0};
  m.n = {51, 51, 51};
  m.p_min = {-0.255, -0.255, -0.255};
  m.resolution = 0.01;
  const std::size_t O = 122 * 12, F = 5, Q = 15;
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (std::size_t o = 0; o < O; ++o) {
    Eigen::Quaternionf q(u(rng), u(rng), u(rng), u(rng));
    q.normalize();
    m.orientations.insert(m.orientations.end(), {q.w(), q.x(), q.y(), q.z()});
  }
  m.num_fingers = 5;
  m.num_joints = 15;
  const std::int64_t nc = m.num_voxels();
  // P poses spread over the voxels near the centre, sorted by (voxel, orientation).
  const std::size_t per_voxel = std::min<std::size_t>(O, (P + static_cast<std::size_t>(nc) / 4 - 1) / (static_cast<std::size_t>(nc) / 4));
  m.valid_count.assign(static_cast<std::size_t>(nc), 0);
  for (std::int64_t v = 0; v < nc && m.voxel.size() < P; v += 2)
    for (std::size_t k = 0; k < per_voxel && m.voxel.size() < P; ++k) {
      m.voxel.push_back(static_cast<std::uint32_t>(v));
      m.orientation.push_back(static_cast<std::uint16_t>(k * (O / per_voxel)));
      m.epsilon.push_back(0.01f + 0.01f * u(rng));
      m.max_weight.push_back(5.0f + u(rng));
      m.finger_mask.push_back(31);
      for (std::size_t f = 0; f < F; ++f) m.region_size.push_back(static_cast<std::uint16_t>(10 + (rng() % 20)));
      for (std::size_t j = 0; j < Q; ++j) m.q_goal.push_back(u(rng));
      for (std::size_t f = 0; f < 3 * F; ++f) m.contact_p.push_back(0.05f * u(rng));
      for (std::size_t f = 0; f < F; ++f) {  // unit normals, as the reader checks
        Eigen::Vector3f n(u(rng), u(rng), u(rng) + 2.0f);
        n.normalize();
        m.contact_n.insert(m.contact_n.end(), {n.x(), n.y(), n.z()});
      }
      ++m.valid_count[static_cast<std::size_t>(v)];
    }
  m.first_pose.assign(static_cast<std::size_t>(nc) + 1, 0);
  for (std::size_t v = 0; v < static_cast<std::size_t>(nc); ++v) m.first_pose[v + 1] = m.first_pose[v] + m.valid_count[v];
  m.nearest_valid.assign(static_cast<std::size_t>(nc), 0);
  for (std::size_t v = 0; v < static_cast<std::size_t>(nc); ++v) m.nearest_valid[v] = m.valid_count[v] ? -1 : 0;  // voxel 0 has poses
  m.stats.valid = static_cast<std::int64_t>(m.voxel.size());
  m.stats.potential = nc * static_cast<std::int64_t>(O);
  m.stats.unreachable = m.stats.potential - m.stats.valid;
  store::ObjectGeometry og;
  og.vertices = {0, 0, 0, 0.01f, 0, 0, 0, 0.01f, 0};
  og.triangles = {0, 1, 2};
  og.cylinder.r_c = 0.02;
  og.cylinder.h_t = og.cylinder.h_b = 0.05;
  m.object = og;
  store::FillSingleContactColumns(m);
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  using Clock = std::chrono::steady_clock;
  const std::size_t P = argc > 1 ? std::strtoull(argv[1], nullptr, 10) : 1000000;
  const int R = argc > 2 ? std::atoi(argv[2]) : 5;
  const std::string file = "/tmp/graspmap_bench_1M.h5";
  std::size_t data_bytes = 0;
  {
    const auto m = Synthetic(P);
    data_bytes = m.data_bytes();
    graspmap::store::WriteMap(m, file);
    std::printf("wrote %s: %zu poses, %.1f MB of pose and voxel data uncompressed, file %.1f MB\n", file.c_str(), m.num_poses(),
                data_bytes / 1e6, static_cast<double>(std::ifstream(file, std::ios::ate | std::ios::binary).tellg()) / 1e6);
  }
  std::vector<double> seconds;
  long added_kb = 0;
  for (int i = 0; i < R; ++i) {
    const long before = RssKb();
    const auto t0 = Clock::now();
    graspmap::server::MapRegistry registry({{"", file}});
    seconds.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
    added_kb = std::max(added_kb, RssKb() - before);
    std::printf("load %d: %.3f s, +%.1f MB resident (map reports %.1f MB)\n", i + 1, seconds.back(), added_kb / 1e3,
                registry.maps()->front()->memory_bytes() / 1e6);
  }
  std::sort(seconds.begin(), seconds.end());
  std::printf("median load %.3f s (target <= 2 s); resident %.1f MB = %.2f x the uncompressed data (target <= 1.5)\n",
              seconds[seconds.size() / 2], added_kb / 1e3, added_kb * 1e3 / static_cast<double>(data_bytes));
  return 0;
}
