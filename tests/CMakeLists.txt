include(GoogleTest)

add_library(graspmap_test_support STATIC support/test_support.cpp)
target_include_directories(graspmap_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_link_libraries(graspmap_test_support PUBLIC graspmap::core GTest::gtest)
target_compile_definitions(graspmap_test_support PUBLIC GRASPMAP_TEST_TMP="${CMAKE_CURRENT_BINARY_DIR}/tmp")
graspmap_warnings(graspmap_test_support)

function(graspmap_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE graspmap_test_support ${ARG_LIBS} GTest::gtest_main TBB::tbb)
  graspmap_warnings(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

graspmap_test(core_tests SOURCES core/test_core.cpp LIBS graspmap::core graspmap::mesh_io)
graspmap_test(hands_tests SOURCES hands/test_hand_model.cpp hands/test_kinematics.cpp hands/test_sphere_cover.cpp hands/test_workspace.cpp hands/test_hand_init.cpp LIBS graspmap::hands)
graspmap_test(objects_tests SOURCES objects/test_objects.cpp LIBS graspmap::objects fcl)

# The CLI, end to end.
add_test(NAME cli_tests COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli.py $<TARGET_FILE:graspmap>)
set_tests_properties(cli_tests PROPERTIES TIMEOUT 600)

# find_package(graspmap) from another project, against an installed tree.
add_test(NAME package_find_package
  COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/package
          -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/package_work -P ${CMAKE_CURRENT_SOURCE_DIR}/package/run.cmake)
set_tests_properties(package_find_package PROPERTIES TIMEOUT 600)
graspmap_test(pipeline_tests SOURCES pipeline/test_force_closure.cpp pipeline/test_icr.cpp pipeline/test_ray_shooting.cpp pipeline/test_optimal_grasp.cpp pipeline/test_reachability.cpp pipeline/test_planner.cpp pipeline/test_finger_collision.cpp pipeline/test_map.cpp pipeline/test_closing.cpp LIBS graspmap::pipeline fcl)
# The reachability tables are private to the pipeline (pipeline/src); their tests see them.
target_include_directories(pipeline_tests PRIVATE ${PROJECT_SOURCE_DIR}/pipeline/src)
graspmap_test(physics_tests SOURCES pipeline/test_physics.cpp LIBS graspmap::physics fmt::fmt)
graspmap_test(store_tests SOURCES store/test_store.cpp LIBS graspmap::store HDF5::HDF5 fmt::fmt)
graspmap_test(jobs_tests SOURCES jobs/test_jobs.cpp LIBS graspmap::jobs)
target_compile_definitions(jobs_tests PRIVATE GRASPMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_test(NAME cluster_tests COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/jobs/test_cluster.py $<TARGET_FILE:graspmap> ${PROJECT_SOURCE_DIR})
set_tests_properties(cluster_tests PROPERTIES TIMEOUT 900)
graspmap_test(server_tests SOURCES server/test_engine.cpp server/test_service.cpp LIBS graspmap::server graspmap_proto gRPC::grpc++)
# The map check child the server runs (graspmap-serve --check-map), for the registry tests.
add_dependencies(server_tests graspmap-serve)
target_compile_definitions(server_tests PRIVATE GRASPMAP_SERVE_EXE="$<TARGET_FILE:graspmap-serve>")
# import graspmap (python/), from the build tree's package.
add_test(NAME python_tests COMMAND ${Python_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/python/test_python.py)
set_tests_properties(python_tests PROPERTIES TIMEOUT 900
  ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;GRASPMAP_EXE=$<TARGET_FILE:graspmap>")
# The server, live, through Python stubs (Debian's python3 has grpcio).
add_test(NAME server_live_tests COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server/test_live.py $<TARGET_FILE:graspmap> ${PROJECT_SOURCE_DIR})
set_tests_properties(server_live_tests PROPERTIES TIMEOUT 600)
graspmap_test(fixture_tests SOURCES server/test_fixture.cpp LIBS graspmap::server)
# Scene queries against FCL on the full hand geometry (links the pipeline, unlike the server).
graspmap_test(scene_tests SOURCES server/test_scene.cpp LIBS graspmap::server graspmap_server_tools graspmap::jobs fcl)
# The server links store, core and gRPC only: no geometry library, no mesh reader, no MPI
# (issues 7 and 21); graspmap-serve, the executable, likewise.
set(GRASPMAP_SERVER_FORBIDDEN "libfcl|libccd|liboctomap|libqhull|libglpk|libtbb|libassimp|libmpi|libopen-pal|libmpfr|graspmap_(pipeline|objects|hands|jobs|mesh_io)")
add_test(NAME server_links_no_geometry
  COMMAND sh -c "ldd $<TARGET_FILE:graspmap_server> | grep -E '${GRASPMAP_SERVER_FORBIDDEN}' && exit 1 || exit 0")
add_test(NAME serve_executable_is_lean
  COMMAND sh -c "ldd $<TARGET_FILE:graspmap-serve> | grep -E '${GRASPMAP_SERVER_FORBIDDEN}' && exit 1 || exit 0")

# The viewer in headless Chromium (Debian's chromium, driven by playwright-core from
# viewer/node_modules). Without the viewer bundle the test fails and says why.
if(GRASPMAP_HAVE_VIEWER)
  add_test(NAME viewer_tests COMMAND node ${CMAKE_CURRENT_SOURCE_DIR}/viewer/test_viewer.mjs $<TARGET_FILE:graspmap>
           ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/viewer_work)
else()
  add_test(NAME viewer_tests COMMAND sh -c "echo 'viewer not built: run npm ci --prefix viewer, then re-run cmake' >&2; exit 1")
endif()
set_tests_properties(viewer_tests PROPERTIES TIMEOUT 600)

# Fuzz targets (issue 22; tests/fuzz/README.md). Here they replay their corpus and every
# crash input found so far; with -DGRASPMAP_FUZZ=ON and clang they are libFuzzer binaries.
option(GRASPMAP_FUZZ "Build the fuzz targets with libFuzzer (clang, -fsanitize=fuzzer)" OFF)
function(graspmap_fuzz name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  if(GRASPMAP_FUZZ)
    add_executable(${name} fuzz/${name}.cpp ${ARG_SOURCES})
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${name} fuzz/${name}.cpp fuzz/replay_main.cpp ${ARG_SOURCES})
  endif()
  target_link_libraries(${name} PRIVATE ${ARG_LIBS})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/fuzz ${PROJECT_SOURCE_DIR})
  graspmap_warnings(${name})
  add_test(NAME ${name}_replay COMMAND ${name} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus/${name})
  set_tests_properties(${name}_replay PROPERTIES TIMEOUT 300)
endfunction()
graspmap_fuzz(fuzz_urdf LIBS graspmap::hands)
graspmap_fuzz(fuzz_mesh LIBS graspmap::mesh_io)
graspmap_fuzz(fuzz_job LIBS graspmap::jobs)
graspmap_fuzz(fuzz_contacts LIBS graspmap_cli_common)
graspmap_fuzz(fuzz_map LIBS graspmap::store)
graspmap_fuzz(fuzz_request LIBS graspmap::server)
graspmap_fuzz(fuzz_workspace LIBS graspmap::hands)
graspmap_fuzz(fuzz_served_map LIBS graspmap::server graspmap::store)
