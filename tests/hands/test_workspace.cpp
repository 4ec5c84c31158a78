// Finger workspaces: analytic 2R annulus, stored poses reproduce their voxels, convergence
// of the sampling, thread-count independence, tip distance field, and the disk cache.
#include <sys/stat.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <numbers>
#include <optional>
#include <random>

#include <tbb/global_control.h>

#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/kinematics.h"
#include "graspmap/core/hash.h"
#include "graspmap/hands/workspace.h"
#include "synthetic.h"

namespace graspmap::hands {
namespace {

using ::testing::HasSubstr;

// A voxel holds every point within half a diagonal of its centre; float storage of q adds
// far less than this slack.
constexpr double kVoxelSlack = 1e-6;
constexpr double kFloatAxis = 1e-5;  // a pad axis from float joint values against the double one
constexpr float kFloatUnit = 1e-6f;  // |decoded unit vector| - 1 in float

TEST(Workspace, Planar2RCoversTheAnnulus) {
  const auto dir = test::FreshDir("ws_planar");
  const HandModel m = LoadHand(test::WritePlanarHand(dir));
  WorkspaceParams p;
  p.resolution = 0.005;
  const FingerWorkspace ws = BuildFingerWorkspace(m, 0, p);
  const double res = p.resolution, half_diag = std::sqrt(3.0) / 2 * res;
  ASSERT_GT(ws.num_reachable(), 0);
  for (int c = 0; c < ws.num_reachable(); ++c) {
    const Eigen::Vector3d centre = ws.CellCenter(c);
    // |l1 - l2| <= r <= l1 + l2 in the z = 0 plane (joint limits trim the inner part).
    EXPECT_LE(std::abs(centre.z()), res);
    EXPECT_LE(centre.head<2>().norm(), test::kL1 + test::kL2 + half_diag);
  }
  // Random reachable configurations land in reachable voxels.
  std::mt19937_64 rng(7);
  int found = 0, total = 2000;
  for (int n = 0; n < total; ++n) {
    FingerQ q(2);
    q << std::uniform_real_distribution<double>(-3, 3)(rng), std::uniform_real_distribution<double>(-2.5, 2.5)(rng);
    FingertipState s;
    FingertipKinematics(m.fingers()[0], q, s);
    found += ws.FindCell(s.p_PC) >= 0 ? 1 : 0;
  }
  EXPECT_GE(found, total * 995 / 1000);
  // The annulus area over the voxel face area bounds the voxel count (one layer in z or two).
  const double area = std::numbers::pi * (std::pow(test::kL1 + test::kL2, 2) - std::pow(test::kL1 - test::kL2, 2));
  EXPECT_GT(ws.num_reachable(), 0.9 * area / (res * res));
  EXPECT_LT(ws.num_reachable(), 2.2 * (area / (res * res)) * 1.1);
}

TEST(Workspace, StoredPosesReproduceTheirVoxelAndPadAxis) {
  const HandModel m = LoadHand(ResolveHandPath("allegro_hand_right"));
  WorkspaceParams p;
  p.resolution = 0.004;
  for (int fi = 0; fi < static_cast<int>(m.fingers().size()); ++fi) {
    const Finger& f = m.fingers()[static_cast<std::size_t>(fi)];
    const FingerWorkspace ws = BuildFingerWorkspace(m, fi, p);
    std::size_t several = 0;
    for (int c = 0; c < ws.num_reachable(); c += 7) {
      const int poses = ws.NumPoses(c);
      ASSERT_GE(poses, 1);
      ASSERT_LE(poses, p.max_poses_per_voxel);
      several += poses > 1;
      for (int j = 0; j < poses; ++j) {
        const FingerQ q = ws.PoseQ(c, j);
        FingertipState s;
        FingertipKinematics(f, q, s);
        EXPECT_LE((s.p_PC - ws.CellCenter(c)).cwiseAbs().maxCoeff(), p.resolution / 2 + kVoxelSlack);
        // The exact axis is the float joint values' to float rounding of q; the stored one
        // is within kPadAxisError of it.
        const Eigen::Vector3f exact = ws.ExactPoseAxis(f, c, j);
        EXPECT_NEAR((s.pad_axis_P - exact.cast<double>()).norm(), 0.0, kFloatAxis);
        EXPECT_LE((ws.PoseAxis(c, j) - exact).norm(), kPadAxisError);
      }
    }
    // The Allegro finger is redundant (4 joints for 3-D positions): many voxels keep
    // several distinct pad axes.
    EXPECT_GT(several, 100u) << f.name;
  }
}

TEST(Workspace, DoublingTheSamplesAddsUnderOnePercent) {
  // The convergence test, on the real target: a dlr_hit2_like finger at 1 mm.
  const HandModel m = LoadHand(ResolveHandPath("dlr_hit2_like"));
  WorkspaceParams p;  // 1 mm, adaptive
  const FingerWorkspace adaptive = BuildFingerWorkspace(m, 1, p);
  WorkspaceParams doubled = p;
  doubled.fixed_samples = 2 * adaptive.samples;
  const FingerWorkspace more = BuildFingerWorkspace(m, 1, doubled);
  const double growth = static_cast<double>(more.num_reachable() - adaptive.num_reachable()) / adaptive.num_reachable();
  EXPECT_GE(growth, 0.0);
  EXPECT_LT(growth, 0.01) << adaptive.samples << " samples: " << adaptive.num_reachable() << " -> " << more.num_reachable();
  // Every voxel of the smaller set is in the larger one (nested sample prefixes).
  for (int c = 0; c < adaptive.num_reachable(); c += 13) EXPECT_GE(more.FindCell(adaptive.CellCenter(c)), 0);
}

std::string Serialized(const HandWorkspace& ws, const std::filesystem::path& file) {
  HandWorkspace copy = ws;
  copy.build_seconds = 0.0;
  SaveWorkspace(copy, file);
  return test::ReadFile(file);
}

TEST(Workspace, IdenticalForOneAndTwoThreads) {
  const HandModel m = LoadHand(ResolveHandPath("schunk_sdh"));
  WorkspaceParams p;
  p.resolution = 0.004;
  const auto dir = test::FreshDir("ws_threads");
  std::string one, two;
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
    one = Serialized(BuildWorkspace(m, p), dir / "one.gmws");
  }
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 2);
    two = Serialized(BuildWorkspace(m, p), dir / "two.gmws");
  }
  ASSERT_FALSE(one.empty());
  EXPECT_TRUE(one == two);
}

TEST(Workspace, TipDistanceFieldMatchesSphereAndLinkGeometry) {
  const HandModel m = LoadHand(ResolveHandPath("dlr_hit2_like"));
  WorkspaceParams p;
  p.distance_field_resolution = 0.001;
  const TipDistanceField field = BuildTipDistanceField(m, 0, p);
  const Finger& f = m.fingers()[0];
  // Beyond the tip the sphere is the closest geometry.
  for (double d : {0.002, 0.005, 0.0123, 0.02}) {
    const Eigen::Vector3d probe = f.p_LC + Eigen::Vector3d(0.3, 0.2, 0.9).normalized() * (f.radius + d);
    EXPECT_NEAR(field.Distance(probe), d, 0.6 * p.distance_field_resolution) << d;
  }
  // Beside the distal capsule (radius 9 mm about the link z axis, 0..25 mm).
  EXPECT_NEAR(field.Distance(Eigen::Vector3d(0.019, 0.0, 0.008)), 0.010, 0.6 * p.distance_field_resolution);
  EXPECT_EQ(field.Distance(f.p_LC), 0.0);
}

TEST(WorkspaceCache, BuildHitAndRebuildOnChange) {
  const auto dir = test::FreshDir("ws_cache");
  const auto hand_dir = dir / "hand";
  std::filesystem::copy(ResolveHandPath("dlr_hit2_like").parent_path(), hand_dir, std::filesystem::copy_options::recursive);
  WorkspaceParams p;
  p.resolution = 0.005;
  const HandModel m = LoadHand(hand_dir / "dlr_hit2_like.toml");
  const auto first = LoadOrBuildWorkspace(m, p, dir / "cache");
  EXPECT_EQ(first.outcome, CacheOutcome::kBuiltMissing);
  const auto second = LoadOrBuildWorkspace(m, p, dir / "cache");
  EXPECT_EQ(second.outcome, CacheOutcome::kHit);
  EXPECT_EQ(second.workspace.fingers[0].num_reachable(), first.workspace.fingers[0].num_reachable());
  EXPECT_EQ(second.file, first.file);

  // Editing the URDF changes the hand hash, so the old file is never used for it.
  std::string urdf = test::ReadFile(hand_dir / "dlr_hit2_like.urdf");
  urdf.replace(urdf.find("upper=\"1.483529864\""), 19, "upper=\"1.2\"");
  test::WriteFile(hand_dir / "dlr_hit2_like.urdf", urdf);
  const HandModel changed = LoadHand(hand_dir / "dlr_hit2_like.toml");
  EXPECT_NE(changed.content_hash(), m.content_hash());
  const auto third = LoadOrBuildWorkspace(changed, p, dir / "cache");
  EXPECT_EQ(third.outcome, CacheOutcome::kBuiltMissing);
  EXPECT_NE(third.file, first.file);
  EXPECT_LT(third.workspace.fingers[0].num_reachable(), first.workspace.fingers[0].num_reachable());

  // A file at the right path but for other inputs is stale: rebuilt, not used.
  std::filesystem::copy_file(first.file, third.file, std::filesystem::copy_options::overwrite_existing);
  const auto fourth = LoadOrBuildWorkspace(changed, p, dir / "cache");
  EXPECT_EQ(fourth.outcome, CacheOutcome::kRebuiltStale);
  EXPECT_EQ(fourth.workspace.hand_hash, changed.content_hash());
}

// The planar test hand's 1 cm workspace, cached in a fresh directory.
struct PlanarCache {
  explicit PlanarCache(const char* name)
      : dir(test::FreshDir(name)), m(LoadHand(test::WritePlanarHand(dir))), p(Params()), built(LoadOrBuildWorkspace(m, p, dir / "cache")) {}
  static WorkspaceParams Params() {
    WorkspaceParams p;
    p.resolution = 0.01;
    return p;
  }
  std::filesystem::path dir;
  HandModel m;
  WorkspaceParams p;
  CachedWorkspace built;
};

TEST(WorkspaceCache, UnreadableCacheIsAClearError) {
  const PlanarCache c("ws_cache_bad");
  const auto& [dir, m, p, built] = c;
  std::string bytes = test::ReadFile(built.file);
  test::WriteFile(built.file, bytes.substr(0, bytes.size() / 2));
  EXPECT_THAT(test::ErrorOf([&] { LoadOrBuildWorkspace(m, p, dir / "cache"); }),
              HasSubstr(built.file.string() + ": unreadable workspace cache: checksum mismatch"));
  test::WriteFile(built.file, "not a cache");
  EXPECT_THAT(test::ErrorOf([&] { LoadOrBuildWorkspace(m, p, dir / "cache"); }), HasSubstr("bad magic"));
  // --rebuild recovers.
  EXPECT_EQ(LoadOrBuildWorkspace(m, p, dir / "cache", true).outcome, CacheOutcome::kRebuiltStale);
  EXPECT_EQ(LoadOrBuildWorkspace(m, p, dir / "cache").outcome, CacheOutcome::kHit);
}

// Issue 43, finding 12: a cache file writable by others (or another user's) is not read,
// whatever its checksum says; it is rebuilt and replaced by one of ours.
TEST(WorkspaceCache, CacheFilesOthersMayWriteAreNotTrusted) {
  const PlanarCache c("ws_cache_untrusted");
  const auto& [dir, m, p, built] = c;
  ASSERT_EQ(::chmod(built.file.c_str(), 0666), 0);
  const auto again = LoadOrBuildWorkspace(m, p, dir / "cache");
  EXPECT_EQ(again.outcome, CacheOutcome::kRebuiltUntrusted);
  EXPECT_EQ(again.workspace.digest, built.workspace.digest);
  struct ::stat st {};
  ASSERT_EQ(::stat(built.file.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & (S_IWGRP | S_IWOTH), 0u);
  EXPECT_EQ(LoadOrBuildWorkspace(m, p, dir / "cache").outcome, CacheOutcome::kHit);
}

TEST(UnitVectorCodec, DecodesWithinTheStatedError) {
  std::mt19937_64 rng(5);
  std::normal_distribution<float> g;
  float worst = 0.0f;
  auto check = [&](const Eigen::Vector3f& v) {
    const Eigen::Vector3f u = v.normalized();
    const Eigen::Vector3f d = DecodeUnitVector(EncodeUnitVector(u));
    EXPECT_NEAR(d.norm(), 1.0f, kFloatUnit);
    worst = std::max(worst, (d - u).norm());
  };
  for (int n = 0; n < 1'000'000; ++n) check(Eigen::Vector3f(g(rng), g(rng), g(rng)));
  // The axes, the fold at z = 0 and the corners of the octahedral square.
  for (int a = 0; a < 3; ++a)
    for (float sgn : {1.0f, -1.0f}) check(sgn * Eigen::Vector3f::Unit(a));
  for (float x : {1.0f, -1.0f})
    for (float y : {1.0f, -1.0f})
      for (float z : {1e-7f, 0.0f, -1e-7f, -1.0f}) check(Eigen::Vector3f(x, y, z));
  EXPECT_LT(worst, 0.8f * kPadAxisError) << worst;
}

TEST(Workspace, RefinementConvergesWhereTheSampleCapStopsTheSequence) {
  // An Allegro finger at 4 mm with a cap of 8192 samples: the R-sequence alone reaches
  // under half of the workspace; boundary refinement then grows it until a round adds
  // under 0.5 %. Every voxel it adds is reached by its stored configuration, and it holds
  // nearly all voxels of 256x as many uniform samples.
  const HandModel m = LoadHand(ResolveHandPath("allegro_hand_right"));
  for (int fi : {0, 3}) {
    const Finger& f = m.fingers()[static_cast<std::size_t>(fi)];
    WorkspaceParams p;
    p.resolution = 0.004;
    p.initial_samples = 1u << 12;
    p.max_samples = 1u << 13;
    WorkspaceParams unrefined = p;
    unrefined.max_refine_rounds = 0;
    const FingerWorkspace raw = BuildFingerWorkspace(m, fi, unrefined);
    EXPECT_FALSE(raw.converged);
    const FingerWorkspace ws = BuildFingerWorkspace(m, fi, p);
    EXPECT_TRUE(ws.converged) << f.name;
    EXPECT_GT(ws.refine_rounds, 0);
    EXPECT_LT(ws.last_round_growth, p.convergence_tolerance);
    EXPECT_GT(ws.num_reachable(), 2 * raw.num_reachable());
    int refined = 0;
    for (int c = 0; c < ws.num_reachable(); ++c)
      for (int j = 0; j < ws.NumPoses(c); ++j) {
        refined += (ws.Pose(c, j).source & PackedPose::kRefined) != 0;
        FingertipState s;
        FingertipKinematics(f, ws.PoseQ(c, j), s);
        EXPECT_TRUE(s.mimic_within_limits);
        ASSERT_LE((s.p_PC - ws.CellCenter(c)).cwiseAbs().maxCoeff(), p.resolution / 2 + kVoxelSlack) << f.name << " cell " << c;
        EXPECT_LE((ws.PoseAxis(c, j) - ws.ExactPoseAxis(f, c, j)).norm(), kPadAxisError);
      }
    EXPECT_GT(refined, 0);
    WorkspaceParams dense = p;
    dense.fixed_samples = 1u << 21;
    const FingerWorkspace reference = BuildFingerWorkspace(m, fi, dense);
    int missing = 0;
    for (int c = 0; c < reference.num_reachable(); ++c) missing += ws.FindCell(reference.CellCenter(c)) < 0;
    EXPECT_LT(missing, reference.num_reachable() / 25) << f.name << ": " << missing << " of " << reference.num_reachable();
  }
  // A finger the sequence covers in time is not refined (its workspace stays the same).
  const HandModel dlr = LoadHand(ResolveHandPath("dlr_hit2_like"));
  WorkspaceParams p;
  p.resolution = 0.004;
  const FingerWorkspace ws = BuildFingerWorkspace(dlr, 1, p);
  EXPECT_TRUE(ws.converged);
  EXPECT_EQ(ws.refine_rounds, 0);
}

TEST(WorkspaceCache, RoundTripKeepsEveryCellAndPose) {
  const auto dir = test::FreshDir("ws_roundtrip");
  const HandModel m = LoadHand(ResolveHandPath("allegro_hand_right"));
  WorkspaceParams p;
  p.resolution = 0.005;
  p.initial_samples = 1u << 13;
  p.max_samples = 1u << 14;  // so that refined configurations are stored too
  const HandWorkspace built = BuildWorkspace(m, p);
  const std::string digest = SaveWorkspace(built, dir / "w.gmws");
  const HandWorkspace loaded = LoadWorkspace(dir / "w.gmws");
  EXPECT_EQ(loaded.digest, digest);
  EXPECT_EQ(WorkspaceDigest(built), digest);
  ASSERT_EQ(loaded.fingers.size(), built.fingers.size());
  for (std::size_t f = 0; f < built.fingers.size(); ++f) {
    const auto &a = built.fingers[f], &b = loaded.fingers[f];
    ASSERT_EQ(a.num_reachable(), b.num_reachable());
    ASSERT_EQ(a.num_poses(), b.num_poses());
    EXPECT_EQ(a.refine_rounds, b.refine_rounds);
    for (int c = 0; c < a.num_reachable(); c += 3) {
      ASSERT_EQ(a.CellVoxel(c), b.CellVoxel(c));
      EXPECT_EQ(b.CellOfVoxel(b.CellVoxel(c)), c);
      for (int j = 0; j < a.NumPoses(c); ++j) {
        EXPECT_EQ(a.PoseQ(c, j), b.PoseQ(c, j));
        EXPECT_EQ(a.Pose(c, j).axis, b.Pose(c, j).axis);
      }
    }
  }
}

// A loaded workspace views its mapped file in place: it, and copies of it, stay intact
// after the loader's own handle is gone and the file is replaced (the cache's rename) or
// removed.
TEST(WorkspaceCache, LoadedWorkspaceOutlivesItsFile) {
  const auto dir = test::FreshDir("ws_mapped");
  const HandModel m = LoadHand(ResolveHandPath("dlr_hit2_like"));
  WorkspaceParams p;
  p.resolution = 0.005;
  p.fixed_samples = 1u << 12;
  const HandWorkspace built = BuildWorkspace(m, p);
  const std::string digest = SaveWorkspace(built, dir / "w.gmws");
  std::optional<HandWorkspace> copy;
  {
    const HandWorkspace loaded = LoadWorkspace(dir / "w.gmws");
    copy = loaded;
  }
  WorkspaceParams other = p;
  other.fixed_samples = 1u << 11;
  SaveWorkspace(BuildWorkspace(m, other), dir / "w.gmws");  // replaced by rename
  EXPECT_EQ(WorkspaceDigest(*copy), digest);
  std::filesystem::remove(dir / "w.gmws");
  EXPECT_EQ(WorkspaceDigest(*copy), digest);
  EXPECT_EQ(copy->fingers[1].PoseQ(0, 0), built.fingers[1].PoseQ(0, 0));
  EXPECT_EQ(copy->tip_fields[1].Distance(Eigen::Vector3d(0.01, 0, 0)), built.tip_fields[1].Distance(Eigen::Vector3d(0.01, 0, 0)));
}

// The planar hand's workspace at 1 cm: the cache tests' file.
WorkspaceParams CoarseParams() {
  WorkspaceParams p;
  p.resolution = 0.01;
  return p;
}

TEST(WorkspaceCache, DamagedOrInconsistentFileIsRefusedNamingIt) {
  const auto dir = test::FreshDir("ws_damaged");
  const HandModel m = LoadHand(test::WritePlanarHand(dir));
  const WorkspaceParams p = CoarseParams();
  const auto built = LoadOrBuildWorkspace(m, p, dir / "cache");
  const std::string bytes = test::ReadFile(built.file);
  // One flipped bit anywhere in the body.
  std::string flipped = bytes;
  flipped[flipped.size() / 2] = static_cast<char>(flipped[flipped.size() / 2] ^ 0x10);
  test::WriteFile(built.file, flipped);
  EXPECT_THAT(test::ErrorOf([&] { LoadOrBuildWorkspace(m, p, dir / "cache"); }),
              HasSubstr(built.file.string() + ": unreadable workspace cache: checksum mismatch"));
  // A valid checksum over inconsistent content (poses whose sample indices lie beyond the
  // samples the file records): refused by the structure checks, never followed.
  HandWorkspace crafted = built.workspace;
  crafted.fingers[0].samples = 1;
  SaveWorkspace(crafted, built.file);
  EXPECT_THAT(test::ErrorOf([&] { LoadOrBuildWorkspace(m, p, dir / "cache"); }),
              HasSubstr(built.file.string() + ": unreadable workspace cache: finger 0 pose source out of range"));
}

// A crafted cache with a valid checksum whose tip field claims 2^21 x 2^21 x 2^22 cells
// (a product that wraps to 0 in 64 bits): refused by the dimension bounds, never read.
TEST(WorkspaceCache, CraftedGridDimensionsAreBounded) {
  const auto dir = test::FreshDir("ws_crafted_dims");
  const HandModel m = LoadHand(test::WritePlanarHand(dir));
  const WorkspaceParams p = CoarseParams();
  const auto built = LoadOrBuildWorkspace(m, p, dir / "cache");
  std::string bytes = test::ReadFile(built.file);
  constexpr std::size_t kDigest = 32;  // hex digits of the file's XXH3-128 at its end
  // The file's digest: of its header and of the digest of the content after it.
  auto digest = [&](const std::string& d, std::size_t header) {
    Hasher content;
    content.Update(d.data() + header, d.size() - header - kDigest);
    Hasher h;
    h.Update(d.data(), header);
    h.Update(content.HexDigest());
    return h.HexDigest();
  };
  std::size_t header = 0;
  while (header < bytes.size() - kDigest && digest(bytes, header) != bytes.substr(bytes.size() - kDigest)) ++header;
  ASSERT_LT(header, bytes.size() - kDigest) << "the header's end was not found";
  // The tip field's dimensions, found by their bytes after the finger sections.
  const Eigen::Vector3i dims = built.workspace.tip_fields[0].dims();
  const std::string pattern(reinterpret_cast<const char*>(dims.data()), sizeof(int) * 3);
  const std::size_t at = bytes.rfind(pattern);
  ASSERT_NE(at, std::string::npos);
  const Eigen::Vector3i huge(1 << 21, 1 << 21, 1 << 22);
  bytes.replace(at, pattern.size(), std::string(reinterpret_cast<const char*>(huge.data()), sizeof(int) * 3));
  bytes.replace(bytes.size() - kDigest, kDigest, digest(bytes, header));
  test::WriteFile(built.file, bytes);
  const std::string error = test::ErrorOf([&] { LoadOrBuildWorkspace(m, p, dir / "cache"); });
  EXPECT_THAT(error, HasSubstr("unreadable workspace cache: tip field 0 grid 2097152 x 2097152 x 4194304 at "));
  EXPECT_THAT(error, HasSubstr(" m is out of bounds; delete it or rerun with --rebuild"));
}

// A cache file others may write is copied into memory, not mapped: truncating it under a
// loaded workspace (issue 43, finding 3: SIGBUS) leaves the workspace readable.
TEST(WorkspaceCache, AFileOthersCanWriteIsNotMapped) {
  const auto dir = test::FreshDir("ws_truncated");
  const HandModel m = LoadHand(test::WritePlanarHand(dir));
  const WorkspaceParams p = CoarseParams();
  const auto built = LoadOrBuildWorkspace(m, p, dir / "cache");
  std::filesystem::permissions(built.file, std::filesystem::perms::others_write, std::filesystem::perm_options::add);
  const HandWorkspace loaded = LoadWorkspace(built.file);
  std::filesystem::resize_file(built.file, 0);
  EXPECT_EQ(WorkspaceDigest(loaded), built.workspace.digest);  // reads every array
  EXPECT_EQ(loaded.fingers[0].num_poses(), built.workspace.fingers[0].num_poses());
}

TEST(WorkspaceParams, ValidationNamesFieldAndValue) {
  WorkspaceParams p;
  p.resolution = 0.0;
  EXPECT_THAT(test::ErrorOf([&] { Validate(p); }), HasSubstr("workspace resolution = 0; need 0.0001..0.05 m"));
  p = {};
  p.max_poses_per_voxel = 0;
  EXPECT_THAT(test::ErrorOf([&] { Validate(p); }), HasSubstr("max_poses_per_voxel = 0"));
}


// Issue 22 item 15: a sidecar name that is a path does not lead the cache file out of the
// cache directory.
TEST(WorkspaceCache, HandNamesCannotLeaveTheCacheDirectory) {
  const auto dir = test::FreshDir("ws_names");
  for (const std::string name : {"../../x", "/etc/passwd", "a/b", ".."}) {
    std::string sidecar = test::PlanarSidecar();
    sidecar.replace(sidecar.find("name = \"planar\""), 15, "name = \"" + name + "\"");
    const HandModel m = LoadHand(test::WritePlanarHand(dir, test::PlanarUrdf(), sidecar));
    ASSERT_EQ(m.name(), name);
    const auto path = WorkspaceCachePath(m, WorkspaceParams{}, dir / "cache");
    EXPECT_EQ(path.parent_path(), dir / "cache") << name;
    EXPECT_EQ(path.filename().string().find('/'), std::string::npos);
    EXPECT_NE(path.filename().string().substr(0, 2), "..") << path;
  }
}

}  // namespace
}  // namespace graspmap::hands
