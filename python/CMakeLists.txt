# `import graspmap`: the pybind11 module graspmap._graspmap, the package's Python part and
# the gRPC client stubs, laid out in ${PROJECT_BINARY_DIR}/python as when installed, so
# that PYTHONPATH=build/python works in the build tree (python/README.md).
set(GRASPMAP_PYTHON_DIR ${PROJECT_BINARY_DIR}/python/graspmap)
pybind11_add_module(graspmap_python MODULE module.cpp)
set_target_properties(graspmap_python PROPERTIES OUTPUT_NAME _graspmap LIBRARY_OUTPUT_DIRECTORY ${GRASPMAP_PYTHON_DIR}
  # Installed under <prefix>/lib/pythonX.Y/dist-packages/graspmap: the libraries are in <prefix>/lib.
  INSTALL_RPATH "$ORIGIN/../../..")
target_link_libraries(graspmap_python PRIVATE graspmap_cli_common graspmap::server graspmap::store graspmap::hands
  graspmap::objects graspmap::pipeline nlohmann_json::nlohmann_json fmt::fmt)
graspmap_warnings(graspmap_python)

# The package's Python files; graspmap.client is the server's Python client
# (server/clients/python), whose stubs are the package's own graspmap.v1.
set(GRASPMAP_PY_OUTPUTS ${GRASPMAP_PYTHON_DIR}/__init__.py ${GRASPMAP_PYTHON_DIR}/client.py)
add_custom_command(OUTPUT ${GRASPMAP_PY_OUTPUTS}
  COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/graspmap/__init__.py ${GRASPMAP_PYTHON_DIR}/__init__.py
  COMMAND ${CMAKE_COMMAND} -E copy ${PROJECT_SOURCE_DIR}/server/clients/python/graspmap_client.py ${GRASPMAP_PYTHON_DIR}/client.py
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/graspmap/__init__.py ${PROJECT_SOURCE_DIR}/server/clients/python/graspmap_client.py
  VERBATIM)

# The gRPC stubs as graspmap.v1 (protoc and Debian's grpc_python_plugin).
find_program(GRASPMAP_GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)
set(GRASPMAP_PB2 ${GRASPMAP_PYTHON_DIR}/v1/graspmap_pb2.py ${GRASPMAP_PYTHON_DIR}/v1/graspmap_pb2_grpc.py)
add_custom_command(OUTPUT ${GRASPMAP_PB2} ${GRASPMAP_PYTHON_DIR}/v1/__init__.py
  COMMAND ${CMAKE_COMMAND} -E make_directory ${GRASPMAP_PYTHON_DIR}/v1
  COMMAND protobuf::protoc --proto_path=${PROJECT_SOURCE_DIR}/server/proto --python_out=${PROJECT_BINARY_DIR}/python
    --grpc_python_out=${PROJECT_BINARY_DIR}/python --plugin=protoc-gen-grpc_python=${GRASPMAP_GRPC_PYTHON_PLUGIN}
    ${PROJECT_SOURCE_DIR}/server/proto/graspmap/v1/graspmap.proto
  COMMAND ${CMAKE_COMMAND} -E touch ${GRASPMAP_PYTHON_DIR}/v1/__init__.py
  DEPENDS ${PROJECT_SOURCE_DIR}/server/proto/graspmap/v1/graspmap.proto
  COMMENT "protoc --python_out graspmap/v1/graspmap.proto" VERBATIM)
add_custom_target(graspmap_python_files ALL DEPENDS ${GRASPMAP_PY_OUTPUTS} ${GRASPMAP_PB2})
add_dependencies(graspmap_python graspmap_python_files)

set(GRASPMAP_PYTHON_INSTALL_DIR ${CMAKE_INSTALL_LIBDIR}/python${Python_VERSION_MAJOR}.${Python_VERSION_MINOR}/dist-packages
  CACHE STRING "Where cmake --install puts the graspmap Python package (relative to the prefix)")
install(TARGETS graspmap_python LIBRARY DESTINATION ${GRASPMAP_PYTHON_INSTALL_DIR}/graspmap)
install(FILES ${GRASPMAP_PY_OUTPUTS} DESTINATION ${GRASPMAP_PYTHON_INSTALL_DIR}/graspmap)
install(FILES ${GRASPMAP_PB2} ${GRASPMAP_PYTHON_DIR}/v1/__init__.py DESTINATION ${GRASPMAP_PYTHON_INSTALL_DIR}/graspmap/v1)
