# CGAL code lives in its own object library: it is slow to compile and adds -frounding-math.
add_library(graspmap_objects_cgal OBJECT src/cgal_mesh.cpp)
target_include_directories(graspmap_objects_cgal PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(graspmap_objects_cgal PRIVATE CGAL::CGAL graspmap::core Eigen3::Eigen)
# Hole fairing solves a sparse system with Eigen (what CGAL::Eigen3_support would define).
target_compile_definitions(graspmap_objects_cgal PRIVATE CGAL_EIGEN3_ENABLED)
graspmap_warnings(graspmap_objects_cgal)

graspmap_library(objects SOURCES src/object_model.cpp src/primitives.cpp src/point_shell.cpp
  $<TARGET_OBJECTS:graspmap_objects_cgal>)
target_link_libraries(graspmap_objects
  PUBLIC graspmap::core graspmap::mesh_io Eigen3::Eigen fcl
  PRIVATE CGAL::CGAL nanoflann::nanoflann tomlplusplus::tomlplusplus)
