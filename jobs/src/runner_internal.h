#pragma once
// Pieces of the batch runner shared by the local, shard and MPI runs (jobs/src only).
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "graspmap/jobs/job.h"

namespace graspmap::jobs::detail {

// A job with its inputs loaded and its chunking fixed. Not movable: the computation
// keeps references to the hand, workspace and object.
// An exclusive lock on a map build's checkpoint directory (flock on its `lock` file, which
// holds the owner's PID): one build per output at a time (issue 22 item 15).
class CheckpointLock {
 public:
  CheckpointLock() = default;
  // Error naming the output and the other build's PID when another process holds it.
  CheckpointLock(const std::filesystem::path& file, const std::filesystem::path& output);
  ~CheckpointLock();
  CheckpointLock(CheckpointLock&& o) noexcept : fd_(o.fd_) { o.fd_ = -1; }
  CheckpointLock& operator=(CheckpointLock&& o) noexcept;
  CheckpointLock(const CheckpointLock&) = delete;
  CheckpointLock& operator=(const CheckpointLock&) = delete;

 private:
  int fd_ = -1;
};

struct PreparedJob {
  JobSpec job;
  hands::HandModel hand;
  objects::ObjectModel object;
  hands::HandWorkspace workspace;
  std::unique_ptr<pipeline::MapComputation> computation;
  std::int64_t num_voxels = 0;
  int num_orientations = 0;
  int chunk_voxels = 0;
  std::int64_t num_chunks = 0;
  int F = 0, Q = 0;
  std::string fingerprint;           // hex, every input that can change a pose
  std::filesystem::path output;      // the map or shard file
  std::filesystem::path checkpoint_root, checkpoint_dir;
  CheckpointLock lock;  // held from Prepare (with create_dirs) to the end of the build

  PreparedJob(JobSpec j, hands::HandModel h, objects::ObjectModel o, hands::HandWorkspace w)
      : job(std::move(j)), hand(std::move(h)), object(std::move(o)), workspace(std::move(w)) {}
  PreparedJob(const PreparedJob&) = delete;
  PreparedJob& operator=(const PreparedJob&) = delete;

  std::int64_t first_voxel(std::int64_t c) const { return c * chunk_voxels; }
  std::int64_t last_voxel(std::int64_t c) const { return std::min<std::int64_t>(num_voxels, (c + 1) * chunk_voxels); }
  std::int64_t potential(std::int64_t c) const { return (last_voxel(c) - first_voxel(c)) * num_orientations; }
};

// Loads the job's hand, object and workspace (building the workspace into the cache
// when needed) and fixes the output, chunks and checkpoint directory. With
// `create_dirs`, checks the output directory, creates the checkpoint directory, takes its
// lock and removes the temporary files killed builds left there and beside the output.
std::unique_ptr<PreparedJob> Prepare(const JobSpec& job, const RunOptions& options, bool create_dirs);

// The chunks this run computes: all, or shard I of N (chunks c with c % N == I, so that
// every shard gets voxels near the object and far from it).
std::vector<std::int64_t> RunChunks(const PreparedJob& p, const RunOptions& options);

// Checkpointed chunks of `chunks` that are complete and of this job, and the rest.
struct CheckpointScan {
  std::vector<pipeline::MapChunk> done;
  std::vector<std::int64_t> pending;
};
CheckpointScan ScanCheckpoints(const PreparedJob& p, const std::vector<std::int64_t>& chunks);

// A chunk as bytes (checkpoint files and MPI messages): header with the fingerprint,
// stats, pose columns, and a trailing content hash.
std::string SerializeChunk(const PreparedJob& p, const pipeline::MapChunk& chunk);
// Empty when the bytes are not a complete chunk of this job (truncated, damaged, foreign).
std::optional<pipeline::MapChunk> ParseChunk(const PreparedJob& p, std::string_view bytes);
// Writes serialized chunk c to its checkpoint file (temporary name, fsync, rename).
void SaveChunk(const PreparedJob& p, std::int64_t c, const std::string& bytes);

// Counts for progress reports.
class ProgressTracker {
 public:
  ProgressTracker(const PreparedJob& p, const CheckpointScan& scan, const RunOptions& options);
  void ChunkDone(const pipeline::MapChunk& chunk);
  void Report(std::int64_t extra_done = 0, std::int64_t extra_valid = 0) const;
  int chunks_done() const { return chunks_done_; }
  int chunks_total() const { return chunks_total_; }
  int chunks_resumed() const { return chunks_resumed_; }

 private:
  const RunOptions& options_;
  std::chrono::steady_clock::time_point t0_;
  std::int64_t done_poses_ = 0, total_poses_ = 0, valid_ = 0;
  int chunks_done_ = 0, chunks_total_ = 0, chunks_resumed_ = 0;
};

// "2026-12-13T15:28:09Z".
std::string UtcNow();

// Assembles the computed chunks and writes the map (or the shard) atomically, then
// removes the checkpoints.
RunResult Finish(const PreparedJob& p, std::vector<pipeline::MapChunk> done, const RunOptions& options,
                 const ProgressTracker& progress, double seconds);

}  // namespace graspmap::jobs::detail
