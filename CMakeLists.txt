cmake_minimum_required(VERSION 3.25)
# HDF5 (later issues) needs the C language enabled.
project(graspmap VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Graspability maps for multi-finger hands (Hertkorn 2015, Ch. 3-4)")

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# Module libraries are shared, so their private dependencies (urdfdom, assimp, CGAL)
# stay out of the exported link interface.
set(BUILD_SHARED_LIBS ON)

option(GRASPMAP_WERROR "Treat warnings in graspmap's own code as errors" ON)
option(GRASPMAP_BUILD_TESTS "Build the tests" ON)
option(GRASPMAP_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)

include(GNUInstallDirs)
set(CMAKE_INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
include(CMakePackageConfigHelpers)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(GraspmapTargets)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(TBB REQUIRED)
find_package(fcl REQUIRED)
find_package(assimp REQUIRED)
find_package(urdfdom REQUIRED)
find_package(tinyxml2 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(nanoflann REQUIRED)
find_package(CGAL REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(Qhull REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)  # needs protobuf-compiler-grpc installed
find_package(mujoco REQUIRED)  # libmujoco-dev: physics verification (issue 20)
# The Python module (python/) is built for Debian's python3, which has NumPy, grpcio and
# protobuf from apt; a pyenv or virtualenv python3 earlier on PATH may lack them.
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python 3 REQUIRED COMPONENTS Interpreter Development.Module)
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG REQUIRED)  # pybind11-dev
find_package(PkgConfig REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)

# Data shipped with graspmap (bundled hands and objects). Found at run time via
# GRASPMAP_DATA_DIR, then <exe>/../share/graspmap, then this source tree.
set(GRASPMAP_INSTALL_DATADIR ${CMAKE_INSTALL_DATADIR}/graspmap)

add_subdirectory(core)
add_subdirectory(hands)
add_subdirectory(objects)
add_subdirectory(pipeline)
add_subdirectory(store)
add_subdirectory(jobs)
add_subdirectory(server)
add_subdirectory(viewer)
add_subdirectory(cli)
add_subdirectory(python)

if(GRASPMAP_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
if(GRASPMAP_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()

# Exported CMake package: find_package(graspmap) gives every graspmap_library target
# (graspmap::core, ::mesh_io, ::hands, ::objects, ::grasp, ::pipeline, ::physics, ::store,
# ::jobs, ::jobs_mpi, ::server) and the executables graspmap::graspmap and
# graspmap::graspmap-serve; README.md lists them.
install(EXPORT graspmapTargets NAMESPACE graspmap:: FILE graspmapTargets.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/graspmap)
configure_package_config_file(cmake/graspmapConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/graspmapConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/graspmap
  PATH_VARS GRASPMAP_INSTALL_DATADIR)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/graspmapConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/graspmapConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/graspmapConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/graspmap)
install(DIRECTORY hands/data/ DESTINATION ${GRASPMAP_INSTALL_DATADIR}/hands)
install(DIRECTORY objects/data/ DESTINATION ${GRASPMAP_INSTALL_DATADIR}/objects)
