// The map file (issue 5): round trip with both compressions, atomic writes that never
// damage an existing map, and clear errors for broken files.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>
#include <hdf5.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <random>

#include "graspmap/core/error.h"
#include "graspmap/store/export.h"
#include "graspmap/store/map_file.h"
#include "test_support.h"

namespace graspmap::store {
namespace {

using ::testing::HasSubstr;

// A consistent synthetic map: a 5 x 4 x 3 grid, 6 orientations, 3 fingers, 7 joints.
MapData Synthetic(std::uint64_t seed = 1) {
  std::mt19937_64 rng(seed);
  MapData m;
  m.attrs.hand_name = "hand";
  m.attrs.object_name = "object";
  m.attrs.hand_sha256 = std::string(64, 'a');
  m.attrs.object_sha256 = std::string(64, 'b');
  m.attrs.finger_names = {"thumb", "index", "middle"};
  for (int j = 0; j < 7; ++j) m.attrs.joint_names.push_back("j" + std::to_string(j));
  m.attrs.mu = 0.5;
  m.attrs.cone_edges = 6;
  m.attrs.friction_safety = 1.5;
  m.attrs.alpha = 0.5;
  m.attrs.object_mass = 0.3;
  m.attrs.inclusion = "search-zone";
  m.attrs.resolution = 0.02;
  m.attrs.k_z = 6;
  m.attrs.k_xy = 1;
  m.attrs.max_tries = 100;
  m.attrs.seed = 9;
  m.attrs.software_version = "test";
  m.n = {5, 4, 3};
  m.p_min = {-0.05, -0.04, -0.03};
  m.resolution = 0.02;
  for (int o = 0; o < 6; ++o)
    for (const float v : {1.0f, 0.0f, 0.0f, 0.0f}) m.orientations.push_back(v);
  m.num_fingers = 3;
  m.num_joints = 7;
  const auto nc = static_cast<std::uint32_t>(m.num_voxels());
  m.valid_count.assign(nc, 0);
  for (std::uint32_t v = 0; v < nc; ++v)
    for (std::uint16_t o = 0; o < 6; ++o) {
      if (rng() % 7 != 0) continue;
      m.voxel.push_back(v);
      m.orientation.push_back(o);
      m.epsilon.push_back(static_cast<float>(rng() % 1000) * 1e-5f);
      m.max_weight.push_back(static_cast<float>(rng() % 1000) * 0.01f);
      m.safe_weight.push_back(0.625f * m.max_weight.back());  // no draw: the other columns stay as they were
      m.finger_mask.push_back(static_cast<std::uint16_t>(1 + rng() % 7));
      for (int f = 0; f < 3; ++f) m.region_size.push_back(static_cast<std::uint16_t>(rng() % 20));
      for (int j = 0; j < 7; ++j) m.q_goal.push_back(static_cast<float>(rng() % 100) * 0.01f);
      // Fingers not in the grasp: NaN; the others a point and a unit axis normal.
      for (int f = 0; f < 3; ++f) {
        const bool used = (m.finger_mask.back() >> f) & 1;
        const int axis = static_cast<int>(rng() % 3);
        for (int k = 0; k < 3; ++k) {
          m.contact_p.push_back(used ? static_cast<float>(rng() % 100) * 1e-3f : NAN);
          m.contact_n.push_back(used ? (k == axis ? (rng() % 2 ? 1.0f : -1.0f) : 0.0f) : NAN);
        }
      }
      ++m.valid_count[v];
    }
  m.first_pose.assign(nc + 1, 0);
  for (std::uint32_t v = 0; v < nc; ++v) m.first_pose[v + 1] = m.first_pose[v] + m.valid_count[v];
  for (std::uint32_t v = 0; v < nc; ++v) {
    std::int32_t best = -1;
    for (std::uint32_t u = 0; u < nc && best < 0; ++u)
      if (m.valid_count[u]) best = static_cast<std::int32_t>(u);
    m.nearest_valid.push_back(m.valid_count[v] ? static_cast<std::int32_t>(v) : best);
  }
  m.stats.valid = static_cast<std::int64_t>(m.voxel.size());
  m.stats.potential = nc * 6;
  m.stats.unreachable = m.stats.potential - m.stats.valid;
  FillSingleContactColumns(m);
  return m;
}

void ExpectSameData(const MapData& a, const MapData& b) {
  EXPECT_EQ(a.n, b.n);
  EXPECT_EQ(a.p_min, b.p_min);
  EXPECT_EQ(a.orientations, b.orientations);
  EXPECT_EQ(a.voxel, b.voxel);
  EXPECT_EQ(a.orientation, b.orientation);
  EXPECT_EQ(a.epsilon, b.epsilon);
  EXPECT_EQ(a.region_size, b.region_size);
  // q_goal is stored rounded to 2^-16 rad: within half a step of what was written.
  ASSERT_EQ(a.q_goal.size(), b.q_goal.size());
  for (std::size_t i = 0; i < a.q_goal.size(); ++i) {
    EXPECT_EQ(RoundJoint(a.q_goal[i]), b.q_goal[i]);
    EXPECT_LE(std::abs(a.q_goal[i] - b.q_goal[i]), std::ldexp(1.0f, -17));
  }
  ASSERT_EQ(a.contact_p.size(), b.contact_p.size());
  for (std::size_t i = 0; i < a.contact_p.size(); ++i)  // NaN marks unused fingers
    EXPECT_TRUE(a.contact_p[i] == b.contact_p[i] || (std::isnan(a.contact_p[i]) && std::isnan(b.contact_p[i])));
  ASSERT_EQ(a.contact_n.size(), b.contact_n.size());
  for (std::size_t i = 0; i < a.contact_n.size(); ++i)
    EXPECT_TRUE(a.contact_n[i] == b.contact_n[i] || (std::isnan(a.contact_n[i]) && std::isnan(b.contact_n[i])));
  EXPECT_EQ(a.max_weight, b.max_weight);
  EXPECT_EQ(a.safe_weight, b.safe_weight);
  EXPECT_EQ(a.attrs.friction_safety, b.attrs.friction_safety);
  EXPECT_EQ(a.finger_mask, b.finger_mask);
  EXPECT_EQ(a.valid_count, b.valid_count);
  EXPECT_EQ(a.first_pose, b.first_pose);
  EXPECT_EQ(a.nearest_valid, b.nearest_valid);
  EXPECT_EQ(a.stats, b.stats);
  EXPECT_EQ(a.attrs.finger_names, b.attrs.finger_names);
  EXPECT_EQ(a.attrs.joint_names, b.attrs.joint_names);
  EXPECT_EQ(a.attrs.hand_sha256, b.attrs.hand_sha256);
  EXPECT_EQ(a.attrs.mu, b.attrs.mu);
  EXPECT_EQ(a.attrs.inclusion, b.attrs.inclusion);
  EXPECT_EQ(a.attrs.seed, b.attrs.seed);
}

TEST(MapFile, RoundTripDeflateAndBlosc) {
  const auto dir = test::FreshDir("store_roundtrip");
  const MapData m = Synthetic();
  ASSERT_GT(m.num_poses(), 5u);
  WriteOptions deflate;
  deflate.compression = Compression::kDeflate;
  EXPECT_EQ(WriteMap(m, dir / "d.h5", deflate), Compression::kDeflate);
  ExpectSameData(m, ReadMap(dir / "d.h5"));
  if (!BloscAvailable()) GTEST_SKIP() << "HDF5 blosc plugin not installed";
  WriteOptions blosc;
  blosc.compression = Compression::kBlosc;
  blosc.chunk_rows = 16;  // several chunks, some too small for blosc (stored unfiltered)
  EXPECT_EQ(WriteMap(m, dir / "b.h5", blosc), Compression::kBlosc);
  ExpectSameData(m, ReadMap(dir / "b.h5"));
  EXPECT_EQ(WriteMap(m, dir / "a.h5"), Compression::kBlosc);  // auto prefers blosc
}

TEST(MapFile, EmptyMapRoundTrips) {
  const auto dir = test::FreshDir("store_empty");
  MapData m = Synthetic();
  m.voxel.clear();
  m.orientation.clear();
  m.epsilon.clear();
  m.region_size.clear();
  m.q_goal.clear();
  m.contact_p.clear();
  m.contact_n.clear();
  m.max_weight.clear();
  m.safe_weight.clear();
  m.finger_mask.clear();
  m.preshape.clear();
  m.contact_link.clear();
  m.patch_p.clear();
  m.patch_n.clear();
  m.patch_link.clear();
  m.palm_offset.clear();
  std::fill(m.valid_count.begin(), m.valid_count.end(), 0);
  std::fill(m.first_pose.begin(), m.first_pose.end(), 0);
  std::fill(m.nearest_valid.begin(), m.nearest_valid.end(), -1);
  m.stats.valid = 0;
  m.stats.unreachable = m.stats.potential;
  WriteMap(m, dir / "e.h5");
  ExpectSameData(m, ReadMap(dir / "e.h5"));
}

// /object and approach_axis_P round trip; a triangle naming a missing vertex is named.
TEST(MapFile, ObjectGeometryRoundTrips) {
  const auto dir = test::FreshDir("store_object");
  MapData m = Synthetic();
  ObjectGeometry o;
  o.vertices = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
  o.triangles = {0, 1, 2, 0, 2, 3};
  o.decimated_from = 100;
  o.bbox_min = {0, 0, 0};
  o.bbox_max = {1, 1, 1};
  o.cylinder = {Eigen::Vector3d::UnitZ(), 0.1, 0.2, 0.3};
  m.object = o;
  m.attrs.approach_axis_P = std::array<double, 3>{1.0, 0.0, 0.0};
  WriteMap(m, dir / "o.h5");
  const MapData r = ReadMap(dir / "o.h5");
  ASSERT_TRUE(r.object.has_value());
  EXPECT_EQ(r.object->vertices, o.vertices);
  EXPECT_EQ(r.object->triangles, o.triangles);
  EXPECT_EQ(r.object->decimated_from, 100);
  EXPECT_EQ(r.object->cylinder, (GravityCylinder{Eigen::Vector3d::UnitZ(), 0.1, 0.2, 0.3}));
  EXPECT_EQ(r.attrs.approach_axis_P, m.attrs.approach_axis_P);
  EXPECT_FALSE(ReadMap([&] {
                 WriteMap(Synthetic(), dir / "plain.h5");
                 return dir / "plain.h5";
               }())
                   .object.has_value());
  m.object->triangles[5] = 9;
  WriteMap(m, dir / "bad.h5");
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "bad.h5"); }),
              HasSubstr("/object/triangles value 5 = 9; the mesh has 4 vertices"));
}

// Per-voxel metrics: counts equal /voxels/valid_count; means over the voxel's poses.
TEST(Export, VoxelMetricsAreMeansOverTheVoxelsPoses) {
  const MapData m = Synthetic();
  const VoxelMetrics v = ComputeVoxelMetrics(m);
  ASSERT_EQ(v.count.size(), static_cast<std::size_t>(m.num_voxels()));
  const auto F = static_cast<std::size_t>(m.num_fingers);
  for (std::size_t x = 0; x < v.count.size(); ++x) {
    EXPECT_EQ(v.count[x], m.valid_count[x]);
    double eps = 0.0, icr = 0.0;
    for (std::uint32_t r = m.first_pose[x]; r < m.first_pose[x + 1]; ++r) {
      eps += m.epsilon[r];
      for (std::size_t f = 0; f < F; ++f) icr += m.region_size[r * F + f];
    }
    const double n = m.valid_count[x];
    // The metrics are float32 means: epsilon (~1e-3) and region sizes (~10) to float rounding.
    constexpr double kFloatEpsilonMean = 1e-6, kFloatIcrMean = 1e-4;
    EXPECT_NEAR(v.epsilon[x], n > 0 ? eps / n : 0.0, kFloatEpsilonMean);
    EXPECT_NEAR(v.icr[x], n > 0 ? icr / n : 0.0, kFloatIcrMean);
  }
  const auto c = m.grid().Center(0);
  EXPECT_DOUBLE_EQ(c[0], m.p_min[0] + 0.5 * m.resolution);
}

// A shard's /shard group round trips; a shard is refused as a whole map, and chunk stats
// that do not add up to /stats are named.
TEST(MapFile, ShardRoundTripsAndIsNotAWholeMap) {
  const auto dir = test::FreshDir("store_shard");
  MapData m = Synthetic();
  ShardInfo sh;
  sh.index = 1;
  sh.count = 3;
  sh.job_fingerprint = "0123456789abcdef0123456789abcdef";
  sh.chunk_voxels = m.num_voxels();
  sh.chunks.push_back({0, m.num_voxels(), m.stats, 17, 0.5});
  m.shard = sh;
  WriteMap(m, dir / "s.h5");
  EXPECT_EQ(test::ErrorOf([&] { ReadMap(dir / "s.h5"); }),
            fmt::format("{}: this is shard 1 of 3 of a sharded build, not a whole map; join the shards with "
                        "`graspmap merge PART... -o MAP.h5`", (dir / "s.h5").string()));
  ReadOptions ro;
  ro.allow_shard = true;
  const MapData r = ReadMap(dir / "s.h5", ro);
  ExpectSameData(m, r);
  ASSERT_TRUE(r.shard.has_value());
  EXPECT_EQ(r.shard->index, 1);
  EXPECT_EQ(r.shard->count, 3);
  EXPECT_EQ(r.shard->job_fingerprint, sh.job_fingerprint);
  ASSERT_EQ(r.shard->chunks.size(), 1u);
  EXPECT_EQ(r.shard->chunks[0].stats, m.stats);
  EXPECT_EQ(r.shard->chunks[0].evaluated, 17);
  EXPECT_FALSE(ReadMap(dir / "s.h5", ro).shard->chunks.empty());
  m.shard->chunks[0].stats.valid += 1;
  m.shard->chunks[0].stats.potential += 1;
  WriteMap(m, dir / "bad.h5");
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "bad.h5", ro); }),
              HasSubstr("/shard/chunk_stats do not add up to /stats"));
}

// A failed write leaves the existing map as it was and no temporary file behind.
TEST(MapFile, FailedWriteKeepsTheExistingMap) {
  const auto dir = test::FreshDir("store_atomic");
  const MapData good = Synthetic(1);
  WriteMap(good, dir / "m.h5");
  const std::string before = test::ReadFile(dir / "m.h5");
  MapData bad = Synthetic(2);
  bad.epsilon.pop_back();
  EXPECT_THAT(test::ErrorOf([&] { WriteMap(bad, dir / "m.h5"); }),
              HasSubstr(fmt::format("/poses/epsilon has {} values; need {}", bad.voxel.size() - 1, bad.voxel.size())));
  bad = Synthetic(2);
  bad.voxel[1] = bad.voxel[0];
  bad.orientation[1] = bad.orientation[0];
  EXPECT_THAT(test::ErrorOf([&] { WriteMap(bad, dir / "m.h5"); }), HasSubstr("/poses not sorted by (voxel, orientation, preshape) at row 1"));
  EXPECT_EQ(test::ReadFile(dir / "m.h5"), before);
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
  EXPECT_THAT(test::ErrorOf([&] { WriteMap(good, dir / "nodir" / "m.h5"); }), HasSubstr("does not exist"));
}

// dir/name: a copy of dir/m.h5 edited by f through the HDF5 API.
void EditCopy(const std::filesystem::path& dir, const std::string& name, const std::function<void(hid_t)>& f) {
  std::filesystem::copy_file(dir / "m.h5", dir / name);
  const hid_t file = H5Fopen((dir / name).c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  f(file);
  H5Fclose(file);
}

TEST(MapFile, BrokenFilesAreNamed) {
  const auto dir = test::FreshDir("store_broken");
  const MapData m = Synthetic();
  WriteMap(m, dir / "m.h5");
  const std::string bytes = test::ReadFile(dir / "m.h5");
  // Truncated.
  test::WriteFile(dir / "cut.h5", bytes.substr(0, bytes.size() / 2));
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "cut.h5"); }), HasSubstr("cut.h5"));
  // Not HDF5, missing.
  test::WriteFile(dir / "text.h5", "hello");
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "text.h5"); }), HasSubstr("text.h5: not an HDF5 file"));
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "none.h5"); }), HasSubstr("none.h5: map file not found"));
  // A damaged chunk: flip bytes inside the largest dataset's data; fletcher32 catches it.
  {
    MapData big = Synthetic();
    WriteOptions o;
    o.compression = Compression::kDeflate;
    WriteMap(big, dir / "big.h5", o);
    // Where the first chunk of /poses/q_goal lies in the file.
    haddr_t addr = 0;
    hsize_t size = 0;
    {
      const hid_t file = H5Fopen((dir / "big.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
      const hid_t ds = H5Dopen2(file, "/poses/q_goal", H5P_DEFAULT);
      hsize_t offset[2];
      unsigned mask = 0;
      const hid_t space = H5Dget_space(ds);
      ASSERT_GE(H5Dget_chunk_info(ds, space, 0, offset, &mask, &addr, &size), 0);
      H5Sclose(space);
      H5Dclose(ds);
      H5Fclose(file);
    }
    ASSERT_GT(size, 8u);
    std::string b = test::ReadFile(dir / "big.h5");
    b[addr + size / 2] = static_cast<char>(b[addr + size / 2] ^ 0x5a);
    test::WriteFile(dir / "flip.h5", b);
    EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "flip.h5"); }),
                HasSubstr("flip.h5: reading /poses/q_goal failed (checksum mismatch, damaged data, or a missing filter plugin)"));
  }
  // A foreign HDF5 file (valid HDF5, not a map), and one whose schema names another format.
  {
    const hid_t file = H5Fcreate((dir / "foreign.h5").c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    const hsize_t n = 4;
    const hid_t space = H5Screate_simple(1, &n, nullptr);
    const hid_t ds = H5Dcreate2(file, "data", H5T_NATIVE_INT, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dclose(ds);
    H5Sclose(space);
    H5Fclose(file);
  }
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "foreign.h5"); }), HasSubstr("foreign.h5: not a graspmap map (no schema attribute)"));
  // Wrong schema and version, missing dataset: edit a copy with HDF5.
  auto edit = [&](const std::string& name, const std::function<void(hid_t)>& f) { EditCopy(dir, name, f); };
  edit("version.h5", [](hid_t file) {
    const hid_t a = H5Aopen(file, "schema_version", H5P_DEFAULT);
    const int v = 99;
    H5Awrite(a, H5T_NATIVE_INT, &v);
    H5Aclose(a);
  });
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "version.h5"); }), HasSubstr(fmt::format("version.h5: schema_version = 99; this graspmap reads 1..{}", kSchemaVersion)));
  // A root string attribute replaced by `value`.
  auto set_string = [](hid_t file, const char* name, const std::string& value) {
    H5Adelete(file, name);
    const hid_t type = H5Tcopy(H5T_C_S1);
    H5Tset_size(type, value.size());
    const hid_t space = H5Screate(H5S_SCALAR);
    const hid_t a = H5Acreate2(file, name, type, space, H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(a, type, value.c_str());
    H5Aclose(a);
    H5Sclose(space);
    H5Tclose(type);
  };
  edit("schema.h5", [&](hid_t file) { set_string(file, "schema", "other"); });
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "schema.h5"); }), HasSubstr("schema.h5: schema = \"other\"; expected \"graspmap\""));
  edit("inclusion.h5", [&](hid_t file) { set_string(file, "inclusion", "loose"); });
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "inclusion.h5"); }),
              HasSubstr("inclusion.h5: inclusion = \"loose\" at /; need thesis, search-zone or strict"));
  edit("nodata.h5", [](hid_t file) { H5Ldelete(file, "/poses/epsilon", H5P_DEFAULT); });
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "nodata.h5"); }), HasSubstr("nodata.h5: /poses/epsilon is missing"));
  edit("stats.h5", [](hid_t file) {
    const hid_t g = H5Gopen2(file, "/stats", H5P_DEFAULT);
    const hid_t a = H5Aopen(g, "valid", H5P_DEFAULT);
    const long long v = 3;
    H5Awrite(a, H5T_NATIVE_LLONG, &v);
    H5Aclose(a);
    H5Gclose(g);
  });
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "stats.h5"); }), HasSubstr("stats.h5: /poses/voxel has shape [" + std::to_string(m.num_poses()) + "]; expected [3]"));
}


// Issue 22 item 2: maps are written in the checksummed HDF5 1.10 format with a content
// digest. Every one of a sweep of single flipped bytes is refused with an Error or reads
// back the same map (a byte HDF5 never reads); none crashes the reader.
TEST(MapFile, FlippedBytesAreRefusedOrHarmless) {
  const auto dir = test::FreshDir("store_flips");
  const MapData m = Synthetic();
  WriteOptions o;
  o.compression = Compression::kDeflate;
  WriteMap(m, dir / "m.h5", o);
  {
    const hid_t file = H5Fopen((dir / "m.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    H5F_info2_t info{};
    ASSERT_GE(H5Fget_info2(file, &info), 0);
    EXPECT_GE(info.super.version, 3u);  // 1.10 format
    H5Fclose(file);
  }
  const std::string bytes = test::ReadFile(dir / "m.h5");
  constexpr std::size_t kStride = 5;  // about 1,000 flips of the ~5 kB file
  int refused = 0, same = 0;
  for (std::size_t i = 0; i < bytes.size(); i += kStride) {
    std::string b = bytes;
    b[i] = static_cast<char>(b[i] ^ (1 << (i % 8)));
    test::WriteFile(dir / "f.h5", b);
    try {
      const MapData r = ReadMap(dir / "f.h5");
      ExpectSameData(m, r);
      ++same;
    } catch (const Error&) {
      ++refused;
    }
    // Nothing of a damaged file stays open in the library.
    ASSERT_EQ(H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL), 0) << "after the flip at byte " << i;
  }
  EXPECT_GT(refused, 0);
  EXPECT_EQ(refused + same, static_cast<int>((bytes.size() + kStride - 1) / kStride));
}

// Edits that keep HDF5's checksums valid are caught by the content digest, by the link and
// type checks, or by the value checks (item 9).
TEST(MapFile, CraftedEditsAreRefusedNamingWhat) {
  const auto dir = test::FreshDir("store_crafted");
  const MapData m = Synthetic();
  WriteMap(m, dir / "m.h5");
  auto edit = [&](const std::string& name, const std::function<void(hid_t)>& f) { EditCopy(dir, name, f); };
  edit("mu.h5", [](hid_t file) {
    const hid_t a = H5Aopen(file, "mu", H5P_DEFAULT);
    const double mu = 0.4;
    H5Awrite(a, H5T_NATIVE_DOUBLE, &mu);
    H5Aclose(a);
  });
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "mu.h5"); }), HasSubstr("mu.h5: content digest mismatch"));
  edit("link.h5", [&](hid_t file) {
    H5Ldelete(file, "/poses/epsilon", H5P_DEFAULT);
    H5Lcreate_external((dir / "m.h5").c_str(), "/poses/epsilon", file, "/poses/epsilon", H5P_DEFAULT, H5P_DEFAULT);
  });
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "link.h5"); }),
              HasSubstr("link.h5: /poses/epsilon is a soft or external link; a map holds its data itself"));
  edit("type.h5", [&](hid_t file) {
    H5Ldelete(file, "/orientations", H5P_DEFAULT);
    const hsize_t dims[2] = {m.num_orientations(), 4};
    const hid_t space = H5Screate_simple(2, dims, nullptr);
    const hid_t ds = H5Dcreate2(file, "/orientations", H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    const std::vector<double> q(m.orientations.begin(), m.orientations.end());
    H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, q.data());
    H5Dclose(ds);
    H5Sclose(space);
  });
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "type.h5"); }), HasSubstr("type.h5: /orientations is stored with another type than f32"));
  // Sizes the file claims are charged against the memory budget before allocating.
  ReadOptions small;
  small.max_bytes = 1000;
  EXPECT_THAT(test::ErrorOf([&] { ReadMap(dir / "m.h5", small); }),
              HasSubstr("would need more than the 1000 bytes a map may take in memory"));
}

TEST(MapFile, ValuesAreChecked) {
  const auto dir = test::FreshDir("store_values");
  auto refused = [&](const std::function<void(MapData&)>& f) {
    MapData m = Synthetic();
    f(m);
    return test::ErrorOf([&] { WriteMap(m, dir / "m.h5"); });
  };
  EXPECT_THAT(refused([](MapData& m) { m.p_min[1] = NAN; }), HasSubstr("/grid p_min = (-0.05, nan, -0.03); need finite values"));
  EXPECT_THAT(refused([](MapData& m) { m.resolution = 1e-9; }), HasSubstr("/grid resolution = 1e-09 but the root resolution = 0.02"));
  EXPECT_THAT(refused([](MapData& m) { m.attrs.mu = 0.0; }), HasSubstr("mu = 0 at /; need 0 < mu <= 10"));
  EXPECT_THAT(refused([](MapData& m) { m.attrs.gravity_O = {0, 0, 0}; }), HasSubstr("gravity_O = (0, 0, 0) at /; need a unit vector"));
  EXPECT_THAT(refused([](MapData& m) { m.attrs.com_O[0] = INFINITY; }), HasSubstr("com_O = (inf, 0, 0) at /; need finite values"));
  EXPECT_THAT(refused([](MapData& m) { m.attrs.finger_names[2] = "thumb"; }), HasSubstr("finger_names has \"thumb\" twice"));
  EXPECT_THAT(refused([](MapData& m) { std::fill(m.orientations.begin(), m.orientations.begin() + 4, 0.0f); }),
              HasSubstr("/orientations row 0 = (0, 0, 0, 0); need a unit quaternion"));
  EXPECT_THAT(refused([](MapData& m) { m.max_weight[0] = -1.0f; }), HasSubstr("/poses/max_weight[0] = -1; need finite >= 0"));
  EXPECT_THAT(refused([](MapData& m) { m.epsilon[0] = NAN; }), HasSubstr("/poses/epsilon[0] = nan; need finite >= 0"));
  EXPECT_THAT(refused([](MapData& m) { m.safe_weight[1] = -2.0f; }), HasSubstr("/poses/safe_weight[1] = -2; need finite >= 0"));
  EXPECT_THAT(refused([](MapData& m) { m.safe_weight.pop_back(); }),
              HasSubstr(fmt::format("/poses/safe_weight has {} values; need {}", Synthetic().num_poses() - 1, Synthetic().num_poses())));
  EXPECT_THAT(refused([](MapData& m) { m.attrs.friction_safety = 0.0; }),
              HasSubstr(fmt::format("/poses/safe_weight has {} values; need 0", Synthetic().num_poses())));
  EXPECT_THAT(refused([](MapData& m) { m.attrs.friction_safety = 0.5; }),
              HasSubstr("friction_safety = 0.5 at /poses; need 1..10 (or 0: no safe_weight)"));
}

// A map without safe_weight (as every map before schema 6) writes and reads, and promises
// max_weight; with it, the promise is safe_weight.
// Names must be printable UTF-8: they go into terminals, logs and protobuf strings (one
// map with a non-UTF-8 hand name made ListMaps fail for every client: issue 43, finding 7).
TEST(MapFile, NamesWithControlCharactersOrInvalidUtf8AreRefused) {
  const auto dir = test::FreshDir("store_names");
  auto refused = [&](const std::function<void(MapData&)>& f) {
    MapData bad = Synthetic();
    f(bad);
    return test::ErrorOf([&] { WriteMap(bad, dir / "bad.h5"); });
  };
  EXPECT_THAT(refused([](MapData& m) { m.attrs.object_name = "can\x1b[2J"; }),
              HasSubstr("object_name = \"can\\x1b[2J\" has a control character or invalid UTF-8 at byte 3"));
  EXPECT_THAT(refused([](MapData& m) { m.attrs.hand_name = "hand\xff"; }), HasSubstr("hand_name = \"hand\\xff\" has a control"));
  EXPECT_THAT(refused([](MapData& m) { m.attrs.finger_names[1] = "in\ndex"; }), HasSubstr("a finger name = \"in\\x0adex\""));
  EXPECT_THAT(refused([](MapData& m) { m.attrs.hand_name = "h\xc0\xaf"; }), HasSubstr("invalid UTF-8 at byte 1"));  // overlong '/'
  MapData fine = Synthetic();
  fine.attrs.object_name = "caf\xc3\xa9 \xe2\x80\x94 \xf0\x9f\x8d\xb5";  // cafe with an acute e, a dash and a cup
  WriteMap(fine, dir / "fine.h5");
  EXPECT_EQ(ReadMap(dir / "fine.h5").attrs.object_name, fine.attrs.object_name);
}

TEST(MapFile, SafeWeightIsOptionalAndLiftableWeightFallsBack) {
  const auto dir = test::FreshDir("store_safe_weight");
  MapData m = Synthetic();
  EXPECT_EQ(m.liftable_weight(2), m.safe_weight[2]);
  m.safe_weight.clear();
  m.attrs.friction_safety = 0.0;
  WriteMap(m, dir / "old.h5");
  const MapData r = ReadMap(dir / "old.h5");
  EXPECT_TRUE(r.safe_weight.empty());
  EXPECT_EQ(r.attrs.friction_safety, 0.0);
  EXPECT_EQ(r.liftable_weight(2), r.max_weight[2]);
  WriteMap(Synthetic(), dir / "new.h5");
  EXPECT_EQ(DiffMaps(ReadMap(dir / "new.h5"), r),
            (std::vector<std::string>{"friction_safety: 1.5 vs 0", fmt::format("/poses/safe_weight: {} vs 0 values", m.num_poses())}));
}

// A palm and three fingers of 2, 2 and 3 links (7 dofs, the last finger's third joint a
// mimic of its second), as the runner writes /hand.
HandGeometry SyntheticHand() {
  HandGeometry h;
  auto link = [&](const std::string& name, int parent, int kind, int dof, double coeff, double offset) {
    h.link_names.push_back(name);
    h.link_parent.push_back(parent);
    h.joint_origin.insert(h.joint_origin.end(), {0.01 * static_cast<double>(h.link_names.size()), 0.0, 0.03, 1.0, 0.0, 0.0, 0.0});
    h.joint_axis.insert(h.joint_axis.end(), {0.0, 1.0, 0.0});
    h.joint_kind.push_back(kind);
    h.joint_dof.push_back(dof);
    h.joint_coeff.push_back(coeff);
    h.joint_offset.push_back(offset);
    return static_cast<int>(h.link_names.size()) - 1;
  };
  const int palm = link("palm", -1, 0, -1, 1.0, 0.0);
  int dof = 0;
  for (int f = 0; f < 3; ++f) {
    int parent = palm;
    for (int k = 0; k < (f == 2 ? 3 : 2); ++k) {
      const bool mimic = f == 2 && k == 2;
      parent = link(fmt::format("f{}_l{}", f, k), parent, 1, mimic ? dof - 1 : dof, mimic ? 0.5 : 1.0, mimic ? 0.1 : 0.0);
      if (!mimic) ++dof;
    }
    h.tip_link.push_back(parent);
    h.tip_center.insert(h.tip_center.end(), {0.0, 0.0, 0.02});
    h.tip_radius.push_back(0.01);
  }
  h.palm_link = palm;
  for (int q = 0; q < 7; ++q) {
    h.dof_lower.push_back(-0.5);
    h.dof_upper.push_back(1.5);
    h.dof_effort.push_back(0.5 + 0.1 * q);
    h.q_open.push_back(0.0);
  }
  const int first[] = {0, 2, 4, 7};
  for (int f = 0; f < 3; ++f)
    for (int q = 0; q < 7; ++q) h.finger_dofs.push_back(q >= first[f] && q < first[f + 1] ? 1 : 0);
  h.finger_method = {0, 0, 0};
  h.preshape_names = {"open"};
  h.preshape_q = h.q_open;
  h.ray_rings = 4;
  h.cover_overshoot = 0.003;
  for (int l = 0; l < static_cast<int>(h.link_names.size()); ++l) {
    h.sphere_link.push_back(l);
    h.sphere_center.insert(h.sphere_center.end(), {0.0f, 0.001f * static_cast<float>(l), 0.01f});
    h.sphere_radius.push_back(0.012f);
  }
  return h;
}

TEST(MapFile, HandGeometryRoundTripsAndIsChecked) {
  const auto dir = test::FreshDir("store_hand");
  MapData m = Synthetic();
  m.hand = SyntheticHand();
  WriteMap(m, dir / "h.h5");
  const MapData r = ReadMap(dir / "h.h5");
  ASSERT_TRUE(r.hand.has_value());
  EXPECT_EQ(r.schema_version, kSchemaVersion);
  // (The synthetic map's q_goal is rounded on write and its contact_tolerance is NaN.)
  for (const auto& line : DiffMaps(m, r)) EXPECT_NE(line.rfind("/hand", 0), 0u) << line;
  MapData other = r;
  other.hand->joint_offset[3] += 1e-3;
  other.hand->sphere_radius[2] += 1e-3f;
  EXPECT_THAT(fmt::format("{}", fmt::join(DiffMaps(r, other), "; ")), HasSubstr("/hand joint_offset: first difference at value 3"));
  EXPECT_THAT(fmt::format("{}", fmt::join(DiffMaps(r, other), "; ")), HasSubstr("/hand/sphere_radius: first difference at value 2"));
  EXPECT_EQ(r.hand->sphere_center, m.hand->sphere_center);
  EXPECT_EQ(r.hand->dof_effort, m.hand->dof_effort);
  EXPECT_EQ(r.hand->ray_rings, 4);
  EXPECT_EQ(r.hand->contact_model, "point");
  EXPECT_FALSE(ReadMap([&] {
    MapData plain = Synthetic();
    WriteMap(plain, dir / "plain.h5");
    return dir / "plain.h5";
  }()).hand.has_value());
  auto refused = [&](const std::function<void(HandGeometry&)>& f) {
    MapData bad = Synthetic();
    bad.hand = SyntheticHand();
    f(*bad.hand);
    return test::ErrorOf([&] { WriteMap(bad, dir / "bad.h5"); });
  };
  EXPECT_THAT(refused([](HandGeometry& h) { h.link_parent[3] = 5; }), HasSubstr("/hand link_parent value 3 = 5; need 0..2"));
  EXPECT_THAT(refused([](HandGeometry& h) { h.joint_dof[1] = 7; }), HasSubstr("/hand joint_dof value 1 = 7; need 0..6"));
  EXPECT_THAT(refused([](HandGeometry& h) { h.joint_kind[0] = 3; }), HasSubstr("/hand joint_kind value 0 = 3; need 0, 1 or 2"));
  EXPECT_THAT(refused([](HandGeometry& h) { h.joint_axis[4] = 2.0; }), HasSubstr("/hand joint_axis row 1 has norm"));
  EXPECT_THAT(refused([](HandGeometry& h) { h.dof_effort[2] = 0.0; }), HasSubstr("/hand dof_effort value 2 = 0; need > 0"));
  EXPECT_THAT(refused([](HandGeometry& h) { h.tip_link[1] = 40; }), HasSubstr("/hand tip_link value 1 = 40; need 0..7"));
  EXPECT_THAT(refused([](HandGeometry& h) { h.tip_radius.pop_back(); }), HasSubstr("/hand finger columns need 3 fingers"));
  EXPECT_THAT(refused([](HandGeometry& h) { h.joint_origin[0] = NAN; }), HasSubstr("/hand holds a non-finite value"));
  EXPECT_THAT(refused([](HandGeometry& h) { h.contact_model = "sticky"; }),
              HasSubstr("/hand contact_model = \"sticky\"; need point, soft or frictionless"));
  EXPECT_THAT(refused([](HandGeometry& h) { h.link_names[2] = "a,b"; }), HasSubstr("link name \"a,b\" has a comma"));
  EXPECT_THAT(refused([](HandGeometry& h) { h.sphere_link[4] = 9; }), HasSubstr("/hand/sphere_link[4] = 9; need 0..7"));
  EXPECT_THAT(refused([](HandGeometry& h) { h.sphere_radius[1] = -1.0f; }), HasSubstr("/hand/sphere_radius[1] = -1; need 0 < r < 10 m"));
  EXPECT_THAT(refused([](HandGeometry& h) { h.sphere_center.pop_back(); }), HasSubstr("/hand sphere columns of different lengths"));
}

// Schema 7: a closing hand's columns (preshape, contact links, patches, palm offset)
// round trip, older maps get the single-contact defaults, and bad values are named.
TEST(MapFile, ClosingColumnsRoundTripAndAreChecked) {
  const auto dir = test::FreshDir("store_closing");
  auto closing_map = [] {
    MapData m = Synthetic();
    m.hand = SyntheticHand();
    m.hand->finger_method = {1, 1, 0};
    m.hand->preshape_names = {"narrow", "wide"};
    m.hand->preshape_q = m.hand->q_open;
    m.hand->preshape_q.insert(m.hand->preshape_q.end(), m.hand->q_open.begin(), m.hand->q_open.end());
    m.hand->preshape_q[7] = 1.0;
    const std::size_t P = m.num_poses(), F = 3, K = kPatchContacts;
    for (std::size_t i = 0; i < P; ++i) {
      m.preshape[i] = static_cast<std::uint8_t>(i % 2);  // one row per (voxel, orientation): any preshape is sorted
      for (int k = 0; k < 3; ++k) m.palm_offset[3 * i + k] = 0.001f * static_cast<float>(k + 1);
      for (std::size_t f = 0; f < F; ++f) {
        if (!((m.finger_mask[i] >> f) & 1u)) continue;
        m.contact_link[i * F + f] = static_cast<std::int16_t>(m.hand->tip_link[f] - 1);  // a middle link
        const std::size_t at = (i * F + f) * K;
        m.patch_link[at] = static_cast<std::int16_t>(m.hand->tip_link[f]);
        for (int k = 0; k < 3; ++k) {
          m.patch_p[at * 3 + k] = 0.01f * static_cast<float>(k);
          m.patch_n[at * 3 + k] = k == 2 ? 1.0f : 0.0f;
        }
      }
    }
    return m;
  };
  const MapData m = closing_map();
  WriteMap(m, dir / "c.h5");
  const MapData r = ReadMap(dir / "c.h5");
  EXPECT_EQ(r.preshape, m.preshape);
  EXPECT_EQ(r.contact_link, m.contact_link);
  EXPECT_EQ(r.patch_link, m.patch_link);
  EXPECT_EQ(r.palm_offset, m.palm_offset);
  EXPECT_EQ(r.hand->finger_method, m.hand->finger_method);
  EXPECT_EQ(r.hand->preshape_names, m.hand->preshape_names);
  EXPECT_EQ(r.hand->preshape_q, m.hand->preshape_q);
  for (const auto& line : DiffMaps(m, r))
    EXPECT_TRUE(line.find("patch") == std::string::npos && line.find("preshape") == std::string::npos) << line;
  EXPECT_EQ(r.num_preshapes(), 2u);

  // What a map without closing fingers (and every map before schema 7) reads as.
  MapData old = Synthetic();
  old.hand = SyntheticHand();
  old.hand->finger_method.clear();
  old.hand->preshape_names.clear();
  old.hand->preshape_q.clear();
  old.preshape.clear();
  old.contact_link.clear();
  old.patch_p.clear();
  old.patch_n.clear();
  old.patch_link.clear();
  old.palm_offset.clear();
  FillSingleContactColumns(old);
  EXPECT_EQ(old.hand->finger_method, (std::vector<std::int32_t>{0, 0, 0}));
  EXPECT_EQ(old.hand->preshape_names, std::vector<std::string>{"open"});
  EXPECT_EQ(old.hand->preshape_q, old.hand->q_open);
  for (std::size_t i = 0; i < old.num_poses(); ++i) {
    EXPECT_EQ(old.preshape[i], 0);
    for (std::size_t f = 0; f < 3; ++f)
      EXPECT_EQ(old.contact_link[i * 3 + f], (old.finger_mask[i] >> f) & 1u ? old.hand->tip_link[f] : -1);
  }
  EXPECT_TRUE(std::all_of(old.patch_link.begin(), old.patch_link.end(), [](std::int16_t l) { return l == -1; }));
  EXPECT_TRUE(std::all_of(old.palm_offset.begin(), old.palm_offset.end(), [](float v) { return v == 0.0f; }));

  auto refused = [&](const std::function<void(MapData&)>& f) {
    MapData bad = closing_map();
    f(bad);
    return test::ErrorOf([&] { WriteMap(bad, dir / "bad.h5"); });
  };
  EXPECT_THAT(refused([](MapData& b) { b.preshape[0] = 2; }), HasSubstr("/poses/preshape[0] = 2; there are 2 preshapes"));
  EXPECT_THAT(refused([](MapData& b) { b.hand->finger_method[1] = 2; }),
              HasSubstr("/hand finger_method value 1 = 2; need 0 (icr) or 1 (close)"));
  EXPECT_THAT(refused([](MapData& b) { b.hand->preshape_q[9] = 3.0; }),
              HasSubstr("/hand preshape_q [1, 2] = 3; need -0.5..1.5 (the joint's limits)"));
  EXPECT_THAT(refused([](MapData& b) { b.palm_offset[4] = 2.0f; }), HasSubstr("/poses/palm_offset row 1 = (0.001, 2, 0.003)"));
  // A link on a finger outside the grasp (the first row with one).
  const auto outside = [&] {
    for (std::size_t i = 0; i < m.num_poses(); ++i)
      for (std::size_t f = 0; f < 3; ++f)
        if (!((m.finger_mask[i] >> f) & 1u)) return std::pair{i, f};
    return std::pair{std::size_t{0}, std::size_t{9}};
  }();
  ASSERT_LT(outside.second, 3u);
  EXPECT_THAT(refused([&](MapData& b) { b.contact_link[outside.first * 3 + outside.second] = 3; }),
              HasSubstr(fmt::format("/poses/contact_link[{}, {}] = 3; need -1", outside.first, outside.second)));
  EXPECT_THAT(refused([](MapData& b) {
                std::size_t at = 0;
                while (b.patch_link[at] == -1) ++at;
                b.patch_n[at * 3] = 0.5f;
              }),
              HasSubstr("need link -1, or a /hand link of a grasp finger with a finite point and a unit normal"));
}

}  // namespace
}  // namespace graspmap::store
