#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "graspmap/core/error.h"
#include "graspmap/core/hash.h"
#include "graspmap/core/mesh.h"
#include "test_support.h"

namespace graspmap {
namespace {

using ::testing::HasSubstr;

TEST(Hasher, StreamingEqualsOneShotAndDetectsChange) {
  Hasher a, b, c;
  a.Update("hello world");
  b.Update("hello ");
  b.Update("world");
  c.Update("hello worle");
  EXPECT_EQ(a.HexDigest(), b.HexDigest());
  EXPECT_NE(a.HexDigest(), c.HexDigest());
  EXPECT_EQ(a.HexDigest().size(), 32u);
}

TEST(Hasher, MissingFileNamesTheFile) {
  EXPECT_THAT(test::ErrorOf([] { HashFileHex("/nonexistent/x.bin"); }), HasSubstr("/nonexistent/x.bin"));
}

constexpr const char* kCubeObj =
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
    "f 1 4 3\nf 1 3 2\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 4 8 7\nf 4 7 3\nf 1 5 8\nf 1 8 4\nf 2 3 7\nf 2 7 6\n";

TEST(LoadMeshFile, ObjCubeWithScale) {
  const auto dir = test::FreshDir("core_mesh");
  test::WriteFile(dir / "cube.obj", kCubeObj);
  MeshLoadOptions options;
  options.scale = Eigen::Vector3d(2.0, 3.0, 0.5);
  const TriangleMesh mesh = LoadMeshFile(dir / "cube.obj", options);
  EXPECT_EQ(mesh.vertices.size(), 8u);
  EXPECT_EQ(mesh.triangles.size(), 12u);
  const auto box = Bounds(mesh);
  EXPECT_TRUE(box.max().isApprox(Eigen::Vector3d(2.0, 3.0, 0.5)));
}

TEST(LoadMeshFile, ErrorsNameTheFile) {
  const auto dir = test::FreshDir("core_mesh_errors");
  EXPECT_THAT(test::ErrorOf([&] { LoadMeshFile(dir / "missing.stl"); }), HasSubstr("missing.stl: mesh file not found"));
  test::WriteFile(dir / "empty.obj", "# nothing\nv 0 0 0\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadMeshFile(dir / "empty.obj"); }), HasSubstr("empty.obj"));
  test::WriteFile(dir / "garbage.stl", "solid x\nthis is not an stl\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadMeshFile(dir / "garbage.stl"); }), HasSubstr("garbage.stl"));
}

// Hostile files (issue 22, item 1): an out-of-range face index crashed assimp's
// post-processing; header counts far beyond the file's size made parsers allocate for
// them. Each is refused naming the file and the value; the well-formed twin loads.
TEST(LoadMeshFile, HostileHeadersAndIndicesAreRefused) {
  const auto dir = test::FreshDir("core_mesh_hostile");
  const std::string header = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                             "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n";
  test::WriteFile(dir / "good.ply", header + "3 0 1 2\n");
  EXPECT_EQ(LoadMeshFile(dir / "good.ply").triangles.size(), 1u);
  test::WriteFile(dir / "index.ply", header + "3 0 1 99999999\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadMeshFile(dir / "index.ply"); }), HasSubstr("index.ply"));
  test::WriteFile(dir / "count.ply", "ply\nformat ascii 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\n"
                                     "property float z\nend_header\n0 0 0\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadMeshFile(dir / "count.ply"); }),
              HasSubstr("count.ply: PLY header claims 4000000000 vertex records of at least 6 bytes each, but 6 bytes"));
  test::WriteFile(dir / "binary.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 1000\nproperty float x\n"
                                      "property float y\nproperty float z\nend_header\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadMeshFile(dir / "binary.ply"); }),
              HasSubstr("binary.ply: PLY header claims 1000 vertex records of at least 12 bytes each"));
  test::WriteFile(dir / "count.off", "OFF\n4000000000 1 0\n0 0 0\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadMeshFile(dir / "count.off"); }),
              HasSubstr("count.off: OFF header claims 4000000000 vertices and 1 faces"));
  test::WriteFile(dir / "faces.off", "OFF\n3 99999999999 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadMeshFile(dir / "faces.off"); }), HasSubstr("faces.off: OFF header claims 3 vertices and 99999999999 faces"));
  test::WriteFile(dir / "words.off", "OFF\nmany 1 0\n");
  EXPECT_THAT(test::ErrorOf([&] { LoadMeshFile(dir / "words.off"); }), HasSubstr("words.off: OFF vertex count \"many\" is not a number"));
}

TEST(WeldExactDuplicates, MergesSoupAndDropsCollapsedTriangles) {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, 0}};
  m.triangles = {{0, 1, 2}, {3, 4, 5}, {0, 6, 1}};
  EXPECT_EQ(WeldExactDuplicates(m), 1);
  EXPECT_EQ(m.vertices.size(), 4u);
  ASSERT_EQ(m.triangles.size(), 2u);
  EXPECT_EQ(m.triangles[1][0], 1);
}

}  // namespace
}  // namespace graspmap
