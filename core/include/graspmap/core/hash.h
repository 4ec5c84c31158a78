#pragma once
// Content hashes (XXH3-128) used to key caches and to tie results to their inputs.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

namespace graspmap {

class Hasher {
 public:
  Hasher();
  ~Hasher();
  Hasher(const Hasher&) = delete;
  Hasher& operator=(const Hasher&) = delete;

  void Update(const void* data, std::size_t size);
  void Update(std::string_view text) { Update(text.data(), text.size()); }
  template <typename T>
  void UpdateValue(const T& value) { Update(&value, sizeof(T)); }
  // Adds the file's bytes; throws Error naming the file when it cannot be read.
  void UpdateFile(const std::filesystem::path& path);
  // 32 lowercase hex digits.
  std::string HexDigest() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

std::string HashFileHex(const std::filesystem::path& path);

}  // namespace graspmap
