add_executable(graspmap main.cpp hand_commands.cpp object_commands.cpp quality_command.cpp icr_command.cpp plan_command.cpp build_command.cpp stats_command.cpp server_commands.cpp export_command.cpp view_command.cpp viewer_page.cpp verify_command.cpp
  $<TARGET_OBJECTS:graspmap_viewer_assets>)
target_link_libraries(graspmap PRIVATE graspmap::hands graspmap::objects graspmap::pipeline graspmap::jobs graspmap::jobs_mpi graspmap::store graspmap::server graspmap::physics graspmap_proto gRPC::grpc++ CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog fmt::fmt OpenSSL::Crypto)
target_include_directories(graspmap PRIVATE ${PROJECT_SOURCE_DIR})
graspmap_warnings(graspmap)
install(TARGETS graspmap EXPORT graspmapTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
