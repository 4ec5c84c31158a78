#pragma once
// Fuzz targets (issue 22): each defines LLVMFuzzerTestOneInput. Built with clang and
// -DGRASPMAP_FUZZ=ON they link libFuzzer; otherwise replay_main.cpp runs them over their
// corpus and regression inputs (tests/fuzz/corpus/TARGET), which ctest does on every build.
// The contract under test: any input gives a result or a graspmap::Error, never a crash,
// a hang or another exception.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

namespace graspmap::fuzz {

// A directory of this process's own for files the loaders read by path.
inline const std::filesystem::path& ScratchDir() {
  static const std::filesystem::path dir = [] {
    auto d = std::filesystem::temp_directory_path() / ("graspmap_fuzz_" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

inline std::filesystem::path WriteScratch(const std::string& name, std::string_view bytes) {
  const auto path = ScratchDir() / name;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return path;
}

inline std::string_view AsText(const std::uint8_t* data, std::size_t size) {
  return std::string_view(reinterpret_cast<const char*>(data), size);
}

}  // namespace graspmap::fuzz
