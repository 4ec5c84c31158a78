// Jobs (issue 5): job files with named errors, and the resumable runner: an interrupted
// job rerun gives the map of an uninterrupted run; foreign or damaged checkpoints are
// never used.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <unistd.h>

#include <atomic>

#include <fmt/format.h>

#include "graspmap/hands/kinematics.h"
#include "graspmap/jobs/job.h"
#include "graspmap/pipeline/force_closure.h"
#include "graspmap/store/map_file.h"
#include "graspmap/store/map_stats.h"
#include "test_support.h"

namespace graspmap::jobs {
namespace {

using ::testing::HasSubstr;

TEST(JobFile, DefaultsPathsAndValues) {
  const auto dir = test::FreshDir("job_parse");
  const JobSpec j = ParseJobText(R"(
hand = "dlr_hit2_like"
object = "meshes/thing.stl"
object_name = "thing_in_mm"
output = "out/map.h5"
[object_params]
scale = 0.001
[map]
resolution = 0.03
k_z = 62
k_xy = 6
[grasp]
mu = 0.4
cone_edges = 8
inclusion = "thesis"
alpha = 0.0
friction_safety = 1.25
[run]
chunk_voxels = 100
compression = "deflate"
)", dir / "job.toml");
  EXPECT_EQ(j.hand, "dlr_hit2_like");
  EXPECT_EQ(j.object, (dir / "meshes/thing.stl").string());
  EXPECT_EQ(j.object_name, "thing_in_mm");
  EXPECT_EQ(j.object_params.scale, 0.001);
  EXPECT_EQ(j.output, dir / "out/map.h5");
  EXPECT_EQ(j.map.resolution, 0.03);
  EXPECT_EQ(j.map.k_z, 62);
  EXPECT_EQ(j.map.k_xy, 6);
  EXPECT_EQ(j.map.planner.grasp.mu, 0.4);
  EXPECT_EQ(j.map.planner.grasp.cone_edges, 8);
  EXPECT_EQ(j.map.planner.icr.inclusion, pipeline::InclusionTest::kThesis);
  EXPECT_EQ(j.map.planner.icr.alpha, 0.0);  // force closure only is allowed
  EXPECT_EQ(j.map.planner.friction_safety, 1.25);
  EXPECT_EQ(j.chunk_voxels, 100);
  EXPECT_EQ(j.compression, store::Compression::kDeflate);
  const JobSpec d = ParseJobText("hand = \"allegro_hand_right\"\nobject = \"ycb:006_mustard_bottle\"\n", dir / "m.toml");
  EXPECT_EQ(d.object, "ycb:006_mustard_bottle");
  EXPECT_EQ(d.output, dir / "m.h5");
  EXPECT_EQ(d.map.k_z, 122);
  EXPECT_EQ(d.map.k_xy, 12);
  EXPECT_EQ(d.map.planner.icr.inclusion, pipeline::InclusionTest::kSearchZone);
}

TEST(JobFile, ErrorsNameTheFileTableKeyAndValue) {
  const std::filesystem::path f = "job.toml";
  auto error = [&](const std::string& text) { return test::ErrorOf([&] { ParseJobText(text, f); }); };
  const std::string head = "hand = \"dlr_hit2_like\"\nobject = \"cylinder\"\n";
  EXPECT_EQ(error(head + "[grasp]\ncone_edges = 2\n"), "cone_edges = 2 in job.toml [grasp]; need 3..64");
  EXPECT_EQ(error(head + "[map]\nk_z = 60\n"), "k_z = 60 in job.toml [map]; need 12 * rings + 2 (14, 26, ..., 62, ..., 122)");
  EXPECT_EQ(error(head + "[map]\nresolution = -1.0\n"), "resolution = -1 in job.toml [map]; need 0.0001..1");
  EXPECT_EQ(error(head + "[map]\nresoluton = 0.02\n"),
            "job.toml: unknown key \"resoluton\" in [map]; known: resolution, k_z, k_xy, l_hand, seed, cull; did you mean \"resolution\"?");
  EXPECT_EQ(error(head + "[map]\nkz = 62\n"),
            "job.toml: unknown key \"kz\" in [map]; known: resolution, k_z, k_xy, l_hand, seed, cull; did you mean \"k_z\"?");
  EXPECT_EQ(error(head + "[map]\nzz = 62\n"), "job.toml: unknown key \"zz\" in [map]; known: resolution, k_z, k_xy, l_hand, seed, cull");
  EXPECT_EQ(error(head + "[grasp]\nmu = \"high\"\n"), "mu in job.toml [grasp] must be a number");
  EXPECT_EQ(error("object = \"cylinder\"\n"), "job.toml: hand is missing in the top level");
  EXPECT_THAT(error(head + "[map\n"), HasSubstr("job.toml:3:"));
  EXPECT_EQ(error(head + "[grasp]\ncontact_model = \"sticky\"\n"),
            "contact_model = \"sticky\" in job.toml [grasp]; need frictionless, point or soft");
  EXPECT_EQ(error(head + "[grasp]\ninclusion = \"loose\"\n"),
            "inclusion = loose in job.toml [grasp]; need thesis, search-zone or strict");
  EXPECT_EQ(error(head + "[grasp]\nalpha = -0.5\n"), "alpha = -0.5 in job.toml [grasp]; need 0..1");
  EXPECT_EQ(error(head + "[grasp]\nfriction_safety = 0.9\n"), "friction_safety = 0.9 in job.toml [grasp]; need 1..10");
  EXPECT_EQ(error(head + "[run]\ncompression = \"zip\"\n"), "compression = \"zip\" in job.toml [run]; need auto, deflate or blosc");
  EXPECT_EQ(error(head + "[closing]\nstop_distance = 0.01\n"), "stop_distance = 0.01 in job.toml [closing]; need 1e-06..0.005 m");
  EXPECT_EQ(error(head + "[closing]\nmax_contacts = 9\n"), "max_contacts = 9 in job.toml [closing]; need 1..4");
  EXPECT_EQ(error(head + "[closing]\nswept_times = 1\n"), "swept_times in job.toml [closing] must be true or false");
  EXPECT_THAT(error(head + "[closing]\nstop = 0.001\n"), HasSubstr("job.toml: unknown key \"stop\" in [closing]"));
  EXPECT_EQ(test::ErrorOf([] { ParseJobFile("/nonexistent/job.toml"); }), "/nonexistent/job.toml: job file not found");
}

TEST(JobFile, ClosingParametersReachThePlanner) {
  const JobSpec j = ParseJobText("hand = \"franka_hand_like\"\nobject = \"box:x=0.05,y=0.06,z=0.1\"\n[closing]\n"
                                 "stop_distance = 0.0003\nmax_contacts = 2\nswept_times = false\n",
                                 "job.toml");
  EXPECT_EQ(j.map.planner.closing.stop_distance, 0.0003);
  EXPECT_EQ(j.map.planner.closing.max_contacts, 2);
  EXPECT_FALSE(j.map.planner.closing.swept_times);
  EXPECT_EQ(j.map.planner.closing.patch_distance, pipeline::ClosingParams{}.patch_distance);
}

TEST(JobList, DefaultsOverridesAndOutputs) {
  const auto dir = test::FreshDir("job_list");
  const auto jobs = ParseJobListText(R"(
object = "ycb:006_mustard_bottle"
[map]
resolution = 0.03
k_xy = 6
[grasp]
mu = 0.4

[[job]]
hand = "dlr_hit2_like"

[[job]]
hand = "allegro_hand_right"
output = "maps/allegro.h5"
[job.map]
k_xy = 4

[[job]]
hand = "barrett_bh282"
object = "cylinder"
)", dir / "study.toml");
  ASSERT_EQ(jobs.size(), 3u);
  EXPECT_EQ(jobs[0].output, dir / "dlr_hit2_like_ycb_006_mustard_bottle.h5");
  EXPECT_EQ(jobs[1].output, dir / "maps/allegro.h5");
  EXPECT_EQ(jobs[2].output, dir / "barrett_bh282_cylinder.h5");
  EXPECT_EQ(jobs[2].object, "cylinder");
  for (const auto& j : jobs) {
    EXPECT_EQ(j.map.resolution, 0.03);   // [map] of the list
    EXPECT_EQ(j.map.planner.grasp.mu, 0.4);
  }
  EXPECT_EQ(jobs[0].map.k_xy, 6);
  EXPECT_EQ(jobs[1].map.k_xy, 4);  // [job.map] over [map], key by key
  EXPECT_EQ(jobs[1].map.resolution, 0.03);
  // A plain job file is a list of one.
  const auto one = ParseJobListText("hand = \"dlr_hit2_like\"\nobject = \"cylinder\"\n", dir / "one.toml");
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0].output, dir / "one.h5");
}

TEST(JobList, ErrorsNameTheJob) {
  const std::filesystem::path f = "study.toml";
  auto error = [&](const std::string& text) { return test::ErrorOf([&] { ParseJobListText(text, f); }); };
  const std::string head = "object = \"cylinder\"\n";
  EXPECT_EQ(error(head + "[[job]]\nhand = \"dlr_hit2_like\"\n[[job]]\nhand = \"schunk_sdh\"\n[job.grasp]\ncone_edges = 2\n"),
            "cone_edges = 2 in study.toml [[job]] 2 [grasp]; need 3..64");
  EXPECT_EQ(error(head + "[[job]]\nhand = \"dlr_hit2_like\"\n[[job]]\nhand = \"dlr_hit2_like\"\n"),
            "study.toml: [[job]] 1 and [[job]] 2 both write dlr_hit2_like_cylinder.h5; give each its own output");
  // Two spellings of one file (issue 22, item 13).
  const std::string dup = error(head + "[[job]]\nhand = \"dlr_hit2_like\"\noutput = \"dup.h5\"\n[[job]]\nhand = \"schunk_sdh\"\n"
                                       "output = \"./sub/../dup.h5\"\n");
  EXPECT_THAT(dup, HasSubstr("study.toml: [[job]] 1 and [[job]] 2 both write "));
  EXPECT_THAT(dup, HasSubstr("dup.h5 (dup.h5 and ./sub/../dup.h5); give each its own output"));
  EXPECT_EQ(error(head + "[[job]]\nobject = \"cylinder\"\n"), "study.toml [[job]] 1: hand is missing in the top level");
  EXPECT_EQ(error(head + "job = 3\n"),
            "study.toml: job must be a list of tables ([[job]] ... [[job]]), one per hand-object pair");
  EXPECT_EQ(error(head + "[[job]]\nhand = \"dlr_hit2_like\"\nk_z = 62\n"),
            "study.toml [[job]] 1: unknown key \"k_z\" in the top level; known: hand, object, object_name, output, object_params, "
            "workspace, map, grasp, closing, run");
  EXPECT_EQ(test::ErrorOf([&] { ParseJobText(head + "[[job]]\nhand = \"dlr_hit2_like\"\n", f); }),
            "study.toml: a job list ([[job]] tables); run it with graspmap build, which takes lists");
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

// Run options with a workspace cache of the test's own.
RunOptions TestRun(const std::filesystem::path& dir) {
  RunOptions o;
  o.cache_dir = dir / "cache";
  std::filesystem::create_directories(o.cache_dir);
  return o;
}

void ExpectSameMaps(const store::MapData& a, const store::MapData& b) {
  EXPECT_EQ(a.stats, b.stats);
  EXPECT_EQ(a.voxel, b.voxel);
  EXPECT_EQ(a.orientation, b.orientation);
  EXPECT_EQ(a.epsilon, b.epsilon);
  EXPECT_EQ(a.region_size, b.region_size);
  EXPECT_EQ(a.q_goal, b.q_goal);
  EXPECT_EQ(a.max_weight, b.max_weight);
  EXPECT_EQ(a.safe_weight, b.safe_weight);
  EXPECT_EQ(a.finger_mask, b.finger_mask);
  EXPECT_EQ(a.valid_count, b.valid_count);
  EXPECT_EQ(a.first_pose, b.first_pose);
  EXPECT_EQ(a.nearest_valid, b.nearest_valid);
  EXPECT_EQ(a.orientations, b.orientations);
}

TEST(Runner, InterruptedJobResumesToTheSameMap) {
  const auto dir = test::FreshDir("job_resume");
  const RunOptions o = TestRun(dir);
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
    if (e.is_regular_file() && e.path().extension() == ".bin") damaged = e.path();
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

// Issue 22 item 15: a second build of the same output while one runs is refused naming the
// first one's PID; temporaries of killed builds are removed by the next build.
TEST(Runner, OneBuildPerOutputAndStaleTemporariesGo) {
  const auto dir = test::FreshDir("job_lock");
  const RunOptions o = TestRun(dir);
  const JobSpec job = SmallJob(dir);
  RunOptions stop = o;
  std::atomic<bool> now{true};
  stop.cancel = &now;
  const RunResult first = RunJob(job, stop);  // creates the checkpoint directory, computes nothing
  ASSERT_EQ(first.status, RunStatus::kCancelled);
  std::filesystem::path chunks;
  for (const auto& e : std::filesystem::directory_iterator(first.checkpoint_dir))
    if (e.is_directory()) chunks = e.path();
  ASSERT_FALSE(chunks.empty());
  const std::vector<std::filesystem::path> stale = {chunks / ".chunk-000000.bin.tmp-a1B2c3", chunks / "chunk-000001.bin.tmp-4242",
                                                    dir / ".map.h5.tmp-Zx9AbC", dir / ".map.h5.tmp-77"};
  for (const auto& f : stale) test::WriteFile(f, "left by a killed build");
  test::WriteFile(dir / ".other.h5.tmp-1", "not ours");
  std::string second;
  std::atomic<bool> cancel{false};
  RunOptions running = o;
  running.cancel = &cancel;
  running.progress = [&](const RunProgress&) {
    if (second.empty()) second = test::ErrorOf([&] { RunJob(job, o); });
    cancel = true;
  };
  EXPECT_EQ(RunJob(job, running).status, RunStatus::kCancelled);
  EXPECT_THAT(second, HasSubstr(fmt::format("{}: another graspmap build (PID {}) is building this map now", job.output.string(),
                                            static_cast<long>(::getpid()))));
  for (const auto& f : stale) EXPECT_FALSE(std::filesystem::exists(f)) << f;
  EXPECT_TRUE(std::filesystem::exists(dir / ".other.h5.tmp-1"));
  EXPECT_EQ(RunJob(job, o).status, RunStatus::kDone);  // the lock went with the first build
}

// The thread count changes nothing in the file.
TEST(Runner, OneAndTwoThreadsWriteTheSameMap) {
  const auto dir = test::FreshDir("job_threads");
  const RunOptions o = TestRun(dir);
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

// A map read back from its file is correct: every stored goal grasp is force closure (an
// independent check from the stored contacts, torques about the stored CM); FK of q_goal
// puts each tip centre within one workspace voxel of p - r n; and rejected poses, re-run
// with their seed, are rejected again.
TEST(Runner, StoredMapIsCorrect) {
  const auto dir = test::FreshDir("job_evidence");
  const RunOptions o = TestRun(dir);
  const JobSpec job = SmallJob(dir);
  RunJob(job, o);
  const store::MapData m = store::ReadMap(job.output);
  const auto hand = hands::LoadHand(hands::ResolveHandPath(job.hand));
  const auto ws = hands::LoadOrBuildWorkspace(hand, job.workspace, o.cache_dir).workspace;
  const auto object = objects::LoadObject(objects::ParseObjectSpec(job.object), job.object_params);
  const std::size_t F = hand.fingers().size(), Q = static_cast<std::size_t>(hand.num_dofs());
  const auto& shell = object.shell();
  ASSERT_EQ(m.num_fingers, static_cast<int>(F));
  ASSERT_GT(m.num_poses(), 10u);
  pipeline::GraspParams gp = job.map.planner.grasp;
  gp.torque_reference_O = Eigen::Vector3d(m.attrs.com_O[0], m.attrs.com_O[1], m.attrs.com_O[2]);
  pipeline::ForceClosureScratch fc;
  std::vector<pipeline::Wrench> w;
  std::vector<int> owner;
  double worst_tip = 0.0;
  const double voxel_diagonal = std::sqrt(3.0) * job.workspace.resolution;
  for (std::size_t i = 0; i < m.num_poses(); ++i) {
    std::vector<pipeline::Contact> grasp;
    const auto o_index = m.orientation[i];
    const Eigen::Quaterniond q(m.orientations[4 * o_index], m.orientations[4 * o_index + 1], m.orientations[4 * o_index + 2],
                               m.orientations[4 * o_index + 3]);
    Eigen::Isometry3d X_OP = Eigen::Isometry3d::Identity();
    X_OP.linear() = q.normalized().toRotationMatrix();
    const auto cell = Eigen::Vector3i(static_cast<int>(m.voxel[i] / (m.n[1] * m.n[2])), static_cast<int>((m.voxel[i] / m.n[2]) % m.n[1]),
                                      static_cast<int>(m.voxel[i] % m.n[2]));
    X_OP.translation() = Eigen::Vector3d(m.p_min[0], m.p_min[1], m.p_min[2]) + (cell.cast<double>().array() + 0.5).matrix() * m.resolution;
    Eigen::VectorXd q_goal(static_cast<int>(Q));
    for (std::size_t j = 0; j < Q; ++j) q_goal[static_cast<int>(j)] = m.q_goal[i * Q + j];
    for (std::size_t f = 0; f < F; ++f) {
      if (!(m.finger_mask[i] >> f & 1u)) {
        EXPECT_TRUE(std::isnan(m.contact_p[(i * F + f) * 3]));
        EXPECT_EQ(m.region_size[i * F + f], 0);
        continue;
      }
      const float* pp = &m.contact_p[(i * F + f) * 3];
      const float* nn = &m.contact_n[(i * F + f) * 3];
      const Eigen::Vector3d p(pp[0], pp[1], pp[2]), n = Eigen::Vector3d(nn[0], nn[1], nn[2]).normalized();
      // The shell point stored (to float precision), with its own tangent: the linearised
      // cone's edges depend on it.
      std::size_t k_best = 0;
      for (std::size_t k = 0; k < shell.size(); ++k)
        if ((shell.p_O[k] - p).squaredNorm() < (shell.p_O[k_best] - p).squaredNorm()) k_best = k;
      ASSERT_LT((shell.p_O[k_best] - p).norm(), 1e-6);
      ASSERT_LT((shell.n_O[k_best] - n).norm(), 1e-6);
      grasp.push_back(pipeline::MakeContact(shell.p_O[k_best], shell.n_O[k_best], shell.s_O[k_best]));
      EXPECT_GT(m.region_size[i * F + f], 0);
      const auto& finger = hand.fingers()[f];
      hands::FingertipState st;
      hands::FingertipKinematics(finger, hands::FingerJointValues(finger, q_goal), st);
      const double tip = ((X_OP * st.p_PC) - (p - finger.radius * n)).norm();
      worst_tip = std::max(worst_tip, tip);
      EXPECT_LE(tip, voxel_diagonal) << "pose " << i << " finger " << f;
    }
    pipeline::L1WrenchSet(grasp, gp, w, owner);
    EXPECT_EQ(pipeline::TestForceClosure(w, fc), pipeline::ForceClosure::kForceClosure) << "pose " << i;
  }
  std::printf("stored goals: worst tip centre %.3f mm from p - r n\n", 1e3 * worst_tip);
  // Rejected poses stay rejected: a sample of the potential poses not in the map.
  const pipeline::MapComputation computation(hand, ws, object, job.map);
  const auto n_o = static_cast<std::int64_t>(m.num_orientations());
  int rejected = 0;
  for (std::int64_t v = 0; v < m.num_voxels() && rejected < 200; v += 7) {
    if (m.valid_count[static_cast<std::size_t>(v)] > 0) continue;
    const pipeline::MapChunk c = computation.Compute(v, v + 1);
    EXPECT_EQ(c.stats.valid, 0) << "voxel " << v;
    EXPECT_EQ(c.stats.potential, n_o);
    rejected += static_cast<int>(c.stats.potential - c.stats.unreachable);
  }
  EXPECT_GT(rejected, 50);
  // The file's approach directions are those of the pipeline's orientations.
  const auto R = pipeline::MapOrientations(hand.approach_axis_P(), job.map.k_z, job.map.k_xy);
  for (int d = 0; d < job.map.k_z; ++d) {
    const auto u = store::ApproachDirection(job.map.k_z, d);
    EXPECT_LT((R[static_cast<std::size_t>(d * job.map.k_xy)] * hand.approach_axis_P() - Eigen::Vector3d(u[0], u[1], u[2])).norm(), 1e-12);
  }
}

// Three shards merged are bitwise the unsharded map, whatever order the files come in;
// each shard holds its own chunks only (c % 3 == I) and is refused as a whole map.
TEST(Shards, MergedShardsEqualTheWholeMap) {
  const auto dir = test::FreshDir("job_shards");
  const RunOptions o = TestRun(dir);
  const JobSpec job = SmallJob(dir);
  RunOptions whole = o;
  whole.output = dir / "whole.h5";
  RunJob(job, whole);
  std::vector<std::filesystem::path> parts;
  std::int64_t valid = 0;
  for (int i = 2; i >= 0; --i) {
    RunOptions s = o;
    s.shard_index = i;
    s.shard_count = 3;
    const RunResult r = RunJob(job, s);
    EXPECT_EQ(r.output, dir / fmt::format("map.shard-{}-of-3.h5", i));
    EXPECT_EQ(r.chunks_total, i == 0 ? 4 : 3);  // 10 chunks
    valid += r.stats.valid;
    parts.push_back(r.output);
    EXPECT_THAT(test::ErrorOf([&] { store::ReadMap(r.output); }),
                HasSubstr(fmt::format("this is shard {} of 3 of a sharded build, not a whole map", i)));
    store::ReadOptions ro;
    ro.allow_shard = true;
    const auto m = store::ReadMap(r.output, ro);
    ASSERT_TRUE(m.shard.has_value());
    EXPECT_EQ(m.shard->index, i);
    for (const auto& c : m.shard->chunks) EXPECT_EQ(c.first_voxel / job.chunk_voxels % 3, i);
  }
  const auto w = store::ReadMap(whole.output);
  EXPECT_EQ(valid, w.stats.valid);
  const MergeResult r = MergeShards(parts, dir / "merged.h5");
  EXPECT_EQ(r.shards, 3);
  const auto m = store::ReadMap(dir / "merged.h5");
  const auto diff = store::DiffMaps(w, m);
  EXPECT_TRUE(diff.empty()) << diff.front();
  ExpectSameMaps(w, m);
  EXPECT_FALSE(m.shard.has_value());
  EXPECT_EQ(m.attrs.evaluated_poses, w.attrs.evaluated_poses);
}

TEST(Shards, MergeRefusesMissingDuplicateAndForeignShards) {
  const auto dir = test::FreshDir("job_shards_bad");
  const RunOptions o = TestRun(dir);
  JobSpec job = SmallJob(dir);
  job.chunk_voxels = 2000;  // 2 chunks: quick
  auto shard = [&](const JobSpec& j, int i, int n, const std::string& name) {
    RunOptions s = o;
    s.shard_index = i;
    s.shard_count = n;
    s.output = dir / name;
    RunJob(j, s);
    return s.output;
  };
  const auto a = shard(job, 0, 2, "a.h5"), b = shard(job, 1, 2, "b.h5"), c = shard(job, 1, 3, "c.h5");
  JobSpec other = job;
  other.map.seed = 4;
  const auto d = shard(other, 1, 2, "d.h5");
  const auto out = dir / "out.h5";
  auto error = [&](const std::vector<std::filesystem::path>& parts) { return test::ErrorOf([&] { MergeShards(parts, out); }); };
  EXPECT_EQ(error({a}), "graspmap merge: shard 1 of 2 missing (given: 1 file)");
  EXPECT_EQ(error({a, b, b}), fmt::format("{} and {} are both shard 1 of 2", b.string(), b.string()));
  EXPECT_EQ(error({a, c}), fmt::format("{} is shard 1 of 3, but {} is shard 0 of 2: not one sharded build", c.string(), a.string()));
  EXPECT_EQ(error({a, d}), fmt::format("{}: seed = 4, but {} has seed = 3: the shards are of different jobs", d.string(), a.string()));
  RunOptions w = o;
  w.output = dir / "whole.h5";
  RunJob(job, w);
  EXPECT_THAT(error({a, w.output}), HasSubstr("whole.h5: a whole map, not a shard"));
  EXPECT_FALSE(std::filesystem::exists(out));  // nothing written on refusal
  MergeShards({b, a}, out);
  ExpectSameMaps(store::ReadMap(w.output), store::ReadMap(out));
}

// Every shipped job file parses, and names a hand and object that exist.
TEST(JobFile, ShippedJobsParse) {
  int count = 0;
  for (const char* sub : {"jobs/maps", "jobs/examples"})
    for (const auto& e : std::filesystem::directory_iterator(std::filesystem::path(GRASPMAP_SOURCE_DIR) / sub)) {
      if (e.path().extension() != ".toml") continue;
      const JobSpec j = ParseJobFile(e.path());
      EXPECT_NO_THROW(hands::ResolveHandPath(j.hand)) << e.path();
      EXPECT_NO_THROW(objects::ParseObjectSpec(j.object)) << e.path();
      ++count;
    }
  EXPECT_GE(count, 16);
  int lists = 0;
  for (const auto& e : std::filesystem::directory_iterator(std::filesystem::path(GRASPMAP_SOURCE_DIR) / "jobs/lists")) {
    const auto jobs = ParseJobList(e.path());
    EXPECT_GE(jobs.size(), 2u) << e.path();
    for (const auto& j : jobs) EXPECT_NO_THROW(hands::ResolveHandPath(j.hand)) << e.path();
    ++lists;
  }
  EXPECT_GE(lists, 1);
}

}  // namespace
}  // namespace graspmap::jobs
