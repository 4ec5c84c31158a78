// graspmap plan: the single-pose planner (thesis 3.5-3.6) for one hand pose.
#include <bit>
#include <chrono>
#include <cmath>
#include <optional>

#include <Eigen/Geometry>
#include <fmt/format.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/core/paths.h"
#include "graspmap/pipeline/planner.h"
#include "graspmap/pipeline/finger_collision.h"

namespace graspmap::cli {
using namespace graspmap::pipeline;
using nlohmann::json;

namespace {

struct PlanFlags {
  std::string hand;
  ObjectFlags object;
  std::string pose;
  double mu = GraspParams{}.mu;
  double friction_safety = PlannerParams{}.friction_safety;
  int cone_edges = GraspParams{}.cone_edges;
  double alpha = IcrParams{}.alpha;
  std::string inclusion{InclusionTestName(IcrParams{}.inclusion)};
  std::uint64_t plan_seed = 1;
  double resolution = hands::WorkspaceParams{}.resolution;
  std::string cache_dir;
  bool optimal = false;
  std::string init = "random";
  std::string fingers;  // comma-separated finger names; empty: all
  std::string preshape;  // name or index; empty: the first
  std::string map;       // with row: replay a map's pose (issue 42)
  std::optional<std::uint32_t> row;
};

// `plan --map FILE --row R` (issue 42: the default --plan-seed gave another grasp than the
// stored one): the map's hand and object (as built), the row's pose, preshape and seed,
// and the map's friction, cone edges, alpha, inclusion test, friction safety, object mass
// and gravity, unless given. Settings a map does not store (workspace resolution, shell
// spacing, closing parameters) stay the flags' (the defaults, as in a default build).
void ApplyMapRow(CLI::App& cmd, PlanFlags& f) {
  Require(f.row.has_value(), "--map {} needs --row R (a pose row of the map)", f.map);
  const store::MapData m = store::ReadMap(f.map);
  const std::uint32_t row = *f.row;
  Require(row < m.num_poses(), "--row = {}; map {} has pose rows 0..{}", row, f.map, static_cast<std::int64_t>(m.num_poses()) - 1);
  auto given = [&](const char* flag) { return cmd.count(flag) > 0; };
  if (!given("--hand")) f.hand = MapHandSpec(m, f.map, "");
  if (f.object.spec.empty()) f.object.spec = MapObjectSpec(m, "");
  if (f.object.mass.empty()) f.object.mass = fmt::format("{:.17g}", m.attrs.object_mass);
  if (f.object.gravity.empty())
    f.object.gravity = fmt::format("{:.17g},{:.17g},{:.17g}", m.attrs.gravity_O[0], m.attrs.gravity_O[1], m.attrs.gravity_O[2]);
  if (!given("--pose")) {
    const float* q = &m.orientations[4 * static_cast<std::size_t>(m.orientation[row])];
    const auto c = m.grid().Center(m.voxel[row]);
    f.pose = fmt::format("{:.17g} {:.17g} {:.17g} {:.9g} {:.9g} {:.9g} {:.9g}", c[0], c[1], c[2], q[0], q[1], q[2], q[3]);
  }
  if (!given("--plan-seed")) f.plan_seed = PlanSeedOfRow(m, row);
  if (!given("--preshape") && !m.preshape.empty()) f.preshape = std::to_string(m.preshape[row]);
  if (!given("--mu")) f.mu = m.attrs.mu;
  if (!given("--cone-edges")) f.cone_edges = m.attrs.cone_edges;
  if (!given("--alpha")) f.alpha = m.attrs.alpha;
  if (!given("--inclusion")) f.inclusion = m.attrs.inclusion;
  if (!given("--friction-safety") && m.has_safe_weight()) f.friction_safety = m.attrs.friction_safety;
}

json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

}  // namespace

std::uint32_t ParseFingerMask(const std::string& text, const hands::HandModel& hand, const std::string& what) {
  if (text.empty()) return kAllFingers;
  std::uint32_t mask = 0;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t end = std::min(text.find(',', start), text.size());
    const std::string name = text.substr(start, end - start);
    std::string known;
    int found = -1;
    for (std::size_t i = 0; i < hand.fingers().size(); ++i) {
      known += (i ? ", " : "") + hand.fingers()[i].name;
      if (hand.fingers()[i].name == name) found = static_cast<int>(i);
    }
    Require(found >= 0, "{} = {}: hand {} has no finger \"{}\" (it has {})", what, text, hand.name(), name, known);
    mask |= 1u << found;
    start = end + 1;
  }
  Require(std::popcount(mask) >= 2, "{} = {}: need at least 2 fingers", what, text);
  return mask;
}

int ParsePreshape(const std::string& text, const hands::HandModel& hand, const std::string& what) {
  if (text.empty()) return 0;
  std::vector<std::string> names;
  for (std::size_t i = 0; i < hand.preshapes().size(); ++i) {
    if (hand.preshapes()[i].name == text || std::to_string(i) == text) return static_cast<int>(i);
    names.push_back(hand.preshapes()[i].name);
  }
  Fail("{} = {}: hand {} has the preshapes {} (or their indices 0..{})", what, text, hand.name(), fmt::join(names, ", "),
       names.size() - 1);
}

// Where the last goal candidate was rejected (finger, link, depth), or null.
nlohmann::json GoalFailureWhere(const hands::HandModel& hand, const objects::ObjectModel& obj, const Eigen::Isometry3d& X_OP,
                                const PlanResult& res) {
  if (res.status != PlanStatus::kGoalCollision || res.goal_failure_finger < 0 || res.goal_failure_link < 0) return nullptr;
  const double depth = pipeline::LinkPenetration(hand, obj, X_OP, res.goal_failure_finger, res.goal_failure_q, res.goal_failure_link);
  return {{"finger", hand.fingers()[static_cast<std::size_t>(res.goal_failure_finger)].name},
          {"link", hand.links()[static_cast<std::size_t>(res.goal_failure_link)].name},
          {"depth_mm", 1e3 * depth}};
}

nlohmann::json PlanJson(const hands::HandModel& hand, const hands::HandWorkspace& ws, const objects::ObjectModel& obj,
                        const Eigen::Isometry3d& X_OP, const PlannerParams& params, std::uint64_t seed, PlanResult& res) {
  const auto t = std::chrono::steady_clock::now();
  // One pose: the direct test of every shell point costs far less than the culling tables.
  const ReachabilityIndex index = DirectReachabilityIndex(hand);
  const double index_ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  PlannerScratch scratch;
  PlanPose(hand, ws, obj, index, X_OP, params, seed, scratch, res);
  const auto& shell = obj.shell();
  json reachable = json::object();
  for (std::size_t i = 0; i < hand.fingers().size(); ++i) reachable[hand.fingers()[i].name] = res.reachable[i];
  json regions = json::object();
  for (std::size_t i = 0; i < res.icr.regions.size() && res.status == PlanStatus::kOk; ++i) {
    json pts = json::array();
    for (const int k : res.icr.regions[i]) {
      const auto kk = static_cast<std::size_t>(k);
      pts.push_back({{"index", k}, {"p", Vec(shell.p_O[kk])}, {"n", Vec(shell.n_O[kk])}, {"s", Vec(shell.s_O[kk])}});
    }
    regions[hand.fingers()[static_cast<std::size_t>(res.fingers[i])].name] = pts;
  }
  auto contacts_json = [&](std::span<const ClosingContact> contacts) {
    json out = json::array();
    for (const auto& c : contacts)
      out.push_back({{"link", hand.links()[static_cast<std::size_t>(c.link)].name}, {"p", Vec(c.p_O)}, {"n", Vec(c.n_O)}, {"gap", c.gap}});
    return out;
  };
  json goal = json::array();
  for (const auto& g : res.goal) {
    std::vector<double> q(g.q.data(), g.q.data() + g.q.size());
    json e{{"finger", hand.fingers()[static_cast<std::size_t>(g.finger)].name},
           {"method", std::string(hands::GraspMethodName(g.method))},
           {"index", g.point},
           {"p", Vec(g.p_O)},
           {"n", Vec(g.n_O)},
           {"q", q},
           {"tip_center", Vec(g.tip_center_O)},
           {"ik_error", g.ik_error},
           {"tip_collision", g.tip_collision}};
    if (g.method == hands::GraspMethod::kClose) e["contacts"] = contacts_json(g.contact_span());
    goal.push_back(e);
  }
  // How each finger went about its contact: aiming at reachable points (icr) or closing.
  json fingers = json::array();
  for (std::size_t i = 0; i < hand.fingers().size(); ++i) {
    const auto& finger = hand.fingers()[i];
    json e{{"finger", finger.name}, {"method", std::string(hands::GraspMethodName(finger.method))}, {"reason", finger.method_reason}};
    if (finger.method == hands::GraspMethod::kIcr) {
      e["reachable_points"] = res.reachable[i];
    } else if (i < res.closing.size()) {
      const auto& c = res.closing[i];
      e["closing"] = {{"status", std::string(ClosingStatusName(c.status))},
                      {"steps", c.steps},
                      {"q", std::vector<double>(c.q.data(), c.q.data() + c.q.size())},
                      {"contacts", contacts_json(c.contact_span())}};
    }
    fingers.push_back(e);
  }
  const bool ok = res.status == PlanStatus::kOk;
  const double weight_needed = obj.mass().mass * objects::kStandardGravity;
  json out{{"status", std::string(PlanStatusName(res.status))},
           {"hand", hand.name()},
           {"object", obj.name()},
           {"reachable", reachable},
           {"fingers", fingers},
           {"preshape", hand.preshapes()[static_cast<std::size_t>(params.preshape)].name},
           {"palm_shift", Vec(res.palm_shift_O)},
           {"epsilon", ok ? json(res.icr.epsilon) : json()},
           {"epsilon_min", ok ? json(res.icr.epsilon_min) : json()},
           {"regions", regions},
           {"goal", goal},
           {"goal_is_initial", res.goal_is_initial},
           {"goal_link_rejections", res.goal_rejections},
           {"goal_failure", res.status == PlanStatus::kGoalCollision ? json(std::string(FingerCollisionName(res.goal_failure))) : json()},
           {"goal_failure_where", GoalFailureWhere(hand, obj, X_OP, res)},
           {"max_weight_N",
            {{"torque_limited", ok ? json(res.weight_torque_limited) : json()},
             {"unit_normal_forces", ok ? json(res.weight_unit_normal) : json()},
             {"safe", ok ? json(res.weight_safe) : json()},
             {"optimal", ok && res.optimal_computed ? json(res.weight_optimal) : json()}}},
           {"object_weight_N", weight_needed},
           {"friction_safety", params.friction_safety},
           {"liftable", ok ? json(res.weight_safe >= weight_needed) : json()},
           {"suggestion", nullptr},
           {"suggestion_status", std::string(SuggestionStatusName(res.suggestion_status))},
           {"timing_ms",
            {{"collision", 1e3 * res.collision_seconds},
             {"reachability", 1e3 * res.reach_seconds},
             {"initial_grasp", 1e3 * res.init_seconds},
             {"ricr", 1e3 * res.icr_seconds},
             {"goal", 1e3 * res.goal_seconds},
             {"weight", 1e3 * res.weight_seconds}}},
           {"load_ms", {{"reachability_index", index_ms}}}};
  if (res.has_suggestion()) {
    const auto& sg = res.suggestion;
    json points = json::array();
    for (std::size_t i = 0; i < sg.points.size(); ++i) {
      if (sg.points[i] < 0) continue;  // finger not allowed by --fingers
      const auto k = static_cast<std::size_t>(sg.points[i]);
      points.push_back({{"finger", hand.fingers()[i].name},
                        {"index", sg.points[i]},
                        {"p", Vec(shell.p_O[k])},
                        {"n", Vec(shell.n_O[k])},
                        {"reachable", sg.reachable[i] != 0}});
    }
    out["suggestion"] = {{"points", points},
                         {"thumb", hand.fingers()[static_cast<std::size_t>(sg.thumb)].name},
                         {"thumb_arrow", {{"from", Vec(sg.thumb_from_O)}, {"to", Vec(sg.thumb_to_O)}}}};
  }
  if (ok && res.optimal_computed) {
    json contacts = json::array();
    for (std::size_t i = 0; i < res.optimal_points.size(); ++i) {
      const auto k = static_cast<std::size_t>(res.optimal_points[i]);
      contacts.push_back({{"finger", hand.fingers()[static_cast<std::size_t>(res.fingers[i])].name},
                          {"index", res.optimal_points[i]},
                          {"p", Vec(shell.p_O[k])},
                          {"n", Vec(shell.n_O[k])}});
    }
    out["optimal"] = contacts;
  }
  return out;
}

namespace {

void Plan(const PlanFlags& f) {
  const Eigen::Isometry3d X_OP = ParsePose(f.pose, "--pose");
  // Wall time of each loading step, reported with the planner's own steps.
  using Clock = std::chrono::steady_clock;
  auto since = [](Clock::time_point t) { return 1e3 * std::chrono::duration<double>(Clock::now() - t).count(); };
  auto t = Clock::now();
  const auto hand = hands::LoadHand(hands::ResolveHandPath(f.hand));
  const double hand_ms = since(t);
  t = Clock::now();
  const objects::ObjectModel obj = LoadFromFlags(f.object);
  const double object_ms = since(t);
  hands::WorkspaceParams wp;
  wp.resolution = f.resolution;
  const auto dir = f.cache_dir.empty() ? CacheDir() : std::filesystem::path(f.cache_dir);
  t = Clock::now();
  const auto cached = hands::LoadOrBuildWorkspace(hand, wp, dir);
  const auto& ws = cached.workspace;
  const double workspace_ms = since(t);
  for (const auto& warning : hand.warnings()) fmt::print(stderr, "graspmap: warning: {}\n", warning);
  for (const auto& warning : hands::ConvergenceWarnings(hand, ws)) fmt::print(stderr, "graspmap: warning: {}\n", warning);
  PlannerParams params;
  params.grasp.mu = f.mu;
  params.friction_safety = f.friction_safety;
  params.grasp.cone_edges = f.cone_edges;
  params.icr.alpha = f.alpha;
  params.icr.inclusion = ParseInclusionTest(f.inclusion, "flags (--inclusion)");
  params.gravity_O = obj.params().gravity_O;
  params.optimal = f.optimal;
  params.fingers = ParseFingerMask(f.fingers, hand, "--fingers");
  Require(f.init == "random" || f.init == "closest", "--init = {}; need random (Alg. 10) or closest (Alg. 3)", f.init);
  params.init = f.init == "closest" ? InitialGrasp::kClosest : InitialGrasp::kRandom;
  params.preshape = ParsePreshape(f.preshape, hand, "--preshape");
  Validate(params, "flags");
  PlanResult res;
  json out = PlanJson(hand, ws, obj, X_OP, params, f.plan_seed, res);
  out["load_ms"].update({{"hand", hand_ms},
                         {"object", object_ms},
                         {"workspace", workspace_ms},
                         {"workspace_cache", cached.outcome == hands::CacheOutcome::kHit ? "hit" : "built"}});
  const bool ok = res.status == PlanStatus::kOk;
  const double weight_needed = obj.mass().mass * objects::kStandardGravity;
  if (f.object.json) {
    PrintJson(out);
    return;
  }
  fmt::print("{} on {}: {}\n", hand.name(), obj.name(), PlanStatusName(res.status));
  if (res.status == PlanStatus::kGoalCollision) {
    const json where = GoalFailureWhere(hand, obj, X_OP, res);
    fmt::print("  no goal with clear links (last reason: {}{}; {} candidates passed over)\n", FingerCollisionName(res.goal_failure),
               where.is_null() ? std::string()
                               : fmt::format(": finger {}, link {}, at least {:.2f} mm inside the object", where["finger"].get<std::string>(),
                                             where["link"].get<std::string>(), where["depth_mm"].get<double>()),
               res.goal_rejections);
    if (!where.is_null() && res.goal_failure == FingerCollision::kTipInObject)
      fmt::print("  (a tip link may touch only inside its fingertip sphere + the contact tolerance: graspmap hand check {} "
                 "measures the sphere against the link)\n", hand.sidecar_path().string());
  }
  if (res.status == PlanStatus::kCollision) return;
  if (hand.has_closing_fingers())
    fmt::print("  preshape {}{}\n", hand.preshapes()[static_cast<std::size_t>(params.preshape)].name,
               res.palm_shift_O.isZero() ? std::string()
                                         : fmt::format("; the jaws centre the object: the palm moves {:.1f} mm",
                                                       1e3 * res.palm_shift_O.norm()));
  for (std::size_t i = 0; i < hand.fingers().size(); ++i) {
    const auto& finger = hand.fingers()[i];
    if (finger.method == hands::GraspMethod::kIcr) {
      fmt::print("  {} (icr): {} reachable points\n", finger.name, res.reachable[i]);
      continue;
    }
    if (i >= res.closing.size() || !(params.fingers >> i & 1u)) {
      fmt::print("  {} (close): not used\n", finger.name);
      continue;
    }
    const auto& c = res.closing[i];
    if (c.status == ClosingStatus::kContact) {
      std::vector<std::string> links;
      for (const auto& k : c.contact_span()) {
        const std::string& name = hand.links()[static_cast<std::size_t>(k.link)].name;
        if (std::find(links.begin(), links.end(), name) == links.end()) links.push_back(name);
      }
      fmt::print("  {} (close): touches with {} contact{} on {}\n", finger.name, c.num_contacts, c.num_contacts == 1 ? "" : "s",
                 fmt::join(links, ", "));
    } else {
      fmt::print("  {} (close): {}\n", finger.name,
                 c.status == ClosingStatus::kNoContact ? "closes to its limits without touching"
                                                       : "advancement ran out of steps before touching or its limits");
    }
  }
  if (res.has_suggestion()) {
    const auto& a = res.suggestion;
    fmt::print("  suggestion: a force-closure grasp {:.4f} m away for the thumb; move its tip from ({:.4f}, {:.4f}, {:.4f}) to ({:.4f}, {:.4f}, {:.4f})\n",
               (a.thumb_to_O - a.thumb_from_O).norm(), a.thumb_from_O.x(), a.thumb_from_O.y(), a.thumb_from_O.z(),
               a.thumb_to_O.x(), a.thumb_to_O.y(), a.thumb_to_O.z());
  } else if (res.suggestion_status == SuggestionStatus::kTooFewFingers) {
    fmt::print("  no suggestion: it needs 2 allowed fingers and a point shell\n");
  } else if (res.suggestion_status == SuggestionStatus::kNoForceClosure) {
    fmt::print("  no suggestion: no force-closure grasp in {} picks that move one contact at a time away from the points "
               "closest to the open fingertips (thesis 5.2.2)\n", res.suggestion.tries);
  }
  if (!ok) return;
  fmt::print("  epsilon {:.5g}, epsilon_min {:.5g}\n", res.icr.epsilon, res.icr.epsilon_min);
  for (std::size_t i = 0; i < res.goal.size(); ++i)
    if (res.goal[i].method == hands::GraspMethod::kIcr)
      fmt::print("  {}: region of {} points, goal point {} (IK error {:.2f} mm)\n",
                 hand.fingers()[static_cast<std::size_t>(res.goal[i].finger)].name, res.icr.regions[i].size(),
                 res.goal[i].point, 1e3 * res.goal[i].ik_error);
  fmt::print("  max weight {:.3f} N within the torque limits ({:.3f} with unit normal forces); the object weighs {:.3f} N\n",
             res.weight_torque_limited, res.weight_unit_normal, weight_needed);
  fmt::print("  safe weight {:.3f} N (friction mu / {}): {}\n", res.weight_safe, f.friction_safety,
             res.weight_safe >= weight_needed ? "liftable" : "not liftable");
  if (res.optimal_computed) fmt::print("  optimal contacts in the regions (Alg. 7): {:.3f} N\n", res.weight_optimal);
}

}  // namespace

void RegisterPlanCommand(CLI::App& app) {
  auto f = std::make_shared<PlanFlags>();
  auto* cmd = app.add_subcommand("plan", "Plan one hand pose: reachable ICRs, goal grasp and liftable weight (thesis 3.5-3.6)");
  cmd->add_option("--hand", f->hand, "Bundled hand name or sidecar path (required without --map)");
  AddObjectOptions(cmd, f->object, false);
  if (CLI::Option* object = cmd->get_option_no_throw("--object")) object->required(false);  // --map gives it
  cmd->add_option("--pose", f->pose, "Palm pose in the object frame: \"x y z qw qx qy qz\" or 16 numbers (4x4 row-major)");
  cmd->add_option("--map", f->map, "Replay pose row --row of this map: its hand, object, pose, preshape, seed and grasp "
                                   "parameters (flags given override them)");
  cmd->add_option("--row", f->row, "With --map: the pose row to replay");
  cmd->add_option("--mu", f->mu, "Friction coefficient")->capture_default_str();
  cmd->add_option("--cone-edges", f->cone_edges, "Edges of the linearised friction cone")->capture_default_str();
  cmd->add_option("--friction-safety", f->friction_safety, "The safe (liftable) weight is Alg. 6 at mu / this")
      ->capture_default_str();
  cmd->add_option("--alpha", f->alpha, "eps_min = alpha * eps")->capture_default_str();
  cmd->add_option("--inclusion", f->inclusion, "ICR inclusion test: search-zone, thesis or strict")->capture_default_str();
  cmd->add_option("--plan-seed", f->plan_seed, "Seed of the random initial grasp (Alg. 10)")->capture_default_str();
  cmd->add_option("--resolution", f->resolution, "Workspace voxel size (m)")->capture_default_str();
  cmd->add_option("--cache-dir", f->cache_dir, "Workspace cache directory");
  cmd->add_option("--init", f->init, "Initial grasp: random (Alg. 10) or closest (Alg. 3)")->capture_default_str();
  cmd->add_option("--fingers", f->fingers, "Fingers the grasp may use, comma-separated (default: all)");
  cmd->add_flag("--optimal", f->optimal, "Also search the regions for the contacts that hold the most (Alg. 7)");
  cmd->add_option("--preshape", f->preshape, "Preshape the closing fingers start from: a name (hand info lists them) or an index (default: the first)");
  cmd->add_flag("--json", f->object.json, "Print JSON");
  cmd->callback([f, cmd] {
    if (!f->map.empty()) ApplyMapRow(*cmd, *f);
    Require(!f->map.empty() || !f->row.has_value(), "--row needs --map FILE");
    Require(!f->hand.empty(), "graspmap plan: give --hand (or --map FILE --row R)");
    Require(!f->object.spec.empty(), "graspmap plan: give --object (or --map FILE --row R)");
    Require(!f->pose.empty(), "graspmap plan: give --pose \"x y z qw qx qy qz\" (or --map FILE --row R)");
    Plan(*f);
  });
}

}  // namespace graspmap::cli
