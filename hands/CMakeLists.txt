graspmap_library(hands SOURCES
  src/hand_loader.cpp src/hand_init.cpp src/collision_geometry.cpp src/kinematics.cpp src/sphere_cover.cpp src/shape_grid.cpp src/link_field.cpp src/workspace.cpp src/workspace_io.cpp)
target_link_libraries(graspmap_hands
  PUBLIC graspmap::core graspmap::mesh_io Eigen3::Eigen fcl
  PRIVATE TBB::tbb urdfdom::urdfdom_model tinyxml2::tinyxml2 tomlplusplus::tomlplusplus)
