// Helpers every command shares: JSON output, number lists and poses from flags.
#include <array>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <sstream>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/pipeline/map.h"
#include "graspmap/server/engine.h"
#include "graspmap/store/map_file.h"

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

nlohmann::json StatsJson(const MapStats& s) {
  return {{"potential", s.potential}, {"collision", s.collision}, {"unreachable", s.unreachable},
          {"one_finger", s.one_finger}, {"no_fc", s.no_fc}, {"goal_collision", s.goal_collision}, {"valid", s.valid}};
}

std::uint64_t PlanSeedOfRow(const store::MapData& m, std::size_t row) {
  const std::size_t presets = m.hand && !m.hand->preshape_names.empty() ? m.hand->preshape_names.size() : 1;
  return pipeline::PoseSeedOf(m.attrs.seed, m.voxel[row], m.orientation[row], m.preshape.empty() ? 0 : m.preshape[row],
                              m.num_orientations(), presets);
}

std::string MapHandSpec(const store::MapData& m, const std::string& map_file, const std::string& requested) {
  if (!requested.empty()) return requested;
  const std::string& source = m.attrs.hand_source;
  if (source.empty()) return m.attrs.hand_name;  // maps before schema 8: the bundled hand of that name
  std::error_code ec;
  Require(hands::IsBundledHandName(source) || std::filesystem::is_regular_file(source, ec),
          "{}: built with hand {} from {}, which is not there now; pass --hand with that hand's sidecar", map_file,
          m.attrs.hand_name, source);
  return source;
}

std::string MapObjectSpec(const store::MapData& m, const std::string& requested) {
  if (!requested.empty()) return requested;
  return m.attrs.object_source.empty() ? m.attrs.object_name : m.attrs.object_source;
}

std::optional<std::string> ThinMapWarning(const MapStats& s, std::int64_t evaluated) {
  // Thin: fewer valid poses than this share of the evaluated (not culled) ones.
  constexpr double kThinShare = 1e-3;
  const double base = static_cast<double>(evaluated > 0 ? evaluated : s.potential);
  if (s.potential == 0 || (s.valid > 0 && static_cast<double>(s.valid) >= kThinShare * base)) return std::nullopt;
  // Culled poses count as unreachable: measure each cause against the evaluated poses.
  const std::int64_t culled = evaluated > 0 ? s.potential - evaluated : 0;
  const std::array<std::pair<std::int64_t, const char*>, 5> causes{{
      {s.collision, "collision: the open hand intersects the object; open it wider ([open] in the sidecar) or check palm_link "
                    "and approach_axis"},
      {s.unreachable - culled, "unreachable: no finger reaches the object's surface; check the fingertip spheres (graspmap hand "
                               "check) and the map's l_hand"},
      {s.one_finger, "one finger: only one finger reaches the surface; a finger that moves its tip along a curve (1-2 joints) "
                     "should close until contact (graspmap hand check shows each finger's method)"},
      {s.no_fc, "no force closure: the reachable points give no force-closure grasp; a higher mu, or fingers that reach "
                "opposite sides"},
      {s.goal_collision, "goal collision: every goal had a link in the object or fingers touching; a fingertip sphere inside "
                         "its tip link's geometry does this (graspmap hand check says by how many mm), or contact_tolerance "
                         "is too tight"},
  }};
  const auto* top = &causes[0];
  for (const auto& c : causes)
    if (c.first > top->first) top = &c;
  const double share = base > 0 ? static_cast<double>(top->first) / base : 0.0;
  return fmt::format("{} valid poses of {} evaluated ({:.3f} %); the most common rejection ({:.0f} % of them) is {}", s.valid,
                     static_cast<std::int64_t>(base), 100.0 * static_cast<double>(s.valid) / std::max(base, 1.0), 100.0 * share,
                     top->second);
}

nlohmann::json MapInfoJson(const store::MapData& m, const std::string& file) {
  using nlohmann::json;
  const auto& a = m.attrs;
  int voxels_valid = 0, max_per_voxel = 0;
  for (const auto c : m.valid_count) {
    voxels_valid += c > 0;
    max_per_voxel = std::max<int>(max_per_voxel, c);
  }
  const double mean = voxels_valid > 0 ? static_cast<double>(m.num_poses()) / voxels_valid : 0.0;
  return {{"file", file},
          {"schema_version", m.schema_version},
          {"hand", a.hand_name},
          {"hand_sha256", a.hand_sha256},
          {"object", a.object_name},
          {"object_sha256", a.object_sha256},
          {"fingers", a.finger_names},
          {"joints", a.joint_names},
          {"parameters",
           {{"mu", a.mu}, {"cone_edges", a.cone_edges}, {"alpha", a.alpha}, {"inclusion", a.inclusion},
            {"contact_tolerance", a.contact_tolerance}, {"resolution", a.resolution},
            {"k_z", a.k_z}, {"k_xy", a.k_xy}, {"max_tries", a.max_tries}, {"seed", a.seed}, {"l_hand", a.l_hand},
            {"friction_safety", m.has_safe_weight() ? json(a.friction_safety) : json()}, {"gravity_O", a.gravity_O},
            {"com_O", a.com_O}, {"object_mass", a.object_mass},
            {"approach_axis_P", a.approach_axis_P ? json(*a.approach_axis_P) : json()}}},
          {"grid", {{"n", m.n}, {"p_min", m.p_min}, {"resolution", m.resolution}, {"voxels", m.num_voxels()}}},
          {"stats", StatsJson(m.stats)},
          {"shard", m.shard ? json{{"index", m.shard->index}, {"count", m.shard->count}, {"chunks", m.shard->chunks.size()}}
                            : json(nullptr)},
          {"voxels_with_valid_poses", voxels_valid},
          {"hand_source", a.hand_source},
          {"object_source", a.object_source},
          {"warnings", [&] {
             const auto thin = m.shard ? std::nullopt : ThinMapWarning(m.stats, a.evaluated_poses);
             return thin ? json::array({*thin}) : json::array();
           }()},
          {"max_valid_per_voxel", max_per_voxel},
          {"mean_valid_per_voxel", mean},
          {"provenance",
           {{"software_version", a.software_version}, {"git_commit", a.git_commit}, {"created_utc", a.created_utc},
            {"compute_seconds", a.compute_seconds}, {"evaluated_poses", a.evaluated_poses}}}};
}

}  // namespace graspmap::cli
