// A hand from fuzzed files: "SIDECAR\n====\nURDF", or a URDF alone with a fixed sidecar.
#include "fuzz_support.h"
#include "graspmap/core/error.h"
#include "graspmap/hands/hand_model.h"

namespace {
constexpr std::string_view kSidecar =
    "format = 1\nname = \"fuzz\"\nurdf = \"fuzz.urdf\"\npalm_link = \"palm\"\napproach_axis = [1, 0, 0]\n"
    "[[fingers]]\nname = \"f\"\ntip_link = \"tip\"\nsphere_center = [0, 0, 0]\nsphere_radius = 0.01\n"
    "pad_axis = [1, 0, 0]\npad_half_angle_deg = 90\n";
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace graspmap;
  const std::string_view text = fuzz::AsText(data, size);
  const auto split = text.find("\n====\n");
  const std::string_view sidecar = split == std::string_view::npos ? kSidecar : text.substr(0, split);
  const std::string_view urdf = split == std::string_view::npos ? text : text.substr(split + 6);
  fuzz::WriteScratch("fuzz.urdf", urdf);
  fuzz::WriteScratch("cube.obj", "v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n");
  const auto path = fuzz::WriteScratch("fuzz.toml", sidecar);
  try {
    const hands::HandModel m = hands::LoadHand(path);
    (void)m.num_dofs();
  } catch (const Error&) {
  }
  return 0;
}
