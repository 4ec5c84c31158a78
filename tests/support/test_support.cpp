#include "test_support.h"

#include <fstream>
#include <sstream>

#include "graspmap/core/error.h"

namespace graspmap::test {

std::filesystem::path FreshDir(const std::string& name) {
  const auto dir = std::filesystem::path(GRASPMAP_TEST_TMP) / name;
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
