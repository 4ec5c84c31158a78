#pragma once
// Running a helper program in a child process: for work that may crash or hang on hostile
// input (reading a replaced map file), so that it cannot take the caller down.
#include <string>
#include <vector>

namespace graspmap {

struct ProcessResult {
  int exit_code = -1;    // when it exited normally
  int signal = 0;        // when a signal ended it (SIGSEGV, or SIGKILL after the timeout)
  bool timed_out = false;
  std::string output;    // stdout and stderr together, at most kMaxProcessOutput bytes kept
  bool ok() const { return signal == 0 && !timed_out && exit_code == 0; }
};
inline constexpr std::size_t kMaxProcessOutput = 64 * 1024;

// Runs argv[0] (a path, not searched in PATH) with argv, stdin from /dev/null, and waits
// up to timeout_seconds before killing it. Throws Error only when it cannot be started.
ProcessResult RunProcess(const std::vector<std::string>& argv, double timeout_seconds);

// Kills every child RunProcess is waiting for (SIGKILL). Async-signal-safe: for a signal
// handler that ends the caller, so that no child outlives it.
void KillRunningChildren();

// Bytes this process may still allocate, as far as the system says: the least of the
// memory available now (/proc/meminfo MemAvailable), the cgroup's limit less its usage
// (cgroup v2 memory.max) and the address-space and data limits (RLIMIT_AS, RLIMIT_DATA).
// For refusing work up front whose estimated memory exceeds it, instead of ending in
// bad_alloc after minutes. Infinity when nothing says.
double UsableMemoryBytes();

// "exit code 1", "signal 11 (Segmentation fault)", "no answer within 60 s (killed)".
std::string DescribeEnd(const ProcessResult& r, double timeout_seconds);

}  // namespace graspmap
