// Workspace cache files: little-endian binary, one file per hand and parameter set,
// written atomically (temp file + rename) and closed by an XXH3-128 of its contents.
#include <cmath>
#include <cctype>
#include <cstring>
#include <fstream>
#include <sstream>
#include <type_traits>

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>

#include <fmt/format.h>

#include "graspmap/core/atomic_file.h"
#include "graspmap/core/error.h"
#include "graspmap/core/hash.h"
#include "graspmap/hands/workspace.h"

namespace graspmap::hands {
namespace {

constexpr char kMagic[8] = {'G', 'M', 'W', 'S', 'P', 'A', 'C', 'E'};
// 3: compact finger workspaces (brick bits, packed poses, refined configurations), the
// checksum over the header and the content digest. 4: arrays start at multiples of
// kArrayAlign in the file, so that a mapped file is used in place.
constexpr std::uint32_t kFormatVersion = 4;
constexpr std::size_t kDigestChars = 32;
constexpr std::size_t kArrayAlign = 16;
constexpr std::size_t PadTo(std::size_t offset) { return (kArrayAlign - offset % kArrayAlign) % kArrayAlign; }

class Writer {
 public:
  template <typename T>
  void Pod(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    out_.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  template <typename T>
  void Pod(const Eigen::Matrix<T, 3, 1>& v) {
    for (int i = 0; i < 3; ++i) Pod<T>(v[i]);
  }
  void String(const std::string& s) {
    Pod<std::uint64_t>(s.size());
    out_.append(s);
  }
  // Count, zero padding to the next multiple of kArrayAlign (file offsets), entries.
  template <typename Array>
  void Vector(const Array& v) {
    using T = std::remove_cvref_t<decltype(*v.data())>;
    static_assert(std::is_trivially_copyable_v<T> && alignof(T) <= kArrayAlign);
    Pod<std::uint64_t>(v.size());
    out_.append(PadTo(out_.size()), '\0');
    out_.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
  }
  std::string& data() { return out_; }

 private:
  std::string out_;
};

class Reader {
 public:
  // data starts at file offset `offset`; owner keeps its storage alive for the arrays
  // that view it.
  Reader(std::string_view data, std::string file, std::size_t offset = 0, std::shared_ptr<const void> owner = {})
      : data_(data), file_(std::move(file)), offset_(offset), owner_(std::move(owner)) {}
  template <typename T>
  T Pod(const char* what) {
    T v;
    Need(sizeof(T), what);
    std::memcpy(&v, data_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  template <typename V>
  V Vec3(const char* what) {
    V v;
    for (int i = 0; i < 3; ++i) v[i] = Pod<typename V::Scalar>(what);
    return v;
  }
  std::string String(const char* what) {
    const auto n = Pod<std::uint64_t>(what);
    Need(n, what);
    std::string s(data_.substr(pos_, n));
    pos_ += n;
    return s;
  }
  // An array written by Writer::Vector: a view of the file's bytes where they are aligned
  // (a mapped file), else a copy.
  template <typename T>
  SharedArray<T> Array(const char* what) {
    const auto n = Pod<std::uint64_t>(what);
    Need(PadTo(offset_ + pos_), what);
    pos_ += PadTo(offset_ + pos_);
    if (n > (data_.size() - pos_) / sizeof(T)) Corrupt(fmt::format("{} claims {} entries, more than the file holds", what, n));
    const char* p = data_.data() + pos_;
    pos_ += n * sizeof(T);
    if (n == 0) return {};
    if (owner_ && reinterpret_cast<std::uintptr_t>(p) % alignof(T) == 0)
      return SharedArray<T>(owner_, reinterpret_cast<const T*>(p), n);
    std::vector<T> v(n);
    std::memcpy(v.data(), p, n * sizeof(T));
    return SharedArray<T>(std::move(v));
  }
  [[noreturn]] void Corrupt(const std::string& why) const {
    Fail("{}: unreadable workspace cache: {}; delete it or rerun with --rebuild", file_, why);
  }
  std::size_t remaining() const { return data_.size() - pos_; }

 private:
  void Need(std::size_t n, const char* what) const {
    if (n > data_.size() - pos_) Corrupt(fmt::format("truncated while reading {}", what));
  }
  std::string_view data_;
  std::string file_;
  std::size_t offset_ = 0;
  std::shared_ptr<const void> owner_;
  std::size_t pos_ = 0;
};

void WriteParams(Writer& w, const WorkspaceParams& p) {
  w.Pod(p.resolution);
  w.Pod(p.convergence_tolerance);
  w.Pod(p.initial_samples);
  w.Pod(p.max_samples);
  w.Pod(p.fixed_samples);
  w.Pod(p.max_poses_per_voxel);
  w.Pod(p.pose_merge_angle_deg);
  w.Pod(p.max_refine_rounds);
  w.Pod(p.distance_field_resolution);
  w.Pod(p.distance_field_margin);
}

WorkspaceParams ReadParams(Reader& r) {
  WorkspaceParams p;
  p.resolution = r.Pod<double>("params");
  p.convergence_tolerance = r.Pod<double>("params");
  p.initial_samples = r.Pod<std::uint64_t>("params");
  p.max_samples = r.Pod<std::uint64_t>("params");
  p.fixed_samples = r.Pod<std::uint64_t>("params");
  p.max_poses_per_voxel = r.Pod<int>("params");
  p.pose_merge_angle_deg = r.Pod<double>("params");
  p.max_refine_rounds = r.Pod<int>("params");
  p.distance_field_resolution = r.Pod<double>("params");
  p.distance_field_margin = r.Pod<double>("params");
  return p;
}

std::string ParamsKey(const WorkspaceParams& params) {
  Writer w;
  WriteParams(w, params);
  return w.data();
}

}  // namespace

class WorkspaceIo {
 public:
  // The file's bytes; *content_begin: where the content the digest covers starts (after
  // the build time, which differs between identical builds).
  static std::string Serialize(const HandWorkspace& ws, std::size_t* content_begin) {
    Writer w;
    w.data().append(kMagic, sizeof(kMagic));
    w.Pod(kFormatVersion);
    w.String(ws.hand_name);
    w.String(ws.hand_hash);
    WriteParams(w, ws.params);
    w.Pod(ws.build_seconds);
    *content_begin = w.data().size();
    w.Pod<std::uint32_t>(static_cast<std::uint32_t>(ws.fingers.size()));
    for (const auto& f : ws.fingers) {
      w.Pod(f.resolution_);
      w.Pod(f.min_index_);
      w.Pod(f.dims_);
      w.Pod(f.dofs_);
      w.Pod(f.lower_);
      w.Pod(f.range_);
      w.Pod(f.alpha_);
      w.Pod(f.samples);
      w.Pod(f.rounds);
      w.Pod(f.refine_rounds);
      w.Pod(f.refine_samples);
      w.Pod(f.last_round_growth);
      w.Pod<std::uint8_t>(f.converged ? 1 : 0);
      w.Vector(f.words_);
      w.Vector(f.pose_begin_);
      w.Vector(f.poses_);
      w.Vector(f.refined_q_);
    }
    for (const auto& d : ws.tip_fields) {
      w.Pod(d.origin_T_);
      w.Pod(d.dims_);
      w.Pod(d.resolution_);
      w.Pod(d.sphere_center_T_);
      w.Pod(d.sphere_radius_);
      w.Vector(d.values_);
    }
    w.data().append(FileDigest(w.data(), *content_begin));
    return std::move(w.data());
  }

  // The file's closing checksum: XXH3-128 of the header bytes and the content digest, so
  // that a load hashes the content once and still covers every byte.
  static std::string FileDigest(std::string_view data_without_digest, std::size_t content_begin) {
    Hasher c;
    c.Update(data_without_digest.data() + content_begin, data_without_digest.size() - content_begin);
    Hasher h;
    h.Update(data_without_digest.data(), content_begin);
    h.Update(c.HexDigest());
    return h.HexDigest();
  }

  static std::string ContentDigest(std::string_view data, std::size_t content_begin) {
    Hasher h;
    h.Update(data.data() + content_begin, data.size() - content_begin - kDigestChars);
    return h.HexDigest();
  }

  // data: the whole file, kept alive by owner (the arrays view it in place when it is
  // set and aligned).
  static HandWorkspace Deserialize(std::string_view data, std::shared_ptr<const void> owner, const std::string& file) {
    Reader r(data, file);
    if (data.size() < sizeof(kMagic) + kDigestChars || std::memcmp(data.data(), kMagic, sizeof(kMagic)) != 0) {
      r.Corrupt("not a graspmap workspace file (bad magic)");
    }
    const std::string_view body = data.substr(sizeof(kMagic), data.size() - sizeof(kMagic) - kDigestChars);
    Reader b(body, file, sizeof(kMagic), std::move(owner));
    const auto version = b.Pod<std::uint32_t>("format version");
    if (version != kFormatVersion) b.Corrupt(fmt::format("format version {} (this graspmap reads {})", version, kFormatVersion));
    HandWorkspace ws;
    ws.hand_name = b.String("hand name");
    ws.hand_hash = b.String("hand hash");
    ws.params = ReadParams(b);
    ws.build_seconds = b.Pod<double>("build time");
    const std::size_t content_begin = data.size() - kDigestChars - b.remaining();
    // The header was read with bounds checks only; nothing else is read before the checksum.
    const std::string digest = ContentDigest(data, content_begin);
    {
      Hasher h;
      h.Update(data.data(), content_begin);
      h.Update(digest);
      if (h.HexDigest() != data.substr(data.size() - kDigestChars)) b.Corrupt("checksum mismatch (truncated or modified)");
    }
    const auto nf = b.Pod<std::uint32_t>("finger count");
    if (nf > 64) b.Corrupt(fmt::format("finger count {}", nf));
    for (std::uint32_t i = 0; i < nf; ++i) {
      FingerWorkspace f;
      f.resolution_ = b.Pod<double>("finger grid");
      f.min_index_ = b.Vec3<Eigen::Vector3i>("finger grid");
      f.dims_ = b.Vec3<Eigen::Vector3i>("finger grid");
      f.dofs_ = b.Pod<int>("finger dofs");
      f.lower_ = b.Pod<std::array<double, kMaxFingerDofs>>("finger joint box");
      f.range_ = b.Pod<std::array<double, kMaxFingerDofs>>("finger joint box");
      f.alpha_ = b.Pod<std::array<double, kMaxFingerDofs>>("finger sequence");
      f.samples = b.Pod<std::uint64_t>("finger stats");
      f.rounds = b.Pod<int>("finger stats");
      f.refine_rounds = b.Pod<int>("finger stats");
      f.refine_samples = b.Pod<std::uint64_t>("finger stats");
      f.last_round_growth = b.Pod<double>("finger stats");
      f.converged = b.Pod<std::uint8_t>("finger stats") != 0;
      f.words_ = b.Array<FingerWorkspace::Word>("voxel bricks");
      f.pose_begin_ = b.Array<std::uint32_t>("pose offsets");
      f.poses_ = b.Array<PackedPose>("poses");
      f.refined_q_ = b.Array<float>("refined configurations");
      f.bricks_ = (f.dims_.array().max(0) + 3) / 4;
      Check(f, i, b);
      ws.fingers.push_back(std::move(f));
    }
    for (std::uint32_t i = 0; i < nf; ++i) {
      TipDistanceField d;
      d.origin_T_ = b.Vec3<Eigen::Vector3d>("tip field");
      d.dims_ = b.Vec3<Eigen::Vector3i>("tip field");
      d.resolution_ = b.Pod<double>("tip field");
      d.sphere_center_T_ = b.Vec3<Eigen::Vector3d>("tip field");
      d.sphere_radius_ = b.Pod<double>("tip field");
      d.values_ = b.Array<float>("tip field values");
      if (!GridInBounds(d.dims_) || !(d.resolution_ > 0.0 && std::isfinite(d.resolution_)) || !d.origin_T_.allFinite())
        b.Corrupt(fmt::format("tip field {} grid {} x {} x {} at {} m is out of bounds", i, d.dims_.x(), d.dims_.y(), d.dims_.z(),
                              d.resolution_));
      if (static_cast<std::int64_t>(d.values_.size()) != d.dims_.cast<std::int64_t>().prod())
        b.Corrupt(fmt::format("tip field {} is inconsistent", i));
      ws.tip_fields.push_back(std::move(d));
    }
    if (b.remaining() != 0) b.Corrupt("trailing bytes");
    ws.digest = digest;
    return ws;
  }

  // A grid's dimensions: each 0..2^20 (a kilometre at 1 mm), so that their product, at
  // most 2^34 cells, cannot wrap in 64 bits.
  static bool GridInBounds(const Eigen::Vector3i& dims) {
    constexpr int kMaxAxis = 1 << 20;
    constexpr std::int64_t kMaxCells = std::int64_t{1} << 34;
    if ((dims.array() < 0).any() || (dims.array() > kMaxAxis).any()) return false;
    return dims.cast<std::int64_t>().prod() <= kMaxCells;
  }

  // Structure checks (a file with a valid checksum may still be written by a buggy or
  // hostile program): every index a lookup follows stays inside its array.
  static void Check(const FingerWorkspace& f, std::uint32_t i, Reader& b) {
    auto bad = [&](std::string_view what) { b.Corrupt(fmt::format("finger {} {}", i, what)); };
    if (!(f.resolution_ > 0.0 && std::isfinite(f.resolution_)) || !GridInBounds(f.dims_)) bad("grid is inconsistent");
    if (f.dofs_ < 1 || f.dofs_ > kMaxFingerDofs) bad(fmt::format("has {} joints", f.dofs_));
    const Eigen::Vector3i bricks = (f.dims_.array() + 3) / 4;
    if (static_cast<std::int64_t>(f.words_.size()) != bricks.cast<std::int64_t>().prod()) bad("voxel bricks do not match the grid");
    std::uint64_t rank = 0;
    for (const auto& w : f.words_) {
      if (w.rank != rank) bad("voxel ranks are inconsistent");
      rank += static_cast<std::uint64_t>(std::popcount(w.bits));
    }
    if (f.pose_begin_.size() != (rank == 0 ? 0 : rank + 1) || (rank > 0 && (f.pose_begin_.front() != 0 || f.pose_begin_.back() != f.poses_.size())))
      bad("pose offsets do not match the voxels");
    for (std::size_t c = 1; c < f.pose_begin_.size(); ++c)
      if (f.pose_begin_[c] <= f.pose_begin_[c - 1] || f.pose_begin_[c] - f.pose_begin_[c - 1] > kMaxPosesPerVoxel)
        bad("pose offsets are not increasing by 1..16");
    if (f.refined_q_.size() % static_cast<std::size_t>(f.dofs_) != 0) bad("refined configurations are truncated");
    const std::size_t refined = f.refined_q_.size() / static_cast<std::size_t>(f.dofs_);
    // The largest index of each kind, without branches (millions of poses per finger).
    std::uint32_t max_refined = 0, max_sample = 0, any_refined = 0, any_sample = 0;
    for (const auto& p : f.poses_) {
      const std::uint32_t is_refined = p.source >> 31, index = p.source & ~PackedPose::kRefined;
      any_refined |= is_refined;
      any_sample |= 1u - is_refined;
      max_refined = std::max(max_refined, is_refined * index);
      max_sample = std::max(max_sample, (1u - is_refined) * index);
    }
    if ((any_refined && max_refined >= refined) || (any_sample && max_sample >= f.samples)) bad("pose source out of range");
  }
};

std::string SaveWorkspace(const HandWorkspace& workspace, const std::filesystem::path& file) {
  std::size_t content_begin = 0;
  const std::string data = WorkspaceIo::Serialize(workspace, &content_begin);
  std::error_code dir_ec;
  std::filesystem::create_directories(file.parent_path(), dir_ec);
  if (dir_ec) Fail("{}: cannot create cache directory: {}", file.parent_path().string(), dir_ec.message());
  WriteFileAtomically(file, data);
  return WorkspaceIo::ContentDigest(data, content_begin);
}

std::string WorkspaceDigest(const HandWorkspace& workspace) {
  std::size_t content_begin = 0;
  const std::string data = WorkspaceIo::Serialize(workspace, &content_begin);
  return WorkspaceIo::ContentDigest(data, content_begin);
}

HandWorkspace LoadWorkspace(const std::filesystem::path& file) {
  // The whole file, mapped (it is checksummed whole): no zero-filled buffer and no copy
  // into it, which were half of a cache hit's time on a 90 MB cache. A file that cannot
  // be mapped, or that others could change (below), is read into memory in one piece.
  auto fail = [&](std::string_view why) {
    Fail("{}: unreadable workspace cache: {}; delete it or rerun with --rebuild", file.string(), why);
  };
  const int fd = ::open(file.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail("cannot open");
  struct Close {
    int fd;
    ~Close() { ::close(fd); }
  } close_fd{fd};
  struct ::stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) fail("not a regular file");
  const auto size = static_cast<std::size_t>(st.st_size);
  if (size == 0) return WorkspaceIo::Deserialize(std::string_view(), {}, file.string());
  // Mapped only when no one else can change the file: pages of a mapped file that someone
  // truncates raise SIGBUS when read. Ours and not writable by group or others, it changes
  // only by our rename (a new inode); anything else is copied into memory.
  const bool ours = st.st_uid == ::geteuid() && (st.st_mode & (S_IWGRP | S_IWOTH)) == 0;
  if (void* map = ours ? ::mmap(nullptr, size, PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd, 0) : MAP_FAILED; map != MAP_FAILED) {
    // The workspace's arrays view the mapping and keep it. Cache files are replaced by
    // rename, never rewritten in place, so the mapped pages stay those of this file.
    std::shared_ptr<const void> owner(map, [size](const void* p) { ::munmap(const_cast<void*>(p), size); });
    return WorkspaceIo::Deserialize(std::string_view(static_cast<const char*>(map), size), owner, file.string());
  }
  // 8-byte aligned storage, so that the arrays view it as they would a mapping.
  auto buffer = std::make_shared<std::vector<std::uint64_t>>((size + 7) / 8);
  char* data = reinterpret_cast<char*>(buffer->data());
  std::size_t done = 0;
  while (done < size) {
    const ssize_t n = ::read(fd, data + done, size - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    done += static_cast<std::size_t>(n);
  }
  if (done != size) fail("read error");
  return WorkspaceIo::Deserialize(std::string_view(data, size), std::shared_ptr<const void>(buffer, data), file.string());
}

std::filesystem::path WorkspaceCachePath(const HandModel& model, const WorkspaceParams& params,
                                         const std::filesystem::path& cache_dir) {
  Hasher h;
  h.Update(model.content_hash());
  h.Update(ParamsKey(params));
  h.UpdateValue(kFormatVersion);
  // The hand's name is the sidecar's and may hold anything ("../../x", "/abs"): only
  // letters, digits, '-', '_' and inner dots reach the file name, so the cache file stays
  // in the cache directory.
  std::string name;
  for (const char c : model.name())
    name += std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || (c == '.' && !name.empty()) ? c : '_';
  if (name.size() > 64) name.resize(64);
  return cache_dir / fmt::format("{}-{}.gmws", name.empty() ? "hand" : name, h.HexDigest().substr(0, 16));
}

CachedWorkspace LoadOrBuildWorkspace(const HandModel& model, const WorkspaceParams& params,
                                     const std::filesystem::path& cache_dir, bool force_rebuild) {
  CachedWorkspace result;
  result.file = WorkspaceCachePath(model, params, cache_dir);
  std::error_code ec;
  const bool exists = std::filesystem::exists(result.file, ec);
  // A cache file someone else owns or may write is not read (issue 43, finding 12: its
  // checksum is no signature, so a resealed file would be believed): rebuilt and
  // replaced by ours.
  struct ::stat st {};
  const bool trusted = exists && ::lstat(result.file.c_str(), &st) == 0 && S_ISREG(st.st_mode) && st.st_uid == ::geteuid() &&
                       (st.st_mode & (S_IWGRP | S_IWOTH)) == 0;
  if (exists && !trusted) {
    result.outcome = CacheOutcome::kRebuiltUntrusted;
    result.workspace = BuildWorkspace(model, params);
    std::filesystem::remove(result.file, ec);  // a symlink or directory in the way: the write below names it
    result.workspace.digest = SaveWorkspace(result.workspace, result.file);
    return result;
  }
  if (exists && !force_rebuild) {
    HandWorkspace cached = LoadWorkspace(result.file);
    bool same_fingers = cached.fingers.size() == model.fingers().size();
    for (std::size_t f = 0; same_fingers && f < cached.fingers.size(); ++f)
      same_fingers = cached.fingers[f].dofs() == static_cast<int>(model.fingers()[f].dofs.size());
    if (cached.hand_hash == model.content_hash() && ParamsKey(cached.params) == ParamsKey(params) && same_fingers) {
      result.workspace = std::move(cached);
      result.outcome = CacheOutcome::kHit;
      return result;
    }
    result.outcome = CacheOutcome::kRebuiltStale;
  } else {
    result.outcome = exists ? CacheOutcome::kRebuiltStale : CacheOutcome::kBuiltMissing;
  }
  result.workspace = BuildWorkspace(model, params);
  result.workspace.digest = SaveWorkspace(result.workspace, result.file);
  return result;
}

}  // namespace graspmap::hands
