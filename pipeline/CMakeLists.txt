# GLPK ships no CMake or pkg-config file on Debian 12.
find_path(GLPK_INCLUDE_DIR glpk.h REQUIRED)
find_library(GLPK_LIBRARY glpk REQUIRED)

# graspmap::grasp: contacts, wrenches and ray shooting (Alg. 5, 6; grasp.h, ray_shooting.h),
# Eigen and core only, so that the server can recompute the torque-limited weight for
# another gravity without the geometry libraries (issue 21).
graspmap_library(grasp SOURCES src/grasp.cpp src/ray_shooting.cpp)
target_link_libraries(graspmap_grasp PUBLIC graspmap::core Eigen3::Eigen)

graspmap_library(pipeline SOURCES src/force_closure.cpp src/hull.cpp src/icr.cpp src/ray_shooting_lp.cpp src/optimal_grasp.cpp src/reachability.cpp src/planner.cpp src/finger_collision.cpp src/closing.cpp src/swept_times.cpp src/map.cpp)
target_include_directories(graspmap_pipeline PRIVATE ${GLPK_INCLUDE_DIR})
target_link_libraries(graspmap_pipeline
  PUBLIC graspmap::grasp graspmap::core graspmap::hands graspmap::objects Eigen3::Eigen
  PRIVATE Qhull::qhull_r fcl TBB::tbb ${GLPK_LIBRARY})

# graspmap::physics: stored grasps simulated in MuJoCo (issue 20, physics.h).
graspmap_library(physics SOURCES src/physics.cpp)
target_link_libraries(graspmap_physics
  PUBLIC graspmap::pipeline graspmap::grasp graspmap::hands graspmap::objects Eigen3::Eigen
  PRIVATE mujoco::mujoco Qhull::qhull_r fmt::fmt ${GLPK_LIBRARY})
