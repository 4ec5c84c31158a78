// `graspmap quality` on fuzzed contacts JSON (force closure, hull, ray shooting, LP).
#include "cli/commands.h"
#include "fuzz_support.h"
#include "graspmap/core/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace graspmap;
  try {
    const nlohmann::json out = cli::EvaluateQuality(std::string(fuzz::AsText(data, size)), "contacts.json");
    (void)out.size();
  } catch (const Error&) {
  }
  return 0;
}
