// A job file or job list of fuzzed TOML.
#include "fuzz_support.h"
#include "graspmap/core/error.h"
#include "graspmap/jobs/job.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace graspmap;
  try {
    const auto jobs = jobs::ParseJobListText(std::string(fuzz::AsText(data, size)), fuzz::ScratchDir() / "job.toml");
    (void)jobs.size();
  } catch (const Error&) {
  }
  return 0;
}
