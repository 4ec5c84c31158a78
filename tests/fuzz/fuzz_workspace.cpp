// A workspace cache whose content is fuzzed behind a valid header and a valid closing
// checksum: the checksum is no signature (issue 43, findings 1 and 12), so the structure
// checks alone must refuse a crafted file. Each accepted workspace is then used as the
// planner uses it (cells, poses, tip-field distances).
// The seed is the content of the bundled gripper's 1 cm workspace, built at start;
// GRASPMAP_FUZZ_WRITE_SEED=FILE writes it to FILE for the corpus.
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "fuzz_support.h"
#include "graspmap/core/error.h"
#include "graspmap/core/hash.h"
#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/workspace.h"

namespace {

using namespace graspmap;

constexpr std::size_t kDigestChars = 32;  // the file's closing XXH3-128, hex

// The closing checksum: of the header and of the content's digest (hands/README.md).
std::string Digest(std::string_view header, std::string_view content) {
  Hasher c;
  c.Update(content.data(), content.size());
  Hasher h;
  h.Update(header.data(), header.size());
  h.Update(c.HexDigest());
  return h.HexDigest();
}

struct Seed {
  std::string header, content;
};

const Seed& TheSeed() {
  static const Seed seed = [] {
    const hands::HandModel hand = hands::LoadHand(hands::ResolveHandPath("franka_hand_like"));
    hands::WorkspaceParams p;
    p.resolution = 0.01;
    const auto file = fuzz::ScratchDir() / "seed.gmws";
    hands::SaveWorkspace(hands::BuildWorkspace(hand, p), file);
    std::ifstream in(file, std::ios::binary);
    std::stringstream text;
    text << in.rdbuf();
    const std::string bytes = text.str();
    const std::string_view closing(bytes.data() + bytes.size() - kDigestChars, kDigestChars);
    std::size_t header = 8;
    while (header + kDigestChars < bytes.size() &&
           Digest(std::string_view(bytes).substr(0, header),
                  std::string_view(bytes).substr(header, bytes.size() - header - kDigestChars)) != closing)
      ++header;
    Require(header + kDigestChars < bytes.size(), "fuzz_workspace: the seed's header was not found");
    Seed s{bytes.substr(0, header), bytes.substr(header, bytes.size() - header - kDigestChars)};
    if (const char* out = std::getenv("GRASPMAP_FUZZ_WRITE_SEED")) std::ofstream(out, std::ios::binary) << s.content;
    return s;
  }();
  return seed;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const Seed& seed = TheSeed();
  const std::string_view content = fuzz::AsText(data, size);
  std::string file = seed.header;
  file.append(content);
  file += Digest(seed.header, content);
  const auto path = fuzz::WriteScratch("workspace.gmws", file);
  try {
    const hands::HandWorkspace ws = hands::LoadWorkspace(path);
    for (const auto& f : ws.fingers) {
      const int cells = f.num_reachable();
      for (int cell = 0; cell < cells && cell < 64; ++cell) {
        (void)f.CellCenter(cell);
        for (int j = 0; j < f.NumPoses(cell) && j < 4; ++j) (void)f.PoseQ(cell, j);
      }
      (void)f.FindCell(Eigen::Vector3d(0.05, 0.0, 0.1));
    }
    for (const auto& t : ws.tip_fields)
      for (const double x : {-0.02, 0.0, 0.01}) (void)t.Distance(Eigen::Vector3d(x, 0.003, -0.004));
  } catch (const Error&) {
  }
  return 0;
}
