// graspmap hand init | hand check: a sidecar from a URDF, and the checks of a sidecar
// (hands/README.md, "A new hand").
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "cli/commands.h"
#include "graspmap/core/error.h"
#include "graspmap/hands/hand_init.h"
#include "graspmap/hands/kinematics.h"
#include "graspmap/pipeline/finger_collision.h"

namespace graspmap::cli {

namespace {

nlohmann::json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

constexpr double kMm = 1e3;

}  // namespace

HandCheck CheckHand(const hands::HandModel& model) {
  HandCheck out;
  const double tolerance = pipeline::FingerColliderParams{}.tolerance;
  // A gap this wide between the sphere and the link puts planned contacts off the link
  // (the fingertip does not touch where the map says).
  constexpr double kGapWarning = 2e-3;  // m, median over the pad core (the bundled meshes: 0-1.4 mm)
  // Fingertip force per unit effort beyond this is not a finger's (placeholder efforts).
  constexpr double kMaxTipForce = 200.0;  // N
  nlohmann::json fingers = nlohmann::json::array();
  hands::HandData data;
  hands::ForwardKinematics(model, model.q_open(), data);
  for (const auto& f : model.fingers()) {
    const auto& tip = model.links()[static_cast<std::size_t>(f.tip_link)];
    nlohmann::json j{{"name", f.name},
                     {"tip_link", tip.name},
                     {"method", std::string(hands::GraspMethodName(f.method))},
                     {"method_reason", f.method_reason},
                     {"reach_dimension", f.reach_dimension}};
    const hands::ContactGeometryCheck c = hands::CheckContactGeometry(model, f);
    j["tip_has_geometry"] = c.has_geometry;
    if (f.method == hands::GraspMethod::kClose) {
      j["contact_geometry"] = "not used: the finger closes onto its links";
    } else if (!c.has_geometry) {
      out.warnings.push_back(fmt::format("finger {}: tip link {} has no collision geometry: the planner's fingertip sphere is the "
                                         "only contact model and nothing checks it against the link; add the link's collision "
                                         "geometry to the URDF", f.name, tip.name));
    } else {
      j["reach_beyond_mm"] = c.reach_beyond * kMm;
      j["gap_median_mm"] = c.gap_median * kMm;
      j["gap_max_mm"] = c.gap_max * kMm;
      const hands::SphereFit fit = hands::FitFingertipSphere(tip, f.pad_axis_L, f.pad_half_angle, f.p_LC);
      const std::string fix = fmt::format("sphere_center = [{:.5f}, {:.5f}, {:.5f}], sphere_radius = {:.5f} fits the link over this "
                                          "pad (or run graspmap hand init on the URDF)", fit.p_LC.x(), fit.p_LC.y(), fit.p_LC.z(),
                                          fit.radius);
      if (c.reach_beyond > tolerance) {
        out.warnings.push_back(fmt::format(
            "finger {}: tip link {} reaches {:.2f} mm beyond the fingertip sphere on the pad (tolerance {:.2f} mm): goals that "
            "touch there fail as goal_collision; {}", f.name, tip.name, c.reach_beyond * kMm, tolerance * kMm, fix));
      } else if (c.gap_median > kGapWarning) {
        out.warnings.push_back(fmt::format(
            "finger {}: the fingertip sphere lies {:.2f} mm (median; up to {:.2f}) off tip link {} on the pad: planned contacts are "
            "off the link, so the real finger does not touch where the map says; {}", f.name, c.gap_median * kMm,
            c.gap_max * kMm, tip.name, fix));
      }
    }
    // Efforts: the force the finger's joints give at the open tip centre (lever arm).
    nlohmann::json joints = nlohmann::json::array();
    const Eigen::Vector3d tip_P = data.X_PL[static_cast<std::size_t>(f.tip_link)] * f.p_LC;
    for (const int d : f.dofs) {
      const auto& joint = model.joints()[static_cast<std::size_t>(model.dof_joints()[static_cast<std::size_t>(d)])];
      nlohmann::json jj{{"name", joint.name}, {"lower", joint.lower}, {"upper", joint.upper}, {"effort", joint.effort}};
      if (joint.upper - joint.lower < 1e-9)
        out.warnings.push_back(fmt::format("joint {} (finger {}): limits [{}, {}] leave it no motion", joint.name, f.name, joint.lower,
                                           joint.upper));
      if (joint.type == hands::JointType::kRevolute || joint.type == hands::JointType::kContinuous) {
        const Eigen::Isometry3d X_PJ = data.X_PL[static_cast<std::size_t>(joint.parent_link)] * joint.X_PJ;
        const Eigen::Vector3d axis = X_PJ.linear() * joint.axis_J;
        const Eigen::Vector3d r = tip_P - X_PJ.translation();
        const double lever = (r - r.dot(axis) * axis).norm();
        if (lever > 1e-3) {
          const double force = joint.effort / lever;
          jj["tip_force_N"] = force;
          if (force > kMaxTipForce)
            out.warnings.push_back(fmt::format("joint {} (finger {}): effort {} Nm gives {:.0f} N at the fingertip ({:.0f} mm lever); "
                                               "a finger gives 5-50 N: the map's weights scale with it. Check [torque_limits]",
                                               joint.name, f.name, joint.effort, force, lever * kMm));
        }
      }
      joints.push_back(jj);
    }
    j["joints"] = joints;
    fingers.push_back(j);
  }
  for (const auto& w : model.warnings()) out.warnings.push_back(w);
  out.json = {{"hand", model.name()}, {"sidecar", model.sidecar_path().string()}, {"fingers", fingers}, {"warnings", out.warnings}};
  return out;
}

namespace {

struct InitFlags {
  std::string urdf, palm, out, name;
  std::vector<std::string> package_paths;
  double effort = hands::SidecarDraftOptions{}.default_effort;
  bool json = false, force = false;
};

void HandInit(const InitFlags& flags) {
  const auto start = std::chrono::steady_clock::now();
  std::filesystem::path out = flags.out;
  if (out.empty()) out = std::filesystem::path(flags.urdf).replace_extension(".toml");
  std::error_code ec;
  Require(flags.force || !std::filesystem::exists(out, ec), "{}: exists; pass --force to replace it (or -o another file)", out.string());
  hands::SidecarDraftOptions o;
  o.palm_link = flags.palm;
  o.name = flags.name;
  o.default_effort = flags.effort;
  for (const auto& p : flags.package_paths) o.package_paths.emplace_back(p);
  const hands::SidecarDraft d = hands::DraftSidecar(flags.urdf, out, o);
  // Atomically: a temporary beside it, then rename (an existing file is replaced whole or kept).
  const auto tmp = std::filesystem::path(out.string() + ".tmp");
  {
    std::ofstream f(tmp);
    Require(static_cast<bool>(f), "{}: cannot write", tmp.string());
    f << d.text;
    f.close();
    Require(static_cast<bool>(f), "{}: write failed", tmp.string());
  }
  std::filesystem::rename(tmp, out, ec);
  Require(!ec, "{}: cannot rename to {}: {}", tmp.string(), out.string(), ec.message());
  const hands::HandModel model = hands::LoadHand(out);
  const HandCheck check = CheckHand(model);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (flags.json) {
    nlohmann::json fingers = nlohmann::json::array();
    for (const auto& f : d.fingers)
      fingers.push_back({{"name", f.name}, {"tip_link", f.tip_link}, {"joints", f.joints}, {"sphere_center", Vec(f.p_LC)},
                         {"sphere_radius", f.radius}, {"pad_axis", Vec(f.pad_axis_L)}, {"fitted", f.fitted}, {"method", f.method},
                         {"reach_beyond_mm", f.check.reach_beyond * kMm}, {"gap_median_mm", f.check.gap_median * kMm}});
    PrintJson({{"sidecar", out.string()}, {"name", d.name}, {"palm_link", d.palm_link}, {"palm_guessed", d.palm_guessed},
               {"wrist_joints", d.wrist_joints}, {"approach_axis", Vec(d.approach_axis_P)}, {"zero_effort_joints", d.zero_effort},
               {"fingers", fingers}, {"notes", d.notes}, {"warnings", check.warnings}, {"seconds", seconds}});
    return;
  }
  fmt::print("wrote {} (hand {}, palm {}{}, {} fingers) in {:.1f} s\n", out.string(), d.name, d.palm_link,
             d.wrist_joints.empty() ? std::string() : fmt::format("; wrist joints {} excluded", fmt::join(d.wrist_joints, ", ")),
             d.fingers.size(), seconds);
  for (const auto& f : d.fingers) {
    if (f.method == "close")
      fmt::print("  {:<20} {} joints, method close (closes onto its links; the sphere is not used)\n", f.name, f.joints.size());
    else
      fmt::print("  {:<20} {} joints, method {}, sphere r {:.1f} mm, {:.2f} mm off the link (median, {:.2f} max)\n", f.name,
                 f.joints.size(), f.method, f.radius * kMm, f.check.gap_median * kMm, f.check.gap_max * kMm);
  }
  for (const auto& n : d.notes) fmt::print("  note: {}\n", n);
  for (const auto& w : check.warnings) fmt::print(stderr, "graspmap: warning: {}\n", w);
  fmt::print("next: graspmap hand check {}, then graspmap build --hand {} --object OBJECT\n", out.string(), out.string());
}

void HandCheckCommand(const std::string& hand, bool json) {
  const auto start = std::chrono::steady_clock::now();
  const hands::HandModel model = hands::LoadHand(hands::ResolveHandPath(hand));
  HandCheck check = CheckHand(model);
  check.json["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (json) {
    PrintJson(check.json);
    return;
  }
  fmt::print("hand {} ({})\n", model.name(), model.sidecar_path().string());
  for (const auto& f : check.json["fingers"]) {
    std::string geometry;
    if (f.contains("reach_beyond_mm"))
      geometry = fmt::format("link reaches {:.2f} mm beyond the sphere, sphere {:.2f} mm off the link (median)",
                             std::max(0.0, f["reach_beyond_mm"].get<double>()), f["gap_median_mm"].get<double>());
    else if (f.contains("contact_geometry"))
      geometry = f["contact_geometry"].get<std::string>();
    fmt::print("  {:<12} method {} ({}); {}\n", f["name"].get<std::string>(), f["method"].get<std::string>(),
               f["method_reason"].get<std::string>(), geometry);
  }
  if (check.warnings.empty()) fmt::print("  no warnings\n");
  for (const auto& w : check.warnings) fmt::print(stderr, "graspmap: warning: {}\n", w);
}

}  // namespace

void RegisterHandInitCommands(CLI::App* hand) {
  auto* init = hand->add_subcommand("init", "Write a sidecar for a URDF: fingers, tip links, fitted fingertip spheres, pad axes");
  auto f = std::make_shared<InitFlags>();
  init->add_option("URDF", f->urdf, "The hand's URDF")->required();
  init->add_option("--palm", f->palm, "The palm link (default: where the movable chains branch)");
  init->add_option("-o,--output", f->out, "Sidecar to write (default: beside the URDF, .toml)");
  init->add_option("--name", f->name, "Hand name (default: the URDF's file name)");
  init->add_option("--default-effort", f->effort, "Nm (N) for joints whose URDF effort is <= 0")->capture_default_str();
  init->add_option("--package-path", f->package_paths, "A root for package:// mesh URIs (repeatable; written to package_path)");
  init->add_flag("--force", f->force, "Replace an existing sidecar");
  init->add_flag("--json", f->json, "Print what was chosen as JSON");
  init->callback([f] { HandInit(*f); });

  auto* check = hand->add_subcommand("check", "Check a sidecar: fingertip spheres against the links, methods, limits, efforts");
  auto hand_arg = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  check->add_option("HAND", *hand_arg, "Bundled hand name or sidecar path")->required();
  check->add_flag("--json", *json, "Print JSON");
  check->callback([hand_arg, json] { HandCheckCommand(*hand_arg, *json); });
}

}  // namespace graspmap::cli
