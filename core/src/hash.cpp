#include "graspmap/core/hash.h"

#include <array>
#include <fstream>

#include <fmt/format.h>
#include <xxhash.h>

#include "graspmap/core/error.h"

namespace graspmap {

struct Hasher::State {
  XXH3_state_t* xxh = nullptr;
};

Hasher::Hasher() : state_(std::make_unique<State>()) {
  state_->xxh = XXH3_createState();
  if (state_->xxh == nullptr) throw std::bad_alloc();
  XXH3_128bits_reset(state_->xxh);
}

Hasher::~Hasher() { XXH3_freeState(state_->xxh); }

void Hasher::Update(const void* data, std::size_t size) {
  XXH3_128bits_update(state_->xxh, data, size);
}

void Hasher::UpdateFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail("{}: cannot open file for hashing", path.string());
  std::array<char, 1 << 16> buffer{};
  while (in) {
    in.read(buffer.data(), buffer.size());
    Update(buffer.data(), static_cast<std::size_t>(in.gcount()));
  }
  if (in.bad()) Fail("{}: read error while hashing", path.string());
}

std::string Hasher::HexDigest() const {
  const XXH128_hash_t h = XXH3_128bits_digest(state_->xxh);
  return fmt::format("{:016x}{:016x}", h.high64, h.low64);
}

std::string HashFileHex(const std::filesystem::path& path) {
  Hasher hasher;
  hasher.UpdateFile(path);
  return hasher.HexDigest();
}

}  // namespace graspmap
