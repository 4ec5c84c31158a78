#pragma once
// Map builds over MPI (`mpirun -np N graspmap build JOB.toml --mpi`). Rank 0 hands out
// voxel chunks dynamically, computes chunks itself on a second thread, writes every
// finished chunk as a checkpoint and finally the map file; the other ranks compute the
// chunks they are given, each with oneTBB threads inside. The map is bitwise that of a
// single-process build (each pose is seeded by its index), and the checkpoints are
// those of a local build, so a failed MPI run resumes with MPI or without.
#include <string>

#include "graspmap/jobs/job.h"

namespace graspmap::jobs {

// MPI_Init_thread (funnelled: only the main thread calls MPI) on construction,
// MPI_Finalize on destruction. One per process.
class MpiSession {
 public:
  MpiSession();
  ~MpiSession();
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;

  int rank() const { return rank_; }
  int size() const { return size_; }
  int local_size() const { return local_size_; }  // ranks on this node
  // Default threads per rank: this node's cores shared by its ranks.
  int DefaultThreads() const;
  // Prints "graspmap (rank R of N on HOST): message" and aborts every rank.
  [[noreturn]] void Abort(const std::string& message) const;

 private:
  int rank_ = 0, size_ = 1, local_size_ = 1;
  std::string host_;
};

// Runs the job on every rank of the session; every rank must call it with the same job.
// Rank 0 returns the result (status kCancelled when options.cancel was set, e.g. by the
// SIGTERM with which mpirun stops the ranks when one dies); the others return an empty
// result with status kDone. Throws Error on rank mismatch (a node whose inputs or
// graspmap build differ from rank 0's).
RunResult RunJobMpi(const JobSpec& job, const RunOptions& options, const MpiSession& mpi);

}  // namespace graspmap::jobs
