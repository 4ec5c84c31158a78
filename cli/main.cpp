#include <cstdio>
#include <iostream>
#include <sstream>

#include <spdlog/spdlog.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/core/paths.h"

namespace graspmap::cli {

void PrintJson(const nlohmann::json& j) { std::cout << j.dump(2) << "\n"; }

std::vector<double> ParseNumberList(const std::string& text, const std::string& flag) {
  std::vector<double> values;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    double v = 0.0;
    try {
      v = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    while (used < item.size() && std::isspace(static_cast<unsigned char>(item[used]))) ++used;
    if (item.empty() || used != item.size() || !std::isfinite(v)) {
      Fail("{} = {}: item {} (\"{}\") is not a finite number", flag, text, values.size(), item);
    }
    values.push_back(v);
  }
  return values;
}

}  // namespace graspmap::cli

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
