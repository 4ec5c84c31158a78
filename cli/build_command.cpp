// graspmap build: the map job (thesis 4.2); graspmap map info: what a map file holds.
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <optional>
#include <set>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/jobs/job.h"
#include "graspmap/jobs/mpi.h"
#include "graspmap/objects/object_model.h"
#include "graspmap/pipeline/map.h"
#include "graspmap/server/engine.h"
#include "graspmap/store/map_file.h"

namespace graspmap::cli {
namespace {

using nlohmann::json;

std::atomic<bool> g_cancel{false};
// Set once a job's chunks are being computed (its first progress report): before that
// (workspace build, loading, the checkpoint scan) nothing checks g_cancel, so a signal
// ends the process at once; while computing it stops after the running chunk.
std::atomic<bool> g_computing{false};

extern "C" void OnInterrupt(int) {
  if (!g_computing.load()) {
    static const char kMessage[] = "graspmap build: interrupted before any chunk was computed; nothing to resume\n";
    [[maybe_unused]] const ssize_t n = ::write(2, kMessage, sizeof(kMessage) - 1);
    std::_Exit(130);
  }
  g_cancel.store(true);
  std::signal(SIGINT, SIG_DFL);  // a second Ctrl-C kills at once
  std::signal(SIGTERM, SIG_DFL);
}

struct BuildFlags {
  std::string job;
  // Without a job file: the job from flags.
  std::string hand, object;
  double resolution = pipeline::MapParams{}.resolution;
  int k_z = pipeline::MapParams{}.k_z, k_xy = pipeline::MapParams{}.k_xy;
  double mu = pipeline::GraspParams{}.mu, alpha = pipeline::IcrParams{}.alpha;
  double friction_safety = pipeline::PlannerParams{}.friction_safety;
  double scale = 1.0;
  std::string object_name;
  std::string inclusion{pipeline::InclusionTestName(pipeline::IcrParams{}.inclusion)};
  int cone_edges = pipeline::GraspParams{}.cone_edges, max_tries = pipeline::PlannerParams{}.max_tries;
  std::uint64_t seed = 1;
  double workspace_resolution = hands::WorkspaceParams{}.resolution;
  double spacing = objects::ObjectParams{}.point_spacing;
  int chunk_voxels = 0;
  std::string output;
  std::string cache_dir;
  int threads = 0;
  bool json = false;
  bool quiet = false;
  bool mpi = false;
  std::string shard;  // "I/N"
  std::vector<std::string> job_flags_given;  // map and grasp flags on the command line, e.g. "--mu"
};

// "--shard 2/8" -> (2, 8).
std::pair<int, int> ParseShard(const std::string& text) {
  int i = -1, n = 0;
  char slash = 0, extra = 0;
  const bool ok = std::sscanf(text.c_str(), "%d %c %d %c", &i, &slash, &n, &extra) == 3 && slash == '/';
  Require(ok && n >= 1 && n <= 100000 && i >= 0 && i < n, "--shard = \"{}\"; need I/N with 0 <= I < N, e.g. 0/4", text);
  return {i, n};
}

std::string Duration(double s) {
  if (!(s >= 0.0) || s > 1e8) return "?";
  const long t = static_cast<long>(s + 0.5);
  return t >= 3600 ? fmt::format("{}h{:02d}m", t / 3600, (t / 60) % 60) : fmt::format("{}m{:02d}s", t / 60, t % 60);
}

// A live bar on a terminal; otherwise a plain line every few seconds.
class ProgressPrinter {
 public:
  explicit ProgressPrinter(bool quiet) : quiet_(quiet), tty_(::isatty(STDERR_FILENO) != 0) {}
  void operator()(const jobs::RunProgress& p) {
    if (quiet_) return;
    const double share = p.total_poses > 0 ? static_cast<double>(p.done_poses) / static_cast<double>(p.total_poses) : 1.0;
    const double rate = p.seconds > 0.0 ? static_cast<double>(p.done_poses - resumed_poses(p)) / p.seconds : 0.0;
    const double eta = rate > 0.0 ? static_cast<double>(p.total_poses - p.done_poses) / rate : -1.0;
    if (tty_) {
      constexpr int kWidth = 30;
      const int filled = static_cast<int>(share * kWidth);
      std::fprintf(stderr, "\r[%s%s] %5.1f%%  %.0f poses/s  %lld valid  chunk %d/%d  ETA %s   ",
                   std::string(static_cast<std::size_t>(filled), '#').c_str(),
                   std::string(static_cast<std::size_t>(kWidth - filled), '.').c_str(), 100.0 * share, rate,
                   static_cast<long long>(p.valid), p.chunks_done, p.chunks_total, Duration(eta).c_str());
      std::fflush(stderr);
      dirty_ = true;
    } else if (p.seconds - last_ >= 5.0 || p.done_poses == p.total_poses) {
      last_ = p.seconds;
      std::fprintf(stderr, "graspmap build: %lld of %lld poses (%.1f%%), %.0f poses/s, %lld valid, chunk %d of %d, ETA %s\n",
                   static_cast<long long>(p.done_poses), static_cast<long long>(p.total_poses), 100.0 * share, rate,
                   static_cast<long long>(p.valid), p.chunks_done, p.chunks_total, Duration(eta).c_str());
    }
  }
  void Finish() {
    if (dirty_) std::fprintf(stderr, "\n");
    dirty_ = false;
  }

 private:
  std::int64_t resumed_poses(const jobs::RunProgress& p) {
    if (first_) {
      first_ = false;
      resumed_ = p.done_poses;
    }
    return resumed_;
  }
  bool quiet_, tty_;
  bool dirty_ = false, first_ = true;
  std::int64_t resumed_ = 0;
  double last_ = -1e9;
};

jobs::JobSpec JobFromFlags(const BuildFlags& f) {
  Require(!f.hand.empty() && !f.object.empty(), "graspmap build: give a job file, or --hand and --object");
  Require(!f.output.empty(), "graspmap build --hand {} --object {}: give the map file with -o", f.hand, f.object);
  jobs::JobSpec job;
  job.hand = f.hand;
  job.object = f.object;
  job.output = f.output;
  job.map.resolution = f.resolution;
  job.map.k_z = f.k_z;
  job.map.k_xy = f.k_xy;
  job.map.seed = f.seed;
  job.map.planner.grasp.mu = f.mu;
  job.map.planner.friction_safety = f.friction_safety;
  job.map.planner.grasp.cone_edges = f.cone_edges;
  job.map.planner.icr.alpha = f.alpha;
  job.map.planner.icr.inclusion = pipeline::ParseInclusionTest(f.inclusion, "flags (--inclusion)");
  job.map.planner.max_tries = f.max_tries;
  job.workspace.resolution = f.workspace_resolution;
  job.object_params.point_spacing = f.spacing;
  job.object_params.scale = f.scale;
  job.object_name = f.object_name;
  job.chunk_voxels = f.chunk_voxels;
  pipeline::Validate(job.map, "flags");
  hands::Validate(job.workspace);
  objects::Validate(job.object_params);
  return job;
}

json ResultJson(const jobs::RunResult& r) {
  const MapStats& s = r.stats;
  const auto thin = ThinMapWarning(s, r.evaluated);
  return {{"output", r.output.string()},
          {"warnings", thin ? json::array({*thin}) : json::array()},
          {"stats", StatsJson(s)},
          {"chunks", r.chunks_total},
          {"chunks_resumed", r.chunks_resumed},
          {"seconds", r.seconds},
          {"compute_seconds", r.compute_seconds},
          {"evaluated_poses", r.evaluated},
          {"compression", r.compression == store::Compression::kBlosc ? "blosc-zstd" : "deflate"}};
}

void PrintResult(const jobs::RunResult& r, bool shard) {
  const auto& s = r.stats;
  fmt::print("wrote {}{}\n", r.output.string(), shard ? " (a shard: join all with graspmap merge)" : "");
  fmt::print("  {} potential poses: {} collision, {} unreachable, {} one finger, {} no force closure, {} goal collision, "
             "{} valid\n",
             s.potential, s.collision, s.unreachable, s.one_finger, s.no_fc, s.goal_collision, s.valid);
  const double cs = r.compute_seconds > 0 ? r.compute_seconds : 1.0;
  fmt::print("  {} chunks ({} resumed), {:.1f} s this run, {:.1f} s compute in all: {:.0f} potential poses/s, "
             "{:.0f} evaluated (not culled) poses/s\n",
             r.chunks_total, r.chunks_resumed, r.seconds, r.compute_seconds, static_cast<double>(s.potential) / cs,
             static_cast<double>(r.evaluated) / cs);
}

void Build(const BuildFlags& f) {
  Require(f.job.empty() || (f.hand.empty() && f.object.empty()), "graspmap build: give a job file or --hand/--object, not both");
  Require(f.job.empty() || f.job_flags_given.empty(),
          "graspmap build {}: {} {} the job file's to set (it does, or takes the default); change the job file, or give "
          "--hand and --object instead of it", f.job, fmt::join(f.job_flags_given, ", "), f.job_flags_given.size() == 1 ? "is" : "are");
  const std::vector<jobs::JobSpec> list = f.job.empty() ? std::vector<jobs::JobSpec>{JobFromFlags(f)} : jobs::ParseJobList(f.job);
  Require(list.size() == 1 || f.output.empty(), "graspmap build {}: -o names one map file, but the file lists {} jobs, "
          "each with its own output", f.job, list.size());
  const auto [shard_index, shard_count] = f.shard.empty() ? std::pair<int, int>{0, 1} : ParseShard(f.shard);
  // Under mpirun without --mpi every rank would build the whole map.
  for (const char* var : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE"}) {
    const char* v = std::getenv(var);
    Require(f.mpi || v == nullptr || std::atoi(v) <= 1,
            "graspmap build: running under mpirun with {} ranks ({} = {}) but without --mpi, so that every rank would "
            "build the whole map; add --mpi", v ? v : "", var, v ? v : "");
  }
  // MPI only with --mpi: a plain build never initialises it.
  std::optional<jobs::MpiSession> mpi;
  if (f.mpi) mpi.emplace();
  const bool leader = !mpi || mpi->rank() == 0;
  if (leader) {  // mpirun stops the ranks with SIGTERM when one dies: rank 0 says so
    std::signal(SIGINT, OnInterrupt);
    std::signal(SIGTERM, OnInterrupt);
  }
  // graspmap hand check's warnings, once per hand, before the long part.
  if (leader) {
    std::set<std::string> checked;
    for (const auto& job : list) {
      if (!checked.insert(job.hand).second) continue;
      const hands::HandModel hand = hands::LoadHand(hands::ResolveHandPath(job.hand));
      for (const auto& w : CheckHand(hand).warnings) fmt::print(stderr, "graspmap build: warning: hand {}: {}\n", hand.name(), w);
    }
  }
  json results = json::array();
  for (std::size_t i = 0; i < list.size(); ++i) {
    const jobs::JobSpec& job = list[i];
    jobs::RunOptions ro;
    ro.threads = f.threads;
    ro.cache_dir = f.cache_dir;
    ro.shard_index = shard_index;
    ro.shard_count = shard_count;
    if (!f.output.empty()) ro.output = f.output;
    ProgressPrinter printer(f.quiet || f.json || !leader);
    g_computing = false;
    ro.progress = [&](const jobs::RunProgress& p) {
      g_computing = true;
      printer(p);
    };
    ro.cancel = &g_cancel;
    if (leader && !f.quiet && !f.json)
      ro.note = [](const std::string& line) { fmt::print(stderr, "graspmap build: {}\n", line); };
    if (list.size() > 1 && leader && !f.quiet && !f.json)
      fmt::print(stderr, "graspmap build: job {} of {} ({} on {})\n", i + 1, list.size(), job.hand, job.object);
    jobs::RunResult r;
    try {
      r = mpi ? jobs::RunJobMpi(job, ro, *mpi) : jobs::RunJob(job, ro);
    } catch (const std::exception& e) {
      if (mpi) mpi->Abort(e.what());  // one rank's error stops all, with its message
      throw;
    }
    printer.Finish();
    if (!leader) continue;
    if (r.status == jobs::RunStatus::kCancelled) {
      if (mpi)
        std::fprintf(stderr,
                     "graspmap build --mpi: stopped by a signal (mpirun stops every rank when one of them dies, and on "
                     "Ctrl-C); %d of %d chunks are saved in %s. Run the same command again to resume.\n",
                     r.chunks_done, r.chunks_total, r.checkpoint_dir.c_str());
      else
        std::fprintf(stderr,
                     "graspmap build: stopped; %d of %d chunks are saved in %s. Run the same command again to resume.\n",
                     r.chunks_done, r.chunks_total, r.checkpoint_dir.c_str());
      std::fflush(stderr);
      std::_Exit(130);  // no MPI_Finalize: the other ranks are gone or going
    }
    if (f.json)
      results.push_back(ResultJson(r));
    else
      PrintResult(r, shard_count > 1);
    if (const auto thin = ThinMapWarning(r.stats, r.evaluated); thin && shard_count == 1)
      fmt::print(stderr, "graspmap build: warning: {}: {}\n", r.output.string(), *thin);
  }
  if (leader) {
    std::signal(SIGINT, SIG_DFL);
    std::signal(SIGTERM, SIG_DFL);
  }
  if (f.json && leader) PrintJson(list.size() == 1 ? results[0] : json{{"jobs", results}});
}

struct MergeFlags {
  std::vector<std::string> parts;
  std::string output, job, compression = "auto";
  int shards = 0;
  bool json = false;
};

// Either the shard files and -o, or a job (list) and the shard count: the default shard
// files of every job (ShardOutput) into the job's output.
void Merge(const MergeFlags& f) {
  const auto parsed = store::ParseCompression(f.compression);
  Require(parsed.has_value(), "--compression = {}; need auto, deflate or blosc", f.compression);
  std::vector<std::pair<std::vector<std::filesystem::path>, std::filesystem::path>> merges;
  if (!f.job.empty()) {
    Require(f.parts.empty() && f.output.empty(), "graspmap merge --job {}: give the job file or shard files and -o, not both",
            f.job);
    Require(f.shards >= 1, "graspmap merge --job {}: --shards = {}; give the shard count N of `build --shard I/N`", f.job,
            f.shards);
    for (const auto& job : jobs::ParseJobList(f.job)) {
      std::vector<std::filesystem::path> parts;
      for (int i = 0; i < f.shards; ++i) parts.push_back(jobs::ShardOutput(job.output, i, f.shards));
      merges.emplace_back(std::move(parts), job.output);
    }
  } else {
    Require(!f.parts.empty() && !f.output.empty(), "graspmap merge: give the shard files and -o MAP.h5 (or --job FILE --shards N)");
    merges.emplace_back(std::vector<std::filesystem::path>(f.parts.begin(), f.parts.end()), f.output);
  }
  json out = json::array();
  for (const auto& [parts, output] : merges) {
    for (const auto& part : parts) {
      std::error_code ec;
      Require(std::filesystem::exists(part, ec), "graspmap merge: {}: shard file not found", part.string());
    }
    const jobs::MergeResult r = jobs::MergeShards(parts, output, *parsed);
    if (f.json) {
      out.push_back({{"output", r.output.string()}, {"shards", r.shards}, {"stats", StatsJson(r.stats)}});
    } else {
      fmt::print("wrote {}: {} shards, {} potential poses, {} valid\n", r.output.string(), r.shards, r.stats.potential,
                 r.stats.valid);
    }
  }
  if (f.json) PrintJson(out.size() == 1 ? out[0] : json{{"maps", out}});
}

struct InfoFlags {
  std::string map;
  bool json = false;
};

void Info(const InfoFlags& f) {
  store::ReadOptions ro;
  ro.allow_shard = true;  // says so below
  const store::MapData m = store::ReadMap(f.map, ro);
  const auto& a = m.attrs;
  const json info = MapInfoJson(m, f.map);
  if (f.json) {
    PrintJson(info);
    return;
  }
  const int voxels_valid = info["voxels_with_valid_poses"].get<int>(), max_per_voxel = info["max_valid_per_voxel"].get<int>();
  const double mean = info["mean_valid_per_voxel"].get<double>();
  fmt::print("map {}: {} on {}\n", f.map, a.hand_name, a.object_name);
  fmt::print("  grid {} x {} x {} = {} voxels at {} m (l_hand {:.4f} m); {} x {} orientations\n", m.n[0], m.n[1], m.n[2],
             m.num_voxels(), m.resolution, a.l_hand, a.k_z, a.k_xy);
  fmt::print("  mu {}, cone edges {}, alpha {}, inclusion {}, max_tries {}, seed {}\n", a.mu, a.cone_edges, a.alpha,
             a.inclusion, a.max_tries, a.seed);
  const auto& s = m.stats;
  fmt::print("  {} potential poses: {} collision, {} unreachable, {} one finger, {} no force closure, {} goal collision, "
             "{} valid\n",
             s.potential, s.collision, s.unreachable, s.one_finger, s.no_fc, s.goal_collision, s.valid);
  fmt::print("  {} voxels with valid poses; per voxel max {}, mean {:.2f}\n", voxels_valid, max_per_voxel, mean);
  if (const auto thin = ThinMapWarning(s, a.evaluated_poses); thin && !m.shard) fmt::print("  warning: {}\n", *thin);
  fmt::print("  built {} by graspmap {} ({}), {:.1f} s compute\n", a.created_utc, a.software_version, a.git_commit,
             a.compute_seconds);
  if (!a.hand_source.empty()) fmt::print("  from hand {} and object {}\n", a.hand_source, a.object_source);
  if (m.shard)
    fmt::print("  shard {} of {} ({} chunks of {} voxels): the counts above are this shard's; join all with graspmap merge\n",
               m.shard->index, m.shard->count, m.shard->chunks.size(), m.shard->chunk_voxels);
}

struct DiffFlags {
  std::string a, b;
  bool json = false;
};

// Exit 0 when the maps hold the same data, 1 when they differ.
void Diff(const DiffFlags& f) {
  const auto d = store::DiffMaps(store::ReadMap(f.a), store::ReadMap(f.b));
  if (f.json) {
    PrintJson({{"same", d.empty()}, {"differences", d}});
  } else if (d.empty()) {
    fmt::print("{} and {} hold the same map (grid, orientations, poses, voxels, stats, parameters)\n", f.a, f.b);
  } else {
    fmt::print("{} and {} differ:\n", f.a, f.b);
    for (const auto& line : d) fmt::print("  {}\n", line);
  }
  if (!d.empty()) std::exit(1);
}

struct PoseFlags {
  std::string map;
  std::int64_t row = 0;
  std::string contacts_out;
  bool json = false;
};

// One stored pose: the hand pose, its quality and its goal grasp; --contacts-json writes
// the goal contacts as `graspmap quality --contacts` input (contact frames rebuilt with
// the point shell's tangent rule, torques about the stored CM).
void Pose(const PoseFlags& f) {
  const store::MapData m = store::ReadMap(f.map);
  Require(f.row >= 0 && f.row < static_cast<std::int64_t>(m.num_poses()), "row = {}; {} holds poses 0..{}", f.row, f.map,
          static_cast<std::int64_t>(m.num_poses()) - 1);
  const auto i = static_cast<std::size_t>(f.row);
  const auto F = static_cast<std::size_t>(m.num_fingers), Q = static_cast<std::size_t>(m.num_joints);
  const auto v = m.voxel[i];
  const std::array<std::int64_t, 3> cell = {v / (static_cast<std::int64_t>(m.n[1]) * m.n[2]), (v / m.n[2]) % m.n[1], v % m.n[2]};
  json position = json::array();
  for (int a = 0; a < 3; ++a)
    position.push_back(m.p_min[static_cast<std::size_t>(a)] + (static_cast<double>(cell[static_cast<std::size_t>(a)]) + 0.5) * m.resolution);
  const float* q = &m.orientations[4 * static_cast<std::size_t>(m.orientation[i])];
  json fingers = json::array(), contacts = json::array();
  for (std::size_t k = 0; k < F; ++k) {
    json joints = json::object();
    if (!(m.finger_mask[i] >> k & 1u)) continue;
    const float* pp = &m.contact_p[(i * F + k) * 3];
    const float* nn = &m.contact_n[(i * F + k) * 3];
    const Eigen::Vector3d p(pp[0], pp[1], pp[2]), n = Eigen::Vector3d(nn[0], nn[1], nn[2]).normalized();
    const Eigen::Vector3d t = objects::ShellTangent(n);
    fingers.push_back({{"finger", m.attrs.finger_names[k]}, {"p", {p.x(), p.y(), p.z()}}, {"n", {n.x(), n.y(), n.z()}},
                       {"region_size", m.region_size[i * F + k]}});
    contacts.push_back({{"p", {p.x(), p.y(), p.z()}}, {"n", {n.x(), n.y(), n.z()}}, {"s", {t.x(), t.y(), t.z()}}});
  }
  json q_goal = json::object();
  for (std::size_t j = 0; j < Q; ++j) q_goal[m.attrs.joint_names[j]] = m.q_goal[i * Q + j];
  const auto& g = m.attrs.gravity_O;
  const json quality = {{"mu", m.attrs.mu},
                        {"cone_edges", m.attrs.cone_edges},
                        {"torque_reference", m.attrs.com_O},
                        {"direction", {g[0], g[1], g[2], 0.0, 0.0, 0.0}},
                        {"contacts", contacts}};
  if (!f.contacts_out.empty()) {
    std::ofstream out(f.contacts_out);
    Require(static_cast<bool>(out), "{}: cannot write", f.contacts_out);
    out << quality.dump(2) << "\n";
  }
  const json j = {{"row", f.row},
                  {"voxel", v},
                  {"orientation", m.orientation[i]},
                  {"X_OP", {{"p", position}, {"q_wxyz", {q[0], q[1], q[2], q[3]}}}},
                  {"epsilon", m.epsilon[i]},
                  {"max_weight_N", m.max_weight[i]},
                  {"safe_weight_N", !m.has_safe_weight() ? json() : json(m.safe_weight[i])},
                  // The seed the build planned this pose with: `graspmap plan --plan-seed` replays it.
                  {"plan_seed", PlanSeedOfRow(m, i)},
                  {"fingers", fingers},
                  {"q_goal", q_goal}};
  if (f.json) {
    PrintJson(j);
    return;
  }
  fmt::print("pose {} of {}: voxel {}, orientation {}; palm at ({:.4f}, {:.4f}, {:.4f}), R_OP wxyz ({:.5f}, {:.5f}, {:.5f}, {:.5f})\n",
             f.row, f.map, v, m.orientation[i], position[0].get<double>(), position[1].get<double>(),
             position[2].get<double>(), q[0], q[1], q[2], q[3]);
  fmt::print("  epsilon {:.5f}, max weight {:.3f} N{}\n", m.epsilon[i], m.max_weight[i],
             !m.has_safe_weight() ? std::string()
                                   : fmt::format(", safe weight {:.3f} N (mu / {})", m.safe_weight[i], m.attrs.friction_safety));
  for (const auto& x : fingers)
    fmt::print("  {}: contact ({:.4f}, {:.4f}, {:.4f}), region of {} points\n", x["finger"].get<std::string>(),
               x["p"][0].get<double>(), x["p"][1].get<double>(), x["p"][2].get<double>(), x["region_size"].get<int>());
}

struct CheckFlags {
  std::string map;
  bool json = false;
};

// Reads the whole file as a server would (shards too); exit 1 with the reason otherwise.
// `graspmap serve` runs this in a child before it reads a map itself.
void CheckMap(const CheckFlags& f) {
  store::ReadOptions options;
  options.allow_shard = true;
  store::MapData m = store::ReadMap(f.map, options);
  const bool digest = m.schema_version >= 4;
  const int schema = m.schema_version;
  const std::size_t poses = m.num_poses(), voxels = m.num_voxels();
  const std::optional<store::ShardInfo> shard = m.shard;
  // A full map is also built as the server serves it (its object against the grid, its
  // /hand and grasp parameters), so that `map check` passes what `serve` serves.
  if (!shard) const server::ServedMap served("check", f.map, std::move(m));
  if (f.json) {
    PrintJson({{"map", f.map}, {"ok", true}, {"schema_version", schema}, {"poses", poses}, {"voxels", voxels},
               {"shard", shard.has_value()}, {"servable", !shard}, {"content_digest_verified", digest}});
    return;
  }
  fmt::print("{}: ok (schema {}, {} valid poses, {} voxels{}; {})\n", f.map, schema, poses, voxels,
             shard ? fmt::format(", shard {} of {}", shard->index, shard->count) : ", servable",
             digest ? "content digest verified"
                    : "no content digest before schema 4: `graspmap map repack FILE FILE` rewrites it with one");
}

struct RepackFlags {
  std::string in, out, compression = "auto";
  int level = store::WriteOptions{}.level;
};

void Repack(const RepackFlags& f) {
  store::WriteOptions o;
  const auto parsed = store::ParseCompression(f.compression);
  Require(parsed.has_value(), "--compression = {}; need auto, deflate or blosc", f.compression);
  o.compression = *parsed;
  o.level = f.level;
  const store::MapData m = store::ReadMap(f.in);
  const auto c = store::WriteMap(m, f.out, o);
  fmt::print("wrote {} ({}, {} bytes; {:.1f} bytes per valid pose with {} voxels)\n", f.out,
             c == store::Compression::kBlosc ? "blosc-zstd" : "deflate", std::filesystem::file_size(f.out),
             m.num_poses() ? static_cast<double>(std::filesystem::file_size(f.out)) / static_cast<double>(m.num_poses()) : 0.0,
             m.num_voxels());
}

}  // namespace

void RegisterBuildCommands(CLI::App& app) {
  auto f = std::make_shared<BuildFlags>();
  auto* cmd = app.add_subcommand("build", "Compute a graspability map from a job file (thesis 4.2, Alg. 8-10)");
  cmd->add_option("job", f->job, "Job file or job list (TOML): hand, object, output, [map], [grasp], ... (jobs/README.md)");
  cmd->add_option("--hand", f->hand, "Without a job file: bundled hand name or sidecar path");
  cmd->add_option("--object", f->object, "Without a job file: object spec (cylinder, ycb:NAME, a mesh, ...)");
  cmd->add_option("--scale", f->scale, "Without a job file: the mesh's unit in metres (0.001: millimetres)")->capture_default_str();
  cmd->add_option("--name", f->object_name, "Without a job file: the object's name in the map (default: from the file)");
  cmd->add_option("--resolution", f->resolution, "Voxel size r (m)")->capture_default_str();
  cmd->add_option("--k-z", f->k_z, "Approach directions (12 * rings + 2)")->capture_default_str();
  cmd->add_option("--k-xy", f->k_xy, "Rolls per direction")->capture_default_str();
  cmd->add_option("--mu", f->mu, "Friction coefficient")->capture_default_str();
  cmd->add_option("--cone-edges", f->cone_edges, "Edges of the linearised friction cone")->capture_default_str();
  cmd->add_option("--friction-safety", f->friction_safety,
                  "The liftable weight (safe_weight) is Alg. 6 at mu / this")->capture_default_str();
  cmd->add_option("--alpha", f->alpha, "eps_min = alpha * eps")->capture_default_str();
  cmd->add_option("--inclusion", f->inclusion, "ICR inclusion test: search-zone, thesis or strict")->capture_default_str();
  cmd->add_option("--max-tries", f->max_tries, "Random initial grasps per pose (Alg. 10)")->capture_default_str();
  cmd->add_option("--seed", f->seed, "Job seed")->capture_default_str();
  cmd->add_option("--workspace-resolution", f->workspace_resolution, "Finger workspace voxel (m)")->capture_default_str();
  cmd->add_option("--spacing", f->spacing, "Point shell spacing (m)")->capture_default_str();
  cmd->add_option("--chunk-voxels", f->chunk_voxels, "Voxels per checkpoint chunk (0: about 200,000 poses)")->capture_default_str();
  cmd->add_option("-o,--output", f->output, "Map file to write (default: the job's output)");
  cmd->add_option("--threads", f->threads, "Worker threads (0: all cores)")->capture_default_str();
  cmd->add_option("--cache-dir", f->cache_dir, "Workspace cache directory");
  cmd->add_flag("--quiet", f->quiet, "No progress output");
  cmd->add_flag("--json", f->json, "Print the result as JSON");
  cmd->add_flag("--mpi", f->mpi, "Run under mpirun: rank 0 hands out voxel chunks and writes the map (jobs/README.md)");
  cmd->add_option("--shard", f->shard, "I/N: compute shard I of N and write a shard file for graspmap merge");
  cmd->callback([f, cmd] {
    for (const char* name : {"--resolution", "--k-z", "--k-xy", "--mu", "--cone-edges", "--friction-safety", "--alpha", "--inclusion", "--max-tries",
                             "--seed", "--workspace-resolution", "--spacing", "--chunk-voxels", "--scale", "--name"})
      if (cmd->count(name) > 0) f->job_flags_given.emplace_back(name);
    Build(*f);
  });

  auto fm = std::make_shared<MergeFlags>();
  auto* merge = app.add_subcommand("merge", "Join the shard files of `build --shard I/N` into one map (bitwise that of an unsharded build)");
  merge->add_option("parts", fm->parts, "Shard files (all N, any order)");
  merge->add_option("-o,--output", fm->output, "Map file to write");
  merge->add_option("--job", fm->job, "Instead of files: a job file or job list; merges each job's default shard files");
  merge->add_option("--shards", fm->shards, "With --job: the shard count N");
  merge->add_option("--compression", fm->compression, "auto, deflate or blosc")->capture_default_str();
  merge->add_flag("--json", fm->json, "Print JSON");
  merge->callback([fm] { Merge(*fm); });

  auto* map = app.add_subcommand("map", "Inspect map files");
  map->require_subcommand(1);
  auto fi = std::make_shared<InfoFlags>();
  auto* info = map->add_subcommand("info", "Identity, parameters and statistics of a map file");
  info->add_option("map", fi->map, "Map file (.h5)")->required();
  info->add_flag("--json", fi->json, "Print JSON");
  info->callback([fi] { Info(*fi); });
  auto fd = std::make_shared<DiffFlags>();
  auto* diff = map->add_subcommand("diff", "Compare two map files bitwise (data and parameters, not provenance); exit 1 if they differ");
  diff->add_option("a", fd->a, "First map file")->required();
  diff->add_option("b", fd->b, "Second map file")->required();
  diff->add_flag("--json", fd->json, "Print JSON");
  diff->callback([fd] { Diff(*fd); });
  auto fc = std::make_shared<CheckFlags>();
  auto* check = map->add_subcommand("check", "Read a whole map file and verify it (checksums, content digest, values); exit 1 if it is unsound");
  check->add_option("map", fc->map, "Map file (.h5)")->required();
  check->add_flag("--json", fc->json, "Print JSON");
  check->callback([fc] { CheckMap(*fc); });
  auto fr = std::make_shared<RepackFlags>();
  auto* repack = map->add_subcommand("repack", "Rewrite a map file with another compression (e.g. after installing the blosc plugin)");
  repack->add_option("in", fr->in, "Map file to read")->required();
  repack->add_option("out", fr->out, "Map file to write (may be the same file)")->required();
  repack->add_option("--compression", fr->compression, "auto, deflate or blosc")->capture_default_str();
  repack->add_option("--level", fr->level, "Compression level 1..9")->capture_default_str();
  repack->callback([fr] { Repack(*fr); });
  auto fp = std::make_shared<PoseFlags>();
  auto* pose = map->add_subcommand("pose", "One stored pose: hand pose, quality, goal contacts and joints");
  pose->add_option("map", fp->map, "Map file")->required();
  pose->add_option("row", fp->row, "Pose row (0-based, in (voxel, orientation) order)")->required();
  pose->add_option("--contacts-json", fp->contacts_out, "Also write the goal contacts as graspmap quality input");
  pose->add_flag("--json", fp->json, "Print JSON");
  pose->callback([fp] { Pose(*fp); });
}

}  // namespace graspmap::cli
