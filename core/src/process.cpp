#include "graspmap/core/process.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>

#include <fmt/format.h>

#include "graspmap/core/error.h"

extern char** environ;

namespace graspmap {
namespace {

// The children RunProcess waits for, for KillRunningChildren (0: a free slot). Lock-free
// atomics, so that a signal handler may read them.
constexpr int kChildSlots = 64;
std::atomic<pid_t> g_children[kChildSlots];
static_assert(std::atomic<pid_t>::is_always_lock_free);

// Holds the child's pid in a slot for its lifetime.
class ChildSlot {
 public:
  explicit ChildSlot(pid_t pid) {
    for (auto& slot : g_children) {
      pid_t free = 0;
      if (slot.compare_exchange_strong(free, pid)) {
        slot_ = &slot;
        return;
      }
    }
  }
  ~ChildSlot() {
    if (slot_) slot_->store(0);
  }
  ChildSlot(const ChildSlot&) = delete;
  ChildSlot& operator=(const ChildSlot&) = delete;

 private:
  std::atomic<pid_t>* slot_ = nullptr;
};

}  // namespace

void KillRunningChildren() {
  for (auto& slot : g_children) {
    const pid_t pid = slot.load();
    if (pid > 0) ::kill(pid, SIGKILL);
  }
}

ProcessResult RunProcess(const std::vector<std::string>& argv, double timeout_seconds) {
  Require(!argv.empty(), "RunProcess: no program given");
  int pipe_fd[2];
  Require(::pipe2(pipe_fd, O_CLOEXEC) == 0, "{}: cannot create a pipe: {}", argv[0], std::strerror(errno));
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_adddup2(&actions, pipe_fd[1], 1);
  posix_spawn_file_actions_adddup2(&actions, pipe_fd[1], 2);
  // The child gets default signal handling and an empty mask (a server blocks SIGHUP and
  // SIGTERM in every thread to sigwait for them).
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t none, all;
  sigemptyset(&none);
  sigfillset(&all);
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setsigdefault(&attr, &all);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = -1;
  const int spawned = ::posix_spawn(&pid, argv[0].c_str(), &actions, &attr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attr);
  ::close(pipe_fd[1]);
  if (spawned != 0) {
    ::close(pipe_fd[0]);
    Fail("{}: cannot start: {}", argv[0], std::strerror(spawned));
  }
  const ChildSlot slot(pid);
  ProcessResult r;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_seconds);
  char buffer[4096];
  while (true) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()).count();
    if (left <= 0) {
      r.timed_out = true;
      ::kill(pid, SIGKILL);
      break;
    }
    pollfd p{pipe_fd[0], POLLIN, 0};
    const int n = ::poll(&p, 1, static_cast<int>(std::min<long long>(left, 1000)));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) continue;
    const ssize_t got = ::read(pipe_fd[0], buffer, sizeof(buffer));
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) break;  // every writer closed: the child ended (or closed its output)
    if (r.output.size() < kMaxProcessOutput)
      r.output.append(buffer, std::min<std::size_t>(static_cast<std::size_t>(got), kMaxProcessOutput - r.output.size()));
  }
  ::close(pipe_fd[0]);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (WIFEXITED(status)) r.exit_code = WEXITSTATUS(status);
  if (WIFSIGNALED(status)) r.signal = WTERMSIG(status);
  return r;
}

double UsableMemoryBytes() {
  double usable = std::numeric_limits<double>::infinity();
  auto read_number = [](const char* file, const char* key) -> double {
    std::ifstream in(file);
    std::string word;
    if (key == nullptr) {  // the file holds one number (or "max")
      if (!(in >> word) || word == "max") return std::numeric_limits<double>::infinity();
      return std::strtod(word.c_str(), nullptr);
    }
    std::string line;
    while (std::getline(in, line))
      if (line.rfind(key, 0) == 0) return 1024.0 * std::strtod(line.c_str() + std::strlen(key), nullptr);  // kB
    return std::numeric_limits<double>::infinity();
  };
  usable = std::min(usable, read_number("/proc/meminfo", "MemAvailable:"));
  const double limit = read_number("/sys/fs/cgroup/memory.max", nullptr);
  if (std::isfinite(limit)) {
    const double used = read_number("/sys/fs/cgroup/memory.current", nullptr);
    usable = std::min(usable, std::isfinite(used) ? std::max(0.0, limit - used) : limit);
  }
  for (const int resource : {RLIMIT_AS, RLIMIT_DATA}) {
    rlimit r{};
    if (::getrlimit(resource, &r) == 0 && r.rlim_cur != RLIM_INFINITY) usable = std::min(usable, static_cast<double>(r.rlim_cur));
  }
  return usable;
}

std::string DescribeEnd(const ProcessResult& r, double timeout_seconds) {
  if (r.timed_out) return fmt::format("no answer within {} s (killed)", timeout_seconds);
  if (r.signal != 0) return fmt::format("signal {} ({})", r.signal, ::strsignal(r.signal));
  return fmt::format("exit code {}", r.exit_code);
}

}  // namespace graspmap
