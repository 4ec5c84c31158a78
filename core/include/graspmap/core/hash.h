#pragma once
// Content hashes (XXH3-128) used to key caches and to tie results to their inputs.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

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

// SHA-256 (OpenSSL), 64 lowercase hex digits: for the map file's provenance, where a
// standard digest that anyone can recompute matters more than speed.
class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void Update(const void* data, std::size_t size);
  void Update(std::string_view text) { Update(text.data(), text.size()); }
  void UpdateFile(const std::filesystem::path& path);  // throws Error naming the file
  std::string HexDigest();  // finishes; Update may not be called after

 private:
  struct State;
  std::unique_ptr<State> state_;
};
std::string Sha256FileHex(const std::filesystem::path& path);
// Of several files: SHA-256 over "name\0<sha256 hex of the file>\n" per file, in the
// given order (names as given, so the digest does not depend on where the files live).
std::string Sha256FilesHex(const std::vector<std::pair<std::string, std::filesystem::path>>& named_files);

}  // namespace graspmap
