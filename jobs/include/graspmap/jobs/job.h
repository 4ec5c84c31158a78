#pragma once
// Batch jobs: a TOML job file names one hand-object pair and the map parameters; the
// runner computes the map in voxel chunks with checkpoints (a killed or interrupted job
// rerun with the same command resumes) and writes one HDF5 map file (store/).
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "graspmap/hands/workspace.h"
#include "graspmap/objects/object_model.h"
#include "graspmap/pipeline/map.h"
#include "graspmap/store/map_file.h"

namespace graspmap::jobs {

struct JobSpec {
  std::filesystem::path file;      // the job file, for messages ("" when built in code)
  std::string hand;                // bundled name or sidecar path
  std::string object;              // object spec (objects::ParseObjectSpec)
  std::string object_name;         // overrides the spec's name (the map's object name); empty: keep it
  std::filesystem::path output;    // map file
  objects::ObjectParams object_params;
  hands::WorkspaceParams workspace;
  pipeline::MapParams map;
  int chunk_voxels = 0;            // voxels per checkpoint chunk; 0: about 200,000 poses each
  store::Compression compression = store::Compression::kAuto;
};

// Parses a job file. Paths in it are relative to the file. Unknown tables or keys and
// out-of-range values are errors naming the file, table, key and value, e.g.
// "cone_edges = 2 in job.toml [grasp]; need 3..64".
JobSpec ParseJobFile(const std::filesystem::path& file);
// The same from TOML text; `file` is used for messages and relative paths.
JobSpec ParseJobText(const std::string& text, const std::filesystem::path& file);

// A job file or a job list: a file with [[job]] tables runs many hand-object pairs, one
// [[job]] each. Its top-level keys and tables are defaults for every job, overridden key
// by key ([job.map] over [map]). Each job's output defaults to HAND_OBJECT.h5 beside the
// file; two jobs writing one output are an error. A plain job file gives one job.
std::vector<JobSpec> ParseJobList(const std::filesystem::path& file);
std::vector<JobSpec> ParseJobListText(const std::string& text, const std::filesystem::path& file);

struct RunProgress {
  std::int64_t done_poses = 0, total_poses = 0, valid = 0;
  int chunks_done = 0, chunks_total = 0, chunks_resumed = 0;
  double seconds = 0.0;  // this run
};

struct RunOptions {
  int threads = 0;                  // 0: oneTBB's default
  std::filesystem::path cache_dir;  // workspace cache; empty: graspmap::CacheDir()
  std::filesystem::path output;     // overrides JobSpec::output when set
  std::function<void(const RunProgress&)> progress;
  // One line about a long phase before the chunks (a workspace build), for the user.
  std::function<void(const std::string&)> note;
  double progress_interval = 2.0;
  const std::atomic<bool>* cancel = nullptr;  // set to stop after the running chunk is dropped
  // Shard I of N (`--shard I/N`): computes chunks c with c % N == I and writes a shard
  // file for `graspmap merge`. N = 1 is the whole map.
  int shard_index = 0, shard_count = 1;
};

// The default file of shard I of N: map.h5 -> map.shard-I-of-N.h5.
std::filesystem::path ShardOutput(const std::filesystem::path& output, int index, int count);

enum class RunStatus { kDone, kCancelled };

struct RunResult {
  RunStatus status = RunStatus::kDone;
  std::filesystem::path output;
  std::filesystem::path checkpoint_dir;
  MapStats stats;
  int chunks_total = 0, chunks_resumed = 0, chunks_done = 0;
  double seconds = 0.0;          // this run
  double compute_seconds = 0.0;  // all chunks, across resumed runs
  std::int64_t evaluated = 0;    // poses not culled
  store::Compression compression = store::Compression::kDeflate;
};

// Computes the map of the job and writes it atomically. Completed chunks are kept in
// OUTPUT.checkpoint/ (one file per chunk, each written atomically) until the map file is
// written; a rerun of the same job reuses them, and the map is identical to an
// uninterrupted run. Checkpoints of a different job (other inputs or parameters) are
// never used: the directory is keyed by a fingerprint of every input.
RunResult RunJob(const JobSpec& job, const RunOptions& options = {});

// The store record of a computed map, with identity, parameters and provenance.
store::MapData ToMapData(const pipeline::GraspMap& map, const hands::HandModel& hand, const objects::ObjectModel& object,
                         const JobSpec& job, const std::string& hand_sha256, const std::string& object_sha256);

struct MergeResult {
  std::filesystem::path output;
  MapStats stats;
  int shards = 0;
  store::Compression compression = store::Compression::kDeflate;
};

// Joins the shard files of one sharded build into the whole map, written atomically; its
// /poses and /voxels are bitwise those of an unsharded build. Refuses, naming the files:
// a file that is not a shard, shards of different jobs (the first differing parameter or
// hash, else the job fingerprint), different shard counts, a duplicate and a missing shard.
MergeResult MergeShards(const std::vector<std::filesystem::path>& shards, const std::filesystem::path& output,
                        store::Compression compression = store::Compression::kAuto);

// SHA-256 of the hand's files (sidecar, URDF, meshes) and of the object's source.
std::string HandSha256(const hands::HandModel& hand);
std::string ObjectSha256(const objects::ObjectModel& object, const std::string& spec);

}  // namespace graspmap::jobs
