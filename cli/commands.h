#pragma once
// graspmap CLI: one executable, git-style subcommands. Each module's commands live in
// their own file and register themselves on the root app.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/workspace.h"
#include "graspmap/objects/object_model.h"
#include "graspmap/pipeline/grasp.h"
#include "graspmap/pipeline/icr.h"
#include "graspmap/pipeline/planner.h"
#include "graspmap/store/map_file.h"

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
// The mesh of the flags as a surface that may stay open (objects::LoadSurfaceMesh).
objects::SurfaceMesh LoadSurfaceFromFlags(const ObjectFlags& flags);

// An object to load, as the CLI's flags or Python's keyword arguments give it; errors name
// an option as prefix + name ("--radius" for the CLI, "radius" for Python).
struct ObjectOptions {
  std::string spec;
  std::optional<double> radius, height, mass;
  std::optional<Eigen::Vector3d> size, radii, com, gravity;
  std::string name;
  double scale = 1.0;
  double spacing = objects::ObjectParams{}.point_spacing;
  std::uint64_t seed = 1;
  int decimate = 0;
};
objects::ObjectModel LoadObjectWith(const ObjectOptions& options, const std::string& prefix);

// `map info --json` of a map read from `file`, and /stats as JSON.
nlohmann::json MapInfoJson(const store::MapData& map, const std::string& file);
nlohmann::json StatsJson(const MapStats& stats);
// The hand and object a map was built from (schema 8 provenance; older maps: the bundled
// hand and the object of their names), unless `requested` (--hand, --object) is given.
// A hand file that moved is an error naming it and --hand.
std::string MapHandSpec(const store::MapData& m, const std::string& map_file, const std::string& requested);
// The seed the build planned pose row `row` with (its preshape included).
std::uint64_t PlanSeedOfRow(const store::MapData& m, std::size_t row);
std::string MapObjectSpec(const store::MapData& m, const std::string& requested);
// A map with no valid pose, or fewer than 0.1 % of its evaluated poses (evaluated <= 0:
// of its potential ones): the warning naming the most common rejection and its fix.
std::optional<std::string> ThinMapWarning(const MapStats& stats, std::int64_t evaluated);

// What `--json` prints, as functions of loaded models: the CLI and the Python module
// (python/) share them, so that both give the same fields.
nlohmann::json HandInfoJson(const hands::HandModel& hand);
// q: the independent joints (empty: the open configuration); errors name it as `what`.
nlohmann::json HandFkJson(const hands::HandModel& hand, const std::vector<double>& q, const std::string& what);
nlohmann::json ObjectInfoJson(const objects::ObjectModel& object);

// `graspmap icr` options besides the object and the prototype grasp.
struct IcrOptions {
  std::string points = "shell";  // or "vertices"
  double mu = pipeline::GraspParams{}.mu;
  int cone_edges = pipeline::GraspParams{}.cone_edges;
  std::string contact_model = "point";
  double alpha = pipeline::IcrParams{}.alpha;
  std::string torque_reference = "com";  // com, origin or "x,y,z"
  std::string torque_scale = "1";        // auto or a length (m)
  std::string growth = "bfs";
  std::string inclusion{pipeline::InclusionTestName(pipeline::IcrParams{}.inclusion)};
  int repeat = 1;
};
// Alg. 1-2 for the prototype grasp `contacts` (point ids); throws Error when it is not
// force closure.
nlohmann::json IcrJson(const objects::ObjectModel& object, const std::vector<double>& contacts, const IcrOptions& options);
// The same on an open surface (points = vertices); com_O: the given CM, else the surface
// centroid stands for it.
nlohmann::json IcrJson(const objects::SurfaceMesh& surface, const std::optional<Eigen::Vector3d>& com_O,
                       const std::vector<double>& contacts, const IcrOptions& options);

// "thumb,index,middle" -> a bit per finger of the hand; errors name the option `what`.
std::uint32_t ParseFingerMask(const std::string& text, const hands::HandModel& hand, const std::string& what);
// A preshape by name or index ("" for the first); throws Error naming the flag and the choices.
int ParsePreshape(const std::string& text, const hands::HandModel& hand, const std::string& what);
// `graspmap plan` for one palm pose X_OP (thesis 3.5-3.6); res is the planner's result.
nlohmann::json PlanJson(const hands::HandModel& hand, const hands::HandWorkspace& ws, const objects::ObjectModel& object,
                        const Eigen::Isometry3d& X_OP, const pipeline::PlannerParams& params, std::uint64_t seed,
                        pipeline::PlanResult& res);

// `graspmap quality` on contacts JSON text: what --json prints. Error naming `file` for bad
// input (also the fuzz target's entry).
nlohmann::json EvaluateQuality(const std::string& text, const std::string& file);

void RegisterHandCommands(CLI::App& app);
void RegisterHandInitCommands(CLI::App* hand);  // hand init, hand check

// graspmap hand check: each finger's contact geometry against its tip link, method,
// limits and efforts; warnings name the fix. build prints the same warnings first.
struct HandCheck {
  nlohmann::json json;
  std::vector<std::string> warnings;
};
HandCheck CheckHand(const hands::HandModel& model);
void RegisterObjectCommands(CLI::App& app);
void RegisterQualityCommand(CLI::App& app);
void RegisterIcrCommand(CLI::App& app);
void RegisterPlanCommand(CLI::App& app);
void RegisterBuildCommands(CLI::App& app);
void RegisterStatsCommands(CLI::App& app);
void RegisterReportCommand(CLI::App& app);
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
// Exactly 3 or exactly 1 of them.
Eigen::Vector3d Vec3Flag(const std::string& text, const std::string& flag);
double NumberFlag(const std::string& text, const std::string& flag);

}  // namespace graspmap::cli
