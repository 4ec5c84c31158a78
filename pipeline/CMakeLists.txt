# GLPK ships no CMake or pkg-config file on Debian 12.
find_path(GLPK_INCLUDE_DIR glpk.h REQUIRED)
find_library(GLPK_LIBRARY glpk REQUIRED)

graspmap_library(pipeline SOURCES src/grasp.cpp src/force_closure.cpp src/hull.cpp src/icr.cpp src/ray_shooting.cpp src/optimal_grasp.cpp src/reachability.cpp src/planner.cpp src/finger_collision.cpp src/map.cpp)
target_include_directories(graspmap_pipeline PRIVATE ${GLPK_INCLUDE_DIR})
target_link_libraries(graspmap_pipeline
  PUBLIC graspmap::core graspmap::hands graspmap::objects Eigen3::Eigen
  PRIVATE Qhull::qhull_r fcl TBB::tbb ${GLPK_LIBRARY})
