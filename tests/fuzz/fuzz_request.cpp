// RateTargetPose and GraspsNear requests of fuzzed numbers against a small served map,
// validated as the gRPC adapter validates them.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "../server/synthetic_map.h"
#include "fuzz_support.h"
#include "graspmap/core/error.h"
#include "graspmap/server/engine.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace graspmap;
  static const server::ServedMap map("fuzz", "synthetic.h5", server::SyntheticMap());
  constexpr std::size_t kNumbers = 27;
  double v[kNumbers] = {};
  std::memcpy(v, data, std::min(size, sizeof(v)));
  // The adapter refuses quaternions that are not unit (within 1e-6): so does this target.
  for (const int q : {3, 13, 20}) {
    const double n = std::sqrt(v[q] * v[q] + v[q + 1] * v[q + 1] + v[q + 2] * v[q + 2] + v[q + 3] * v[q + 3]);
    if (!(std::abs(n - 1.0) <= 1e-6)) return 0;
  }
  server::RateRequest r;
  r.X_WO.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
  r.X_WO.linear() = Eigen::Quaterniond(v[3], v[4], v[5], v[6]).toRotationMatrix();
  r.gravity_W = Eigen::Vector3d(v[7], v[8], v[9]);
  r.X_WE.translation() = Eigen::Vector3d(v[10], v[11], v[12]);
  r.X_WE.linear() = Eigen::Quaterniond(v[13], v[14], v[15], v[16]).toRotationMatrix();
  r.v_user_W = Eigen::Vector3d(v[17], v[18], v[19]);
  r.R_init_W = Eigen::Quaterniond(v[20], v[21], v[22], v[23]);
  r.weights = {v[24], v[25], v[26]};
  r.max_candidates = size > sizeof(v) ? data[sizeof(v)] % 50 : 0;
  server::RateScratch scratch;
  try {
    server::Validate(r);
    const server::RateResult result = server::RateTargetPose(map, r, scratch);
    (void)result.ranked.size();
    const server::NearResult near = server::GraspsNear(map, r, scratch);
    (void)near.ranked.size();
  } catch (const Error&) {
  }
  return 0;
}
