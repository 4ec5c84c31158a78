#pragma once
// graspmap CLI: one executable, git-style subcommands. Each module's commands live in
// their own file and register themselves on the root app.
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "graspmap/objects/object_model.h"

namespace graspmap::cli {

// Object flags shared by every command that loads an object.
struct ObjectFlags {
  std::string spec;
  std::string radius, height, size, radii, mass, com, gravity, name;
  double scale = 1.0;
  double spacing = objects::ObjectParams{}.point_spacing;
  std::uint64_t seed = 1;
  int decimate = 0;
  bool json = false;
  std::string out;
  std::string points = "shell";
};
// Adds OBJ (positional, or --object) and the size, mass, shell and decimation flags.
void AddObjectOptions(CLI::App* cmd, ObjectFlags& flags, bool positional);
objects::ObjectModel LoadFromFlags(const ObjectFlags& flags);

// `graspmap quality` on contacts JSON text: what --json prints. Error naming `file` for bad
// input (also the fuzz target's entry).
nlohmann::json EvaluateQuality(const std::string& text, const std::string& file);

void RegisterHandCommands(CLI::App& app);
void RegisterObjectCommands(CLI::App& app);
void RegisterQualityCommand(CLI::App& app);
void RegisterIcrCommand(CLI::App& app);
void RegisterPlanCommand(CLI::App& app);
void RegisterBuildCommands(CLI::App& app);
void RegisterStatsCommands(CLI::App& app);
void RegisterVerifyCommand(CLI::App& app);
void RegisterServerCommands(CLI::App& app);
void RegisterExportCommand(CLI::App& app);
void RegisterViewCommand(CLI::App& app);

// Prints JSON (indented) to stdout.
void PrintJson(const nlohmann::json& j);
// "x y z qw qx qy qz" (quaternion normalised), or 16 numbers, a row-major 4x4 matrix;
// throws Error naming the flag.
Eigen::Isometry3d ParsePose(const std::string& text, const std::string& flag);
// Parses "a,b,c" into numbers; throws Error naming the flag and the bad item.
std::vector<double> ParseNumberList(const std::string& text, const std::string& flag);

}  // namespace graspmap::cli
