# The commands' shared part: flag helpers and what --json prints for hand, object, icr,
# plan and quality, as functions of loaded models. The Python module (python/) links it
# too, so that both give the same fields.
add_library(graspmap_cli_common STATIC common.cpp hand_commands.cpp hand_init_command.cpp object_commands.cpp quality_command.cpp
  icr_command.cpp plan_command.cpp)
target_link_libraries(graspmap_cli_common PUBLIC graspmap::hands graspmap::objects graspmap::pipeline graspmap::store graspmap::server
  CLI11::CLI11 nlohmann_json::nlohmann_json fmt::fmt)
target_include_directories(graspmap_cli_common PUBLIC ${PROJECT_SOURCE_DIR})
graspmap_warnings(graspmap_cli_common)

add_executable(graspmap main.cpp build_command.cpp stats_command.cpp report_command.cpp server_commands.cpp export_command.cpp view_command.cpp
  viewer_page.cpp verify_command.cpp $<TARGET_OBJECTS:graspmap_viewer_assets>)
target_link_libraries(graspmap PRIVATE graspmap_cli_common graspmap::hands graspmap::objects graspmap::pipeline graspmap::jobs graspmap::jobs_mpi graspmap::store graspmap::server graspmap_server_tools graspmap::physics graspmap_proto gRPC::grpc++ CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog fmt::fmt OpenSSL::Crypto)
target_include_directories(graspmap PRIVATE ${PROJECT_SOURCE_DIR})
graspmap_warnings(graspmap)
install(TARGETS graspmap EXPORT graspmapTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
