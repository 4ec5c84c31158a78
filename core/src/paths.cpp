#include "graspmap/core/paths.h"

#include <dlfcn.h>
#include <sys/stat.h>
#include <unistd.h>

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
    // A per-user directory under the shared temp directory (issue 43, finding 12): one
    // name for everyone let any user plant cache files for all.
    dir = std::filesystem::temp_directory_path() / fmt::format("graspmap-cache-{}", static_cast<unsigned long>(::geteuid()));
  }
  std::error_code ec;
  const bool existed = std::filesystem::is_directory(dir, ec);
  std::filesystem::create_directories(dir, ec);
  if (ec) Fail("{}: cannot create cache directory: {}", dir.string(), ec.message());
  if (!existed) ::chmod(dir.c_str(), 0700);  // ours alone
  // Caches are code-like input (a crafted one can crash a reader or mislead a plan): the
  // directory must be ours and writable by no one else.
  struct ::stat st {};
  Require(::lstat(dir.c_str(), &st) == 0 && S_ISDIR(st.st_mode), "{}: the cache directory is not a directory (a symlink?)",
          dir.string());
  Require(st.st_uid == ::geteuid(), "{}: the cache directory belongs to user {}, not to you ({}); set GRASPMAP_CACHE_DIR to "
          "a directory of your own", dir.string(), static_cast<unsigned long>(st.st_uid), static_cast<unsigned long>(::geteuid()));
  Require((st.st_mode & (S_IWGRP | S_IWOTH)) == 0, "{}: the cache directory is writable by {} (mode {:o}); others could "
          "plant cache files: chmod go-w it, or set GRASPMAP_CACHE_DIR to a directory of your own", dir.string(),
          (st.st_mode & S_IWOTH) ? "everyone" : "its group", st.st_mode & 07777);
  return dir;
}

std::string Version() { return GRASPMAP_VERSION; }
std::string GitCommit() { return GRASPMAP_GIT_COMMIT; }

}  // namespace graspmap
