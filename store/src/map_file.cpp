#include "graspmap/store/map_file.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string_view>
#include <type_traits>

#include <fmt/format.h>
#include <hdf5.h>

#include "graspmap/core/atomic_file.h"
#include "graspmap/core/error.h"
#include "graspmap/core/hash.h"
#include "hdf5_id.h"

namespace graspmap::store {
namespace {

constexpr H5Z_filter_t kBloscFilter = 32001;
constexpr unsigned kBloscZstd = 5;  // blosc compressor code (hdf5-blosc cd_values[6])


// HDF5 prints its error stack to stderr by default; we report errors ourselves. Off for
// the whole process from the first map read or write on, not restored: HDF5 1.10 can
// leave state behind after a damaged file (a bounded leak, HDFGroup/hdf5#6677) and then
// prints "infinite loop closing library" at exit unless printing is off.
struct QuietErrors {
  QuietErrors() {
    static const bool off = H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr) >= 0;
    (void)off;
  }
};

// An object's HDF5 path, "" for the root.
std::string PathOf(hid_t id) {
  char buffer[256];
  const ssize_t n = H5Iget_name(id, buffer, sizeof(buffer));
  if (n <= 0 || n >= static_cast<ssize_t>(sizeof(buffer))) return "?";
  return n == 1 && buffer[0] == '/' ? std::string() : std::string(buffer, static_cast<std::size_t>(n));
}

// The content digest (schema 4): XXH3-128 over every attribute and dataset a map holds,
// each hashed as (HDF5 path, element size, count, values as the program sees them), in
// path order, so that writer and reader agree whatever order they visit things in. The
// reader collects what it reads: an item added to a file changes nothing unless it is
// read, and then it is in the reader's list but not the writer's, and the file is refused.
class ContentDigest {
 public:
  void Add(hid_t parent, const char* name, std::size_t element_size, std::size_t count, const void* values) {
    Hasher h;
    h.UpdateValue(static_cast<std::uint64_t>(element_size));
    h.UpdateValue(static_cast<std::uint64_t>(count));
    h.Update(values, element_size * count);
    items_.emplace_back(PathOf(parent) + "/" + name, h.HexDigest());
  }
  std::string Finish() {
    std::sort(items_.begin(), items_.end());
    Hasher h;
    for (const auto& [path, digest] : items_) {
      h.Update(path);
      h.Update(std::string_view("\0", 1));
      h.Update(digest);
    }
    return h.HexDigest();
  }

 private:
  std::vector<std::pair<std::string, std::string>> items_;
};
constexpr const char* kDigestAttribute = "content_digest";

template <class T>
hid_t NativeType();
template <> hid_t NativeType<std::uint8_t>() { return H5T_NATIVE_UINT8; }
template <> hid_t NativeType<std::int16_t>() { return H5T_NATIVE_INT16; }
template <> hid_t NativeType<std::uint16_t>() { return H5T_NATIVE_UINT16; }
template <> hid_t NativeType<std::uint32_t>() { return H5T_NATIVE_UINT32; }
template <> hid_t NativeType<std::int32_t>() { return H5T_NATIVE_INT32; }
template <> hid_t NativeType<std::int64_t>() { return H5T_NATIVE_INT64; }
template <> hid_t NativeType<std::uint64_t>() { return H5T_NATIVE_UINT64; }
template <> hid_t NativeType<float>() { return H5T_NATIVE_FLOAT; }
template <> hid_t NativeType<double>() { return H5T_NATIVE_DOUBLE; }
// File types: little-endian, fixed.
template <class T>
constexpr const char* TypeName() {
  if constexpr (std::is_same_v<T, float>) return "f32";
  else if constexpr (std::is_same_v<T, double>) return "f64";
  else if constexpr (std::is_same_v<T, std::uint8_t>) return "u8";
  else if constexpr (std::is_same_v<T, std::int16_t>) return "i16";
  else if constexpr (std::is_same_v<T, std::uint16_t>) return "u16";
  else if constexpr (std::is_same_v<T, std::uint32_t>) return "u32";
  else if constexpr (std::is_same_v<T, std::int32_t>) return "i32";
  else if constexpr (std::is_same_v<T, std::int64_t>) return "i64";
  else return "u64";
}

template <class T>
hid_t FileType();
template <> hid_t FileType<std::uint8_t>() { return H5T_STD_U8LE; }
template <> hid_t FileType<std::int16_t>() { return H5T_STD_I16LE; }
template <> hid_t FileType<std::uint16_t>() { return H5T_STD_U16LE; }
template <> hid_t FileType<std::uint32_t>() { return H5T_STD_U32LE; }
template <> hid_t FileType<std::int32_t>() { return H5T_STD_I32LE; }
template <> hid_t FileType<std::int64_t>() { return H5T_STD_I64LE; }
template <> hid_t FileType<std::uint64_t>() { return H5T_STD_U64LE; }
template <> hid_t FileType<float>() { return H5T_IEEE_F32LE; }
template <> hid_t FileType<double>() { return H5T_IEEE_F64LE; }

class Writer {
 public:
  Writer(const std::filesystem::path& path, const WriteOptions& options, Compression compression)
      : path_(path), options_(options), compression_(compression) {
    // The 1.10 file format: checksums on the superblock and on every object header and
    // chunk index, so that damaged metadata is an HDF5 error instead of a wild read.
    Id fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    Require(fapl.valid() && H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_V110, H5F_LIBVER_V110) >= 0,
            "{}: cannot select the HDF5 1.10 file format", path.string());
    file_ = Id(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl.get()), H5Fclose);
    Require(file_.valid(), "{}: cannot create the HDF5 file", path.string());
  }
  hid_t file() const { return file_.get(); }
  ContentDigest& digest() { return digest_; }
  void Close() {
    Require(H5Fflush(file_.get(), H5F_SCOPE_GLOBAL) >= 0, "{}: flush failed", path_.string());
    const hid_t id = file_.release();
    Require(H5Fclose(id) >= 0, "{}: closing the HDF5 file failed", path_.string());
  }

  Id Group(hid_t parent, const char* name) {
    Id g(H5Gcreate2(parent, name, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    Require(g.valid(), "{}: cannot create group {}", path_.string(), name);
    return g;
  }

  // A chunked, filtered dataset of shape dims (first dimension unlimited).
  // shuffle: byte-shuffle before compressing. Off for the contact columns, whose raw
  // bytes repeat (the same shell points recur across poses), which zstd and deflate find
  // only unshuffled (measured: contact_p 121 kB unshuffled vs 281 kB shuffled on the
  // thesis cylinder map).
  template <class T>
  void Dataset(hid_t parent, const char* name, const std::vector<hsize_t>& dims, const std::vector<T>& data,
               bool shuffle = true) {
    hsize_t count = 1;
    for (const auto d : dims) count *= d;
    Require(count == data.size(), "{}: dataset {} has {} values for shape of {}", path_.string(), name, data.size(), count);
    std::vector<hsize_t> maxdims = dims, chunk = dims;
    maxdims[0] = H5S_UNLIMITED;
    hsize_t row = 1;
    for (std::size_t i = 1; i < dims.size(); ++i) row *= dims[i];
    const hsize_t rows = std::max<hsize_t>(1, std::max<hsize_t>(1, options_.chunk_rows / std::max<hsize_t>(1, row)));
    chunk[0] = std::max<hsize_t>(1, std::min<hsize_t>(dims[0], rows));
    for (std::size_t i = 1; i < dims.size(); ++i) chunk[i] = std::max<hsize_t>(1, dims[i]);
    Id space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), maxdims.data()), H5Sclose);
    Id dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
    Require(space.valid() && dcpl.valid() && H5Pset_chunk(dcpl.get(), static_cast<int>(chunk.size()), chunk.data()) >= 0,
            "{}: HDF5 refused the layout of dataset {}", path_.string(), name);
    if (compression_ == Compression::kBlosc) {
      // Optional: blosc fails on chunks it cannot shrink (under 128 bytes, or noise), and
      // HDF5 then stores that chunk unfiltered (its filter mask says so) instead of failing.
      const unsigned cd[7] = {0, 0, 0, 0, static_cast<unsigned>(options_.level), shuffle ? 1u : 0u, kBloscZstd};
      Require(H5Pset_filter(dcpl.get(), kBloscFilter, H5Z_FLAG_OPTIONAL, 7, cd) >= 0, "{}: blosc filter rejected",
              path_.string());
    } else {
      Require((!shuffle || H5Pset_shuffle(dcpl.get()) >= 0) && H5Pset_deflate(dcpl.get(), static_cast<unsigned>(options_.level)) >= 0,
              "{}: HDF5 refused the deflate filters of dataset {}", path_.string(), name);
    }
    Require(H5Pset_fletcher32(dcpl.get()) >= 0, "{}: HDF5 refused the checksum filter of dataset {}", path_.string(), name);
    Id ds(H5Dcreate2(parent, name, FileType<T>(), space.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT), H5Dclose);
    Require(ds.valid(), "{}: cannot create dataset {}", path_.string(), name);
    if (count > 0)
      Require(H5Dwrite(ds.get(), NativeType<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()) >= 0,
              "{}: writing dataset {} failed", path_.string(), name);
    digest_.Add(parent, name, sizeof(T), data.size(), data.data());
    // Chunks are filtered and written when the dataset closes: check that too.
    const hid_t id = ds.get();
    ds.release();
    Require(H5Dclose(id) >= 0, "{}: writing dataset {} failed (filter error or disk full)", path_.string(), name);
  }

  template <class T>
  void Attribute(hid_t parent, const char* name, const std::vector<T>& values) {
    const hsize_t dims = values.size();
    Id space(H5Screate_simple(1, &dims, nullptr), H5Sclose);
    Id a(H5Acreate2(parent, name, FileType<T>(), space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    Require(a.valid() && H5Awrite(a.get(), NativeType<T>(), values.data()) >= 0, "{}: writing attribute {} failed",
            path_.string(), name);
    digest_.Add(parent, name, sizeof(T), values.size(), values.data());
  }
  template <class T>
  void Attribute(hid_t parent, const char* name, T value) {
    Id space(H5Screate(H5S_SCALAR), H5Sclose);
    Id a(H5Acreate2(parent, name, FileType<T>(), space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    Require(a.valid() && H5Awrite(a.get(), NativeType<T>(), &value) >= 0, "{}: writing attribute {} failed",
            path_.string(), name);
    digest_.Add(parent, name, sizeof(T), 1, &value);
  }
  void StringAttribute(hid_t parent, const char* name, const std::string& value, bool digested = true) {
    // (What a reader sees: the value up to its first NUL.)
    if (digested) digest_.Add(parent, name, 1, std::strlen(value.c_str()), value.c_str());
    Id type(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(type.get(), std::max<std::size_t>(1, value.size()));
    H5Tset_cset(type.get(), H5T_CSET_UTF8);
    Id space(H5Screate(H5S_SCALAR), H5Sclose);
    Id a(H5Acreate2(parent, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    std::string padded = value.empty() ? std::string(1, '\0') : value;
    Require(a.valid() && H5Awrite(a.get(), type.get(), padded.data()) >= 0, "{}: writing attribute {} failed",
            path_.string(), name);
  }
  void StringListAttribute(hid_t parent, const char* name, const std::vector<std::string>& values) {
    std::string joined;
    for (std::size_t i = 0; i < values.size(); ++i) joined += (i ? "," : "") + values[i];
    StringAttribute(parent, name, joined);
  }

 private:
  std::filesystem::path path_;
  WriteOptions options_;
  Compression compression_;
  Id file_;
  ContentDigest digest_;
};

class Reader {
 public:
  Reader(const std::filesystem::path& path, std::size_t max_bytes) : path_(path), max_bytes_(max_bytes), budget_(max_bytes) {
    std::error_code ec;
    Require(std::filesystem::is_regular_file(path, ec), "{}: map file not found", path.string());
    Require(H5Fis_hdf5(path.c_str()) > 0, "{}: not an HDF5 file", path.string());
    // Strong close: closing the file closes whatever a failed read left open in it, so a
    // damaged file leaves nothing behind in the library.
    Id fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    Require(fapl.valid() && H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG) >= 0, "{}: HDF5 file access properties failed",
            path.string());
    file_ = Id(H5Fopen(path.c_str(), H5F_ACC_RDONLY, fapl.get()), H5Fclose);
    Require(file_.valid(), "{}: cannot open the HDF5 file (truncated or damaged?)", path.string());
  }
  hid_t file() const { return file_.get(); }
  ContentDigest& digest() { return digest_; }
  // The superblock's version: 2 and later carry a checksum (the 1.10 format has 3).
  unsigned SuperblockVersion() const {
    H5F_info2_t info{};
    Require(H5Fget_info2(file_.get(), &info) >= 0, "{}: cannot read the HDF5 superblock", path_.string());
    return info.super.version;
  }

  Id Open(hid_t parent, const std::string& where, const char* name) {
    RequireHardLink(parent, where, name);
    Id g(H5Oopen(parent, name, H5P_DEFAULT), H5Oclose);
    Require(g.valid(), "{}: cannot open {}/{}", path_.string(), where, name);
    return g;
  }

  // The shape of a dataset (for datasets whose length the file alone says).
  std::vector<hsize_t> Dims(hid_t parent, const std::string& where, const char* name) {
    RequireHardLink(parent, where, name);
    Id ds(H5Dopen2(parent, name, H5P_DEFAULT), H5Dclose);
    Require(ds.valid(), "{}: cannot open {}/{}", path_.string(), where, name);
    Id space(H5Dget_space(ds.get()), H5Sclose);
    const int rank = H5Sget_simple_extent_ndims(space.get());
    Require(rank >= 0 && rank <= 8, "{}: {}/{} has rank {}", path_.string(), where, name, rank);
    std::vector<hsize_t> got(static_cast<std::size_t>(rank));
    if (rank > 0) H5Sget_simple_extent_dims(space.get(), got.data(), nullptr);
    return got;
  }

  template <class T>
  std::vector<T> Dataset(hid_t parent, const std::string& where, const char* name, const std::vector<hsize_t>& dims) {
    const std::vector<hsize_t> got = Dims(parent, where, name);
    Id ds(H5Dopen2(parent, name, H5P_DEFAULT), H5Dclose);
    auto shape = [](const std::vector<hsize_t>& d) {
      std::string s;
      for (std::size_t i = 0; i < d.size(); ++i) s += (i ? " x " : "") + std::to_string(d[i]);
      return "[" + s + "]";
    };
    Require(got == dims, "{}: {}/{} has shape {}; expected {}", path_.string(), where, name, shape(got), shape(dims));
    RequireType<T>(Id(H5Dget_type(ds.get()), H5Tclose), where, name);
    const std::size_t count = Take<T>(dims, where, name);
    std::vector<T> out(count);
    if (count > 0)
      Require(H5Dread(ds.get(), NativeType<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) >= 0,
              "{}: reading {}/{} failed (checksum mismatch, damaged data, or a missing filter plugin)", path_.string(),
              where, name);
    digest_.Add(parent, name, sizeof(T), out.size(), out.data());
    return out;
  }

  // (A negative answer is an HDF5 error, e.g. an object header whose checksum fails.)
  bool HasAttribute(hid_t parent, const char* name) {
    const htri_t r = H5Aexists(parent, name);
    Require(r >= 0, "{}: cannot read the attributes of {}/ (damaged HDF5 metadata)", path_.string(), PathOf(parent));
    return r > 0;
  }
  bool HasLink(hid_t parent, const char* name) {
    const htri_t r = H5Lexists(parent, name, H5P_DEFAULT);
    Require(r >= 0, "{}: cannot read the links of {}/ (damaged HDF5 metadata)", path_.string(), PathOf(parent));
    return r > 0;
  }

  template <class T>
  std::vector<T> Attribute(hid_t parent, const std::string& where, const char* name, std::size_t size) {
    Require(HasAttribute(parent, name), "{}: attribute {} of {} is missing", path_.string(), name, where);
    Id a(H5Aopen(parent, name, H5P_DEFAULT), H5Aclose);
    Id space(H5Aget_space(a.get()), H5Sclose);
    const hssize_t n = H5Sget_simple_extent_npoints(space.get());
    Require(n == static_cast<hssize_t>(size), "{}: attribute {} of {} has {} values; expected {}", path_.string(), name,
            where, n, size);
    RequireType<T>(Id(H5Aget_type(a.get()), H5Tclose), where, name);
    std::vector<T> out(size);
    Require(H5Aread(a.get(), NativeType<T>(), out.data()) >= 0, "{}: reading attribute {} of {} failed", path_.string(),
            name, where);
    digest_.Add(parent, name, sizeof(T), out.size(), out.data());
    return out;
  }
  template <class T>
  T Scalar(hid_t parent, const std::string& where, const char* name) {
    return Attribute<T>(parent, where, name, 1)[0];
  }
  std::string String(hid_t parent, const std::string& where, const char* name, bool digested = true) {
    Require(HasAttribute(parent, name), "{}: attribute {} of {} is missing", path_.string(), name, where);
    Id a(H5Aopen(parent, name, H5P_DEFAULT), H5Aclose);
    Id type(H5Aget_type(a.get()), H5Tclose);
    Require(H5Tget_class(type.get()) == H5T_STRING && !H5Tis_variable_str(type.get()),
            "{}: attribute {} of {} is not a fixed-length string", path_.string(), name, where);
    Id space(H5Aget_space(a.get()), H5Sclose);
    Require(H5Sget_simple_extent_npoints(space.get()) == 1, "{}: attribute {} of {} is not one string", path_.string(), name,
            where);
    const std::size_t size = H5Tget_size(type.get());
    Require(size >= 1 && size <= (std::size_t{1} << 20), "{}: attribute {} of {} is {} bytes long; need 1..1048576",
            path_.string(), name, where, size);
    std::string out(size + 1, '\0');
    Require(H5Aread(a.get(), type.get(), out.data()) >= 0, "{}: reading attribute {} of {} failed", path_.string(), name,
            where);
    out.resize(std::strlen(out.c_str()));
    if (digested) digest_.Add(parent, name, 1, out.size(), out.data());
    return out;
  }
  std::vector<std::string> StringList(hid_t parent, const std::string& where, const char* name) {
    const std::string s = String(parent, where, name);
    std::vector<std::string> out;
    std::size_t start = 0;
    while (!s.empty() && start <= s.size()) {
      const std::size_t end = std::min(s.find(',', start), s.size());
      out.push_back(s.substr(start, end - start));
      start = end + 1;
    }
    return out;
  }

 private:
  // A soft or external link could point anywhere (another file, a loop): only hard links.
  void RequireHardLink(hid_t parent, const std::string& where, const char* name) {
    Require(HasLink(parent, name), "{}: {}/{} is missing", path_.string(), where, name);
    H5L_info_t info{};
    Require(H5Lget_info(parent, name, &info, H5P_DEFAULT) >= 0 && info.type == H5L_TYPE_HARD,
            "{}: {}/{} is a soft or external link; a map holds its data itself", path_.string(), where, name);
  }
  // The stored type must be the one the writer uses: HDF5 would convert any other one
  // (a damaged float type turned every orientation into (1, 0, 0, 0)).
  template <class T>
  void RequireType(const Id& type, const std::string& where, const char* name) {
    Require(type.valid() && H5Tequal(type.get(), FileType<T>()) > 0, "{}: {}/{} is stored with another type than {}",
            path_.string(), where, name, TypeName<T>());
  }
  // Element count of dims, charged to the read budget before anything is allocated.
  template <class T>
  std::size_t Take(const std::vector<hsize_t>& dims, const std::string& where, const char* name) {
    std::size_t count = 1;
    for (const auto d : dims) {
      Require(d == 0 || count <= budget_ / sizeof(T) / d,
              "{}: {}/{} would need more than the {} bytes a map may take in memory (ReadOptions::max_bytes)",
              path_.string(), where, name, max_bytes_);
      count *= static_cast<std::size_t>(d);
    }
    budget_ -= count * sizeof(T);
    return count;
  }
  std::filesystem::path path_;
  std::size_t max_bytes_, budget_;
  Id file_;
  ContentDigest digest_;
};

}  // namespace

std::size_t MapData::data_bytes() const {
  return voxel.size() * 4 + orientation.size() * 2 + epsilon.size() * 4 + region_size.size() * 2 + q_goal.size() * 4 +
         contact_p.size() * 4 + contact_n.size() * 4 + max_weight.size() * 4 + safe_weight.size() * 4 + finger_mask.size() * 2 +
         preshape.size() + contact_link.size() * 2 + patch_p.size() * 4 + patch_n.size() * 4 + patch_link.size() * 2 +
         palm_offset.size() * 4 +
         valid_count.size() * 2 + first_pose.size() * 4 + nearest_valid.size() * 4 + orientations.size() * 4;
}

namespace {
template <class T>
void DiffColumn(const char* name, const std::vector<T>& a, const std::vector<T>& b, std::vector<std::string>& out) {
  if (a.size() != b.size()) {
    out.push_back(fmt::format("{}: {} vs {} values", name, a.size(), b.size()));
    return;
  }
  // Bitwise, so that NaN (unused fingers) equals NaN.
  for (std::size_t i = 0; i < a.size(); ++i)
    if (std::memcmp(&a[i], &b[i], sizeof(T)) != 0) {
      out.push_back(fmt::format("{}: first difference at value {}", name, i));
      return;
    }
}
template <class T>
void DiffValue(const char* name, const T& a, const T& b, std::vector<std::string>& out) {
  if constexpr (std::is_floating_point_v<T>) {
    if (std::isnan(a) && std::isnan(b)) return;  // e.g. contact_tolerance of schema 1 maps
  }
  if (!(a == b)) out.push_back(fmt::format("{}: {} vs {}", name, a, b));
}
}  // namespace

std::vector<std::string> DiffMaps(const MapData& a, const MapData& b) {
  std::vector<std::string> d;
  DiffValue("schema_version", a.schema_version, b.schema_version, d);
  DiffValue("hand", a.attrs.hand_name, b.attrs.hand_name, d);
  DiffValue("hand_sha256", a.attrs.hand_sha256, b.attrs.hand_sha256, d);
  DiffValue("object", a.attrs.object_name, b.attrs.object_name, d);
  DiffValue("object_sha256", a.attrs.object_sha256, b.attrs.object_sha256, d);
  DiffValue("mu", a.attrs.mu, b.attrs.mu, d);
  DiffValue("cone_edges", a.attrs.cone_edges, b.attrs.cone_edges, d);
  DiffValue("friction_safety", a.attrs.friction_safety, b.attrs.friction_safety, d);
  DiffValue("alpha", a.attrs.alpha, b.attrs.alpha, d);
  DiffValue("contact_tolerance", a.attrs.contact_tolerance, b.attrs.contact_tolerance, d);
  DiffValue("inclusion", a.attrs.inclusion, b.attrs.inclusion, d);
  DiffValue("resolution", a.attrs.resolution, b.attrs.resolution, d);
  DiffValue("k_z", a.attrs.k_z, b.attrs.k_z, d);
  DiffValue("k_xy", a.attrs.k_xy, b.attrs.k_xy, d);
  DiffValue("max_tries", a.attrs.max_tries, b.attrs.max_tries, d);
  DiffValue("seed", a.attrs.seed, b.attrs.seed, d);
  DiffValue("l_hand", a.attrs.l_hand, b.attrs.l_hand, d);
  DiffColumn("/grid n", std::vector<std::int32_t>(a.n.begin(), a.n.end()), std::vector<std::int32_t>(b.n.begin(), b.n.end()), d);
  DiffColumn("/grid p_min", std::vector<double>(a.p_min.begin(), a.p_min.end()), std::vector<double>(b.p_min.begin(), b.p_min.end()), d);
  DiffValue("/grid resolution", a.resolution, b.resolution, d);
  DiffColumn("/orientations", a.orientations, b.orientations, d);
  DiffColumn("/poses/voxel", a.voxel, b.voxel, d);
  DiffColumn("/poses/orientation", a.orientation, b.orientation, d);
  DiffColumn("/poses/epsilon", a.epsilon, b.epsilon, d);
  DiffColumn("/poses/region_size", a.region_size, b.region_size, d);
  DiffColumn("/poses/q_goal", a.q_goal, b.q_goal, d);
  DiffColumn("/poses/contact_p", a.contact_p, b.contact_p, d);
  DiffColumn("/poses/contact_n", a.contact_n, b.contact_n, d);
  DiffColumn("/poses/max_weight", a.max_weight, b.max_weight, d);
  DiffColumn("/poses/safe_weight", a.safe_weight, b.safe_weight, d);
  DiffColumn("/poses/finger_mask", a.finger_mask, b.finger_mask, d);
  DiffColumn("/poses/preshape", a.preshape, b.preshape, d);
  DiffColumn("/poses/contact_link", a.contact_link, b.contact_link, d);
  DiffColumn("/poses/patch_p", a.patch_p, b.patch_p, d);
  DiffColumn("/poses/patch_n", a.patch_n, b.patch_n, d);
  DiffColumn("/poses/patch_link", a.patch_link, b.patch_link, d);
  DiffColumn("/poses/palm_offset", a.palm_offset, b.palm_offset, d);
  DiffColumn("/voxels/valid_count", a.valid_count, b.valid_count, d);
  DiffColumn("/voxels/first_pose", a.first_pose, b.first_pose, d);
  DiffColumn("/voxels/nearest_valid", a.nearest_valid, b.nearest_valid, d);
  DiffValue("/object", std::string(a.object ? "present" : "absent"), std::string(b.object ? "present" : "absent"), d);
  if (a.object && b.object) {
    DiffColumn("/object/vertices", a.object->vertices, b.object->vertices, d);
    DiffColumn("/object/triangles", a.object->triangles, b.object->triangles, d);
  }
  DiffValue("/hand", std::string(a.hand ? "present" : "absent"), std::string(b.hand ? "present" : "absent"), d);
  if (a.hand && b.hand) {
    const HandGeometry &x = *a.hand, &y = *b.hand;
    DiffValue("/hand link_names", fmt::format("{}", fmt::join(x.link_names, ",")), fmt::format("{}", fmt::join(y.link_names, ",")), d);
    DiffColumn("/hand link_parent", x.link_parent, y.link_parent, d);
    DiffColumn("/hand joint_origin", x.joint_origin, y.joint_origin, d);
    DiffColumn("/hand joint_axis", x.joint_axis, y.joint_axis, d);
    DiffColumn("/hand joint_kind", x.joint_kind, y.joint_kind, d);
    DiffColumn("/hand joint_dof", x.joint_dof, y.joint_dof, d);
    DiffColumn("/hand joint_coeff", x.joint_coeff, y.joint_coeff, d);
    DiffColumn("/hand joint_offset", x.joint_offset, y.joint_offset, d);
    DiffValue("/hand palm_link", x.palm_link, y.palm_link, d);
    DiffColumn("/hand dof_effort", x.dof_effort, y.dof_effort, d);
    DiffColumn("/hand q_open", x.q_open, y.q_open, d);
    DiffColumn("/hand tip_link", x.tip_link, y.tip_link, d);
    DiffColumn("/hand tip_center", x.tip_center, y.tip_center, d);
    DiffColumn("/hand tip_radius", x.tip_radius, y.tip_radius, d);
    DiffColumn("/hand finger_dofs", x.finger_dofs, y.finger_dofs, d);
    DiffValue("/hand contact_model", x.contact_model, y.contact_model, d);
    DiffColumn("/hand finger_method", x.finger_method, y.finger_method, d);
    DiffValue("/hand preshape_names", fmt::format("{}", fmt::join(x.preshape_names, ",")),
              fmt::format("{}", fmt::join(y.preshape_names, ",")), d);
    DiffColumn("/hand preshape_q", x.preshape_q, y.preshape_q, d);
    DiffColumn("/hand/sphere_link", x.sphere_link, y.sphere_link, d);
    DiffColumn("/hand/sphere_center", x.sphere_center, y.sphere_center, d);
    DiffColumn("/hand/sphere_radius", x.sphere_radius, y.sphere_radius, d);
  }
  const auto stats = [](const MapStats& s) {
    return std::vector<std::int64_t>{s.potential, s.collision, s.unreachable, s.one_finger, s.no_fc, s.valid, s.goal_collision};
  };
  DiffColumn("/stats", stats(a.stats), stats(b.stats), d);
  return d;
}

std::optional<Compression> ParseCompression(const std::string& name) {
  if (name == "auto") return Compression::kAuto;
  if (name == "deflate") return Compression::kDeflate;
  if (name == "blosc") return Compression::kBlosc;
  return std::nullopt;
}

bool BloscAvailable() {
  QuietErrors quiet;
  return H5Zfilter_avail(kBloscFilter) > 0;
}

// /hand: shapes and every value the server follows (indices, units, limits).
void CheckHand(const HandGeometry& h, const MapData& m, const std::string& where) {
  const std::size_t L = h.num_links(), Q = static_cast<std::size_t>(m.num_joints), F = static_cast<std::size_t>(m.num_fingers);
  Require(L >= 1 && h.link_parent.size() == L && h.joint_origin.size() == 7 * L && h.joint_axis.size() == 3 * L &&
              h.joint_kind.size() == L && h.joint_dof.size() == L && h.joint_coeff.size() == L && h.joint_offset.size() == L,
          "{}: /hand link columns of different lengths ({} link names)", where, L);
  Require(h.dof_lower.size() == Q && h.dof_upper.size() == Q && h.dof_effort.size() == Q && h.q_open.size() == Q,
          "{}: /hand dof columns need {} values (the map's joints)", where, Q);
  Require(h.tip_link.size() == F && h.tip_center.size() == 3 * F && h.tip_radius.size() == F && h.finger_dofs.size() == F * Q,
          "{}: /hand finger columns need {} fingers", where, F);
  auto finite = [](const std::vector<double>& v) { return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); }); };
  Require(finite(h.joint_origin) && finite(h.joint_axis) && finite(h.joint_coeff) && finite(h.joint_offset) &&
              finite(h.dof_lower) && finite(h.dof_upper) && finite(h.dof_effort) && finite(h.q_open) && finite(h.tip_center) &&
              finite(h.tip_radius),
          "{}: /hand holds a non-finite value", where);
  for (std::size_t l = 0; l < L; ++l) {
    const std::int32_t parent = h.link_parent[l];
    Require(l == 0 ? parent == -1 : (parent >= 0 && static_cast<std::size_t>(parent) < l),
            "{}: /hand link_parent value {} = {}; need {}", where, l, parent, l == 0 ? std::string("-1") : fmt::format("0..{}", l - 1));
    const std::int32_t kind = h.joint_kind[l], dof = h.joint_dof[l];
    Require(kind >= 0 && kind <= 2, "{}: /hand joint_kind value {} = {}; need 0, 1 or 2", where, l, kind);
    Require(kind == 0 ? dof == -1 : (dof >= 0 && static_cast<std::size_t>(dof) < Q),
            "{}: /hand joint_dof value {} = {}; need {}", where, l, dof, kind == 0 ? std::string("-1 (fixed joint)") : fmt::format("0..{}", Q - 1));
    const double* o = &h.joint_origin[7 * l];
    const double qn = std::sqrt(o[3] * o[3] + o[4] * o[4] + o[5] * o[5] + o[6] * o[6]);
    Require(std::abs(qn - 1.0) < 1e-6, "{}: /hand joint_origin row {} has a quaternion of norm {}; need 1", where, l, qn);
    const double* a = &h.joint_axis[3 * l];
    const double an = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    Require(std::abs(an - 1.0) < 1e-6, "{}: /hand joint_axis row {} has norm {}; need 1", where, l, an);
  }
  Require(h.palm_link >= 0 && static_cast<std::size_t>(h.palm_link) < L, "{}: /hand palm_link = {}; need 0..{}", where,
          h.palm_link, L - 1);
  for (std::size_t q = 0; q < Q; ++q) {
    Require(h.dof_lower[q] <= h.dof_upper[q], "{}: /hand dof {} limits [{}, {}]; need lower <= upper", where, q, h.dof_lower[q],
            h.dof_upper[q]);
    Require(h.dof_effort[q] > 0.0, "{}: /hand dof_effort value {} = {}; need > 0", where, q, h.dof_effort[q]);
  }
  for (std::size_t f = 0; f < F; ++f) {
    Require(h.tip_link[f] >= 0 && static_cast<std::size_t>(h.tip_link[f]) < L, "{}: /hand tip_link value {} = {}; need 0..{}",
            where, f, h.tip_link[f], L - 1);
    Require(h.tip_radius[f] > 0.0, "{}: /hand tip_radius value {} = {}; need > 0", where, f, h.tip_radius[f]);
    for (std::size_t q = 0; q < Q; ++q)
      Require(h.finger_dofs[f * Q + q] <= 1, "{}: /hand finger_dofs [{}, {}] = {}; need 0 or 1", where, f, q, h.finger_dofs[f * Q + q]);
  }
  const std::size_t NS = h.preshape_names.size();
  Require(h.finger_method.size() == F, "{}: /hand finger_method has {} values; need {} (the fingers)", where,
          h.finger_method.size(), F);
  for (std::size_t f = 0; f < F; ++f)
    Require(h.finger_method[f] == 0 || h.finger_method[f] == 1, "{}: /hand finger_method value {} = {}; need 0 (icr) or 1 (close)",
            where, f, h.finger_method[f]);
  Require(NS >= 1 && NS <= 255 && h.preshape_q.size() == NS * Q, "{}: /hand has {} preshape names and {} preshape_q values; "
          "need 1..255 names and {} values each", where, NS, h.preshape_q.size(), Q);
  for (std::size_t i = 0; i < NS; ++i) {
    Require(!h.preshape_names[i].empty(), "{}: /hand preshape_names entry {} is empty", where, i);
    for (std::size_t q = 0; q < Q; ++q) {
      const double v = h.preshape_q[i * Q + q];
      Require(std::isfinite(v) && v >= h.dof_lower[q] - 1e-9 && v <= h.dof_upper[q] + 1e-9,
              "{}: /hand preshape_q [{}, {}] = {}; need {}..{} (the joint's limits)", where, i, q, v, h.dof_lower[q], h.dof_upper[q]);
    }
  }
  const std::size_t S = h.sphere_radius.size();
  Require(h.sphere_link.size() == S && h.sphere_center.size() == 3 * S, "{}: /hand sphere columns of different lengths ({} radii)",
          where, S);
  Require(std::isfinite(h.cover_overshoot) && h.cover_overshoot >= 0.0 && h.cover_overshoot <= 0.05,
          "{}: /hand cover_overshoot = {}; need 0..0.05 m", where, h.cover_overshoot);
  for (std::size_t i = 0; i < S; ++i) {
    Require(h.sphere_link[i] >= 0 && static_cast<std::size_t>(h.sphere_link[i]) < L, "{}: /hand/sphere_link[{}] = {}; need 0..{}",
            where, i, h.sphere_link[i], L - 1);
    Require(std::isfinite(h.sphere_radius[i]) && h.sphere_radius[i] > 0.0f && h.sphere_radius[i] < 10.0f,
            "{}: /hand/sphere_radius[{}] = {}; need 0 < r < 10 m", where, i, h.sphere_radius[i]);
    Require(std::isfinite(h.sphere_center[3 * i]) && std::isfinite(h.sphere_center[3 * i + 1]) && std::isfinite(h.sphere_center[3 * i + 2]),
            "{}: /hand/sphere_center row {} is not finite", where, i);
  }
  Require(h.contact_model == "point" || h.contact_model == "soft" || h.contact_model == "frictionless",
          "{}: /hand contact_model = \"{}\"; need point, soft or frictionless", where, h.contact_model);
  Require(std::isfinite(h.torsion_coefficient) && h.torsion_coefficient >= 0.0 && std::isfinite(h.torque_scale) && h.torque_scale > 0.0,
          "{}: /hand torsion_coefficient = {}, torque_scale = {}; need >= 0 and > 0", where, h.torsion_coefficient, h.torque_scale);
  Require(h.ray_rings >= 1 && h.ray_rings <= 64 && h.ray_max_iterations >= 1 && h.ray_max_iterations <= 1000000 &&
              std::isfinite(h.ray_tolerance) && h.ray_tolerance > 0.0 && std::isfinite(h.ray_max_normal_force) &&
              h.ray_max_normal_force > 0.0,
          "{}: /hand ray parameters rings = {}, max_iterations = {}, tolerance = {}, max_normal_force = {} out of range", where,
          h.ray_rings, h.ray_max_iterations, h.ray_tolerance, h.ray_max_normal_force);
}

// Values a reader follows or serves (issue 22 item 9): a file with consistent shapes and
// a valid digest can still have been written by a buggy or hostile program.
void CheckValues(const MapData& m, const std::string& where) {
  const auto& a = m.attrs;
  auto finite3 = [](const std::array<double, 3>& v) { return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]); };
  auto norm3 = [](const std::array<double, 3>& v) { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); };
  Require(finite3(m.p_min), "{}: /grid p_min = ({}, {}, {}); need finite values", where, m.p_min[0], m.p_min[1], m.p_min[2]);
  Require(m.resolution == a.resolution, "{}: /grid resolution = {} but the root resolution = {}; need the same", where,
          m.resolution, a.resolution);
  Require(std::isfinite(a.mu) && a.mu > 0.0 && a.mu <= 10.0, "{}: mu = {} at /; need 0 < mu <= 10", where, a.mu);
  Require(std::isfinite(a.alpha) && a.alpha > 0.0 && a.alpha <= 1.0, "{}: alpha = {} at /; need 0 < alpha <= 1", where, a.alpha);
  Require(a.cone_edges >= 3 && a.cone_edges <= 64, "{}: cone_edges = {} at /; need 3..64", where, a.cone_edges);
  Require(std::isfinite(a.object_mass) && a.object_mass > 0.0, "{}: object_mass = {} at /; need > 0", where, a.object_mass);
  Require(std::isfinite(a.l_hand) && a.l_hand >= 0.0, "{}: l_hand = {} at /; need >= 0", where, a.l_hand);
  Require(finite3(a.gravity_O) && std::abs(norm3(a.gravity_O) - 1.0) < 1e-6, "{}: gravity_O = ({}, {}, {}) at /; need a unit vector",
          where, a.gravity_O[0], a.gravity_O[1], a.gravity_O[2]);
  Require(finite3(a.com_O), "{}: com_O = ({}, {}, {}) at /; need finite values", where, a.com_O[0], a.com_O[1], a.com_O[2]);
  auto distinct = [&](const std::vector<std::string>& names, const char* what) {
    for (std::size_t i = 0; i < names.size(); ++i) {
      Require(!names[i].empty(), "{}: {} entry {} is empty", where, what, i);
      for (std::size_t j = 0; j < i; ++j)
        Require(names[i] != names[j], "{}: {} has \"{}\" twice", where, what, names[i]);
    }
  };
  distinct(a.finger_names, "finger_names");
  distinct(a.joint_names, "joint_names");
  constexpr double kUnitTolerance = 1e-3;  // float storage of unit quaternions and normals
  for (std::size_t o = 0; o < m.orientations.size() / 4; ++o) {
    const float* q = &m.orientations[4 * o];
    const double n = std::sqrt(double(q[0]) * q[0] + double(q[1]) * q[1] + double(q[2]) * q[2] + double(q[3]) * q[3]);
    Require(std::abs(n - 1.0) < kUnitTolerance, "{}: /orientations row {} = ({}, {}, {}, {}); need a unit quaternion", where, o,
            q[0], q[1], q[2], q[3]);
  }
  const std::size_t F = static_cast<std::size_t>(m.num_fingers), Q = static_cast<std::size_t>(m.num_joints);
  for (std::size_t i = 0; i < m.voxel.size(); ++i) {
    Require(std::isfinite(m.epsilon[i]) && m.epsilon[i] >= 0.0f, "{}: /poses/epsilon[{}] = {}; need finite >= 0", where, i,
            m.epsilon[i]);
    Require(std::isfinite(m.max_weight[i]) && m.max_weight[i] >= 0.0f, "{}: /poses/max_weight[{}] = {}; need finite >= 0",
            where, i, m.max_weight[i]);
    if (m.has_safe_weight())
      Require(std::isfinite(m.safe_weight[i]) && m.safe_weight[i] >= 0.0f, "{}: /poses/safe_weight[{}] = {}; need finite >= 0",
              where, i, m.safe_weight[i]);
    const std::uint32_t mask = m.finger_mask[i];
    Require(mask != 0 && (mask >> F) == 0, "{}: /poses/finger_mask[{}] = {}; need 1..{}", where, i, mask, (1u << F) - 1);
    for (std::size_t j = 0; j < Q; ++j)
      Require(std::isfinite(m.q_goal[i * Q + j]), "{}: /poses/q_goal[{}, {}] = {}; need finite", where, i, j, m.q_goal[i * Q + j]);
    constexpr double kMaxPalmOffset = 1.0;  // m: a jaw's whole stroke is far below
    const float* off = &m.palm_offset[3 * i];
    Require(std::isfinite(off[0]) && std::isfinite(off[1]) && std::isfinite(off[2]) &&
                std::sqrt(double(off[0]) * off[0] + double(off[1]) * off[1] + double(off[2]) * off[2]) <= kMaxPalmOffset,
            "{}: /poses/palm_offset row {} = ({}, {}, {}); need finite and at most {} m", where, i, off[0], off[1], off[2],
            kMaxPalmOffset);
    const std::int64_t L = m.hand ? static_cast<std::int64_t>(m.hand->num_links()) : 0;
    auto link_ok = [&](std::int16_t l) { return l == -1 || (l >= 0 && l < L); };
    for (std::size_t f = 0; f < F; ++f) {
      const std::int16_t link = m.contact_link[i * F + f];
      Require(link_ok(link) && (((mask >> f) & 1u) || link == -1), "{}: /poses/contact_link[{}, {}] = {}; need -1{}", where, i, f,
              link, L > 0 ? fmt::format(" or a /hand link 0..{} for a grasp finger", L - 1) : std::string());
      for (int k = 0; k < kPatchContacts; ++k) {
        const std::size_t at = (i * F + f) * kPatchContacts + static_cast<std::size_t>(k);
        const std::int16_t pl = m.patch_link[at];
        const float* p = &m.patch_p[at * 3];
        const float* n = &m.patch_n[at * 3];
        const double nn = std::sqrt(double(n[0]) * n[0] + double(n[1]) * n[1] + double(n[2]) * n[2]);
        Require(link_ok(pl) && (pl == -1 || (((mask >> f) & 1u) && std::isfinite(p[0]) && std::isfinite(p[1]) &&
                                             std::isfinite(p[2]) && std::abs(nn - 1.0) < kUnitTolerance)),
                "{}: /poses row {} finger {} further contact {}: link {}, point ({}, {}, {}), normal ({}, {}, {}); need link -1, "
                "or a /hand link of a grasp finger with a finite point and a unit normal", where, i, f, k, pl, p[0], p[1], p[2],
                n[0], n[1], n[2]);
      }
      if (!((mask >> f) & 1u)) continue;
      const float* p = &m.contact_p[(i * F + f) * 3];
      const float* n = &m.contact_n[(i * F + f) * 3];
      const double nn = std::sqrt(double(n[0]) * n[0] + double(n[1]) * n[1] + double(n[2]) * n[2]);
      Require(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]) && std::abs(nn - 1.0) < kUnitTolerance,
              "{}: /poses row {} finger {}: contact ({}, {}, {}), normal ({}, {}, {}); need a finite point and a unit normal",
              where, i, f, p[0], p[1], p[2], n[0], n[1], n[2]);
    }
  }
}

namespace {

// Where text is not valid UTF-8 or holds a control character (it would go raw into
// terminals, logs and protobuf strings, which must be UTF-8): its byte offset, else npos.
std::size_t BadTextAt(std::string_view s) {
  for (std::size_t i = 0; i < s.size();) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x20 || c == 0x7F) return i;
    const int n = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xE ? 3 : (c >> 3) == 0x1E ? 4 : 0;
    if (n == 0 || i + static_cast<std::size_t>(n) > s.size()) return i;
    for (int k = 1; k < n; ++k)
      if ((static_cast<unsigned char>(s[i + static_cast<std::size_t>(k)]) >> 6) != 0x2) return i;
    // Overlong forms, surrogates and code points above U+10FFFF.
    const auto c1 = n > 1 ? static_cast<unsigned char>(s[i + 1]) : 0;
    if ((n == 2 && c < 0xC2) || (n == 3 && c == 0xE0 && c1 < 0xA0) || (n == 3 && c == 0xED && c1 >= 0xA0) ||
        (n == 4 && c == 0xF0 && c1 < 0x90) || (n == 4 && (c > 0xF4 || (c == 0xF4 && c1 >= 0x90))))
      return i;
    i += static_cast<std::size_t>(n);
  }
  return std::string_view::npos;
}

// The bytes around a bad one, printable (\xNN for the rest).
std::string Escaped(std::string_view s) {
  std::string out;
  for (const char ch : s.substr(0, 80)) {
    const auto c = static_cast<unsigned char>(ch);
    out += c >= 0x20 && c < 0x7F ? std::string(1, ch) : fmt::format("\\x{:02x}", c);
  }
  return out;
}

void CheckText(std::string_view text, const std::string& where, std::string_view field) {
  const std::size_t at = BadTextAt(text);
  Require(at == std::string_view::npos, "{}: {} = \"{}\" has a control character or invalid UTF-8 at byte {}; names must be "
          "printable UTF-8", where, field, Escaped(text), at);
}

}  // namespace

void CheckConsistent(const MapData& m, const std::string& where) {
  // Names go to terminals, logs and protobuf strings (which must be UTF-8).
  const auto& a = m.attrs;
  for (const auto& [field, text] : std::initializer_list<std::pair<const char*, const std::string*>>{
           {"hand_name", &a.hand_name}, {"object_name", &a.object_name}, {"hand_source", &a.hand_source},
           {"object_source", &a.object_source}, {"inclusion", &a.inclusion}})
    CheckText(*text, where, field);
  for (const auto& n : a.finger_names) CheckText(n, where, "a finger name");
  for (const auto& n : a.joint_names) CheckText(n, where, "a joint name");
  if (m.hand) {
    for (const auto& n : m.hand->link_names) CheckText(n, where, "a /hand link name");
    for (const auto& n : m.hand->preshape_names) CheckText(n, where, "a /hand preshape name");
  }
  const auto P = m.voxel.size();
  const auto F = static_cast<std::size_t>(m.num_fingers), Q = static_cast<std::size_t>(m.num_joints);
  const std::int64_t n_c = m.num_voxels();
  for (int a = 0; a < 3; ++a) Require(m.n[static_cast<std::size_t>(a)] >= 1, "{}: /grid n[{}] = {}; need >= 1", where, a, m.n[static_cast<std::size_t>(a)]);
  Require(std::isfinite(m.resolution) && m.resolution > 0.0, "{}: /grid resolution = {}; need > 0", where, m.resolution);
  Require(m.orientations.size() % 4 == 0 && !m.orientations.empty(), "{}: /orientations has {} values; need O x 4",
          where, m.orientations.size());
  Require(F >= 1 && F <= 16, "{}: {} fingers; need 1..16", where, F);
  Require(m.attrs.finger_names.size() == F, "{}: {} finger names for {} fingers", where, m.attrs.finger_names.size(), F);
  Require(m.attrs.joint_names.size() == Q, "{}: {} joint names for {} joints", where, m.attrs.joint_names.size(), Q);
  auto rows = [&](std::size_t got, std::size_t per, const char* name) {
    Require(got == P * per, "{}: /poses/{} has {} values; need {} ({} poses x {})", where, name, got, P * per, P, per);
  };
  rows(m.orientation.size(), 1, "orientation");
  rows(m.epsilon.size(), 1, "epsilon");
  rows(m.region_size.size(), F, "region_size");
  rows(m.q_goal.size(), Q, "q_goal");
  rows(m.contact_p.size(), F * 3, "contact_p");
  rows(m.contact_n.size(), F * 3, "contact_n");
  rows(m.max_weight.size(), 1, "max_weight");
  // friction_safety 0: no safe_weight (maps before schema 6).
  Require(m.attrs.friction_safety == 0.0 || (m.attrs.friction_safety >= 1.0 && m.attrs.friction_safety <= 10.0),
          "{}: friction_safety = {} at /poses; need 1..10 (or 0: no safe_weight)", where, m.attrs.friction_safety);
  rows(m.safe_weight.size(), m.has_safe_weight() ? 1 : 0, "safe_weight");
  rows(m.finger_mask.size(), 1, "finger_mask");
  rows(m.preshape.size(), 1, "preshape");
  rows(m.contact_link.size(), F, "contact_link");
  rows(m.patch_p.size(), F * kPatchContacts * 3, "patch_p");
  rows(m.patch_n.size(), F * kPatchContacts * 3, "patch_n");
  rows(m.patch_link.size(), F * kPatchContacts, "patch_link");
  rows(m.palm_offset.size(), 3, "palm_offset");
  const auto nc = static_cast<std::size_t>(n_c);
  Require(m.valid_count.size() == nc, "{}: /voxels/valid_count has {} values; the grid has {} voxels", where,
          m.valid_count.size(), nc);
  Require(m.first_pose.size() == nc + 1, "{}: /voxels/first_pose has {} values; need {}", where, m.first_pose.size(), nc + 1);
  Require(m.nearest_valid.size() == nc, "{}: /voxels/nearest_valid has {} values; need {}", where, m.nearest_valid.size(), nc);
  const auto O = m.num_orientations();
  const auto S = m.num_preshapes();
  for (std::size_t i = 0; i < P; ++i) {
    Require(m.voxel[i] < nc, "{}: /poses/voxel[{}] = {}; the grid has {} voxels", where, i, m.voxel[i], nc);
    Require(m.orientation[i] < O, "{}: /poses/orientation[{}] = {}; there are {} orientations", where, i, m.orientation[i], O);
    Require(m.preshape[i] < S, "{}: /poses/preshape[{}] = {}; there are {} preshapes", where, i, m.preshape[i], S);
    if (i > 0) {
      const bool ordered = m.voxel[i - 1] < m.voxel[i] ||
                           (m.voxel[i - 1] == m.voxel[i] && (m.orientation[i - 1] < m.orientation[i] ||
                                                              (m.orientation[i - 1] == m.orientation[i] && m.preshape[i - 1] < m.preshape[i])));
      Require(ordered, "{}: /poses not sorted by (voxel, orientation, preshape) at row {}", where, i);
    }
  }
  Require(m.first_pose[0] == 0 && m.first_pose[nc] == P, "{}: /voxels/first_pose runs {}..{}; need 0..{}", where,
          m.first_pose[0], m.first_pose[nc], P);
  for (std::size_t v = 0; v < nc; ++v) {
    const auto b = m.first_pose[v], e = m.first_pose[v + 1];
    Require(b <= e && m.valid_count[v] == std::min<std::uint32_t>(e - b, 65535),
            "{}: /voxels/first_pose and valid_count disagree at voxel {}", where, v);
    for (auto k = b; k < e; ++k) Require(m.voxel[k] == v, "{}: /voxels/first_pose[{}] points at pose {} of voxel {}", where, v, k, m.voxel[k]);
    const auto nv = m.nearest_valid[v];
    Require(nv >= -1 && nv < static_cast<std::int64_t>(nc) && (nv < 0 || m.valid_count[static_cast<std::size_t>(nv)] > 0),
            "{}: /voxels/nearest_valid[{}] = {} is not a valid voxel", where, v, nv);
  }
  CheckValues(m, where);
  if (m.hand) CheckHand(*m.hand, m, where);
  const MapStats& s = m.stats;
  Require(s.valid == static_cast<std::int64_t>(P), "{}: /stats valid = {} but /poses has {} rows", where, s.valid, P);
  Require(s.goal_collision >= 0 && s.collision + s.unreachable + s.one_finger + s.no_fc + s.goal_collision + s.valid == s.potential,
          "{}: /stats do not add up to potential = {}", where, s.potential);
}

void FillSingleContactColumns(MapData& m) {
  const std::size_t P = m.num_poses(), F = static_cast<std::size_t>(m.num_fingers);
  if (m.hand) {
    HandGeometry& h = *m.hand;
    if (h.finger_method.empty()) h.finger_method.assign(F, 0);
    if (h.preshape_names.empty()) {
      h.preshape_names = {"open"};
      h.preshape_q = h.q_open;
    }
  }
  if (m.preshape.empty()) m.preshape.assign(P, 0);
  if (m.contact_link.empty()) {
    m.contact_link.assign(P * F, -1);
    for (std::size_t i = 0; i < P && m.hand && m.hand->tip_link.size() == F && m.finger_mask.size() == P; ++i)
      for (std::size_t f = 0; f < F; ++f)
        if ((m.finger_mask[i] >> f) & 1u) m.contact_link[i * F + f] = static_cast<std::int16_t>(m.hand->tip_link[f]);
  }
  if (m.patch_p.empty()) m.patch_p.assign(P * F * kPatchContacts * 3, std::numeric_limits<float>::quiet_NaN());
  if (m.patch_n.empty()) m.patch_n.assign(P * F * kPatchContacts * 3, std::numeric_limits<float>::quiet_NaN());
  if (m.patch_link.empty()) m.patch_link.assign(P * F * kPatchContacts, -1);
  if (m.palm_offset.empty()) m.palm_offset.assign(P * 3, 0.0f);
}

float RoundJoint(float q) { return std::isfinite(q) ? std::ldexp(std::nearbyint(std::ldexp(q, 16)), -16) : q; }

namespace {

// WriteMap's parts, in the order it writes them (the content digest covers that order).
// The root's attributes: schema, provenance, the grasp and map parameters.
void WriteRootAttributes(Writer& w, const MapData& m) {
  const hid_t root = w.file();
  const auto& a = m.attrs;
  w.StringAttribute(root, "schema", "graspmap");
  w.Attribute<std::int32_t>(root, "schema_version", kSchemaVersion);  // the layout this writer writes
  w.StringAttribute(root, "hand", a.hand_name);
  w.StringAttribute(root, "hand_sha256", a.hand_sha256);
  w.StringAttribute(root, "object", a.object_name);
  w.StringAttribute(root, "object_sha256", a.object_sha256);
  w.StringListAttribute(root, "finger_names", a.finger_names);
  w.StringListAttribute(root, "joint_names", a.joint_names);
  w.Attribute<double>(root, "mu", a.mu);
  w.Attribute<std::int32_t>(root, "cone_edges", a.cone_edges);
  w.Attribute<double>(root, "alpha", a.alpha);
  w.Attribute<double>(root, "contact_tolerance", a.contact_tolerance);
  w.StringAttribute(root, "inclusion", a.inclusion);
  w.Attribute<double>(root, "resolution", a.resolution);
  w.Attribute<std::int32_t>(root, "k_z", a.k_z);
  w.Attribute<std::int32_t>(root, "k_xy", a.k_xy);
  w.Attribute<std::int32_t>(root, "max_tries", a.max_tries);
  w.Attribute<std::uint64_t>(root, "seed", a.seed);
  w.Attribute<double>(root, "l_hand", a.l_hand);
  w.Attribute<double>(root, "object_mass", a.object_mass);
  w.Attribute<double>(root, "gravity_O", std::vector<double>(a.gravity_O.begin(), a.gravity_O.end()));
  w.Attribute<double>(root, "com_O", std::vector<double>(a.com_O.begin(), a.com_O.end()));
  w.StringAttribute(root, "software_version", a.software_version);
  w.StringAttribute(root, "hand_source", a.hand_source);
  w.StringAttribute(root, "object_source", a.object_source);
  w.StringAttribute(root, "git_commit", a.git_commit);
  w.StringAttribute(root, "created_utc", a.created_utc);
  w.Attribute<double>(root, "compute_seconds", a.compute_seconds);
  w.Attribute<std::int64_t>(root, "evaluated_poses", a.evaluated_poses);
  if (a.approach_axis_P)
    w.Attribute<double>(root, "approach_axis_P", std::vector<double>(a.approach_axis_P->begin(), a.approach_axis_P->end()));
}

// /grid and /orientations.
void WriteGrid(Writer& w, const MapData& m) {
  const hid_t root = w.file();
  {
    Id grid = w.Group(root, "grid");
    w.Attribute<std::int32_t>(grid.get(), "n", std::vector<std::int32_t>(m.n.begin(), m.n.end()));
    w.Attribute<double>(grid.get(), "p_min", std::vector<double>(m.p_min.begin(), m.p_min.end()));
    w.Attribute<double>(grid.get(), "resolution", m.resolution);
  }
  const hsize_t O = m.num_orientations();
  w.Dataset<float>(root, "orientations", {O, 4}, m.orientations);
}

// /poses and /voxels.
void WritePosesAndVoxels(Writer& w, const MapData& m) {
  const hid_t root = w.file();
  const hsize_t P = m.num_poses(), F = static_cast<hsize_t>(m.num_fingers), Q = static_cast<hsize_t>(m.num_joints);
  {
    Id poses = w.Group(root, "poses");
    const hid_t g = poses.get();
    w.Dataset(g, "voxel", {P}, m.voxel);
    w.Dataset(g, "orientation", {P}, m.orientation);
    w.Dataset(g, "epsilon", {P}, m.epsilon);
    w.Dataset(g, "region_size", {P, F}, m.region_size);
    // q_goal to 2^-16 rad (15 urad; at most about 5 um at a 10 cm fingertip, 40x below
    // the planner's 0.2 mm IK tolerance): the lower mantissa bits are IK noise, and
    // clearing them takes the thesis cylinder map from 73 to 63 bytes per valid pose.
    std::vector<float> q = m.q_goal;
    for (float& v : q) v = RoundJoint(v);
    w.Dataset(g, "q_goal", {P, Q}, q);
    w.Dataset(g, "contact_p", {P, F, 3}, m.contact_p, false);
    w.Dataset(g, "contact_n", {P, F, 3}, m.contact_n, false);
    w.Dataset(g, "max_weight", {P}, m.max_weight);
    if (m.has_safe_weight()) {
      w.Dataset(g, "safe_weight", {P}, m.safe_weight);
      w.Attribute<double>(g, "friction_safety", m.attrs.friction_safety);
    }
    w.Dataset(g, "finger_mask", {P}, m.finger_mask);
    const hsize_t K = kPatchContacts;
    w.Dataset(g, "preshape", {P}, m.preshape);
    w.Dataset(g, "contact_link", {P, F}, m.contact_link);
    w.Dataset(g, "patch_p", {P, F, K, 3}, m.patch_p, false);
    w.Dataset(g, "patch_n", {P, F, K, 3}, m.patch_n, false);
    w.Dataset(g, "patch_link", {P, F, K}, m.patch_link);
    w.Dataset(g, "palm_offset", {P, 3}, m.palm_offset);
  }
  {
    Id voxels = w.Group(root, "voxels");
    const hid_t g = voxels.get();
    const auto nc = static_cast<hsize_t>(m.num_voxels());
    w.Dataset(g, "valid_count", {static_cast<hsize_t>(m.n[0]), static_cast<hsize_t>(m.n[1]), static_cast<hsize_t>(m.n[2])},
              m.valid_count);
    w.Dataset(g, "first_pose", {nc + 1}, m.first_pose);
    w.Dataset(g, "nearest_valid", {nc}, m.nearest_valid);
  }
}

void WriteStats(Writer& w, const MapData& m) {
  const hid_t root = w.file();
  {
    Id stats = w.Group(root, "stats");
    const hid_t g = stats.get();
    w.Attribute<std::int64_t>(g, "potential", m.stats.potential);
    w.Attribute<std::int64_t>(g, "collision", m.stats.collision);
    w.Attribute<std::int64_t>(g, "unreachable", m.stats.unreachable);
    w.Attribute<std::int64_t>(g, "one_finger", m.stats.one_finger);
    w.Attribute<std::int64_t>(g, "no_fc", m.stats.no_fc);
    w.Attribute<std::int64_t>(g, "valid", m.stats.valid);
    w.Attribute<std::int64_t>(g, "goal_collision", m.stats.goal_collision);
  }
}

// /object, /hand and /shard, each when the map has it.
void WriteObject(Writer& w, const MapData& m) {
  const hid_t root = w.file();
  if (m.object) {
    const ObjectGeometry& o = *m.object;
    Id object = w.Group(root, "object");
    const hid_t g = object.get();
    w.Dataset(g, "vertices", {o.vertices.size() / 3, 3}, o.vertices);
    w.Dataset(g, "triangles", {o.triangles.size() / 3, 3}, o.triangles);
    w.Attribute<std::int64_t>(g, "decimated_from", o.decimated_from);
    w.Attribute<double>(g, "bbox_min", std::vector<double>(o.bbox_min.begin(), o.bbox_min.end()));
    w.Attribute<double>(g, "bbox_max", std::vector<double>(o.bbox_max.begin(), o.bbox_max.end()));
    const GravityCylinder& c = o.cylinder;
    w.Attribute<double>(g, "cylinder_up", std::vector<double>(c.up_O.data(), c.up_O.data() + 3));
    w.Attribute<double>(g, "r_c", c.r_c);
    w.Attribute<double>(g, "h_t", c.h_t);
    w.Attribute<double>(g, "h_b", c.h_b);
  }
}

void WriteHand(Writer& w, const MapData& m, const std::filesystem::path& path) {
  const hid_t root = w.file();
  if (m.hand) {
    const HandGeometry& h = *m.hand;
    for (const auto& name : h.link_names)
      Require(name.find(',') == std::string::npos, "{}: /hand link name \"{}\" has a comma; link names are stored "
              "comma-separated", path.string(), name);
    Id hand = w.Group(root, "hand");
    const hid_t g = hand.get();
    w.StringListAttribute(g, "link_names", h.link_names);
    w.Attribute<std::int32_t>(g, "link_parent", h.link_parent);
    w.Attribute<double>(g, "joint_origin", h.joint_origin);
    w.Attribute<double>(g, "joint_axis", h.joint_axis);
    w.Attribute<std::int32_t>(g, "joint_kind", h.joint_kind);
    w.Attribute<std::int32_t>(g, "joint_dof", h.joint_dof);
    w.Attribute<double>(g, "joint_coeff", h.joint_coeff);
    w.Attribute<double>(g, "joint_offset", h.joint_offset);
    w.Attribute<std::int32_t>(g, "palm_link", h.palm_link);
    w.Attribute<double>(g, "dof_lower", h.dof_lower);
    w.Attribute<double>(g, "dof_upper", h.dof_upper);
    w.Attribute<double>(g, "dof_effort", h.dof_effort);
    w.Attribute<double>(g, "q_open", h.q_open);
    w.Attribute<std::int32_t>(g, "tip_link", h.tip_link);
    w.Attribute<double>(g, "tip_center", h.tip_center);
    w.Attribute<double>(g, "tip_radius", h.tip_radius);
    w.Attribute<std::uint16_t>(g, "finger_dofs", h.finger_dofs);
    w.Attribute<std::int32_t>(g, "finger_method", h.finger_method);
    w.StringListAttribute(g, "preshape_names", h.preshape_names);
    w.Attribute<double>(g, "preshape_q", h.preshape_q);
    w.StringAttribute(g, "contact_model", h.contact_model);
    w.Attribute<double>(g, "torsion_coefficient", h.torsion_coefficient);
    w.Attribute<double>(g, "torque_scale", h.torque_scale);
    w.Attribute<std::int32_t>(g, "ray_rings", h.ray_rings);
    w.Attribute<std::int32_t>(g, "ray_max_iterations", h.ray_max_iterations);
    w.Attribute<double>(g, "ray_tolerance", h.ray_tolerance);
    w.Attribute<double>(g, "ray_max_normal_force", h.ray_max_normal_force);
    w.Attribute<double>(g, "cover_overshoot", h.cover_overshoot);
    w.Dataset(g, "sphere_link", {h.sphere_link.size()}, h.sphere_link);
    w.Dataset(g, "sphere_center", {h.sphere_radius.size(), 3}, h.sphere_center);
    w.Dataset(g, "sphere_radius", {h.sphere_radius.size()}, h.sphere_radius);
  }
}

void WriteShard(Writer& w, const MapData& m) {
  const hid_t root = w.file();
  if (m.shard) {
    const ShardInfo& sh = *m.shard;
    Id shard = w.Group(root, "shard");
    const hid_t g = shard.get();
    w.Attribute<std::int32_t>(g, "index", sh.index);
    w.Attribute<std::int32_t>(g, "count", sh.count);
    w.StringAttribute(g, "job_fingerprint", sh.job_fingerprint);
    w.Attribute<std::int64_t>(g, "chunk_voxels", sh.chunk_voxels);
    const hsize_t K = sh.chunks.size();
    std::vector<std::int64_t> range, stats, evaluated;
    std::vector<double> seconds;
    for (const auto& c : sh.chunks) {
      range.insert(range.end(), {c.first_voxel, c.last_voxel});
      stats.insert(stats.end(), {c.stats.potential, c.stats.collision, c.stats.unreachable, c.stats.one_finger,
                                 c.stats.no_fc, c.stats.valid, c.stats.goal_collision});
      evaluated.push_back(c.evaluated);
      seconds.push_back(c.seconds);
    }
    w.Dataset(g, "chunk_ranges", {K, 2}, range);
    w.Dataset(g, "chunk_stats", {K, 7}, stats);
    w.Dataset(g, "chunk_evaluated", {K}, evaluated);
    w.Dataset(g, "chunk_seconds", {K}, seconds);
  }
}

}  // namespace

Compression WriteMap(const MapData& m, const std::filesystem::path& path, const WriteOptions& options) {
  Require(options.level >= 1 && options.level <= 9, "compression level = {}; need 1..9", options.level);
  CheckConsistent(m, path.string());
  QuietErrors quiet;
  Compression c = options.compression;
  if (c == Compression::kAuto) c = BloscAvailable() ? Compression::kBlosc : Compression::kDeflate;
  if (c == Compression::kBlosc)
    Require(BloscAvailable(), "{}: blosc compression asked for, but the HDF5 blosc filter plugin (id 32001) is not "
            "available; install hdf5-filter-plugin-blosc-serial or use deflate", path.string());
  // A fresh exclusive temporary beside the target, renamed over it when complete; those
  // of writers killed before (kill -9 during a repack) go first.
  RemoveStaleTempFiles(path);
  TempFile tmp(path);
  {
    tmp.CheckStillOurs();
    Writer w(tmp.path(), options, c);
    const hid_t root = w.file();
    WriteRootAttributes(w, m);
    WriteGrid(w, m);
    WritePosesAndVoxels(w, m);
    WriteStats(w, m);
    WriteObject(w, m);
    WriteHand(w, m, path);
    WriteShard(w, m);
    // Last: the digest of everything above (not of itself).
    w.StringAttribute(root, kDigestAttribute, w.digest().Finish(), false);
    w.Close();
  }
  tmp.Commit();  // fsync (the data is on disk before the rename makes it visible), rename
  return c;
}

namespace {

// ReadMap's parts, in the order it reads them (the content digest covers that order).
// The root's attributes: schema, provenance, the grasp and map parameters.
void ReadRootAttributes(Reader& r, const std::string& file, MapData& m) {
  const hid_t root = r.file();
  Require(r.HasAttribute(root, "schema"), "{}: not a graspmap map (no schema attribute)", file);
  const std::string schema = r.String(root, "/", "schema");
  Require(schema == "graspmap", "{}: schema = \"{}\"; expected \"graspmap\"", file, schema);
  m.schema_version = r.Scalar<std::int32_t>(root, "/", "schema_version");
  Require(m.schema_version >= 1 && m.schema_version <= kSchemaVersion,
          "{}: schema_version = {}; this graspmap reads 1..{}", file, m.schema_version, kSchemaVersion);
  if (m.schema_version >= 4) {
    const unsigned superblock = r.SuperblockVersion();
    Require(superblock >= 2, "{}: schema_version {} but HDF5 superblock version {}: schema 4 maps are written in the "
            "checksummed 1.10 format; the file was rewritten by another program", file, m.schema_version, superblock);
  }
  auto& a = m.attrs;
  a.hand_name = r.String(root, "/", "hand");
  a.hand_sha256 = r.String(root, "/", "hand_sha256");
  a.object_name = r.String(root, "/", "object");
  a.object_sha256 = r.String(root, "/", "object_sha256");
  a.finger_names = r.StringList(root, "/", "finger_names");
  a.joint_names = r.StringList(root, "/", "joint_names");
  a.mu = r.Scalar<double>(root, "/", "mu");
  a.cone_edges = r.Scalar<std::int32_t>(root, "/", "cone_edges");
  a.alpha = r.Scalar<double>(root, "/", "alpha");
  if (m.schema_version >= 2) a.contact_tolerance = r.Scalar<double>(root, "/", "contact_tolerance");
  if (m.schema_version >= 3) {
    a.inclusion = r.String(root, "/", "inclusion");
    Require(a.inclusion == "thesis" || a.inclusion == "search-zone" || a.inclusion == "strict",
            "{}: inclusion = \"{}\" at /; need thesis, search-zone or strict", file, a.inclusion);
  }
  a.resolution = r.Scalar<double>(root, "/", "resolution");
  a.k_z = r.Scalar<std::int32_t>(root, "/", "k_z");
  a.k_xy = r.Scalar<std::int32_t>(root, "/", "k_xy");
  a.max_tries = r.Scalar<std::int32_t>(root, "/", "max_tries");
  a.seed = r.Scalar<std::uint64_t>(root, "/", "seed");
  a.l_hand = r.Scalar<double>(root, "/", "l_hand");
  a.object_mass = r.Scalar<double>(root, "/", "object_mass");
  const auto g = r.Attribute<double>(root, "/", "gravity_O", 3);
  std::copy(g.begin(), g.end(), a.gravity_O.begin());
  const auto com = r.Attribute<double>(root, "/", "com_O", 3);
  std::copy(com.begin(), com.end(), a.com_O.begin());
  a.software_version = r.String(root, "/", "software_version");
  a.git_commit = r.String(root, "/", "git_commit");
  a.created_utc = r.String(root, "/", "created_utc");
  if (m.schema_version >= 8) {
    a.hand_source = r.String(root, "/", "hand_source");
    a.object_source = r.String(root, "/", "object_source");
  }
  a.compute_seconds = r.Scalar<double>(root, "/", "compute_seconds");
  // Provenance only, and added within version 1: optional.
  a.evaluated_poses = r.HasAttribute(root, "evaluated_poses") ? r.Scalar<std::int64_t>(root, "/", "evaluated_poses") : -1;
  if (r.HasAttribute(root, "approach_axis_P")) {
    const auto axis = r.Attribute<double>(root, "/", "approach_axis_P", 3);
    a.approach_axis_P = std::array<double, 3>{axis[0], axis[1], axis[2]};
    const double norm = std::sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    Require(std::abs(norm - 1.0) < 1e-6, "{}: approach_axis_P has length {}; need a unit vector", file, norm);
  }
}

// /grid, /orientations and /stats.
void ReadGridAndStats(Reader& r, const std::string& file, MapData& m) {
  const hid_t root = r.file();
  auto& a = m.attrs;
  {
    Id grid = r.Open(root, "", "grid");
    const auto n = r.Attribute<std::int32_t>(grid.get(), "/grid", "n", 3);
    for (int i = 0; i < 3; ++i) {
      Require(n[static_cast<std::size_t>(i)] >= 1 && n[static_cast<std::size_t>(i)] <= 1'000'000,
              "{}: /grid n[{}] = {}; need 1..1000000", file, i, n[static_cast<std::size_t>(i)]);
      m.n[static_cast<std::size_t>(i)] = n[static_cast<std::size_t>(i)];
    }
    const auto p = r.Attribute<double>(grid.get(), "/grid", "p_min", 3);
    std::copy(p.begin(), p.end(), m.p_min.begin());
    m.resolution = r.Scalar<double>(grid.get(), "/grid", "resolution");
  }
  Require(a.k_z >= 1 && a.k_xy >= 1 && static_cast<std::int64_t>(a.k_z) * a.k_xy <= 65535,
          "{}: k_z = {}, k_xy = {}; need k_z * k_xy in 1..65535", file, a.k_z, a.k_xy);
  const hsize_t O = static_cast<hsize_t>(a.k_z) * static_cast<hsize_t>(a.k_xy);
  m.orientations = r.Dataset<float>(root, "", "orientations", {O, 4});
  m.num_fingers = static_cast<int>(a.finger_names.size());
  m.num_joints = static_cast<int>(a.joint_names.size());
  {
    Id stats = r.Open(root, "", "stats");
    const hid_t s = stats.get();
    m.stats.potential = r.Scalar<std::int64_t>(s, "/stats", "potential");
    m.stats.collision = r.Scalar<std::int64_t>(s, "/stats", "collision");
    m.stats.unreachable = r.Scalar<std::int64_t>(s, "/stats", "unreachable");
    m.stats.one_finger = r.Scalar<std::int64_t>(s, "/stats", "one_finger");
    m.stats.no_fc = r.Scalar<std::int64_t>(s, "/stats", "no_fc");
    m.stats.valid = r.Scalar<std::int64_t>(s, "/stats", "valid");
    if (m.schema_version >= 2) m.stats.goal_collision = r.Scalar<std::int64_t>(s, "/stats", "goal_collision");
  }
  Require(m.stats.valid >= 0 && m.stats.valid <= (std::int64_t{1} << 32), "{}: /stats valid = {}; out of range", file,
          m.stats.valid);
}

// /poses and /voxels.
void ReadPosesAndVoxels(Reader& r, MapData& m) {
  const hid_t root = r.file();
  auto& a = m.attrs;
  const auto P = static_cast<hsize_t>(m.stats.valid);
  const hsize_t F = static_cast<hsize_t>(m.num_fingers), Q = static_cast<hsize_t>(m.num_joints);
  {
    Id poses = r.Open(root, "", "poses");
    const hid_t p = poses.get();
    m.voxel = r.Dataset<std::uint32_t>(p, "/poses", "voxel", {P});
    m.orientation = r.Dataset<std::uint16_t>(p, "/poses", "orientation", {P});
    m.epsilon = r.Dataset<float>(p, "/poses", "epsilon", {P});
    m.region_size = r.Dataset<std::uint16_t>(p, "/poses", "region_size", {P, F});
    m.q_goal = r.Dataset<float>(p, "/poses", "q_goal", {P, Q});
    m.contact_p = r.Dataset<float>(p, "/poses", "contact_p", {P, F, 3});
    m.contact_n = r.Dataset<float>(p, "/poses", "contact_n", {P, F, 3});
    m.max_weight = r.Dataset<float>(p, "/poses", "max_weight", {P});
    // Schema 6; optional so that maps assembled without it (tests, tools) still write.
    if (m.schema_version >= 6 && r.HasLink(p, "safe_weight")) {
      m.safe_weight = r.Dataset<float>(p, "/poses", "safe_weight", {P});
      a.friction_safety = r.Scalar<double>(p, "/poses", "friction_safety");
    }
    m.finger_mask = r.Dataset<std::uint16_t>(p, "/poses", "finger_mask", {P});
    if (m.schema_version >= 7) {
      const hsize_t K = kPatchContacts;
      m.preshape = r.Dataset<std::uint8_t>(p, "/poses", "preshape", {P});
      m.contact_link = r.Dataset<std::int16_t>(p, "/poses", "contact_link", {P, F});
      m.patch_p = r.Dataset<float>(p, "/poses", "patch_p", {P, F, K, 3});
      m.patch_n = r.Dataset<float>(p, "/poses", "patch_n", {P, F, K, 3});
      m.patch_link = r.Dataset<std::int16_t>(p, "/poses", "patch_link", {P, F, K});
      m.palm_offset = r.Dataset<float>(p, "/poses", "palm_offset", {P, 3});
    }
  }
  {
    Id voxels = r.Open(root, "", "voxels");
    const hid_t v = voxels.get();
    const auto nc = static_cast<hsize_t>(m.num_voxels());
    m.valid_count = r.Dataset<std::uint16_t>(
        v, "/voxels", "valid_count", {static_cast<hsize_t>(m.n[0]), static_cast<hsize_t>(m.n[1]), static_cast<hsize_t>(m.n[2])});
    m.first_pose = r.Dataset<std::uint32_t>(v, "/voxels", "first_pose", {nc + 1});
    m.nearest_valid = r.Dataset<std::int32_t>(v, "/voxels", "nearest_valid", {nc});
  }
}

// /object: the display mesh, its box and the eq. 4.8 cylinder (optional).
void ReadObject(Reader& r, const std::string& file, MapData& m) {
  const hid_t root = r.file();
  if (r.HasLink(root, "object")) {
    Id object = r.Open(root, "", "object");
    const hid_t g = object.get();
    ObjectGeometry o;
    const auto vd = r.Dims(g, "/object", "vertices"), td = r.Dims(g, "/object", "triangles");
    Require(vd.size() == 2 && vd[1] == 3 && td.size() == 2 && td[1] == 3, "{}: /object/vertices and /object/triangles "
            "must be [V, 3] and [T, 3]", file);
    o.vertices = r.Dataset<float>(g, "/object", "vertices", vd);
    o.triangles = r.Dataset<std::uint32_t>(g, "/object", "triangles", td);
    for (std::size_t i = 0; i < o.triangles.size(); ++i)
      Require(o.triangles[i] < vd[0], "{}: /object/triangles value {} = {}; the mesh has {} vertices", file, i,
              o.triangles[i], vd[0]);
    o.decimated_from = r.Scalar<std::int64_t>(g, "/object", "decimated_from");
    auto vec3 = [&](const char* name, std::array<double, 3>& out) {
      const auto v = r.Attribute<double>(g, "/object", name, 3);
      std::copy(v.begin(), v.end(), out.begin());
    };
    vec3("bbox_min", o.bbox_min);
    vec3("bbox_max", o.bbox_max);
    GravityCylinder& c = o.cylinder;
    const auto up = r.Attribute<double>(g, "/object", "cylinder_up", 3);
    c.up_O = Eigen::Vector3d(up[0], up[1], up[2]);
    c.r_c = r.Scalar<double>(g, "/object", "r_c");
    c.h_t = r.Scalar<double>(g, "/object", "h_t");
    c.h_b = r.Scalar<double>(g, "/object", "h_b");
    Require(c.r_c >= 0.0 && c.h_t >= 0.0 && c.h_b >= 0.0 && std::isfinite(c.r_c + c.h_t + c.h_b),
            "{}: /object inscribed cylinder r_c = {}, h_t = {}, h_b = {}; need finite values >= 0", file, c.r_c, c.h_t, c.h_b);
    m.object = std::move(o);
  }
}

// /hand: the kinematic tree and sphere cover of schema 5 and later (optional).
void ReadHand(Reader& r, const std::string& file, MapData& m) {
  const hid_t root = r.file();
  if (m.schema_version >= 5 && r.HasLink(root, "hand")) {
    Id hand = r.Open(root, "", "hand");
    const hid_t g = hand.get();
    HandGeometry h;
    h.link_names = r.StringList(g, "/hand", "link_names");
    const std::size_t L = h.link_names.size(), Q = static_cast<std::size_t>(m.num_joints),
                      F = static_cast<std::size_t>(m.num_fingers);
    Require(L >= 1 && L <= 4096, "{}: /hand has {} links; need 1..4096", file, L);
    h.link_parent = r.Attribute<std::int32_t>(g, "/hand", "link_parent", L);
    h.joint_origin = r.Attribute<double>(g, "/hand", "joint_origin", 7 * L);
    h.joint_axis = r.Attribute<double>(g, "/hand", "joint_axis", 3 * L);
    h.joint_kind = r.Attribute<std::int32_t>(g, "/hand", "joint_kind", L);
    h.joint_dof = r.Attribute<std::int32_t>(g, "/hand", "joint_dof", L);
    h.joint_coeff = r.Attribute<double>(g, "/hand", "joint_coeff", L);
    h.joint_offset = r.Attribute<double>(g, "/hand", "joint_offset", L);
    h.palm_link = r.Scalar<std::int32_t>(g, "/hand", "palm_link");
    h.dof_lower = r.Attribute<double>(g, "/hand", "dof_lower", Q);
    h.dof_upper = r.Attribute<double>(g, "/hand", "dof_upper", Q);
    h.dof_effort = r.Attribute<double>(g, "/hand", "dof_effort", Q);
    h.q_open = r.Attribute<double>(g, "/hand", "q_open", Q);
    h.tip_link = r.Attribute<std::int32_t>(g, "/hand", "tip_link", F);
    h.tip_center = r.Attribute<double>(g, "/hand", "tip_center", 3 * F);
    h.tip_radius = r.Attribute<double>(g, "/hand", "tip_radius", F);
    h.finger_dofs = r.Attribute<std::uint16_t>(g, "/hand", "finger_dofs", F * Q);
    if (m.schema_version >= 7) {
      h.finger_method = r.Attribute<std::int32_t>(g, "/hand", "finger_method", F);
      h.preshape_names = r.StringList(g, "/hand", "preshape_names");
      Require(h.preshape_names.size() >= 1 && h.preshape_names.size() <= 255, "{}: /hand has {} preshapes; need 1..255", file,
              h.preshape_names.size());
      h.preshape_q = r.Attribute<double>(g, "/hand", "preshape_q", h.preshape_names.size() * Q);
    } else {
      h.finger_method.assign(F, 0);
      h.preshape_names = {"open"};
      h.preshape_q = h.q_open;
    }
    h.contact_model = r.String(g, "/hand", "contact_model");
    h.torsion_coefficient = r.Scalar<double>(g, "/hand", "torsion_coefficient");
    h.torque_scale = r.Scalar<double>(g, "/hand", "torque_scale");
    h.ray_rings = r.Scalar<std::int32_t>(g, "/hand", "ray_rings");
    h.ray_max_iterations = r.Scalar<std::int32_t>(g, "/hand", "ray_max_iterations");
    h.ray_tolerance = r.Scalar<double>(g, "/hand", "ray_tolerance");
    h.ray_max_normal_force = r.Scalar<double>(g, "/hand", "ray_max_normal_force");
    h.cover_overshoot = r.Scalar<double>(g, "/hand", "cover_overshoot");
    const auto sd = r.Dims(g, "/hand", "sphere_radius");
    Require(sd.size() == 1, "{}: /hand/sphere_radius must be [S]", file);
    const hsize_t S = sd[0];
    h.sphere_link = r.Dataset<std::int32_t>(g, "/hand", "sphere_link", {S});
    h.sphere_center = r.Dataset<float>(g, "/hand", "sphere_center", {S, 3});
    h.sphere_radius = r.Dataset<float>(g, "/hand", "sphere_radius", {S});
    m.hand = std::move(h);
  }
}

// Maps before schema 7 (see FillSingleContactColumns).
void FillClosingDefaults(MapData& m) {
  if (m.schema_version < 7) FillSingleContactColumns(m);
}

// /shard: one shard's chunks of a sharded build (refused unless allowed).
void ReadShard(Reader& r, const std::string& file, const ReadOptions& options, MapData& m) {
  const hid_t root = r.file();
  if (r.HasLink(root, "shard")) {
    Id shard = r.Open(root, "", "shard");
    const hid_t g = shard.get();
    ShardInfo sh;
    sh.index = r.Scalar<std::int32_t>(g, "/shard", "index");
    sh.count = r.Scalar<std::int32_t>(g, "/shard", "count");
    Require(sh.count >= 1 && sh.index >= 0 && sh.index < sh.count, "{}: /shard index = {}, count = {}; need 0 <= index < count",
            file, sh.index, sh.count);
    Require(options.allow_shard,
            "{}: this is shard {} of {} of a sharded build, not a whole map; join the shards with "
            "`graspmap merge PART... -o MAP.h5`", file, sh.index, sh.count);
    sh.job_fingerprint = r.String(g, "/shard", "job_fingerprint");
    sh.chunk_voxels = r.Scalar<std::int64_t>(g, "/shard", "chunk_voxels");
    const std::int64_t nc = m.num_voxels();
    Require(sh.chunk_voxels >= 1 && sh.chunk_voxels <= nc + 1, "{}: /shard chunk_voxels = {}; the grid has {} voxels", file,
            sh.chunk_voxels, nc);
    const hsize_t K = static_cast<hsize_t>((nc + sh.chunk_voxels - 1) / sh.chunk_voxels);
    const auto dims = r.Dims(g, "/shard", "chunk_seconds");
    Require(dims.size() == 1 && dims[0] <= K, "{}: /shard/chunk_seconds has {} rows; the grid has {} chunks", file,
            dims.empty() ? 0 : dims[0], K);
    const hsize_t k = dims[0];
    const auto range = r.Dataset<std::int64_t>(g, "/shard", "chunk_ranges", {k, 2});
    const hsize_t ns = m.schema_version >= 2 ? 7 : 6;  // schema 2 adds goal_collision
    const auto stats = r.Dataset<std::int64_t>(g, "/shard", "chunk_stats", {k, ns});
    const auto evaluated = r.Dataset<std::int64_t>(g, "/shard", "chunk_evaluated", {k});
    const auto seconds = r.Dataset<double>(g, "/shard", "chunk_seconds", {k});
    MapStats sum;
    for (hsize_t i = 0; i < k; ++i) {
      ShardChunk c;
      c.first_voxel = range[2 * i];
      c.last_voxel = range[2 * i + 1];
      Require(c.first_voxel >= 0 && c.first_voxel < c.last_voxel && c.last_voxel <= nc &&
                  (i == 0 || c.first_voxel >= sh.chunks.back().last_voxel),
              "{}: /shard/chunk_ranges row {} = [{}, {}); need increasing ranges within 0..{}", file, i, c.first_voxel,
              c.last_voxel, nc);
      const std::int64_t* s = &stats[ns * i];
      c.stats = {s[0], s[1], s[2], s[3], s[4], s[5], ns > 6 ? s[6] : 0};
      c.evaluated = evaluated[i];
      c.seconds = seconds[i];
      sum += c.stats;
      sh.chunks.push_back(c);
    }
    Require(sum == m.stats, "{}: /shard/chunk_stats do not add up to /stats (valid {} vs {})", file, sum.valid, m.stats.valid);
    m.shard = std::move(sh);
  }
}

// Schema 4 and later: the stored content digest against the one of what was read.
void CheckDigest(Reader& r, const std::string& file, const MapData& m) {
  const hid_t root = r.file();
  if (m.schema_version >= 4) {
    Require(r.HasAttribute(root, kDigestAttribute), "{}: attribute {} of / is missing (schema {} maps carry one)", file,
            kDigestAttribute, m.schema_version);
    const std::string stored = r.String(root, "/", kDigestAttribute, false);
    const std::string computed = r.digest().Finish();
    Require(stored == computed, "{}: content digest mismatch (stored {}, computed {}): the file was modified or damaged",
            file, stored.substr(0, 32), computed);
  }
}

}  // namespace

MapData ReadMap(const std::filesystem::path& path, const ReadOptions& options) {
  QuietErrors quiet;
  Reader r(path, options.max_bytes);
  const std::string file = path.string();
  MapData m;
  ReadRootAttributes(r, file, m);
  ReadGridAndStats(r, file, m);
  ReadPosesAndVoxels(r, m);
  ReadObject(r, file, m);
  ReadHand(r, file, m);
  FillClosingDefaults(m);
  ReadShard(r, file, options, m);
  CheckDigest(r, file, m);
  CheckConsistent(m, file);
  return m;
}

}  // namespace graspmap::store
