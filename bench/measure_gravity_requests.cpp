// Requests with a fresh gravity direction (issue 22 item 17): each needs the eq. 4.8
// cylinder for that direction. Measures, on a real map file, (1) the median latency of
// RateTargetPose with a new gravity direction per request, and (2) the p50/p99 latency
// of ordinary requests (the map's gravity) on one thread, alone and while 4 other threads
// send fresh-gravity requests without pause.
//   ./build/bench/measure_gravity_requests MAP.h5 [N=200]
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <thread>
#include <vector>

#include "graspmap/server/engine.h"
#include "graspmap/store/map_file.h"

namespace {

using Clock = std::chrono::steady_clock;
using graspmap::server::RateRequest;

double Ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

double Quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

// The hand at the voxel of the map's first valid pose, moving towards the CM: a request
// that rates candidates.
RateRequest Approach(const graspmap::server::ServedMap& map) {
  RateRequest r;
  const Eigen::Vector3d p = map.VoxelCenter(map.data().voxel.empty() ? 0 : map.data().voxel[0]);
  const Eigen::Vector3d com(map.data().attrs.com_O[0], map.data().attrs.com_O[1], map.data().attrs.com_O[2]);
  r.X_WE.translation() = p;
  r.v_user_W = 0.1 * (com - p).normalized();
  r.max_candidates = 10;
  return r;
}

// Ordinary requests for `seconds`, one at a time: their latencies (ms).
std::vector<double> Ordinary(const graspmap::server::ServedMap& map, double seconds) {
  graspmap::server::RateScratch scratch;
  const RateRequest r = Approach(map);
  std::vector<double> ms;
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < end) {
    const auto t = Clock::now();
    graspmap::server::RateTargetPose(map, r, scratch);
    ms.push_back(Ms(Clock::now() - t));
  }
  return ms;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s MAP.h5 [N=200]\n", argv[0]);
    return 2;
  }
  const int n = argc > 2 ? std::atoi(argv[2]) : 200;
  const graspmap::server::ServedMap map("m", argv[1], graspmap::store::ReadMap(argv[1]));
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal;
  auto fresh = [&](std::mt19937_64& g) {
    RateRequest r = Approach(map);
    r.gravity_W = Eigen::Vector3d(normal(g), normal(g), normal(g)).normalized();
    return r;
  };
  {
    graspmap::server::RateScratch scratch;
    std::vector<double> ms;
    for (int i = 0; i < n; ++i) {
      const RateRequest r = fresh(rng);
      const auto t = Clock::now();
      graspmap::server::RateTargetPose(map, r, scratch);
      ms.push_back(Ms(Clock::now() - t));
    }
    std::printf("fresh gravity per request: p50 %.3f ms, p99 %.3f ms (%d requests; map in memory %zu bytes)\n", Quantile(ms, 0.5),
                Quantile(ms, 0.99), n, map.memory_bytes());
  }
  {
    // 4 clients with fresh directions at once: each request's latency.
    std::vector<std::vector<double>> per(4);
    std::vector<std::thread> clients;
    for (int k = 0; k < 4; ++k)
      clients.emplace_back([&, k] {
        std::mt19937_64 g(50 + static_cast<unsigned>(k));
        graspmap::server::RateScratch scratch;
        for (int i = 0; i < n / 4; ++i) {
          const RateRequest r = fresh(g);
          const auto t = Clock::now();
          graspmap::server::RateTargetPose(map, r, scratch);
          per[static_cast<std::size_t>(k)].push_back(Ms(Clock::now() - t));
        }
      });
    for (auto& t : clients) t.join();
    std::vector<double> all;
    for (const auto& v : per) all.insert(all.end(), v.begin(), v.end());
    std::printf("fresh gravity, 4 clients at once: p50 %.3f ms, p99 %.3f ms\n", Quantile(all, 0.5), Quantile(all, 0.99));
  }
  const auto alone = Ordinary(map, 2.0);
  std::atomic<bool> stop{false};
  std::vector<std::thread> loud;
  for (int k = 0; k < 4; ++k)
    loud.emplace_back([&, k] {
      std::mt19937_64 g(100 + static_cast<unsigned>(k));
      graspmap::server::RateScratch scratch;
      while (!stop) graspmap::server::RateTargetPose(map, fresh(g), scratch);
    });
  const auto busy = Ordinary(map, 2.0);
  stop = true;
  for (auto& t : loud) t.join();
  std::printf("ordinary requests alone: p50 %.3f ms, p99 %.3f ms (%zu)\n", Quantile(alone, 0.5), Quantile(alone, 0.99),
              alone.size());
  std::printf("ordinary requests beside 4 fresh-gravity clients: p50 %.3f ms, p99 %.3f ms (%zu)\n", Quantile(busy, 0.5),
              Quantile(busy, 0.99), busy.size());
  return 0;
}
