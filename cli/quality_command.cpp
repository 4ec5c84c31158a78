// graspmap quality --contacts FILE.json: force closure, epsilon, and the largest
// disturbance along a direction (Alg. 5, Alg. 6 and the exact LP) for a given grasp.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <optional>
#include <algorithm>

#include <fmt/format.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/pipeline/force_closure.h"
#include "graspmap/pipeline/hull.h"
#include "graspmap/pipeline/ray_shooting.h"
#include "graspmap/pipeline/ray_shooting_lp.h"

namespace graspmap::cli {
namespace {

using namespace graspmap::pipeline;
using nlohmann::json;

// Hand-typed unit vectors are rounded; accept |n| within this of 1 and renormalise.
constexpr double kUnitTolerance = 1e-4;
constexpr int kExactEdges = 64;

struct QualityFlags {
  std::string contacts;
  bool json = false;
};

struct QualityInput {
  GraspParams grasp;
  std::vector<Contact> contacts;
  std::vector<FingerContact> fingers;  // all contacts, when every one has a jacobian
  std::optional<Wrench> direction;
};

// Contacts files are small: a limit on size and nesting keeps hostile input from
// exhausting memory or the stack (dump() recurses), and echoed values are shortened.
constexpr std::size_t kMaxContactsBytes = std::size_t{16} << 20;
constexpr int kMaxJsonDepth = 32;

// A value for an error message: structures of more than a few items by their size,
// anything else as JSON cut to 80 characters.
std::string Shown(const json& j) {
  if (j.is_array() && j.size() > 8) return fmt::format("[array of {} items]", j.size());
  if (j.is_object() && j.size() > 8) return fmt::format("{{object of {} keys}}", j.size());
  std::string s = j.dump();
  if (s.size() > 80) s = s.substr(0, 77) + "...";
  return s;
}

double Number(const json& j, const std::string& where) {
  Require(j.is_number(), "{} = {}; need a number", where, Shown(j));
  const double v = j.get<double>();
  Require(std::isfinite(v), "{} = {}; need a finite number", where, Shown(j));
  return v;
}

template <int N>
Eigen::Matrix<double, N, 1> Vector(const json& j, const std::string& where) {
  Require(j.is_array() && j.size() == N, "{} = {}; need an array of {} numbers", where, Shown(j), N);
  Eigen::Matrix<double, N, 1> v;
  for (int i = 0; i < N; ++i) v(i) = Number(j[static_cast<std::size_t>(i)], fmt::format("{}[{}]", where, i));
  return v;
}

Eigen::Vector3d UnitVector(const json& j, const std::string& where) {
  const Eigen::Vector3d v = Vector<3>(j, where);
  Require(std::abs(v.norm() - 1.0) <= kUnitTolerance, "{} = {} has norm {:.6g}; need a unit vector", where, Shown(j),
          v.norm());
  return v.normalized();
}

QualityInput Parse(const json& j, const std::string& file) {
  Require(j.is_object(), "{}: the top level must be an object", file);
  QualityInput in;
  auto at = [&](const std::string& key) { return file + ": " + key; };
  for (const auto& [key, value] : j.items()) {
    static const std::vector<std::string> known = {"mu", "cone_edges", "contact_model", "torque_reference",
                                                   "torque_scale", "contacts", "direction", "torsion_coefficient"};
    Require(std::find(known.begin(), known.end(), key) != known.end(), "{}: unknown field \"{}\"", file, key);
    (void)value;
  }
  if (j.contains("mu")) in.grasp.mu = Number(j["mu"], at("mu"));
  if (j.contains("cone_edges")) {
    Require(j["cone_edges"].is_number_integer(), "{} = {}; need an integer", at("cone_edges"), Shown(j["cone_edges"]));
    // Range-checked before narrowing: 4294967302 must not become 6.
    const auto edges = j["cone_edges"].is_number_unsigned() ? static_cast<std::int64_t>(std::min<std::uint64_t>(
                                                                  j["cone_edges"].get<std::uint64_t>(), std::uint64_t{1} << 62))
                                                            : j["cone_edges"].get<std::int64_t>();
    Require(edges >= 3 && edges <= kMaxConeEdges, "cone_edges = {} in {}; need 3..{}", edges, file, kMaxConeEdges);
    in.grasp.cone_edges = static_cast<int>(edges);
  }
  if (j.contains("contact_model")) {
    Require(j["contact_model"].is_string(), "{} = {}; need a string", at("contact_model"), Shown(j["contact_model"]));
    try {
      in.grasp.contact_model = ParseContactModel(j["contact_model"].get<std::string>());
    } catch (const Error& e) {
      Fail("{}: {}", file, e.what());
    }
  }
  if (j.contains("torsion_coefficient")) in.grasp.torsion_coefficient = Number(j["torsion_coefficient"], at("torsion_coefficient"));

  Require(j.contains("contacts") && j["contacts"].is_array() && !j["contacts"].empty(),
          "{}: \"contacts\" must be a non-empty array", file);
  const auto& cs = j["contacts"];
  Require(cs.size() <= static_cast<std::size_t>(kMaxContacts), "{}: {} contacts; at most {}", file, cs.size(), kMaxContacts);
  int with_jacobian = 0;
  for (std::size_t i = 0; i < cs.size(); ++i) {
    const std::string where = fmt::format("{}: contacts[{}]", file, i);
    const auto& c = cs[i];
    Require(c.is_object(), "{} must be an object", where);
    Require(c.contains("p") && c.contains("n"), "{} needs \"p\" and \"n\"", where);
    const Eigen::Vector3d p = Vector<3>(c["p"], where + ".p");
    const Eigen::Vector3d n = UnitVector(c["n"], where + ".n");
    Contact contact;
    if (c.contains("s")) {
      const Eigen::Vector3d s = Vector<3>(c["s"], where + ".s");
      Require((s - s.dot(n) * n).norm() > 1e-3 * std::max(1.0, s.norm()), "{}.s = {} is parallel to n; need a tangent",
              where, Shown(c["s"]));
      contact = MakeContact(p, n, s);  // s is projected onto the tangent plane
    } else {
      contact = MakeContact(p, n);
    }
    in.contacts.push_back(contact);
    const bool has_j = c.contains("jacobian"), has_tau = c.contains("tau_max");
    Require(has_j == has_tau, "{} has {} but not {}", where, has_j ? "\"jacobian\"" : "\"tau_max\"",
            has_j ? "\"tau_max\"" : "\"jacobian\"");
    if (!has_j) continue;
    ++with_jacobian;
    const auto& J = c["jacobian"];
    Require(J.is_array() && J.size() == 3, "{}.jacobian must be 3 rows (contact-point velocity per joint velocity)",
            where);
    const std::size_t k = J[0].is_array() ? J[0].size() : 0;
    Require(k >= 1 && k <= static_cast<std::size_t>(kMaxContactJoints), "{}.jacobian[0] has {} columns; need 1..{}",
            where, k, kMaxContactJoints);
    FingerContact f;
    f.contact = contact;
    f.J_O.resize(3, static_cast<int>(k));
    for (std::size_t r = 0; r < 3; ++r) {
      Require(J[r].is_array() && J[r].size() == k, "{}.jacobian[{}] has {} columns but row 0 has {}", where, r,
              J[r].is_array() ? J[r].size() : 0, k);
      for (std::size_t col = 0; col < k; ++col)
        f.J_O(static_cast<int>(r), static_cast<int>(col)) = Number(J[r][col], fmt::format("{}.jacobian[{}][{}]", where, r, col));
    }
    const auto& tau = c["tau_max"];
    Require(tau.is_array() && tau.size() == k, "{}.tau_max has {} entries but the jacobian has {} columns", where,
            tau.is_array() ? tau.size() : 0, k);
    f.tau_max.resize(static_cast<int>(k));
    for (std::size_t l = 0; l < k; ++l) {
      f.tau_max(static_cast<int>(l)) = Number(tau[l], fmt::format("{}.tau_max[{}]", where, l));
      Require(f.tau_max(static_cast<int>(l)) > 0.0, "{}.tau_max[{}] = {}; need > 0", where, l, Shown(tau[l]));
    }
    in.fingers.push_back(f);
  }
  Require(with_jacobian == 0 || with_jacobian == static_cast<int>(cs.size()),
          "{}: {} of {} contacts have a jacobian; torque limits need all or none", file, with_jacobian, cs.size());

  // Torque reference: [x, y, z], "origin" (default) or "centroid" of the contacts.
  if (j.contains("torque_reference")) {
    const auto& r = j["torque_reference"];
    if (r.is_string() && r.get<std::string>() == "origin") {
      in.grasp.torque_reference_O.setZero();
    } else if (r.is_string() && r.get<std::string>() == "centroid") {
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (const auto& x : in.contacts) c += x.p_O;
      in.grasp.torque_reference_O = c / static_cast<double>(in.contacts.size());
    } else {
      Require(r.is_array(), "{} = {}; need [x, y, z], \"origin\" or \"centroid\"", at("torque_reference"), Shown(r));
      in.grasp.torque_reference_O = Vector<3>(r, at("torque_reference"));
    }
  }
  // Torque scale: a length (m) or "auto", the largest contact distance from the reference.
  if (j.contains("torque_scale")) {
    const auto& s = j["torque_scale"];
    if (s.is_string() && s.get<std::string>() == "auto") {
      double rho = 0.0;
      for (const auto& x : in.contacts) rho = std::max(rho, (x.p_O - in.grasp.torque_reference_O).norm());
      Require(rho > 0.0, "{}: torque_scale = \"auto\" but every contact is at the torque reference", file);
      in.grasp.torque_scale = rho;
    } else {
      in.grasp.torque_scale = Number(s, at("torque_scale"));
    }
  }
  Validate(in.grasp, file);
  if (j.contains("direction")) {
    const Wrench d = Vector<6>(j["direction"], at("direction"));
    Require(d.norm() > 1e-12, "{} = {} is zero; need a 6-D direction", at("direction"), Shown(j["direction"]));
    in.direction = d.normalized();
  }
  return in;
}

json ForcesJson(const std::vector<Eigen::Vector3d>& forces) {
  json out = json::array();
  for (const auto& f : forces) out.push_back({f.x(), f.y(), f.z()});
  return out;
}

json ParseContactsJson(const std::string& text, const std::string& file) {
  Require(text.size() <= kMaxContactsBytes, "{}: contacts of {} bytes; the limit is {} bytes", file, text.size(),
          kMaxContactsBytes);
  json j;
  try {
    j = json::parse(text, [&](int depth, json::parse_event_t, json&) {
      Require(depth <= kMaxJsonDepth, "{}: JSON nested deeper than {} levels", file, kMaxJsonDepth);
      return true;
    });
  } catch (const json::exception& e) {  // parse errors and number overflow (1e999)
    Fail("{}: not valid JSON: {}", file, e.what());
  }
  return j;
}

// What --json prints, for parsed contacts.
json Evaluate(const QualityInput& in) {

  std::vector<Wrench> w;
  std::vector<int> owner;
  L1WrenchSet(in.contacts, in.grasp, w, owner);
  ForceClosureScratch fc;
  const ForceClosure closure = TestForceClosure(w, fc);
  HullScratch hs;
  WrenchHull hull;
  ComputeHull(w, owner, hs, hull);

  json out{{"force_closure", closure == ForceClosure::kForceClosure},
           {"force_closure_detail", std::string(ForceClosureName(closure))},
           {"epsilon", hull.epsilon},
           {"facets", hull.facets.size()},
           {"max_disturbance", {{"unit_normal_forces", nullptr}, {"torque_limited", nullptr}, {"torque_limited_exact", nullptr}}},
           {"forces", nullptr},
           {"torque_reference", {in.grasp.torque_reference_O.x(), in.grasp.torque_reference_O.y(), in.grasp.torque_reference_O.z()}},
           {"torque_scale", in.grasp.torque_scale}};
  if (in.direction) {
    const RayShootingParams rp;
    RayShootingScratch rs;
    RayShootingResult unit;
    ShootRayUnitNormal(in.contacts, in.grasp, *in.direction, rp, rs, unit);
    auto& md = out["max_disturbance"];
    // kNoConvergence still gives a feasible t, within a factor 1 + gap of the optimum.
    md["unit_normal_forces"] = unit.t;
    md["unit_normal_forces_gap"] = unit.gap;
    out["forces"] = ForcesJson(unit.forces_O);
    out["forces_from"] = "unit_normal_forces";
    if (!in.fingers.empty()) {
      RayShootingResult limited;
      ShootRayTorqueLimited(in.fingers, in.grasp, *in.direction, rp, rs, limited);
      md["torque_limited"] = limited.t;
      md["torque_limited_gap"] = limited.gap;
      const auto exact = MaxDisturbanceLp(in.fingers, in.grasp, *in.direction, kExactEdges, ConeLinearization::kCircumscribed, rp);
      const auto inner = MaxDisturbanceLp(in.fingers, in.grasp, *in.direction, kExactEdges, ConeLinearization::kInscribed, rp);
      // The LP over circumscribed 64-edge cones bounds the circular-cone optimum from above;
      // the inscribed one from below. A solver failure is null.
      auto lp_value = [](const LpDisturbanceResult& r) {
        return r.status == RayStatus::kSolverFailed ? json() : json(r.t);
      };
      md["torque_limited_exact"] = lp_value(exact);
      md["torque_limited_exact_inscribed"] = lp_value(inner);
      out["forces"] = ForcesJson(limited.forces_O);
      out["forces_from"] = "torque_limited";
    }
  }
  return out;
}

}  // namespace

json EvaluateQuality(const std::string& text, const std::string& file) {
  return Evaluate(Parse(ParseContactsJson(text, file), file));
}

namespace {

void Quality(const QualityFlags& flags) {
  std::string text;
  const std::string file = flags.contacts;
  if (file == "-") {
    text.assign(std::istreambuf_iterator<char>(std::cin), std::istreambuf_iterator<char>());
  } else {
    std::ifstream in(file, std::ios::binary);
    Require(static_cast<bool>(in), "{}: cannot open the contacts file", file);
    std::error_code ec;
    const auto size = std::filesystem::file_size(file, ec);
    Require(ec || size <= kMaxContactsBytes, "{}: contacts file of {} bytes; the limit is {} bytes", file, size,
            kMaxContactsBytes);
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  const QualityInput in = Parse(ParseContactsJson(text, file), file);
  const json out = Evaluate(in);
  if (flags.json) {
    PrintJson(out);
    return;
  }
  fmt::print("{} contacts, mu {}, {} cone edges, {} contacts\n", in.contacts.size(), in.grasp.mu, in.grasp.cone_edges,
             ContactModelName(in.grasp.contact_model));
  fmt::print("  {}; epsilon {:.6g} ({} hull facets)\n", out["force_closure_detail"].get<std::string>(),
             out["epsilon"].get<double>(), out["facets"].get<std::size_t>());
  if (!in.direction) {
    fmt::print("  no \"direction\" given: no disturbance computed\n");
    return;
  }
  const auto& md = out["max_disturbance"];
  fmt::print("  largest disturbance along the direction: {:.6g} (unit normal forces)\n", md["unit_normal_forces"].get<double>());
  if (!in.fingers.empty())
    fmt::print("  with torque limits: {:.6g} (rings), exact LP {:.6g}\n", md["torque_limited"].get<double>(),
               md["torque_limited_exact"].is_number() ? md["torque_limited_exact"].get<double>() : std::nan(""));
  for (std::size_t i = 0; i < out["forces"].size(); ++i) {
    const auto& f = out["forces"][i];
    fmt::print("  force {}: [{:.5g}, {:.5g}, {:.5g}] N\n", i, f[0].get<double>(), f[1].get<double>(), f[2].get<double>());
  }
}

}  // namespace

void RegisterQualityCommand(CLI::App& app) {
  auto flags = std::make_shared<QualityFlags>();
  auto* cmd = app.add_subcommand("quality",
                                 "Force closure, epsilon and the largest resisted disturbance of a grasp given as JSON");
  cmd->add_option("--contacts", flags->contacts,
                  "JSON file ('-' for stdin): {mu, cone_edges, contact_model, torque_reference, torque_scale, "
                  "contacts: [{p, n, s?, jacobian? (3 x k rows), tau_max? (k)}], direction? (6)}")
      ->required();
  cmd->add_flag("--json", flags->json, "Print JSON");
  cmd->callback([flags] { Quality(*flags); });
}

}  // namespace graspmap::cli
