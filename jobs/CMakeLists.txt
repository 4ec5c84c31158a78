# Batch jobs: job files (TOML), the chunked, resumable runner, and the map file record.
graspmap_library(jobs SOURCES src/job_file.cpp src/runner.cpp)
target_link_libraries(graspmap_jobs
  PUBLIC graspmap::pipeline graspmap::store graspmap::hands graspmap::objects
  PRIVATE tomlplusplus::tomlplusplus fmt::fmt)
