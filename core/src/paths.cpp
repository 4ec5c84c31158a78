#include "graspmap/core/paths.h"

#include <dlfcn.h>

#include <cstdlib>
#include <vector>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "graspmap/core/error.h"
#include "graspmap_git.h"  // generated at build time

namespace graspmap {
namespace {

std::filesystem::path ExecutableDir() { return ExecutablePath().parent_path(); }

// The directory of this library (libgraspmap_core.so): for programs that are not ours, such
// as python3 importing the graspmap module, <lib>/../share/graspmap is the installed data.
std::filesystem::path LibraryDir() {
  Dl_info info{};
  if (dladdr(reinterpret_cast<void*>(&LibraryDir), &info) == 0 || info.dli_fname == nullptr) return {};
  std::error_code ec;
  const auto path = std::filesystem::canonical(info.dli_fname, ec);
  return ec ? std::filesystem::path() : path.parent_path();
}

}  // namespace

std::filesystem::path ExecutablePath() {
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::filesystem::path() : exe;
}

std::filesystem::path BundledDataDir(std::string_view kind) {
  std::vector<std::filesystem::path> tried;
  if (const char* env = std::getenv("GRASPMAP_DATA_DIR"); env != nullptr && *env != '\0') {
    tried.push_back(std::filesystem::path(env) / kind);
  }
  if (const auto exe_dir = ExecutableDir(); !exe_dir.empty()) {
    tried.push_back(exe_dir / ".." / "share" / "graspmap" / kind);
  }
  if (const auto lib_dir = LibraryDir(); !lib_dir.empty()) {
    tried.push_back(lib_dir / ".." / "share" / "graspmap" / kind);
  }
  tried.push_back(std::filesystem::path(GRASPMAP_SOURCE_DIR) / kind / "data");
  std::vector<std::string> names;
  for (const auto& dir : tried) {
    std::error_code ec;
    if (std::filesystem::is_directory(dir, ec)) return std::filesystem::weakly_canonical(dir);
    names.push_back(dir.string());
  }
  Fail("bundled {} data not found; tried {} (set GRASPMAP_DATA_DIR)", kind, fmt::join(names, ", "));
}

std::filesystem::path CacheDir() {
  std::filesystem::path dir;
  if (const char* env = std::getenv("GRASPMAP_CACHE_DIR"); env != nullptr && *env != '\0') {
    dir = env;
  } else if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg != nullptr && *xdg != '\0') {
    dir = std::filesystem::path(xdg) / "graspmap";
  } else if (const char* home = std::getenv("HOME"); home != nullptr && *home != '\0') {
    dir = std::filesystem::path(home) / ".cache" / "graspmap";
  } else {
    dir = std::filesystem::temp_directory_path() / "graspmap-cache";
  }
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) Fail("{}: cannot create cache directory: {}", dir.string(), ec.message());
  return dir;
}

std::string Version() { return GRASPMAP_VERSION; }
std::string GitCommit() { return GRASPMAP_GIT_COMMIT; }

}  // namespace graspmap
