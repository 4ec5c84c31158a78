#include "graspmap/core/hash.h"

#include <array>
#include <fstream>

#include <fmt/format.h>
#include <openssl/evp.h>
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

struct Sha256::State {
  EVP_MD_CTX* ctx = nullptr;
};

Sha256::Sha256() : state_(std::make_unique<State>()) {
  state_->ctx = EVP_MD_CTX_new();
  if (state_->ctx == nullptr || EVP_DigestInit_ex(state_->ctx, EVP_sha256(), nullptr) != 1) throw std::bad_alloc();
}

Sha256::~Sha256() { EVP_MD_CTX_free(state_->ctx); }

void Sha256::Update(const void* data, std::size_t size) { EVP_DigestUpdate(state_->ctx, data, size); }

void Sha256::UpdateFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail("{}: cannot open for hashing", path.string());
  std::array<char, 1 << 16> buf;
  while (in) {
    in.read(buf.data(), buf.size());
    if (in.gcount() > 0) Update(buf.data(), static_cast<std::size_t>(in.gcount()));
  }
  if (in.bad()) Fail("{}: read error while hashing", path.string());
}

std::string Sha256::HexDigest() {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_DigestFinal_ex(state_->ctx, md, &len);
  std::string out;
  for (unsigned int i = 0; i < len; ++i) out += fmt::format("{:02x}", md[i]);
  return out;
}

std::string Sha256FileHex(const std::filesystem::path& path) {
  Sha256 h;
  h.UpdateFile(path);
  return h.HexDigest();
}

std::string Sha256FilesHex(const std::vector<std::pair<std::string, std::filesystem::path>>& named_files) {
  Sha256 h;
  for (const auto& [name, path] : named_files) {
    h.Update(name);
    h.Update(std::string_view("\0", 1));
    h.Update(Sha256FileHex(path));
    h.Update("\n");
  }
  return h.HexDigest();
}

}  // namespace graspmap
