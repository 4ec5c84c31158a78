#include "test_support.h"

#include <unistd.h>

#include <fstream>
#include <sstream>

#include "graspmap/core/error.h"

namespace graspmap::test {

std::filesystem::path FreshDir(const std::string& name) {
  // One directory per process: ctest runs each test as its own process, two at a time,
  // and two tests of one suite share names (the physics gripper's wiped the other's).
  const auto dir = std::filesystem::path(GRASPMAP_TEST_TMP) / (name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

void WriteFile(const std::filesystem::path& path, const std::string& text) {
  std::filesystem::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
}

std::string ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const graspmap::Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace graspmap::test
