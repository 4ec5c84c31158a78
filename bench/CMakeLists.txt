add_executable(bench_workspace bench_workspace.cpp)
target_link_libraries(bench_workspace PRIVATE graspmap::hands graspmap::objects benchmark::benchmark)
graspmap_warnings(bench_workspace)

# Not a Google Benchmark: a measurement of what several poses per voxel buy (issue 2).
add_executable(measure_voxel_poses measure_voxel_poses.cpp)
target_link_libraries(measure_voxel_poses PRIVATE graspmap::hands graspmap::objects)
graspmap_warnings(measure_voxel_poses)

add_executable(bench_grasp bench_grasp.cpp)
target_link_libraries(bench_grasp PRIVATE graspmap::pipeline graspmap::objects benchmark::benchmark)
graspmap_warnings(bench_grasp)

# Not a Google Benchmark: the planner's step times per N, m and finger count (issue 4,
# thesis Fig. 3.11/3.12), printed as a table.
add_executable(measure_planner measure_planner.cpp)
target_link_libraries(measure_planner PRIVATE graspmap::pipeline graspmap::objects)
graspmap_warnings(measure_planner)

add_executable(measure_server_load measure_server_load.cpp)
target_link_libraries(measure_server_load PRIVATE graspmap::server)
graspmap_warnings(measure_server_load)

# Not a Google Benchmark: an independent check that stored goal configurations keep every
# link out of the object (issue 19), by surface sampling and brute-force depths.
add_executable(measure_goal_penetration measure_goal_penetration.cpp)
target_link_libraries(measure_goal_penetration PRIVATE graspmap::hands graspmap::objects graspmap::store)
graspmap_warnings(measure_goal_penetration)

# Not a Google Benchmark: the soundness of each ICR inclusion test (issue 19), random picks
# checked by LP and by a fresh hull, over hands x objects.
add_executable(measure_icr_soundness measure_icr_soundness.cpp)
target_link_libraries(measure_icr_soundness PRIVATE graspmap::pipeline graspmap::objects graspmap::hands)
graspmap_warnings(measure_icr_soundness)
add_executable(measure_gravity_requests measure_gravity_requests.cpp)
target_link_libraries(measure_gravity_requests PRIVATE graspmap::server)
graspmap_warnings(measure_gravity_requests)
