// graspmap icr: independent contact regions for a prototype grasp on any object (Alg. 1-2).
#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/pipeline/icr.h"

namespace graspmap::cli {
namespace {

using namespace graspmap::pipeline;
using nlohmann::json;

struct IcrFlags {
  ObjectFlags object;
  std::string contacts;
  IcrOptions icr;
};

struct Quantiles {
  double median, p10, p90;
};
Quantiles QuantilesOf(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  auto at = [&](double q) { return v[static_cast<std::size_t>(std::lround(q * static_cast<double>(v.size() - 1)))]; };
  return {at(0.5), at(0.1), at(0.9)};
}
json QuantilesJson(const std::vector<double>& seconds) {
  const Quantiles q = QuantilesOf(seconds);
  return {{"median", q.median * 1e6}, {"p10", q.p10 * 1e6}, {"p90", q.p90 * 1e6}};
}
json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

}  // namespace

namespace {

// The candidate points of an ICR run and how their ids read.
struct IcrPoints {
  std::string object;
  objects::PointShell set;
  bool file_order = false;       // ids are the mesh file's vertex records
  std::vector<int> file_to_point;  // when file_order
  std::string source;              // the mesh file, for messages
  Eigen::Vector3d com_O = Eigen::Vector3d::Zero();  // what --torque-reference com means
  std::string com_from;            // ... and where it comes from
};

json IcrOnPoints(const IcrPoints& in, const std::vector<double>& values, const IcrOptions& f) {
  Require(f.growth == "bfs" || f.growth == "all", "--growth = {}; need bfs or all", f.growth);
  Require(f.repeat >= 1 && f.repeat <= 100000, "--repeat = {}; need 1..100000", f.repeat);
  Require(values.size() >= 2 && values.size() <= static_cast<std::size_t>(kMaxContacts),
          "--contacts = {}: {} indices; need 2..{}", fmt::join(values, ","), values.size(), kMaxContacts);
  const bool use_vertices = f.points == "vertices";
  const objects::PointShell& set = in.set;
  const ContactPoints pts = PointsOf(set);
  const bool file_order = in.file_order;
  const std::vector<int>& file_to_point = in.file_to_point;
  std::vector<int> point_to_file;  // the smallest file id of each point
  if (file_order) {
    point_to_file.assign(pts.size(), -1);
    for (std::size_t k = file_to_point.size(); k-- > 0;)
      if (file_to_point[k] >= 0) point_to_file[static_cast<std::size_t>(file_to_point[k])] = static_cast<int>(k);
  }
  auto id_of = [&](int point) { return file_order ? point_to_file[static_cast<std::size_t>(point)] : point; };
  std::vector<int> initial;
  for (std::size_t i = 0; i < values.size(); ++i) {
    const double v = values[i];
    if (file_order) {
      Require(v == std::floor(v) && v >= 0 && v < static_cast<double>(file_to_point.size()),
              "--contacts item {} = {} is out of range 0..{} for the {} vertices of {}", i, v,
              file_to_point.size() - 1, file_to_point.size(), in.source);
      const int p = file_to_point[static_cast<std::size_t>(v)];
      Require(p >= 0, "--contacts item {} = {}: vertex {} of {} is on no face of the loaded mesh", i, v, v, in.source);
      initial.push_back(p);
      continue;
    }
    Require(v == std::floor(v) && v >= 0 && v < static_cast<double>(pts.size()),
            "--contacts item {} = {} is out of range 0..{} for the {} {} points of {}", i, v, pts.size() - 1,
            pts.size(), f.points, in.object);
    initial.push_back(static_cast<int>(v));
  }

  GraspParams gp;
  gp.mu = f.mu;
  gp.cone_edges = f.cone_edges;
  gp.contact_model = ParseContactModel(f.contact_model);
  if (f.torque_reference == "com") {
    gp.torque_reference_O = in.com_O;
  } else if (f.torque_reference == "origin") {
    gp.torque_reference_O.setZero();
  } else {
    const auto c = ParseNumberList(f.torque_reference, "--torque-reference");
    Require(c.size() == 3, "--torque-reference = {}; need com, origin or x,y,z", f.torque_reference);
    gp.torque_reference_O = {c[0], c[1], c[2]};
  }
  if (f.torque_scale == "auto") {
    double rho = 0.0;  // the largest distance from the torque reference to a point
    for (const auto& p : set.p_O) rho = std::max(rho, (p - gp.torque_reference_O).norm());
    gp.torque_scale = rho;
  } else {
    const auto r = ParseNumberList(f.torque_scale, "--torque-scale");
    Require(r.size() == 1, "--torque-scale = {}; need auto or a length in m", f.torque_scale);
    gp.torque_scale = r[0];
  }
  Validate(gp, "flags");
  IcrParams ip;
  ip.alpha = f.alpha;
  ip.growth = f.growth == "all" ? RegionGrowth::kAll : RegionGrowth::kBreadthFirst;
  ip.inclusion = ParseInclusionTest(f.inclusion, "flags (--inclusion)");
  Validate(ip, "flags (--alpha)");

  IcrScratch scratch;
  IcrResult res;
  std::vector<double> hull_s, setup_s, growth_s, total_s;
  for (int k = 0; k < f.repeat; ++k) {
    ComputeIcr(pts, initial, gp, ip, scratch, res);
    hull_s.push_back(res.hull_seconds);
    setup_s.push_back(res.setup_seconds);
    growth_s.push_back(res.growth_seconds);
    total_s.push_back(res.hull_seconds + res.setup_seconds + res.growth_seconds);
    if (res.status != IcrStatus::kOk) break;
  }
  Require(res.status == IcrStatus::kOk,
          "the prototype grasp --contacts {} on {} is not force closure (mu {}, {} cone edges, {} contacts); "
          "choose other points",
          fmt::join(values, ","), in.object, gp.mu, gp.cone_edges, ContactModelName(gp.contact_model));

  json regions = json::array();
  for (std::size_t i = 0; i < res.regions.size(); ++i) {
    json points = json::array();
    for (const int k : res.regions[i]) {
      const auto kk = static_cast<std::size_t>(k);
      points.push_back({{"index", id_of(k)}, {"p", Vec(set.p_O[kk])}, {"n", Vec(set.n_O[kk])}, {"s", Vec(set.s_O[kk])}});
    }
    regions.push_back({{"finger", i}, {"initial", id_of(initial[i])}, {"size", res.regions[i].size()}, {"points", points}});
  }
  json out{{"object", in.object},
           {"points",
            {{"kind", f.points},
             {"count", pts.size()},
             {"spacing", set.spacing},
             {"ids", !use_vertices ? "shell" : file_order ? "file vertex order" : "loaded mesh vertex order"}}},
           {"torque_reference_from", f.torque_reference == "com" ? json(in.com_from) : json(f.torque_reference)},
           {"params",
            {{"mu", gp.mu},
             {"cone_edges", gp.cone_edges},
             {"contact_model", std::string(ContactModelName(gp.contact_model))},
             {"alpha", ip.alpha},
             {"torque_reference", Vec(gp.torque_reference_O)},
             {"torque_scale", gp.torque_scale},
             {"growth", std::string(RegionGrowthName(ip.growth))},
             {"inclusion", std::string(InclusionTestName(ip.inclusion))}}},
           {"force_closure", true},
           {"epsilon", res.epsilon},
           {"epsilon_min", res.epsilon_min},
           {"facets", res.facets},
           {"tested_points", res.tested_points},
           {"regions", regions},
           {"repeat", f.repeat},
           {"timings_us",
            {{"hull", QuantilesJson(hull_s)},
             {"setup", QuantilesJson(setup_s)},
             {"growth", QuantilesJson(growth_s)},
             {"total", QuantilesJson(total_s)}}}};
  return out;
}

}  // namespace

nlohmann::json IcrJson(const objects::ObjectModel& obj, const std::vector<double>& values, const IcrOptions& f) {
  Require(f.points == "shell" || f.points == "vertices", "--points = {}; need shell or vertices", f.points);
  IcrPoints in;
  in.object = obj.name();
  in.set = f.points == "vertices" ? objects::VertexPoints(obj.mesh()) : obj.shell();
  // Vertex ids are the mesh file's own (its k-th vertex record) unless the mesh was
  // decimated or is a primitive: then they follow the loaded mesh's vertex order.
  in.file_order = f.points == "vertices" && obj.params().decimate_triangles == 0 && !obj.source_path().empty();
  if (in.file_order) in.file_to_point = objects::FileVertexPoints(obj, in.set);
  in.source = obj.source_path().string();
  in.com_O = obj.mass().com_O;
  in.com_from = obj.mass().com_overridden ? "the given centre of mass" : "the centre of mass";
  return IcrOnPoints(in, values, f);
}

nlohmann::json IcrJson(const objects::SurfaceMesh& surface, const std::optional<Eigen::Vector3d>& com_O,
                       const std::vector<double>& values, const IcrOptions& f) {
  Require(f.points == "vertices", "--points = {}: an open mesh has vertices only (no point shell)", f.points);
  IcrPoints in;
  in.object = surface.name;
  in.set = objects::VertexPoints(surface.mesh);
  in.file_order = !surface.source.empty();
  if (in.file_order)
    in.file_to_point = objects::FileVertexPoints(surface.source, surface.scale, surface.bbox_O.diagonal().norm(), in.set);
  in.source = surface.source.string();
  // An open surface bounds no volume: its CM is unknown, so "com" is the given one or the
  // area-weighted surface centroid, and the output says which.
  in.com_O = com_O.value_or(surface.centroid_O);
  in.com_from = com_O ? "the given centre of mass" : "the surface centroid (open mesh: no volume, no centre of mass)";
  json out = IcrOnPoints(in, values, f);
  out["mesh"] = {{"watertight", surface.report.watertight}, {"repairs", surface.report.notes}};
  return out;
}

namespace {

void RunIcr(const IcrFlags& f) {
  const auto values = ParseNumberList(f.contacts, "--contacts");
  // Vertices need no volume: a mesh that cannot be closed is read as an open surface.
  const objects::ObjectSource source = objects::ParseObjectSpec(f.object.spec);
  std::optional<objects::SurfaceMesh> open;
  if (f.icr.points == "vertices" && source.primitive == objects::PrimitiveKind::kNone) {
    objects::SurfaceMesh surface = LoadSurfaceFromFlags(f.object);
    if (!surface.report.watertight) {
      Require(f.object.decimate == 0, "--decimate = {}: {} is an open mesh; decimation needs a closed one", f.object.decimate,
              f.object.spec);
      open = std::move(surface);
    }
  }
  const json out = open ? IcrJson(*open, f.object.com.empty() ? std::optional<Eigen::Vector3d>() : Vec3Flag(f.object.com, "--com"),
                                  values, f.icr)
                        : IcrJson(LoadFromFlags(f.object), values, f.icr);
  if (f.object.json) {
    PrintJson(out);
    return;
  }
  const auto& t = out["timings_us"];
  fmt::print("ICRs on {} ({} {} points): epsilon {:.6g}, epsilon_min {:.6g}, {} hull facets\n", out["object"].get<std::string>(),
             out["points"]["count"].get<std::size_t>(), f.icr.points, out["epsilon"].get<double>(), out["epsilon_min"].get<double>(),
             out["facets"].get<int>());
  for (const auto& r : out["regions"])
    fmt::print("  finger {}: {} points around point {}\n", r["finger"].get<int>(), r["size"].get<std::size_t>(), r["initial"].get<int>());
  if (open) fmt::print("  open mesh: torque reference com is {}\n", out["torque_reference_from"].get<std::string>());
  fmt::print("  time (median of {}): hull {:.1f} us, setup {:.1f} us, growth {:.1f} us\n", f.icr.repeat,
             t["hull"]["median"].get<double>(), t["setup"]["median"].get<double>(), t["growth"]["median"].get<double>());
}

}  // namespace

void RegisterIcrCommand(CLI::App& app) {
  auto f = std::make_shared<IcrFlags>();
  auto* cmd = app.add_subcommand("icr", "Independent contact regions for a force-closure prototype grasp (Alg. 1-2)");
  AddObjectOptions(cmd, f->object, false);
  cmd->add_option("--contacts", f->contacts, "Prototype grasp: point indices i,j,k[,l,...]")->required();
  cmd->add_option("--points", f->icr.points,
                  "Candidate points: shell (the point shell) or vertices (the mesh's vertices and edges; ids are the mesh "
                  "file's vertex order, or the loaded mesh's after --decimate)")
      ->capture_default_str();
  cmd->add_option("--mu", f->icr.mu, "Friction coefficient")->capture_default_str();
  cmd->add_option("--cone-edges", f->icr.cone_edges, "Edges of the linearised friction cone")->capture_default_str();
  cmd->add_option("--contact-model", f->icr.contact_model, "point, soft or frictionless")->capture_default_str();
  cmd->add_option("--alpha", f->icr.alpha, "eps_min = alpha * eps of the prototype")->capture_default_str();
  cmd->add_option("--torque-reference", f->icr.torque_reference, "com, origin or x,y,z (object frame)")
      ->capture_default_str();
  cmd->add_option("--torque-scale", f->icr.torque_scale, "auto (largest point distance) or a length in m")
      ->capture_default_str();
  cmd->add_option("--growth", f->icr.growth, "bfs (breadth-first over neighbours) or all (every point)")
      ->capture_default_str();
  cmd->add_option("--inclusion", f->icr.inclusion, "search-zone (Roa and Suarez 2009), thesis (Alg. 2) or strict (one wrench beyond all planes)")
      ->capture_default_str();
  cmd->add_option("--repeat", f->icr.repeat, "Run N times; timings are median, p10, p90")->capture_default_str();
  cmd->add_flag("--json", f->object.json, "Print JSON");
  cmd->callback([f] { RunIcr(*f); });
}

}  // namespace graspmap::cli
