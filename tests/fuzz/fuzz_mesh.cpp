// A mesh file of fuzzed bytes; the first byte picks the format (PLY, OBJ, STL, OFF).
#include "fuzz_support.h"
#include "graspmap/core/error.h"
#include "graspmap/core/mesh.h"
#include "graspmap/core/mesh_file.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace graspmap;
  if (size == 0) return 0;
  static constexpr const char* kExtensions[] = {".ply", ".obj", ".stl", ".off"};
  const auto path = fuzz::WriteScratch(std::string("mesh") + kExtensions[data[0] % 4], fuzz::AsText(data + 1, size - 1));
  try {
    const TriangleMesh mesh = LoadMeshFile(path);
    (void)mesh.triangles.size();
  } catch (const Error&) {
  }
  return 0;
}
