#include <cstdio>
#include <iostream>

#include <spdlog/spdlog.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/core/paths.h"

int main(int argc, char** argv) {
  CLI::App app{"graspmap: graspability maps for multi-finger hands (Hertkorn 2015, Ch. 3-4)", "graspmap"};
  app.set_version_flag("--version", "graspmap " + graspmap::Version());
  app.require_subcommand(1);
  bool verbose = false;
  app.add_flag("-v,--verbose", verbose, "Log progress to stderr");
  app.parse_complete_callback([&] { spdlog::set_level(verbose ? spdlog::level::info : spdlog::level::warn); });
  graspmap::cli::RegisterHandCommands(app);
  graspmap::cli::RegisterObjectCommands(app);
  graspmap::cli::RegisterQualityCommand(app);
  graspmap::cli::RegisterIcrCommand(app);
  graspmap::cli::RegisterPlanCommand(app);
  graspmap::cli::RegisterBuildCommands(app);
  graspmap::cli::RegisterStatsCommands(app);
  graspmap::cli::RegisterReportCommand(app);
  graspmap::cli::RegisterVerifyCommand(app);
  graspmap::cli::RegisterServerCommands(app);
  graspmap::cli::RegisterExportCommand(app);
  graspmap::cli::RegisterViewCommand(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const graspmap::Error& e) {
    std::fprintf(stderr, "graspmap: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "graspmap: internal error: %s\n", e.what());
    return 2;
  }
  return 0;
}
