# The query server (thesis 4.3): the proto, the engine (no gRPC), the gRPC service and
# the fixture client. Links store/ and gRPC only: no CGAL, FCL or pipeline (tested).

# graspmap.proto -> C++ messages and gRPC stubs, its own target.
set(GRASPMAP_PROTO ${CMAKE_CURRENT_SOURCE_DIR}/proto/graspmap/v1/graspmap.proto)
set(GRASPMAP_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/generated)
set(GRASPMAP_PROTO_SRCS
  ${GRASPMAP_PROTO_OUT}/graspmap/v1/graspmap.pb.cc ${GRASPMAP_PROTO_OUT}/graspmap/v1/graspmap.pb.h
  ${GRASPMAP_PROTO_OUT}/graspmap/v1/graspmap.grpc.pb.cc ${GRASPMAP_PROTO_OUT}/graspmap/v1/graspmap.grpc.pb.h)
add_custom_command(
  OUTPUT ${GRASPMAP_PROTO_SRCS}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${GRASPMAP_PROTO_OUT}
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}/proto
    --cpp_out=${GRASPMAP_PROTO_OUT}
    --grpc_out=${GRASPMAP_PROTO_OUT}
    --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
    ${GRASPMAP_PROTO}
  DEPENDS ${GRASPMAP_PROTO}
  COMMENT "protoc graspmap/v1/graspmap.proto"
  VERBATIM)
add_library(graspmap_proto STATIC ${GRASPMAP_PROTO_SRCS})
add_library(graspmap::proto ALIAS graspmap_proto)
set_target_properties(graspmap_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_include_directories(graspmap_proto PUBLIC $<BUILD_INTERFACE:${GRASPMAP_PROTO_OUT}>)
target_link_libraries(graspmap_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)

graspmap_library(server SOURCES src/engine.cpp src/service.cpp src/fixture.cpp)
target_link_libraries(graspmap_server
  PUBLIC graspmap::store graspmap::core graspmap::grasp Eigen3::Eigen
  PRIVATE graspmap_proto gRPC::grpc++ gRPC::grpc++_reflection fmt::fmt)

# Evaluation tools, not the serving path: the simulated Study 3 operator (RunStudy), for
# `graspmap fixture-sim` and the tests. Not installed.
add_library(graspmap_server_tools STATIC tools/fixture_sim.cpp)
target_include_directories(graspmap_server_tools PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/tools/include)
target_link_libraries(graspmap_server_tools PUBLIC graspmap::server graspmap::store PRIVATE fmt::fmt)
graspmap_warnings(graspmap_server_tools)

# graspmap-serve: the server as its own lean executable (`graspmap serve` runs it). Built
# next to `graspmap` so that each finds the other in the build tree as when installed.
add_executable(graspmap-serve src/serve_main.cpp)
target_link_libraries(graspmap-serve PRIVATE graspmap::server graspmap::store graspmap::core CLI11::CLI11 fmt::fmt)
set_target_properties(graspmap-serve PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/cli)
graspmap_warnings(graspmap-serve)
install(TARGETS graspmap-serve EXPORT graspmapTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
