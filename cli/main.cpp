#include <cmath>
#include <cstdio>
#include <iostream>
#include <sstream>

#include <spdlog/spdlog.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/core/paths.h"
#include "graspmap/server/engine.h"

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

Eigen::Isometry3d ParsePose(const std::string& text, const std::string& flag) {
  std::string commas = text;
  for (char& c : commas)
    if (c == ' ' || c == '\t') c = ',';
  std::string cleaned;
  for (std::size_t i = 0; i < commas.size(); ++i)
    if (commas[i] != ',' || (!cleaned.empty() && cleaned.back() != ',')) cleaned += commas[i];
  while (!cleaned.empty() && cleaned.back() == ',') cleaned.pop_back();
  const auto v = ParseNumberList(cleaned, flag);
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  if (v.size() == 7) {
    Eigen::Quaterniond q(v[3], v[4], v[5], v[6]);
    Require(q.norm() > 1e-9, "{} = {}: the quaternion (qw qx qy qz) is zero", flag, text);
    // As the server: a quaternion off unit length is refused, not silently normalised
    // (a norm of 2 is a typo, not a rotation); within the tolerance, rounding is.
    Require(std::abs(q.norm() - 1.0) <= server::kQuatTolerance,
            "{} = {}: the quaternion (qw qx qy qz) has norm {:.6g}; need a unit quaternion (within {})", flag, text, q.norm(),
            server::kQuatTolerance);
    X.linear() = q.normalized().toRotationMatrix();
    X.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
    return X;
  }
  Require(v.size() == 16, "{} = {}: {} numbers; need 7 (x y z qw qx qy qz) or 16 (4x4 row-major)", flag, text, v.size());
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = v[static_cast<std::size_t>(4 * r + c)];
  const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
  Require((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-6 && R.determinant() > 0 &&
              M.row(3).isApprox(Eigen::RowVector4d(0, 0, 0, 1)),
          "{} = {}: the 4x4 matrix is not a rigid transform", flag, text);
  X.matrix() = M;
  return X;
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
