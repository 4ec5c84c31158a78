// Jobs (issue 5): job files with named errors, and the resumable runner: an interrupted
// job rerun gives the map of an uninterrupted run; foreign or damaged checkpoints are
// never used.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>

#include "graspmap/jobs/job.h"
#include "graspmap/store/map_file.h"
#include "test_support.h"

namespace graspmap::jobs {
namespace {

using ::testing::HasSubstr;

TEST(JobFile, DefaultsPathsAndValues) {
  const auto dir = test::FreshDir("job_parse");
  const JobSpec j = ParseJobText(R"(
hand = "dlr_hit2_like"
object = "meshes/thing.stl"
output = "out/map.h5"
[map]
resolution = 0.03
k_z = 62
k_xy = 6
[grasp]
mu = 0.4
cone_edges = 8
[run]
chunk_voxels = 100
compression = "deflate"
)", dir / "job.toml");
  EXPECT_EQ(j.hand, "dlr_hit2_like");
  EXPECT_EQ(j.object, (dir / "meshes/thing.stl").string());
  EXPECT_EQ(j.output, dir / "out/map.h5");
  EXPECT_EQ(j.map.resolution, 0.03);
  EXPECT_EQ(j.map.k_z, 62);
  EXPECT_EQ(j.map.k_xy, 6);
  EXPECT_EQ(j.map.planner.grasp.mu, 0.4);
  EXPECT_EQ(j.map.planner.grasp.cone_edges, 8);
  EXPECT_EQ(j.chunk_voxels, 100);
  EXPECT_EQ(j.compression, store::Compression::kDeflate);
  const JobSpec d = ParseJobText("hand = \"allegro_hand_right\"\nobject = \"ycb:006_mustard_bottle\"\n", dir / "m.toml");
  EXPECT_EQ(d.object, "ycb:006_mustard_bottle");
  EXPECT_EQ(d.output, dir / "m.h5");
  EXPECT_EQ(d.map.k_z, 122);
  EXPECT_EQ(d.map.k_xy, 12);
}

TEST(JobFile, ErrorsNameTheFileTableKeyAndValue) {
  const std::filesystem::path f = "job.toml";
  auto error = [&](const std::string& text) { return test::ErrorOf([&] { ParseJobText(text, f); }); };
  const std::string head = "hand = \"dlr_hit2_like\"\nobject = \"cylinder\"\n";
  EXPECT_EQ(error(head + "[grasp]\ncone_edges = 2\n"), "cone_edges = 2 in job.toml [grasp]; need 3..64");
  EXPECT_EQ(error(head + "[map]\nk_z = 60\n"), "k_z = 60 in job.toml [map]; need 12 * rings + 2 (14, 26, ..., 62, ..., 122)");
  EXPECT_EQ(error(head + "[map]\nresolution = -1.0\n"), "resolution = -1 in job.toml [map]; need 0.0001..1");
  EXPECT_EQ(error(head + "[map]\nresoluton = 0.02\n"),
            "job.toml: unknown key \"resoluton\" in [map]; known: resolution, k_z, k_xy, l_hand, seed, cull");
  EXPECT_EQ(error(head + "[grasp]\nmu = \"high\"\n"), "mu in job.toml [grasp] must be a number");
  EXPECT_EQ(error("object = \"cylinder\"\n"), "job.toml: hand is missing in the top level");
  EXPECT_THAT(error(head + "[map\n"), HasSubstr("job.toml:3:"));
  EXPECT_EQ(error(head + "[run]\ncompression = \"zip\"\n"), "compression = \"zip\" in job.toml [run]; need auto, deflate or blosc");
  EXPECT_EQ(test::ErrorOf([] { ParseJobFile("/nonexistent/job.toml"); }), "/nonexistent/job.toml: job file not found");
}

JobSpec SmallJob(const std::filesystem::path& dir) {
  JobSpec j;
  j.hand = "dlr_hit2_like";
  j.object = "cylinder";
  j.output = dir / "map.h5";
  j.workspace.resolution = 0.002;
  j.workspace.fixed_samples = 1u << 18;
  j.map.resolution = 0.04;
  j.map.k_z = 14;
  j.map.k_xy = 4;
  j.map.seed = 3;
  j.chunk_voxels = 400;  // 10 chunks
  return j;
}

void ExpectSameMaps(const store::MapData& a, const store::MapData& b) {
  EXPECT_EQ(a.stats, b.stats);
  EXPECT_EQ(a.voxel, b.voxel);
  EXPECT_EQ(a.orientation, b.orientation);
  EXPECT_EQ(a.epsilon, b.epsilon);
  EXPECT_EQ(a.region_size, b.region_size);
  EXPECT_EQ(a.q_goal, b.q_goal);
  EXPECT_EQ(a.max_weight, b.max_weight);
  EXPECT_EQ(a.finger_mask, b.finger_mask);
  EXPECT_EQ(a.valid_count, b.valid_count);
  EXPECT_EQ(a.first_pose, b.first_pose);
  EXPECT_EQ(a.nearest_valid, b.nearest_valid);
  EXPECT_EQ(a.orientations, b.orientations);
}

TEST(Runner, InterruptedJobResumesToTheSameMap) {
  const auto dir = test::FreshDir("job_resume");
  RunOptions o;
  o.cache_dir = dir / "cache";
  std::filesystem::create_directories(o.cache_dir);
  const JobSpec job = SmallJob(dir);
  // Uninterrupted, into another file.
  RunOptions whole = o;
  whole.output = dir / "whole.h5";
  const RunResult w = RunJob(job, whole);
  ASSERT_EQ(w.status, RunStatus::kDone);
  EXPECT_EQ(w.chunks_total, 10);
  EXPECT_FALSE(std::filesystem::exists(w.checkpoint_dir));  // removed once the map is written
  // Interrupted after three chunks, as Ctrl-C does.
  std::atomic<bool> cancel{false};
  RunOptions cut = o;
  cut.cancel = &cancel;
  cut.progress = [&](const RunProgress& p) {
    if (p.chunks_done >= 3) cancel = true;
  };
  const RunResult c = RunJob(job, cut);
  EXPECT_EQ(c.status, RunStatus::kCancelled);
  EXPECT_EQ(c.chunks_done, 3);
  EXPECT_FALSE(std::filesystem::exists(job.output));
  // A damaged checkpoint is recomputed, not trusted.
  std::filesystem::path damaged;
  for (const auto& e : std::filesystem::recursive_directory_iterator(c.checkpoint_dir))
    if (e.is_regular_file()) damaged = e.path();
  ASSERT_FALSE(damaged.empty());
  std::string bytes = test::ReadFile(damaged);
  bytes[bytes.size() / 2] = static_cast<char>(bytes[bytes.size() / 2] ^ 1);
  test::WriteFile(damaged, bytes);
  const RunResult r = RunJob(job, o);
  ASSERT_EQ(r.status, RunStatus::kDone);
  EXPECT_EQ(r.chunks_resumed, 2);
  ExpectSameMaps(store::ReadMap(w.output), store::ReadMap(r.output));
  // Another seed is another job: its checkpoints would never be mixed in.
  JobSpec other = job;
  other.map.seed = 4;
  RunOptions stop = o;
  std::atomic<bool> now{true};
  stop.cancel = &now;
  EXPECT_EQ(RunJob(other, stop).chunks_resumed, 0);
}

// The thread count changes nothing in the file.
TEST(Runner, OneAndTwoThreadsWriteTheSameMap) {
  const auto dir = test::FreshDir("job_threads");
  RunOptions o;
  o.cache_dir = dir / "cache";
  std::filesystem::create_directories(o.cache_dir);
  const JobSpec job = SmallJob(dir);
  RunOptions one = o, two = o;
  one.threads = 1;
  one.output = dir / "one.h5";
  two.threads = 2;
  two.output = dir / "two.h5";
  RunJob(job, one);
  RunJob(job, two);
  ExpectSameMaps(store::ReadMap(one.output), store::ReadMap(two.output));
  const auto m = store::ReadMap(one.output);
  EXPECT_EQ(m.attrs.hand_name, "dlr_hit2_like");
  EXPECT_EQ(m.attrs.hand_sha256.size(), 64u);
  EXPECT_EQ(m.attrs.finger_names, (std::vector<std::string>{"thumb", "index", "middle", "ring", "little"}));
  EXPECT_EQ(m.attrs.joint_names.size(), 15u);
  EXPECT_EQ(m.attrs.k_z, 14);
  EXPECT_GT(m.stats.valid, 0);
}

}  // namespace
}  // namespace graspmap::jobs
