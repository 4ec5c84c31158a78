// The MPI map build: dynamic chunk scheduling from rank 0 (thesis Alg. 9 is embarrassingly
// parallel over voxels, but pose costs near the object are orders of magnitude above the
// culled far field, so static splits would leave ranks idle).
#include <mpi.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <deque>
#include <exception>
#include <mutex>
#include <thread>

#include <fmt/format.h>

#include "graspmap/core/error.h"
#include "graspmap/jobs/mpi.h"
#include "runner_internal.h"

namespace graspmap::jobs {
namespace {

using Clock = std::chrono::steady_clock;

enum Tag : int { kReady = 1, kResult = 2, kAssign = 3 };

// Waits for a request without spinning a core (OpenMPI's blocking calls busy-poll, which
// would take a core from the rank computing on the same node).
void Wait(MPI_Request& request) {
  int done = 0;
  while (MPI_Test(&request, &done, MPI_STATUS_IGNORE) == MPI_SUCCESS && !done)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
}

void Barrier() {
  MPI_Request r;
  MPI_Ibarrier(MPI_COMM_WORLD, &r);
  Wait(r);
}

pipeline::MapChunk ComputeChunk(const detail::PreparedJob& p, std::int64_t c, int threads, const std::atomic<bool>* cancel) {
  pipeline::MapBuildOptions bo;
  bo.threads = threads;
  bo.cancel = cancel;
  return p.computation->Compute(p.first_voxel(c), p.last_voxel(c), bo);
}

// The first message says "ready" and carries this rank's job fingerprint, which rank 0
// checks: every rank must compute the same job (same inputs, same graspmap build).
void Worker(const detail::PreparedJob& p, int threads) {
  MPI_Send(p.fingerprint.data(), static_cast<int>(p.fingerprint.size()), MPI_CHAR, 0, kReady, MPI_COMM_WORLD);
  while (true) {
    std::int64_t c = -1;
    MPI_Request r;
    MPI_Irecv(&c, 1, MPI_INT64_T, 0, kAssign, MPI_COMM_WORLD, &r);
    Wait(r);
    if (c < 0) break;
    const pipeline::MapChunk chunk = ComputeChunk(p, c, threads, nullptr);
    const std::string bytes = detail::SerializeChunk(p, chunk);
    Require(bytes.size() < static_cast<std::size_t>(std::numeric_limits<int>::max()),
            "chunk {} is {} bytes, above MPI's message limit; use a smaller [run] chunk_voxels", c, bytes.size());
    MPI_Send(bytes.data(), static_cast<int>(bytes.size()), MPI_BYTE, 0, kResult, MPI_COMM_WORLD);
  }
}

RunResult Coordinator(const detail::PreparedJob& p, const RunOptions& options, int size, int threads) {
  const auto t0 = Clock::now();
  detail::CheckpointScan scan = detail::ScanCheckpoints(p, detail::RunChunks(p, options));
  detail::ProgressTracker progress(p, scan, options);
  progress.Report();

  std::mutex mutex;  // guards queue, local_done, local_error
  std::deque<std::int64_t> queue(scan.pending.begin(), scan.pending.end());
  std::vector<std::pair<std::int64_t, pipeline::MapChunk>> local_done;
  std::exception_ptr local_error;
  std::atomic<bool> stop{false}, local_finished{false};
  auto next = [&] {
    std::lock_guard lock(mutex);
    if (queue.empty()) return std::int64_t{-1};
    const std::int64_t c = queue.front();
    queue.pop_front();
    return c;
  };
  // Rank 0 computes too; its main thread only talks MPI and writes checkpoints.
  std::thread local([&] {
    try {
      for (std::int64_t c = next(); c >= 0 && !stop.load(); c = next()) {
        pipeline::MapChunk chunk = ComputeChunk(p, c, threads, &stop);
        if (!chunk.complete) break;
        std::lock_guard lock(mutex);
        local_done.emplace_back(c, std::move(chunk));
      }
    } catch (...) {
      std::lock_guard lock(mutex);
      local_error = std::current_exception();
    }
    local_finished.store(true);
  });
  auto cancelled = [&] {
    stop.store(true);
    local.join();
    RunResult r;
    r.status = RunStatus::kCancelled;
    r.output = p.output;
    r.checkpoint_dir = p.checkpoint_root;
    r.chunks_total = progress.chunks_total();
    r.chunks_resumed = progress.chunks_resumed();
    r.chunks_done = progress.chunks_done();
    r.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    return r;
  };
  auto accept = [&](std::int64_t c, pipeline::MapChunk chunk, const std::string& bytes) {
    detail::SaveChunk(p, c, bytes);
    progress.ChunkDone(chunk);
    scan.done.push_back(std::move(chunk));
    progress.Report();
  };
  std::vector<std::int64_t> assigned(static_cast<std::size_t>(size), -1);
  int active = size - 1;  // workers not yet told to stop
  while (active > 0 || !local_finished.load()) {
    if (options.cancel && options.cancel->load()) return cancelled();
    bool idle = true;
    int flag = 0;
    MPI_Status st;
    MPI_Iprobe(MPI_ANY_SOURCE, MPI_ANY_TAG, MPI_COMM_WORLD, &flag, &st);
    if (flag) {
      idle = false;
      const int src = st.MPI_SOURCE;
      if (st.MPI_TAG == kResult) {
        int n = 0;
        MPI_Get_count(&st, MPI_BYTE, &n);
        std::string bytes(static_cast<std::size_t>(n), '\0');
        MPI_Recv(bytes.data(), n, MPI_BYTE, src, kResult, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        const std::int64_t c = assigned[static_cast<std::size_t>(src)];
        auto chunk = detail::ParseChunk(p, bytes);
        Require(c >= 0 && chunk && chunk->first_voxel == p.first_voxel(c) && chunk->last_voxel == p.last_voxel(c),
                "rank {} sent a damaged or unexpected result for chunk {}", src, c);
        accept(c, std::move(*chunk), bytes);
      } else {
        Require(st.MPI_TAG == kReady, "rank {} sent a message with unknown tag {}", src, st.MPI_TAG);
        int n = 0;
        MPI_Get_count(&st, MPI_CHAR, &n);
        std::string fingerprint(static_cast<std::size_t>(n), '\0');
        MPI_Recv(fingerprint.data(), n, MPI_CHAR, src, kReady, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        Require(fingerprint == p.fingerprint,
                "rank {}: the job's inputs or the graspmap build differ from rank 0's (fingerprint {} vs {}); every node "
                "needs the same hand, object and graspmap", src, fingerprint.substr(0, 16), p.fingerprint.substr(0, 16));
      }
      const std::int64_t c = next();
      assigned[static_cast<std::size_t>(src)] = c;
      MPI_Send(&c, 1, MPI_INT64_T, src, kAssign, MPI_COMM_WORLD);
      if (c < 0) --active;
    }
    std::vector<std::pair<std::int64_t, pipeline::MapChunk>> mine;
    {
      std::lock_guard lock(mutex);
      mine.swap(local_done);
      if (local_error) {
        stop.store(true);
        local.join();
        std::rethrow_exception(local_error);
      }
    }
    for (auto& [c, chunk] : mine) {
      idle = false;
      const std::string bytes = detail::SerializeChunk(p, chunk);
      accept(c, std::move(chunk), bytes);
    }
    // Idle: chunks take about a second, so 5 ms of latency costs nothing, and waking less
    // often leaves the core to the compute thread (rank 0 is bound to one core by default).
    if (idle) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  local.join();
  for (auto& [c, chunk] : local_done) {
    const std::string bytes = detail::SerializeChunk(p, chunk);  // before the chunk is moved
    accept(c, std::move(chunk), bytes);
  }
  if (local_error) std::rethrow_exception(local_error);
  return detail::Finish(p, std::move(scan.done), options, progress, std::chrono::duration<double>(Clock::now() - t0).count());
}

}  // namespace

MpiSession::MpiSession() {
  int provided = 0;
  MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
  MPI_Comm node;
  MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, rank_, MPI_INFO_NULL, &node);
  MPI_Comm_size(node, &local_size_);
  MPI_Comm_free(&node);
  char name[MPI_MAX_PROCESSOR_NAME];
  int len = 0;
  MPI_Get_processor_name(name, &len);
  host_.assign(name, static_cast<std::size_t>(len));
  if (provided < MPI_THREAD_FUNNELED)
    Abort(fmt::format("this MPI library gives thread level {}; graspmap --mpi needs MPI_THREAD_FUNNELED", provided));
}

MpiSession::~MpiSession() { MPI_Finalize(); }

int MpiSession::DefaultThreads() const {
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  return std::max(1, cores / std::max(1, local_size_));
}

void MpiSession::Abort(const std::string& message) const {
  std::fprintf(stderr, "graspmap (rank %d of %d on %s): %s\n", rank_, size_, host_.c_str(), message.c_str());
  std::fflush(stderr);
  MPI_Abort(MPI_COMM_WORLD, 1);
  std::_Exit(1);
}

RunResult RunJobMpi(const JobSpec& job, const RunOptions& options, const MpiSession& mpi) {
  const int threads = options.threads > 0 ? options.threads : mpi.DefaultThreads();
  // Rank 0 first: it builds a missing workspace into the cache, which the others then
  // read when the cache is on a shared file system. Rank 0 starts computing while they
  // load.
  std::unique_ptr<detail::PreparedJob> p;
  if (mpi.rank() == 0) p = detail::Prepare(job, options, true);
  Barrier();
  if (mpi.rank() != 0) p = detail::Prepare(job, options, false);
  RunResult result;
  if (mpi.rank() == 0) {
    result = Coordinator(*p, options, mpi.size(), threads);
    if (result.status == RunStatus::kCancelled) return result;  // the other ranks are being stopped
  } else {
    Worker(*p, threads);
  }
  Barrier();  // the next job (of a list) starts together
  return result;
}

}  // namespace graspmap::jobs
