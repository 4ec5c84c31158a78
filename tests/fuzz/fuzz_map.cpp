// A map file of fuzzed bytes (the corpus holds a real small map to mutate).
#include "fuzz_support.h"
#include "graspmap/core/error.h"
#include "graspmap/store/map_file.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace graspmap;
  const auto path = fuzz::WriteScratch("map.h5", fuzz::AsText(data, size));
  try {
    store::ReadOptions options;
    options.allow_shard = true;
    options.max_bytes = std::size_t{256} << 20;
    const store::MapData m = store::ReadMap(path, options);
    (void)m.num_poses();
  } catch (const Error&) {
  }
  return 0;
}
