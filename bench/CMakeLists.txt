add_executable(bench_workspace bench_workspace.cpp)
target_link_libraries(bench_workspace PRIVATE graspmap::hands graspmap::objects benchmark::benchmark)
graspmap_warnings(bench_workspace)
