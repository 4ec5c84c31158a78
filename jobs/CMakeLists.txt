# Batch jobs: job files (TOML), the chunked, resumable runner, and the map file record.
graspmap_library(jobs SOURCES src/job_file.cpp src/runner.cpp src/merge.cpp)
target_link_libraries(graspmap_jobs
  PUBLIC graspmap::pipeline graspmap::store graspmap::hands graspmap::objects
  PRIVATE tomlplusplus::tomlplusplus fmt::fmt)

# MPI builds (`graspmap build --mpi`): its own target, so that only the CLI links MPI.
find_package(MPI REQUIRED COMPONENTS CXX)
graspmap_library(jobs_mpi SOURCES src/mpi_runner.cpp)
target_link_libraries(graspmap_jobs_mpi PUBLIC graspmap::jobs PRIVATE MPI::MPI_CXX fmt::fmt)
