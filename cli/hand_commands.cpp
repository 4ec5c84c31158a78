// graspmap hand info | hand fk | workspace
#include <chrono>
#include <iostream>
#include <numbers>

#include <fmt/format.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/core/paths.h"
#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/kinematics.h"
#include "graspmap/hands/workspace.h"

namespace graspmap::cli {
namespace {

using hands::HandModel;

nlohmann::json PoseJson(const Eigen::Isometry3d& X) {
  const Eigen::Quaterniond q(X.linear());
  const Eigen::Vector3d p = X.translation();
  return {p.x(), p.y(), p.z(), q.w(), q.x(), q.y(), q.z()};
}
nlohmann::json VecJson(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

HandModel LoadHandArg(const std::string& hand) {
  HandModel model = hands::LoadHand(hands::ResolveHandPath(hand));
  for (const auto& warning : model.warnings()) fmt::print(stderr, "graspmap: warning: {}\n", warning);
  return model;
}

}  // namespace

nlohmann::json HandInfoJson(const HandModel& model) {
  nlohmann::json j;
  j["name"] = model.name();
  j["sidecar"] = model.sidecar_path().string();
  j["urdf"] = model.urdf_path().string();
  j["hash"] = model.content_hash();
  j["palm_link"] = model.links()[static_cast<std::size_t>(model.palm_link())].name;
  j["approach_axis"] = VecJson(model.approach_axis_P());
  j["dof"] = model.num_dofs();
  j["num_links"] = model.links().size();
  nlohmann::json joints = nlohmann::json::array();
  for (const auto& joint : model.joints()) {
    nlohmann::json e{{"name", joint.name}, {"type", std::string(hands::JointTypeName(joint.type))}, {"independent", joint.independent()}};
    if (joint.type != hands::JointType::kFixed) {
      e["lower"] = joint.lower;
      e["upper"] = joint.upper;
      e["effort"] = joint.effort;
      e["dof"] = joint.dof;
      if (!joint.mimic_of.empty()) {
        e["mimic"] = {{"joint", joint.mimic_of}, {"multiplier", joint.mimic_multiplier}, {"offset", joint.mimic_offset}};
      }
    }
    joints.push_back(e);
  }
  j["joints"] = joints;
  nlohmann::json fingers = nlohmann::json::array();
  for (const auto& f : model.fingers()) {
    nlohmann::json dofs = nlohmann::json::array();
    for (int d : f.dofs) dofs.push_back(model.joints()[static_cast<std::size_t>(model.dof_joints()[static_cast<std::size_t>(d)])].name);
    fingers.push_back({{"name", f.name},
                       {"tip_link", model.links()[static_cast<std::size_t>(f.tip_link)].name},
                       {"tip_radius", f.radius},
                       {"sphere_center", VecJson(f.p_LC)},
                       {"pad_axis", VecJson(f.pad_axis_L)},
                       {"pad_half_angle_deg", f.pad_half_angle * 180.0 / std::numbers::pi},
                       {"dof", f.dofs.size()},
                       {"joints", dofs},
                       {"method", std::string(hands::GraspMethodName(f.method))},
                       {"method_reason", f.method_reason},
                       {"reach_dimension", f.reach_dimension},
                       {"closing", f.closing}});
  }
  j["fingers"] = fingers;
  nlohmann::json preshapes = nlohmann::json::array();
  for (const auto& p : model.preshapes())
    preshapes.push_back({{"name", p.name}, {"q", std::vector<double>(p.q.data(), p.q.data() + p.q.size())}});
  j["preshapes"] = preshapes;
  std::vector<double> q_open(model.q_open().data(), model.q_open().data() + model.q_open().size());
  j["q_open"] = q_open;
  return j;
}

namespace {

void HandInfo(const std::string& hand_arg, bool json) {
  const HandModel model = LoadHandArg(hand_arg);
  const nlohmann::json j = HandInfoJson(model);
  if (json) {
    PrintJson(j);
    return;
  }
  fmt::print("hand {} ({} dof, {} links, {} fingers)\n  sidecar {}\n  urdf    {}\n", model.name(), model.num_dofs(),
             model.links().size(), model.fingers().size(), model.sidecar_path().string(), model.urdf_path().string());
  fmt::print("  independent joints (q order):\n");
  for (int d = 0; d < model.num_dofs(); ++d) {
    const auto& joint = model.joints()[static_cast<std::size_t>(model.dof_joints()[static_cast<std::size_t>(d)])];
    fmt::print("    {:2d} {:<20} [{:8.4f}, {:8.4f}] effort {:g}\n", d, joint.name, joint.lower, joint.upper, joint.effort);
  }
  for (const auto& joint : model.joints()) {
    if (!joint.mimic_of.empty()) fmt::print("    mimic {} = {} * {} + {}\n", joint.name, joint.mimic_multiplier, joint.mimic_of, joint.mimic_offset);
  }
  fmt::print("  fingers:\n");
  for (const auto& f : model.fingers()) {
    fmt::print("    {:<8} tip {:<20} radius {:.4f} m, {} dof, method {} ({})\n", f.name,
               model.links()[static_cast<std::size_t>(f.tip_link)].name, f.radius, f.dofs.size(),
               hands::GraspMethodName(f.method), f.method_reason);
    if (f.method != hands::GraspMethod::kClose) continue;
    std::vector<std::string> closing;
    for (std::size_t k = 0; k < f.dofs.size(); ++k)
      closing.push_back(fmt::format(
          "{} {}", model.joints()[static_cast<std::size_t>(model.dof_joints()[static_cast<std::size_t>(f.dofs[k])])].name,
          f.closing[k] > 0 ? "closes +" : f.closing[k] < 0 ? "closes -" : "held"));
    fmt::print("             {}\n", fmt::join(closing, ", "));
  }
  if (model.has_closing_fingers()) {
    fmt::print("  preshapes (closing fingers start from these):\n");
    for (const auto& p : model.preshapes()) {
      std::vector<std::string> held;
      for (int d = 0; d < model.num_dofs(); ++d)
        if (p.q[d] != model.q_open()[d])
          held.push_back(fmt::format(
              "{} = {:.4f}", model.joints()[static_cast<std::size_t>(model.dof_joints()[static_cast<std::size_t>(d)])].name, p.q[d]));
      fmt::print("    {:<12} {}\n", p.name, held.empty() ? std::string("(the open configuration)") : fmt::format("{}", fmt::join(held, ", ")));
    }
  }
}

}  // namespace

nlohmann::json HandFkJson(const HandModel& model, const std::vector<double>& values, const std::string& what) {
  Eigen::VectorXd q = model.q_open();
  if (!values.empty()) {
    Require(static_cast<int>(values.size()) == model.num_dofs(), "{} has {} values; hand {} has {} independent joints (see hand info)",
            what, values.size(), model.name(), model.num_dofs());
    for (int i = 0; i < model.num_dofs(); ++i) {
      const auto& joint = model.joints()[static_cast<std::size_t>(model.dof_joints()[static_cast<std::size_t>(i)])];
      Require(values[static_cast<std::size_t>(i)] >= joint.lower && values[static_cast<std::size_t>(i)] <= joint.upper,
              "{}[{}] = {} for joint {}; need {}..{}", what, i, values[static_cast<std::size_t>(i)], joint.name, joint.lower, joint.upper);
      q[i] = values[static_cast<std::size_t>(i)];
    }
  }
  hands::HandData data;
  hands::ForwardKinematics(model, q, data);
  nlohmann::json links = nlohmann::json::object();
  for (std::size_t l = 0; l < model.links().size(); ++l) links[model.links()[l].name] = PoseJson(data.X_PL[l]);
  nlohmann::json fingers = nlohmann::json::object();
  for (const auto& f : model.fingers()) {
    hands::FingertipState state;
    hands::FingerJacobian J;
    hands::FingertipKinematics(f, hands::FingerJointValues(f, q), state, &J);
    nlohmann::json rows = nlohmann::json::array();
    for (int r = 0; r < 3; ++r) {
      std::vector<double> row(static_cast<std::size_t>(J.cols()));
      for (Eigen::Index c = 0; c < J.cols(); ++c) row[static_cast<std::size_t>(c)] = J(r, c);
      rows.push_back(row);
    }
    fingers[f.name] = {{"tip_center", VecJson(state.p_PC)}, {"pad_axis", VecJson(state.pad_axis_P)}, {"jacobian", rows},
                       {"mimic_within_limits", state.mimic_within_limits}};
  }
  std::vector<double> qv(q.data(), q.data() + q.size());
  return {{"hand", model.name()}, {"frame", model.links()[static_cast<std::size_t>(model.palm_link())].name},
          {"q", qv}, {"links", links}, {"fingers", fingers}};
}

namespace {

void HandFk(const std::string& hand_arg, const std::string& q_text, bool json) {
  const HandModel model = LoadHandArg(hand_arg);
  const nlohmann::json j = HandFkJson(model, q_text.empty() ? std::vector<double>{} : ParseNumberList(q_text, "--q"), "--q");
  if (json) {
    PrintJson(j);
    return;
  }
  fmt::print("hand {} at q = [{}] (palm frame, pose = x y z qw qx qy qz)\n", model.name(),
             fmt::join(j["q"].get<std::vector<double>>(), ", "));
  for (const auto& link : model.links()) {
    const auto& p = j["links"][link.name];
    fmt::print("  {:<22} {:9.5f} {:9.5f} {:9.5f}  {:7.4f} {:7.4f} {:7.4f} {:7.4f}\n", link.name, p[0].get<double>(),
               p[1].get<double>(), p[2].get<double>(), p[3].get<double>(), p[4].get<double>(), p[5].get<double>(), p[6].get<double>());
  }
  for (const auto& f : model.fingers()) {
    const auto& fj = j["fingers"][f.name];
    fmt::print("  finger {:<8} tip centre ({:.5f}, {:.5f}, {:.5f})\n", f.name, fj["tip_center"][0].get<double>(),
               fj["tip_center"][1].get<double>(), fj["tip_center"][2].get<double>());
  }
}

struct WorkspaceFlags {
  std::string hand;
  hands::WorkspaceParams params;
  bool json = false;
  bool rebuild = false;
  std::string cache_dir;
};

void Workspace(const WorkspaceFlags& flags) {
  const HandModel model = LoadHandArg(flags.hand);
  hands::Validate(flags.params);
  const auto dir = flags.cache_dir.empty() ? CacheDir() : std::filesystem::path(flags.cache_dir);
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  const auto start = std::chrono::steady_clock::now();
  const auto cached = hands::LoadOrBuildWorkspace(model, flags.params, dir, flags.rebuild);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const auto& ws = cached.workspace;
  for (const auto& warning : hands::ConvergenceWarnings(model, ws)) fmt::print(stderr, "graspmap: warning: {}\n", warning);
  const char* outcome = cached.outcome == hands::CacheOutcome::kHit            ? "hit"
                        : cached.outcome == hands::CacheOutcome::kRebuiltStale ? "rebuilt (stale)"
                        : cached.outcome == hands::CacheOutcome::kRebuiltUntrusted
                            ? "rebuilt (the cache file was another user's or writable by others)"
                            : "built";
  nlohmann::json fingers = nlohmann::json::array();
  for (std::size_t i = 0; i < ws.fingers.size(); ++i) {
    const auto& f = ws.fingers[i];
    std::size_t multi = 0;
    for (int c = 0; c < f.num_reachable(); ++c) multi += f.NumPoses(c) > 1 ? 1 : 0;
    fingers.push_back({{"name", model.fingers()[i].name},
                       {"reachable_voxels", f.num_reachable()},
                       {"grid_voxels", f.num_grid_voxels()},
                       {"grid_dims", {f.dims().x(), f.dims().y(), f.dims().z()}},
                       {"poses", f.num_poses()},
                       {"voxels_with_several_poses", multi},
                       {"samples", f.samples},
                       {"rounds", f.rounds},
                       {"refine_rounds", f.refine_rounds},
                       {"refine_samples", f.refine_samples},
                       {"last_round_growth", f.last_round_growth},
                       {"converged", f.converged},
                       {"bytes", f.bytes() + ws.tip_fields[i].bytes()}});
  }
  nlohmann::json j{{"hand", model.name()}, {"resolution", ws.params.resolution}, {"cache", outcome},
                   {"cache_file", cached.file.string()}, {"fingers", fingers}, {"bytes", ws.bytes()},
                   {"build_seconds", ws.build_seconds}, {"seconds", seconds}};
  if (flags.json) {
    PrintJson(j);
    return;
  }
  fmt::print("workspace of {} at {} m: cache {} ({})\n", model.name(), ws.params.resolution, outcome, cached.file.string());
  for (const auto& f : fingers) {
    fmt::print("  {:<8} {:>8} reachable of {:>9} grid voxels, {:>8} poses, {:>9} samples, {:.1f} MB, {}\n",
               f["name"].get<std::string>(), f["reachable_voxels"].get<int>(), f["grid_voxels"].get<std::int64_t>(),
               f["poses"].get<std::size_t>(), f["samples"].get<std::uint64_t>(), f["bytes"].get<std::size_t>() / 1e6,
               ws.params.fixed_samples > 0 ? std::string("fixed sample count")
               : f["converged"].get<bool>() ? std::string("converged")
                                            : fmt::format("NOT converged (the last round added {:.3g} % of the voxels)",
                                                          100.0 * f["last_round_growth"].get<double>()));
  }
  fmt::print("  total {:.1f} MB; built in {:.2f} s; this run {:.2f} s\n", ws.bytes() / 1e6, ws.build_seconds, seconds);
}

}  // namespace

void RegisterHandCommands(CLI::App& app) {
  auto* hand = app.add_subcommand("hand", "Inspect hand models (URDF + sidecar)");
  hand->require_subcommand(1);

  auto* info = hand->add_subcommand("info", "Fingers, joints, DoF, limits and tip radii");
  auto hand_arg = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  info->add_option("HAND", *hand_arg, "Bundled hand name or sidecar path")->required();
  info->add_flag("--json", *json, "Print JSON");
  info->callback([hand_arg, json] { HandInfo(*hand_arg, *json); });

  RegisterHandInitCommands(hand);

  auto* fk = hand->add_subcommand("fk", "Forward kinematics: link poses, tip centres, pad axes, Jacobians");
  auto fk_hand = std::make_shared<std::string>();
  auto fk_q = std::make_shared<std::string>();
  auto fk_json = std::make_shared<bool>(false);
  fk->add_option("HAND", *fk_hand, "Bundled hand name or sidecar path")->required();
  fk->add_option("--q", *fk_q, "Independent joint values v1,v2,... in URDF order (default: open configuration)");
  fk->add_flag("--json", *fk_json, "Print JSON");
  fk->callback([fk_hand, fk_q, fk_json] { HandFk(*fk_hand, *fk_q, *fk_json); });

  auto* ws = app.add_subcommand("workspace", "Build (or load from cache) the finger workspaces of a hand");
  auto flags = std::make_shared<WorkspaceFlags>();
  ws->add_option("HAND", flags->hand, "Bundled hand name or sidecar path")->required();
  ws->add_option("--resolution", flags->params.resolution, "Voxel edge in m")->capture_default_str();
  ws->add_option("--max-poses", flags->params.max_poses_per_voxel, "Distinct pad axes kept per voxel")->capture_default_str();
  ws->add_option("--samples", flags->params.fixed_samples, "Exact joint-space samples per finger (default: adaptive until converged)");
  ws->add_option("--max-samples", flags->params.max_samples, "Cap of the adaptive R-sequence samples per finger (<= 2^31)")
      ->capture_default_str();
  ws->add_option("--refine-rounds", flags->params.max_refine_rounds, "Cap of the boundary refinement rounds after the sample cap")
      ->capture_default_str();
  ws->add_option("--cache-dir", flags->cache_dir, "Cache directory (default: $GRASPMAP_CACHE_DIR or ~/.cache/graspmap)");
  ws->add_flag("--rebuild", flags->rebuild, "Ignore and overwrite the cached workspace");
  ws->add_flag("--json", flags->json, "Print JSON");
  ws->callback([flags] { Workspace(*flags); });
}

}  // namespace graspmap::cli
