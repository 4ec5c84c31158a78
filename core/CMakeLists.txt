graspmap_library(core SOURCES src/hash.cpp src/distance_transform.cpp src/hand_tree.cpp src/mesh_shapes.cpp src/paths.cpp src/inscribed_cylinder.cpp src/process.cpp src/atomic_file.cpp src/segment_box.cpp src/markup.cpp src/names.cpp)
target_link_libraries(graspmap_core
  PUBLIC Eigen3::Eigen fmt::fmt
  PRIVATE PkgConfig::XXHASH OpenSSL::Crypto)

# Mesh files (assimp), for hands and objects; the store and the server never read them.
graspmap_library(mesh_io SOURCES src/mesh.cpp src/mesh_file_vertices.cpp)
target_link_libraries(graspmap_mesh_io PUBLIC graspmap::core PRIVATE assimp::assimp)
target_compile_definitions(graspmap_core PRIVATE
  GRASPMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}" GRASPMAP_VERSION="${PROJECT_VERSION}")

# The git commit, refreshed on every build (map files record it).
add_custom_target(graspmap_git_commit
  COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/generated/graspmap_git.h
          -P ${PROJECT_SOURCE_DIR}/cmake/GitCommit.cmake
  BYPRODUCTS ${CMAKE_CURRENT_BINARY_DIR}/generated/graspmap_git.h
  COMMENT "" VERBATIM)
add_dependencies(graspmap_core graspmap_git_commit)
target_include_directories(graspmap_core PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
