graspmap_library(core SOURCES src/hash.cpp src/mesh.cpp src/paths.cpp)
target_link_libraries(graspmap_core
  PUBLIC Eigen3::Eigen fmt::fmt
  PRIVATE assimp::assimp PkgConfig::XXHASH)
target_compile_definitions(graspmap_core PRIVATE
  GRASPMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}" GRASPMAP_VERSION="${PROJECT_VERSION}")
