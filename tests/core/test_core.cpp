#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <limits>
#include <random>
#include <cstdlib>
#include <optional>
#include <thread>

#include <fmt/format.h>

#include "graspmap/core/atomic_file.h"
#include "graspmap/core/distance_transform.h"
#include "graspmap/core/error.h"
#include "graspmap/core/hash.h"
#include "graspmap/core/paths.h"
#include "graspmap/core/inscribed_cylinder.h"
#include "graspmap/core/mesh.h"
#include "graspmap/core/mesh_file.h"
#include "graspmap/core/names.h"
#include "graspmap/core/process.h"
#include "graspmap/core/segment_box.h"
#include "graspmap/core/splitmix.h"
#include "test_support.h"

namespace graspmap {
namespace {

using ::testing::HasSubstr;

// The separable transform against brute force: the squared distance in grid steps to the
// nearest seed, on random seed sets of a 9 x 7 x 5 grid; no seed: +inf everywhere.
// The site-carrying 1-D pass: each output's site is the input that attains its minimum.
TEST(DistanceTransform, SitesAttainTheMinimum) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  std::mt19937_64 rng(8);
  DistanceTransformScratch scratch;
  for (int trial = 0; trial < 50; ++trial) {
    const std::size_t n = 1 + rng() % 30;
    std::vector<double> f(n), out(n);
    std::vector<std::int32_t> sites(n), got(n);
    for (std::size_t i = 0; i < n; ++i) {
      f[i] = rng() % 3 == 0 ? static_cast<double>(rng() % 20) : kInf;
      sites[i] = std::isfinite(f[i]) ? static_cast<std::int32_t>(100 + i) : -1;
    }
    SquaredDistanceTransform1d(f, sites, out, got, scratch);
    for (std::size_t i = 0; i < n; ++i) {
      double best = kInf;
      for (std::size_t j = 0; j < n; ++j) best = std::min(best, (double(i) - double(j)) * (double(i) - double(j)) + f[j]);
      ASSERT_EQ(out[i], best) << trial << " " << i;
      if (!std::isfinite(best)) {
        EXPECT_EQ(got[i], -1);
        continue;
      }
      ASSERT_GE(got[i], 100);
      const auto j = static_cast<std::size_t>(got[i] - 100);
      EXPECT_EQ((double(i) - double(j)) * (double(i) - double(j)) + f[j], best) << trial << " " << i;
    }
  }
}

// Sampled at another grid's positions (q0 + j step, as the coarse reachability blocks
// sample the voxel lines): each output is the brute-force minimum there, exactly.
TEST(DistanceTransform, SampledElsewhereEqualsBruteForce) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  std::mt19937_64 rng(9);
  DistanceTransformScratch scratch;
  for (int trial = 0; trial < 50; ++trial) {
    const std::size_t n = 1 + rng() % 30, m = 1 + rng() % 15;
    const int q0 = static_cast<int>(rng() % 9) - 4, step = 1 + static_cast<int>(rng() % 3);
    std::vector<double> f(n), out(m);
    for (auto& x : f) x = rng() % 3 == 0 ? static_cast<double>(rng() % 20) : kInf;
    SquaredDistanceTransform1d(f, q0, step, out, scratch);
    for (std::size_t i = 0; i < m; ++i) {
      const double x = q0 + static_cast<double>(i) * step;
      double best = kInf;
      for (std::size_t j = 0; j < n; ++j) best = std::min(best, (x - double(j)) * (x - double(j)) + f[j]);
      ASSERT_EQ(out[i], best) << trial << " " << i;
    }
  }
  std::vector<double> out(2);
  EXPECT_THAT(test::ErrorOf([&] { SquaredDistanceTransform1d(std::vector<double>{0.0}, 0, 0, out, scratch); }),
              HasSubstr("distance transform: output step 0; need >= 1"));
}

TEST(DistanceTransform, EqualsBruteForce) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const int n[3] = {9, 7, 5};
  std::mt19937_64 rng(3);
  DistanceTransformScratch scratch;
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<double> grid(9 * 7 * 5, kInf);
    std::vector<std::array<int, 3>> seeds;
    for (int s = 0; s < 1 + trial % 5; ++s) {
      const std::array<int, 3> p{static_cast<int>(rng() % 9), static_cast<int>(rng() % 7), static_cast<int>(rng() % 5)};
      seeds.push_back(p);
      grid[static_cast<std::size_t>((p[0] * 7 + p[1]) * 5 + p[2])] = 0.0;
    }
    SquaredDistanceTransform3d(grid, n, scratch);
    for (int i = 0; i < 9; ++i)
      for (int j = 0; j < 7; ++j)
        for (int k = 0; k < 5; ++k) {
          double best = kInf;
          for (const auto& p : seeds)
            best = std::min(best, static_cast<double>((i - p[0]) * (i - p[0]) + (j - p[1]) * (j - p[1]) + (k - p[2]) * (k - p[2])));
          ASSERT_EQ(grid[static_cast<std::size_t>((i * 7 + j) * 5 + k)], best) << i << " " << j << " " << k;
        }
  }
  std::vector<double> empty(9 * 7 * 5, kInf);
  SquaredDistanceTransform3d(empty, n, scratch);
  for (const double x : empty) EXPECT_EQ(x, kInf);
  std::vector<double> wrong(10);
  EXPECT_THAT(test::ErrorOf([&] { SquaredDistanceTransform3d(wrong, n, scratch); }),
              testing::HasSubstr("a grid of 10 values for 9 x 7 x 5"));
}

// Surface samples for the server's cylinders: every point of the surface within the
// spacing of a sample, about area / spacing^2 of them, slivers included (a long thin box).
// The segment-box distance: analytic cases, then random segments against the least of
// 20,001 samples along each (the sampled minimum is an upper bound, within one sample
// step of the exact one).
TEST(SegmentBox, AnalyticCasesAndDenseSampling) {
  constexpr double kExact = 1e-12;
  const Eigen::Vector3d h(0.1, 0.2, 0.3);
  // Through the box; parallel to a face at 0.05; past an edge; past a corner; a point.
  EXPECT_NEAR(SegmentBoxSquaredDistance({-1, 0, 0}, {1, 0, 0}, h), 0.0, kExact);
  EXPECT_NEAR(SegmentBoxSquaredDistance({-1, 0.25, 0}, {1, 0.25, 0}, h), 0.05 * 0.05, kExact);
  EXPECT_NEAR(SegmentBoxSquaredDistance({0.2, -1, 0.4}, {0.2, 1, 0.4}, h), 0.1 * 0.1 + 0.1 * 0.1, kExact);
  EXPECT_NEAR(SegmentBoxSquaredDistance({0.3, 0.4, 0.5}, {0.3, 0.4, 0.5}, h), 3 * 0.2 * 0.2, kExact);
  // Across the corner's diagonal: closest at the segment's midpoint (0.2, 0.3, 0.3).
  EXPECT_NEAR(SegmentBoxSquaredDistance({0.3, 0.2, 0.3}, {0.1, 0.4, 0.3}, h), 0.1 * 0.1 + 0.1 * 0.1, kExact);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-0.6, 0.6);
  constexpr int kSamples = 20000;
  for (int trial = 0; trial < 2000; ++trial) {
    const Eigen::Vector3d a(u(rng), u(rng), u(rng));
    const Eigen::Vector3d b = trial % 5 == 0 ? Eigen::Vector3d(a.x(), u(rng), a.z()) : Eigen::Vector3d(u(rng), u(rng), u(rng));
    double sampled = std::numeric_limits<double>::infinity();
    for (int k = 0; k <= kSamples; ++k) {
      const Eigen::Vector3d x = a + (b - a) * (static_cast<double>(k) / kSamples);
      sampled = std::min(sampled, (x.cwiseAbs() - h).cwiseMax(0.0).norm());
    }
    const double exact = std::sqrt(SegmentBoxSquaredDistance(a, b, h));
    ASSERT_LE(exact, sampled + kExact) << "trial " << trial;
    ASSERT_GE(exact, sampled - (b - a).norm() / kSamples - kExact) << "trial " << trial;
  }
}

TEST(SurfaceSamples, CoverTheSurfaceWithoutOversampling) {
  constexpr double kSpacing = 0.003;
  const TriangleMesh box = BoxMesh(Eigen::Vector3d(0.2, 0.004, 0.05));
  const auto samples = SurfaceSamples(box, kSpacing);
  double area = 0.0;
  for (const auto& t : box.triangles)
    area += 0.5 * (box.vertices[static_cast<std::size_t>(t[1])] - box.vertices[static_cast<std::size_t>(t[0])])
                      .cross(box.vertices[static_cast<std::size_t>(t[2])] - box.vertices[static_cast<std::size_t>(t[0])])
                      .norm();
  EXPECT_LT(static_cast<double>(samples.size()), 4.0 * area / (kSpacing * kSpacing) + 2000.0);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  double worst = 0.0;
  for (int n = 0; n < 3000; ++n) {
    const auto& t = box.triangles[rng() % box.triangles.size()];
    double x = u(rng), y = u(rng);
    if (x + y > 1.0) x = 1.0 - x, y = 1.0 - y;
    const auto& a = box.vertices[static_cast<std::size_t>(t[0])];
    const Eigen::Vector3d p = a + x * (box.vertices[static_cast<std::size_t>(t[1])] - a) + y * (box.vertices[static_cast<std::size_t>(t[2])] - a);
    double nearest = 1e9;
    for (const auto& s : samples) nearest = std::min(nearest, (s - p).norm());
    worst = std::max(worst, nearest);
  }
  EXPECT_LE(worst, kSpacing);
}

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


// Issue 22 item 14: temporaries are fresh, exclusive and removed on failure; a swapped-in
// file is detected; a planted file or symlink is never written through.
TEST(TempFile, ExclusiveRemovedOnFailureAndChecked) {
  const auto dir = test::FreshDir("tempfile");
  const auto target = dir / "out.bin";
  WriteFileAtomically(target, "one");
  EXPECT_EQ(test::ReadFile(target), "one");
  struct ::stat st {};
  ASSERT_EQ(::stat(target.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0644u);
  std::filesystem::path left;
  {
    TempFile a(target), b(target);
    EXPECT_NE(a.path(), b.path());
    EXPECT_TRUE(IsTempFileOf(a.path(), target));
    EXPECT_FALSE(IsTempFileOf(target, target));
    EXPECT_FALSE(IsTempFileOf(dir / ".other.bin.tmp-abc", target));
    a.Write("partial");
    left = a.path();
    // b's name now holds another file: b refuses to commit.
    test::WriteFile(dir / "intruder", "x");
    std::filesystem::rename(dir / "intruder", b.path());
    EXPECT_THAT(test::ErrorOf([&] { b.Commit(); }), testing::HasSubstr("was replaced by another process"));
  }  // neither committed: both temporaries removed
  EXPECT_FALSE(std::filesystem::exists(left));
  EXPECT_EQ(test::ReadFile(target), "one");
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
  // A symlink planted at the old predictable name leads nowhere now.
  test::WriteFile(dir / "victim", "precious");
  std::filesystem::create_symlink(dir / "victim", dir / fmt::format(".out.bin.tmp-{}", static_cast<long>(::getpid())));
  WriteFileAtomically(target, "two");
  EXPECT_EQ(test::ReadFile(dir / "victim"), "precious");
  EXPECT_EQ(test::ReadFile(target), "two");
  EXPECT_THAT(test::ErrorOf([&] { WriteFileAtomically(dir / "missing" / "x", "y"); }), testing::HasSubstr("does not exist"));
}

// Issue 43, finding 13: a writer killed by SIGKILL (a map repack) leaves its temporary;
// the next write of the target removes it, never a live writer's, a symlink or another
// target's.
TEST(TempFile, StaleTemporariesOfKilledWritersAreRemoved) {
  const auto dir = test::FreshDir("tempfile_stale");
  const auto target = dir / "map.h5";
  // A killed writer: a child that makes a temporary and dies with SIGKILL.
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    TempFile t(target);
    t.Write("partial");
    ::kill(::getpid(), SIGKILL);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFSIGNALED(status));
  std::vector<std::filesystem::path> left;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (IsTempFileOf(e.path(), target)) left.push_back(e.path());
  ASSERT_EQ(left.size(), 1u);
  test::WriteFile(dir / "victim", "precious");
  std::filesystem::create_symlink(dir / "victim", dir / ".map.h5.tmp-link00");
  test::WriteFile(dir / ".other.h5.tmp-abc123", "another target's");
  {
    TempFile live(target);  // a writer running now
    EXPECT_EQ(RemoveStaleTempFiles(target), 1);
    EXPECT_FALSE(std::filesystem::exists(left[0]));
    EXPECT_TRUE(std::filesystem::exists(live.path()));
    EXPECT_EQ(RemoveStaleTempFiles(target), 0);
  }
  EXPECT_EQ(test::ReadFile(dir / "victim"), "precious");
  EXPECT_TRUE(std::filesystem::is_symlink(dir / ".map.h5.tmp-link00"));
  EXPECT_TRUE(std::filesystem::exists(dir / ".other.h5.tmp-abc123"));
}

// Issue 43, finding 12: the cache directory is the user's own. Without HOME and XDG it is a
// per-user 0700 directory under the temp directory; a directory others may write is
// refused, naming it and what to do.
TEST(CacheDir, IsTheUsersOwnAndWritableByNoOneElse) {
  struct Env {
    std::string name;
    std::optional<std::string> value;
    explicit Env(std::string n) : name(std::move(n)) {
      if (const char* v = std::getenv(name.c_str())) value = v;
    }
    ~Env() {
      if (value) ::setenv(name.c_str(), value->c_str(), 1);
      else ::unsetenv(name.c_str());
    }
  } cache("GRASPMAP_CACHE_DIR"), xdg("XDG_CACHE_HOME"), home("HOME"), tmpdir("TMPDIR");
  const auto dir = test::FreshDir("cache_dir");
  ::setenv("TMPDIR", dir.c_str(), 1);
  ::unsetenv("GRASPMAP_CACHE_DIR");
  ::unsetenv("XDG_CACHE_HOME");
  ::unsetenv("HOME");
  const auto fallback = CacheDir();
  EXPECT_EQ(fallback, dir / fmt::format("graspmap-cache-{}", static_cast<unsigned long>(::geteuid())));
  struct ::stat st {};
  ASSERT_EQ(::stat(fallback.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0700u);
  const auto shared = dir / "shared";
  std::filesystem::create_directories(shared);
  ASSERT_EQ(::chmod(shared.c_str(), 0777), 0);
  ::setenv("GRASPMAP_CACHE_DIR", shared.c_str(), 1);
  EXPECT_EQ(test::ErrorOf([] { CacheDir(); }),
            shared.string() + ": the cache directory is writable by everyone (mode 777); others could plant cache files: chmod "
            "go-w it, or set GRASPMAP_CACHE_DIR to a directory of your own");
  ASSERT_EQ(::chmod(shared.c_str(), 0755), 0);
  EXPECT_EQ(CacheDir(), shared);
}

// UsableMemoryBytes sees an address-space limit (a child sets one: it stays there).
TEST(RunProcess, UsableMemorySeesTheAddressSpaceLimit) {
  EXPECT_GT(UsableMemoryBytes(), 0.0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    constexpr rlim_t kLimit = rlim_t{3} << 30;
    const rlimit r{kLimit, kLimit};
    const bool ok = ::setrlimit(RLIMIT_AS, &r) == 0 && UsableMemoryBytes() <= static_cast<double>(kLimit);
    ::_exit(ok ? 0 : 1);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
}

TEST(RunProcess, ExitCodesSignalsTimeoutsAndOutput) {
  const ProcessResult ok = RunProcess({"/bin/sh", "-c", "echo out; echo err >&2"}, 10.0);
  EXPECT_TRUE(ok.ok());
  EXPECT_EQ(ok.output, "out\nerr\n");
  const ProcessResult fail = RunProcess({"/bin/sh", "-c", "exit 7"}, 10.0);
  EXPECT_EQ(DescribeEnd(fail, 10.0), "exit code 7");
  const ProcessResult crash = RunProcess({"/bin/sh", "-c", "kill -SEGV $$"}, 10.0);
  EXPECT_EQ(crash.signal, 11);
  const ProcessResult hang = RunProcess({"/bin/sleep", "20"}, 0.3);
  EXPECT_TRUE(hang.timed_out);
  EXPECT_EQ(DescribeEnd(hang, 0.3), "no answer within 0.3 s (killed)");
  const ProcessResult loud = RunProcess({"/bin/sh", "-c", "head -c 1000000 /dev/zero"}, 10.0);
  EXPECT_TRUE(loud.ok());
  EXPECT_EQ(loud.output.size(), kMaxProcessOutput);
}

// KillRunningChildren (a server's start-up signal handler) ends the children RunProcess
// waits for, from another thread, long before their timeout.
TEST(RunProcess, RunningChildrenCanBeKilled) {
  ProcessResult slow;
  std::thread waiting([&] { slow = RunProcess({"/bin/sleep", "30"}, 60.0); });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto t0 = std::chrono::steady_clock::now();
  KillRunningChildren();
  waiting.join();
  EXPECT_EQ(slow.signal, SIGKILL);
  EXPECT_FALSE(slow.timed_out);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 5.0);
  KillRunningChildren();  // none left: nothing to do
  EXPECT_TRUE(RunProcess({"/bin/true"}, 10.0).ok());
}

// SplitMix64 seeded with 0 gives the published reference sequence (Vigna's splitmix64.c).
TEST(SplitMix, ReferenceSequenceFromZero) {
  std::uint64_t state = 0;
  EXPECT_EQ(SplitMix64(state), 0xE220A8397B1DCDAFull);
  EXPECT_EQ(SplitMix64(state), 0x6E789E6AA1B965F4ull);
  EXPECT_EQ(SplitMix64(state), 0x06C45D188009454Full);
  EXPECT_EQ(state, 3 * kSplitMixGamma);
  static_assert(Mix64(0) == 0);
}

}  // namespace
}  // namespace graspmap

namespace graspmap {
namespace {

// Did-you-mean (issue 24): typos within 2 edits find their name; unrelated words do not.
TEST(Names, EditDistanceAndClosestName) {
  EXPECT_EQ(EditDistance("kitten", "sitting"), 3);
  EXPECT_EQ(EditDistance("", "abc"), 3);
  EXPECT_EQ(EditDistance("Tip", "tip"), 0);  // case-insensitive
  const std::vector<std::string> links{"palm", "fingertip_1", "fingertip_2", "fingertip_3"};
  EXPECT_EQ(ClosestName("fingertip2", links), "fingertip_2");
  EXPECT_EQ(ClosestName("fingertip_4", links), "fingertip_1");  // one edit from each: the first
  EXPECT_EQ(ClosestName("thumb", links), "");
  EXPECT_EQ(ClosestName("x", {"y"}), "");  // 1 edit is too many for a 1-letter name
  EXPECT_EQ(ClosestName("kz", {"resolution", "k_z", "k_xy"}), "k_z");
  EXPECT_EQ(DidYouMean("torque_limit", {"torque_limits", "fingers"}), "; did you mean \"torque_limits\"?");
  EXPECT_EQ(DidYouMean("palm", {"palm"}), "");  // never itself
}

}  // namespace
}  // namespace graspmap
