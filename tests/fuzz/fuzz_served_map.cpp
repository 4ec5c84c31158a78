// A served map built from fuzzed map data (issue 43, findings 5 and 6): a file's digest
// can be valid while its values are crafted, so the fuzzed bytes overwrite the numbers of
// a small map (grid, object, cylinder, CM, hand, grasp parameters, poses) after it was
// read; the data must pass the store's consistency check and the server's construction,
// or be refused with an Error, and a served map must rate requests in bounded work.
#include <algorithm>
#include <cstring>

#include "../server/synthetic_map.h"
#include "fuzz_support.h"
#include "graspmap/core/error.h"
#include "graspmap/server/engine.h"
#include "graspmap/store/map_file.h"

namespace {

// Reads doubles from the fuzz input in turn (0 once it runs out).
struct Numbers {
  const std::uint8_t* data;
  std::size_t size, at = 0;
  double Next() {
    double v = 0.0;
    if (at + sizeof v <= size) std::memcpy(&v, data + at, sizeof v);
    at += sizeof v;
    return v;
  }
  std::uint8_t Byte() { return at < size ? data[at++] : 0; }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace graspmap;
  store::MapData d = server::SyntheticMap();
  Numbers in{data, size};
  // Which fields to overwrite: one bit each.
  const std::uint8_t fields = in.Byte(), more = in.Byte();
  if (fields & 1) d.p_min = {in.Next(), in.Next(), in.Next()};
  if (fields & 2) d.resolution = d.attrs.resolution = in.Next();
  if (fields & 4) d.attrs.com_O = {in.Next(), in.Next(), in.Next()};
  if (fields & 8) d.object->cylinder = {Eigen::Vector3d(in.Next(), in.Next(), in.Next()), in.Next(), in.Next(), in.Next()};
  if (fields & 16)
    for (auto& v : d.object->vertices) v = static_cast<float>(in.Next());
  if (fields & 32) d.attrs.mu = in.Next();
  if (fields & 64) d.attrs.cone_edges = static_cast<int>(in.Byte());
  if (fields & 128)
    for (auto& w : d.max_weight) w = static_cast<float>(in.Next());
  if (more & 1)
    for (auto& e : d.epsilon) e = static_cast<float>(in.Next());
  if (more & 2) d.n = {static_cast<std::int32_t>(in.Byte()), static_cast<std::int32_t>(in.Byte()), static_cast<std::int32_t>(in.Byte())};
  if (more & 4)
    for (auto& q : d.orientations) q = static_cast<float>(in.Next());
  if (more & 8) d.attrs.approach_axis_P = std::array<double, 3>{in.Next(), in.Next(), in.Next()};
  try {
    store::CheckConsistent(d, "fuzz.h5");
    const server::ServedMap map("fuzz", "fuzz.h5", std::move(d));
    server::RateRequest r;
    r.X_WE.translation() = Eigen::Vector3d(0.0, 0.5, 0.0);
    r.v_user_W = Eigen::Vector3d(0.0, -0.1, 0.0);
    r.max_candidates = 5;
    server::RateScratch scratch;
    (void)server::RateTargetPose(map, r, scratch).ranked.size();
    r.gravity_W = Eigen::Vector3d(in.Next(), in.Next(), -1.0);
    server::Validate(r);
    (void)server::GraspsNear(map, r, scratch).ranked.size();
  } catch (const Error&) {
  }
  return 0;
}
