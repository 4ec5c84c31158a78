// graspmap verify: stored grasps simulated in MuJoCo (issue 20; pipeline/physics.h): does
// each hold its object for 2 s, and how much does it lift against the stored max_weight?
#include <algorithm>
#include <cmath>
#include <numeric>
#include <optional>
#include <numbers>
#include <random>

#include <fmt/format.h>

#include "commands.h"
#include "graspmap/core/atomic_file.h"
#include "graspmap/core/error.h"
#include "graspmap/core/splitmix.h"
#include "graspmap/hands/hand_model.h"
#include "graspmap/jobs/job.h"
#include "graspmap/pipeline/physics.h"
#include "graspmap/store/export.h"
#include "graspmap/store/map_file.h"

namespace graspmap::cli {
namespace {

using nlohmann::json;

struct VerifyFlags {
  std::string map, hand, object, csv, mjcf;
  std::vector<std::uint32_t> rows;  // these rows instead of a sample
  int samples = 200;
  pipeline::PhysicsParams physics;
  std::uint64_t seed = 1;
  std::optional<double> mu;  // default: the map's
  std::string pose_noise;    // "TRANS,ROT": m, degrees
  int trials = 5;
  bool json = false;
};

// Object pose error (issue 39, item 3): each trial places the object displaced by
// trans_m along a random direction and turned by rot_deg about a random axis, while the
// hand goes to the stored pose and closes to the stored goal (and on until it touches).
struct PoseNoise {
  double trans_m = 0.0, rot_deg = 0.0;
  int trials = 0;  // 0: off
  std::uint64_t seed = 1;
};

struct Row {
  std::uint32_t row = 0;
  double predicted_N = 0.0;
  bool liftable = false;
  pipeline::GraspSimResult sim;
  int noise_held = 0;  // trials held under pose noise
};

// The palm pose relative to an object displaced by E (a seeded error of trial t of
// row): E^-1 X_OP. Every trial's error is seeded by (seed, row, t) alone.
Eigen::Isometry3d NoisyPalmPose(const Eigen::Isometry3d& X_OP, const PoseNoise& noise, std::uint32_t row, int t) {
  std::uint64_t state = Mix64(noise.seed ^ Mix64((static_cast<std::uint64_t>(row) << 20) + static_cast<std::uint64_t>(t)));
  std::mt19937_64 rng(SplitMix64(state));
  std::normal_distribution<double> n01;
  auto direction = [&] {
    Eigen::Vector3d v(n01(rng), n01(rng), n01(rng));
    return v.norm() > 1e-12 ? Eigen::Vector3d(v.normalized()) : Eigen::Vector3d::UnitX();
  };
  Eigen::Isometry3d E = Eigen::Isometry3d::Identity();
  E.linear() = Eigen::AngleAxisd(noise.rot_deg * std::numbers::pi / 180.0, direction()).toRotationMatrix();
  E.translation() = noise.trans_m * direction();
  return E.inverse() * X_OP;
}

double Median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
}

// The rows: a seeded sample without replacement (all when there are fewer), or --rows.
std::vector<std::uint32_t> SampleRows(const VerifyFlags& f, const store::MapData& m) {
  std::vector<std::uint32_t> rows(m.num_poses());
  std::iota(rows.begin(), rows.end(), 0u);
  std::mt19937_64 rng(f.seed);
  const std::size_t n = std::min<std::size_t>(rows.size(), static_cast<std::size_t>(f.samples));
  for (std::size_t i = 0; i < n; ++i) std::swap(rows[i], rows[i + std::uniform_int_distribution<std::size_t>(0, rows.size() - 1 - i)(rng)]);
  rows.resize(n);
  std::sort(rows.begin(), rows.end());
  if (!f.rows.empty()) {
    for (const auto r : f.rows) Require(r < m.num_poses(), "--rows: row {} of {}; the map has rows 0..{}", r, f.map, m.num_poses() - 1);
    rows = f.rows;
  }
  return rows;
}

// The map's Alg. 6 parameters (its /hand group; the defaults for older maps).
void MapAlg6Params(const store::MapData& m, const Eigen::Vector3d& com_O, pipeline::GraspParams& grasp, pipeline::RayShootingParams& ray) {
  grasp.mu = m.attrs.mu;
  grasp.cone_edges = m.attrs.cone_edges;
  grasp.torque_reference_O = com_O;
  if (m.hand) {
    grasp.contact_model = pipeline::ParseContactModel(m.hand->contact_model);
    grasp.torsion_coefficient = m.hand->torsion_coefficient;
    grasp.torque_scale = m.hand->torque_scale;
    ray.rings = m.hand->ray_rings;
    ray.max_iterations = m.hand->ray_max_iterations;
    ray.tolerance = m.hand->ray_tolerance;
    ray.max_normal_force = m.hand->ray_max_normal_force;
  }
}

// Each row's stored grasp simulated: the palm at its pose, the fingers from open to q_goal.
std::vector<Row> SimulateRows(const store::MapData& m, const hands::HandModel& hand, pipeline::GraspSim& sim,
                              const std::vector<std::uint32_t>& rows, const pipeline::GraspParams& grasp,
                              const pipeline::RayShootingParams& ray, double weight_N, const PoseNoise& noise) {
  const Eigen::Vector3d g(m.attrs.gravity_O[0], m.attrs.gravity_O[1], m.attrs.gravity_O[2]);
  const auto Q = static_cast<std::size_t>(m.num_joints);
  // The map's /hand links as the hand's (contact_link, patch_link index them).
  std::vector<int> model_link;
  if (m.hand)
    for (const auto& name : m.hand->link_names) model_link.push_back(hand.FindLink(name));
  for (std::size_t i = 0; i < m.contact_link.size(); ++i)
    Require(m.contact_link[i] < 0 || (static_cast<std::size_t>(m.contact_link[i]) < model_link.size() &&
                                      model_link[static_cast<std::size_t>(m.contact_link[i])] >= 0),
            "/poses/contact_link value {} = {} names no link of hand {}; pass --hand with the hand the map was built with", i,
            m.contact_link[i], hand.name());
  std::vector<Row> out;
  for (const std::uint32_t row : rows) {
    Eigen::Isometry3d X_OP = Eigen::Isometry3d::Identity();
    const float* o = &m.orientations[4 * static_cast<std::size_t>(m.orientation[row])];
    X_OP.linear() = Eigen::Quaterniond(o[0], o[1], o[2], o[3]).normalized().toRotationMatrix();
    const auto c = m.grid().Center(m.voxel[row]);
    X_OP.translation() = Eigen::Vector3d(c[0], c[1], c[2]) +
                         Eigen::Vector3d(m.palm_offset[3 * row], m.palm_offset[3 * row + 1], m.palm_offset[3 * row + 2]);
    Eigen::VectorXd q(static_cast<Eigen::Index>(Q));
    for (std::size_t k = 0; k < Q; ++k) q[static_cast<Eigen::Index>(k)] = m.q_goal[row * Q + k];
    std::vector<pipeline::SimContact> contacts;
    const std::size_t F = hand.fingers().size();
    auto link = [&](std::int16_t tree_link) { return tree_link < 0 ? -1 : model_link[static_cast<std::size_t>(tree_link)]; };
    for (std::size_t fi = 0; fi < F; ++fi)
      if (m.finger_mask[row] >> fi & 1u) {
        const float* cp = &m.contact_p[(row * F + fi) * 3];
        const float* cn = &m.contact_n[(row * F + fi) * 3];
        contacts.push_back({static_cast<int>(fi), Eigen::Vector3d(cp[0], cp[1], cp[2]), Eigen::Vector3d(cn[0], cn[1], cn[2]),
                            link(m.contact_link[row * F + fi])});
        // A closing finger's further contacts (its patch).
        for (int k = 0; k < store::kPatchContacts; ++k) {
          const std::size_t at = (row * F + fi) * store::kPatchContacts + static_cast<std::size_t>(k);
          if (m.patch_link[at] < 0) continue;
          const float* pp = &m.patch_p[at * 3];
          const float* pn = &m.patch_n[at * 3];
          contacts.push_back({static_cast<int>(fi), Eigen::Vector3d(pp[0], pp[1], pp[2]), Eigen::Vector3d(pn[0], pn[1], pn[2]),
                              link(m.patch_link[at])});
        }
      }
    Row r;
    r.row = row;
    r.predicted_N = m.max_weight[row];
    // The map's promise: safe_weight (Alg. 6 at mu / friction_safety); max_weight in maps
    // before schema 6. The load test still compares with max_weight, Alg. 6 at mu.
    r.liftable = m.liftable_weight(row) >= weight_N;
    // The fingers start from the pose's preshape (the open hand for icr hands).
    r.sim = sim.Run(X_OP, hand.preshapes()[m.preshape[row]].q, q, contacts, grasp, ray, g, r.predicted_N);
    for (int t = 0; t < noise.trials; ++t)
      r.noise_held += sim.Run(NoisyPalmPose(X_OP, noise, row, t), hand.preshapes()[m.preshape[row]].q, q, contacts, grasp, ray, g,
                              r.predicted_N)
                          .outcome == pipeline::SimOutcome::kHeld;
    out.push_back(r);
  }
  return out;
}

// The liftable grasps by quartile of epsilon (the map's quality): barely force-closure
// grasps are the ones physics drops.
void EpsilonQuartiles(const store::MapData& m, const std::vector<Row>& out, json& quartiles, std::string& quartile_text) {
  std::vector<const Row*> by_eps;
  for (const auto& r : out)
    if (r.liftable) by_eps.push_back(&r);
  std::sort(by_eps.begin(), by_eps.end(), [&](const Row* a, const Row* b) { return m.epsilon[a->row] < m.epsilon[b->row]; });
  for (std::size_t q = 0; q < 4 && !by_eps.empty(); ++q) {
    const std::size_t b = q * by_eps.size() / 4, e = (q + 1) * by_eps.size() / 4;
    if (b == e) continue;
    int h = 0;
    for (std::size_t i = b; i < e; ++i) h += by_eps[i]->sim.outcome == pipeline::SimOutcome::kHeld;
    const double lo = m.epsilon[by_eps[b]->row], hi = m.epsilon[by_eps[e - 1]->row];
    quartiles.push_back({{"epsilon_min", lo}, {"epsilon_max", hi}, {"grasps", e - b}, {"held", h}});
    quartile_text += fmt::format("{}{:.4f}-{:.4f}: {} of {}", quartile_text.empty() ? "" : "; ", lo, hi, h, e - b);
  }
}

void WriteCsv(const std::string& path, const store::MapData& m, const std::vector<Row>& out) {
  std::string csv = "row,voxel,orientation,predicted_N,liftable,outcome,close_translation_m,translation_m,rotation_deg,contacts,"
                    "load_N,load_capped,load_ratio,seconds,safe_weight_N,contact_search_m,noise_held\n";
  for (const auto& r : out)
    csv += fmt::format("{},{},{},{:.6g},{},{},{:.6g},{:.6g},{:.6g},{},{:.6g},{},{:.6g},{:.6g},{:.6g},{:.6g},{}\n", r.row, m.voxel[r.row],
                       m.orientation[r.row], r.predicted_N, r.liftable ? 1 : 0, pipeline::ToString(r.sim.outcome),
                       r.sim.close_translation, r.sim.translation, r.sim.rotation_deg, r.sim.contacts, r.sim.load_N,
                       r.sim.load_capped ? 1 : 0, r.predicted_N > 0.0 ? r.sim.load_N / r.predicted_N : std::nan(""), r.sim.seconds,
                       m.has_safe_weight() ? static_cast<double>(m.safe_weight[r.row]) : std::nan(""), r.sim.contact_search, r.noise_held);
  WriteFileAtomically(path, csv);
}

void Verify(const VerifyFlags& f) {
  Require(f.samples >= 1 && f.samples <= 1000000, "--samples = {}; need 1..1000000", f.samples);
  const store::MapData m = store::ReadMap(f.map);
  Require(m.num_poses() > 0, "{}: no valid poses to verify", f.map);
  const hands::HandModel hand = hands::LoadHand(hands::ResolveHandPath(MapHandSpec(m, f.map, f.hand)));
  std::vector<std::string> dofs;
  for (const int j : hand.dof_joints()) dofs.push_back(hand.joints()[static_cast<std::size_t>(j)].name);
  Require(dofs == m.attrs.joint_names, "{}: hand {} has joints [{}], the map [{}]; pass --hand with the hand it was built with",
          f.map, hand.name(), fmt::join(dofs, ","), fmt::join(m.attrs.joint_names, ","));
  if (m.hand) {
    std::vector<std::string> names;
    for (const auto& p : hand.preshapes()) names.push_back(p.name);
    Require(names == m.hand->preshape_names, "{}: hand {} has preshapes [{}], the map [{}]; pass --hand with the hand it was "
            "built with", f.map, hand.name(), fmt::join(names, ","), fmt::join(m.hand->preshape_names, ","));
  }
  // The object as the map had it: its mass, CM and gravity.
  const std::string spec = MapObjectSpec(m, f.object);
  objects::ObjectParams op;
  op.mass = m.attrs.object_mass;
  op.com_O = Eigen::Vector3d(m.attrs.com_O[0], m.attrs.com_O[1], m.attrs.com_O[2]);
  op.gravity_O = Eigen::Vector3d(m.attrs.gravity_O[0], m.attrs.gravity_O[1], m.attrs.gravity_O[2]);
  objects::ObjectModel object;
  try {
    object = objects::LoadObject(objects::ParseObjectSpec(spec), op);
  } catch (const Error& e) {
    Fail("{}: cannot load its object \"{}\" ({}); pass --object with the object spec it was built with", f.map, spec, e.what());
  }
  std::vector<std::string> notes;
  if (jobs::HandSha256(hand) != m.attrs.hand_sha256)
    notes.push_back(fmt::format("hand {} differs from the files the map was built with (hand_sha256)", hand.name()));
  if (jobs::ObjectSha256(object, spec) != m.attrs.object_sha256)
    notes.push_back(fmt::format("object {} differs from the one the map was built with (object_sha256)", spec));
  // What the map promises as liftable, named once for the summary, the text and the JSON.
  const std::string promise =
      m.has_safe_weight() ? fmt::format("safe_weight, mu / {}", m.attrs.friction_safety) : std::string("max_weight");
  if (!m.has_safe_weight())
    notes.push_back("the map has no safe_weight (schema < 6): liftable means max_weight >= the object's weight, at the "
                    "friction's edge; rebuild it for a friction margin");
  if (!f.physics.joint_limits)
    notes.push_back("--no-joint-limits: a diagnostic model without joint limits, not the protocol (docs/RESULTS.md)");
  pipeline::PhysicsParams pp = f.physics;
  Require(!f.mu || (std::isfinite(*f.mu) && *f.mu >= 0.0 && *f.mu <= 10.0), "--mu = {}; need 0..10 (or leave it out for the map's {})",
          f.mu.value_or(0.0), m.attrs.mu);
  pp.mu = f.mu.value_or(m.attrs.mu);
  const double hull_excess = pipeline::HullExcess(object);
  const std::vector<std::uint32_t> rows = SampleRows(f, m);
  pipeline::GraspSim sim(hand, object, pp);
  if (!f.mjcf.empty()) WriteFileAtomically(f.mjcf, sim.mjcf());
  pipeline::GraspParams grasp;
  pipeline::RayShootingParams ray;
  MapAlg6Params(m, op.com_O.value(), grasp, ray);
  const double weight_N = object.mass().mass * pp.gravity;
  PoseNoise noise;
  if (!f.pose_noise.empty()) {
    const auto v = ParseNumberList(f.pose_noise, "--pose-noise");
    Require(v.size() == 2 && std::isfinite(v[0]) && std::isfinite(v[1]) && v[0] >= 0.0 && v[0] <= 0.05 && v[1] >= 0.0 && v[1] <= 45.0,
            "--pose-noise = {}; need TRANS,ROT with 0 <= TRANS <= 0.05 m and 0 <= ROT <= 45 degrees", f.pose_noise);
    Require(f.trials >= 1 && f.trials <= 100, "--trials = {}; need 1..100", f.trials);
    noise = {v[0], v[1], f.trials, f.seed};
  }
  const std::vector<Row> out = SimulateRows(m, hand, sim, rows, grasp, ray, weight_N, noise);
  // The summary: success overall and by the map's liftable flag, the confusion matrix,
  // the simulated load over the prediction.
  int held = 0, held_liftable = 0, liftable = 0, held_not = 0, unstable = 0;
  std::vector<double> ratio, seconds, searched;
  std::vector<std::uint32_t> failing;
  for (const auto& r : out) {
    const bool h = r.sim.outcome == pipeline::SimOutcome::kHeld;
    held += h;
    liftable += r.liftable;
    held_liftable += h && r.liftable;
    held_not += h && !r.liftable;
    unstable += r.sim.outcome == pipeline::SimOutcome::kUnstable;
    if (h && r.predicted_N > 0.0) ratio.push_back(r.sim.load_N / r.predicted_N);
    if (!h && r.liftable) failing.push_back(r.row);
    seconds.push_back(r.sim.seconds);
    if (r.sim.contact_search > 0.0) searched.push_back(r.sim.contact_search);
  }
  const int total = static_cast<int>(out.size());
  const int not_liftable = total - liftable;
  // Under pose noise: the liftable grasps' trials held, overall and per grasp.
  int noise_trials = 0, noise_held = 0;
  std::vector<double> noise_share;
  for (const auto& r : out)
    if (r.liftable && noise.trials > 0) {
      noise_trials += noise.trials;
      noise_held += r.noise_held;
      noise_share.push_back(static_cast<double>(r.noise_held) / noise.trials);
    }
  json quartiles = json::array();
  std::string quartile_text;
  EpsilonQuartiles(m, out, quartiles, quartile_text);
  if (!f.csv.empty()) WriteCsv(f.csv, m, out);
  const json summary = {
      {"map", f.map},
      {"hand", hand.name()},
      {"object", object.name()},
      {"object_weight_N", weight_N},
      {"map_mu", m.attrs.mu},
      {"simulated_mu", pp.mu},
      {"joint_limits", pp.joint_limits},
      {"servo_damping_ratio", pp.servo_damping_ratio},
      {"press_with_load", pp.press_with_load},
      {"contact_search", {{"limit_m", pp.contact_search}, {"grasps", searched.size()}, {"median_m", Median(searched)}}},
      {"liftable_by", m.has_safe_weight() ? "safe_weight" : "max_weight"},
      {"friction_safety", m.has_safe_weight() ? json(m.attrs.friction_safety) : json()},
      {"hull_excess", hull_excess},
      {"collision_shape", pipeline::Describe(sim.object_collision())},
      {"collision_pieces", sim.object_collision().pieces},
      {"collision_excess", sim.object_collision().excess},
      {"samples", total},
      {"seed", f.seed},
      {"held", held},
      {"held_share", static_cast<double>(held) / total},
      {"liftable", liftable},
      {"held_share_liftable", liftable ? static_cast<double>(held_liftable) / liftable : std::nan("")},
      {"held_share_not_liftable", not_liftable ? static_cast<double>(held_not) / not_liftable : std::nan("")},
      {"confusion", {{"liftable_held", held_liftable}, {"liftable_dropped", liftable - held_liftable},
                     {"not_liftable_held", held_not}, {"not_liftable_dropped", not_liftable - held_not}}},
      {"unstable", unstable},
      {"liftable_by_epsilon_quartile", quartiles},
      {"load_ratio", {{"count", ratio.size()}, {"p10", Quantile(ratio, 0.1)}, {"median", Median(ratio)}, {"p90", Quantile(ratio, 0.9)}}},
      {"seconds_per_grasp", {{"median", Median(seconds)}, {"max", seconds.empty() ? 0.0 : *std::max_element(seconds.begin(), seconds.end())}}},
      {"failing_liftable_rows", failing},
      {"pose_noise", noise.trials == 0 ? json()
                                       : json{{"translation_m", noise.trans_m}, {"rotation_deg", noise.rot_deg}, {"trials", noise.trials},
                                              {"liftable_trials", noise_trials}, {"liftable_held", noise_held},
                                              {"held_share_liftable", noise_trials ? static_cast<double>(noise_held) / noise_trials : std::nan("")},
                                              {"per_grasp_share", {{"p10", Quantile(noise_share, 0.1)}, {"median", Median(noise_share)}}}}},
      {"notes", notes}};
  if (f.json) {
    PrintJson(summary);
    return;
  }
  fmt::print("graspmap verify {}: {} on {} ({:.3f} N), {} grasps simulated in MuJoCo (seed {}), mu {}{}\n", f.map, hand.name(),
             object.name(), weight_N, total, f.seed, pp.mu, pp.mu == m.attrs.mu ? std::string(" as planned") : fmt::format(" (planned at {})", m.attrs.mu));
  fmt::print("  object collides as {}: {:.1f} % of its volume outside it (its own hull: {:.1f} %)\n",
             sim.object_collision().primitive != objects::PrimitiveKind::kNone
                 ? "its exact " + pipeline::Describe(sim.object_collision())
             : sim.object_collision().pieces == 1 ? std::string("its mesh's convex hull")
                                                  : fmt::format("{} convex pieces", sim.object_collision().pieces),
             std::max(0.0, 100.0 * sim.object_collision().excess), std::max(0.0, 100.0 * hull_excess));
  for (const auto& note : notes) fmt::print("  note: {}\n", note);
  fmt::print("  held for {} s: {} of {} ({:.1f} %); the map says liftable ({}): {} of {} held; not liftable: {} of {} held\n",
             pp.hold_seconds, held, total, 100.0 * held / total, promise, held_liftable, liftable, held_not, not_liftable);
  if (!quartile_text.empty()) fmt::print("  liftable ones held, by epsilon quartile: {}\n", quartile_text);
  fmt::print("  simulated load / max_weight: median {:.2f} (p10 {:.2f}, p90 {:.2f}) over {} held grasps\n", Median(ratio),
             Quantile(ratio, 0.1), Quantile(ratio, 0.9), ratio.size());
  if (noise.trials > 0)
    fmt::print("  under pose noise ({} m, {} degrees, {} trials each): {} of {} liftable trials held ({:.1f} %); per grasp median {:.2f}, p10 {:.2f}\n",
               noise.trans_m, noise.rot_deg, noise.trials, noise_held, noise_trials, noise_trials ? 100.0 * noise_held / noise_trials : 0.0,
               Median(noise_share), Quantile(noise_share, 0.1));
  if (!searched.empty())
    fmt::print("  {} of {} grasps closed on past the plan to touch (median {:.2f} mm, limit {:.1f} mm)\n", searched.size(), total,
               1e3 * Median(searched), 1e3 * pp.contact_search);
  fmt::print("  {:.1f} ms per grasp (median); {} unstable\n", 1e3 * Median(seconds), unstable);
  if (!failing.empty())
    fmt::print("  liftable grasps that dropped (graspmap view {} --pose ROW): {}\n", f.map,
               fmt::join(failing.begin(), failing.begin() + static_cast<std::ptrdiff_t>(std::min<std::size_t>(failing.size(), 20)), " "));
}

}  // namespace

void RegisterVerifyCommand(CLI::App& app) {
  auto f = std::make_shared<VerifyFlags>();
  auto* cmd = app.add_subcommand("verify", "Simulate stored grasps in MuJoCo: held for 2 s? simulated load against max_weight");
  cmd->add_option("map", f->map, "Map file (.h5)")->required();
  cmd->add_option("--samples", f->samples, "Grasps to simulate (a seeded sample of the map's poses)")->capture_default_str();
  cmd->add_option("--seed", f->seed, "Seed of the sample")->capture_default_str();
  cmd->add_option("--hand", f->hand, "Hand sidecar or bundled name (default: the map's hand)");
  cmd->add_option("--object", f->object, "Object spec (default: the map's object name)");
  cmd->add_option("--rows", f->rows, "Simulate these pose rows instead of a sample")->delimiter(',');
  cmd->add_option("--csv", f->csv, "Write one row per simulated grasp to this CSV file");
  cmd->add_option("--mjcf", f->mjcf, "Write the generated MuJoCo model (palm at the object's origin; each grasp moves it) to this file");
  cmd->add_option("--squeeze", f->physics.squeeze, "Fingertip targets past the contact along the inward normal (m)")->capture_default_str();
  cmd->add_option("--press-weight", f->physics.press_weight_factor, "Internal forces' largest contact force at most this x the weight (0: off)")
      ->capture_default_str();
  cmd->add_flag("!--press-fixed", f->physics.press_with_load,
                "Diagnostic: the internal forces' cap stays at --press-weight x the weight under the load test (default: x the load)");
  cmd->add_option("--servo-damping-ratio", f->physics.servo_damping_ratio,
                  "Servo joint damping, as a fraction of critical for the servo's stiffness on the joint's armature")
      ->capture_default_str();
  cmd->add_option("--contact-search", f->physics.contact_search,
                  "A finger that touches nothing after closing goes on along its contact normal by at most this (m; 0: off)")
      ->capture_default_str();
  cmd->add_option("--press", f->physics.press_torque_fraction, "Internal grasp forces' largest joint torque, as a fraction of its limit")
      ->capture_default_str();
  cmd->add_option("--servo-deflection", f->physics.servo_deflection, "Deflection at which a servo reaches its torque limit (rad, m)")
      ->capture_default_str();
  cmd->add_option("--mu", f->mu,
                  "Friction in the simulation (default: the map's mu); e.g. a map planned at mu / 1.5 checked at mu");
  cmd->add_option("--timestep", f->physics.timestep, "Simulation time step (s)")->capture_default_str();
  cmd->add_option("--contact-time-constant", f->physics.contact_time_constant,
                  "Time constant of the contacts' spring-damper (s; at least 2 time steps)")
      ->capture_default_str();
  cmd->add_flag("!--no-feed-forward", f->physics.feed_forward,
                "Fingers only press and yield: no servo torques for the load from the map's Alg. 6 contact forces");
  cmd->add_flag("!--no-joint-limits", f->physics.joint_limits,
                "Diagnostic: no joint limits in the model, so that a finger at its limit holds only by its servo's torque, as Alg. 6 assumes");
  cmd->add_option("--pose-noise", f->pose_noise,
                  "TRANS,ROT: also simulate each grasp --trials times with the object displaced TRANS m and turned ROT degrees "
                  "(random directions, seeded), e.g. 0.005,5");
  cmd->add_option("--trials", f->trials, "Trials per grasp under --pose-noise")->capture_default_str();
  cmd->add_flag("--json", f->json, "Print JSON");
  cmd->callback([f] { Verify(*f); });
}

}  // namespace graspmap::cli
