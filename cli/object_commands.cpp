// graspmap object info | object sample
#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "commands.h"
#include "graspmap/core/atomic_file.h"
#include "graspmap/core/error.h"
#include "graspmap/objects/object_model.h"

namespace graspmap::cli {
namespace {

using objects::ObjectModel;

nlohmann::json VecJson(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }


}  // namespace

nlohmann::json ObjectInfoJson(const ObjectModel& obj) {
  const auto& m = obj.mass();
  const auto& r = obj.report();
  const auto& c = obj.inscribed_cylinder();
  const Eigen::Matrix3d& I = m.inertia_com;
  return {
      {"name", obj.name()},
      {"source", obj.source_path().string()},
      {"hash", obj.content_hash()},
      {"volume", m.volume},
      {"mass", m.mass},
      {"mass_overridden", m.mass_overridden},
      {"com", VecJson(m.com_O)},
      {"com_overridden", m.com_overridden},
      {"inertia", {{I(0, 0), I(0, 1), I(0, 2)}, {I(1, 0), I(1, 1), I(1, 2)}, {I(2, 0), I(2, 1), I(2, 2)}}},
      {"surface_area", obj.surface_area()},
      {"bbox", {{"min", VecJson(obj.bbox_O().min())}, {"max", VecJson(obj.bbox_O().max())}, {"size", VecJson(obj.bbox_O().sizes())}}},
      {"inscribed_cylinder", {{"up", VecJson(c.up_O)}, {"r_c", c.r_c}, {"h_t", c.h_t}, {"h_b", c.h_b}}},
      {"watertight", r.watertight},
      {"mesh", {{"input_vertices", r.input_vertices}, {"input_triangles", r.input_triangles}, {"triangles", r.triangles},
                {"components", r.components}, {"self_intersecting", r.self_intersecting}, {"repairs", r.notes}}},
      {"point_spacing", obj.shell().spacing},
      {"point_count", obj.shell().size()},
      {"vertex_count", obj.mesh().vertices.size()}};
}

namespace {

void Info(const ObjectFlags& f) {
  const ObjectModel obj = LoadFromFlags(f);
  const auto& m = obj.mass();
  const auto& r = obj.report();
  const auto& c = obj.inscribed_cylinder();
  if (f.json) {
    PrintJson(ObjectInfoJson(obj));
    return;
  }
  fmt::print("object {}\n  volume {:.6g} m^3, mass {:.4g} kg{}, com ({:.5f}, {:.5f}, {:.5f}){}\n", obj.name(), m.volume, m.mass,
             m.mass_overridden ? " (given)" : " (uniform density)", m.com_O.x(), m.com_O.y(), m.com_O.z(), m.com_overridden ? " (given)" : "");
  const auto s = obj.bbox_O().sizes();
  fmt::print("  bbox {:.4f} x {:.4f} x {:.4f} m, area {:.5f} m^2\n", s.x(), s.y(), s.z(), obj.surface_area());
  fmt::print("  inscribed cylinder r_c {:.4f} m, h_t {:.4f} m, h_b {:.4f} m\n", c.r_c, c.h_t, c.h_b);
  fmt::print("  mesh {} triangles, {} component(s), watertight {}{}\n", r.triangles, r.components, r.watertight ? "yes" : "no",
             r.self_intersecting ? ", self-intersecting" : "");
  for (const auto& note : r.notes) fmt::print("  repaired: {}\n", note);
  fmt::print("  point shell {} points at {} m spacing\n", obj.shell().size(), obj.shell().spacing);
}

void Sample(const ObjectFlags& f) {
  Require(!f.out.empty(), "--out is required (pts.ply or pts.json)");
  const std::filesystem::path out(f.out);
  const auto ext = out.extension().string();
  Require(ext == ".ply" || ext == ".json", "--out {}: need a .ply or .json file", f.out);
  Require(f.points == "shell" || f.points == "vertices", "--points = {}; need shell or vertices", f.points);
  const ObjectModel obj = LoadFromFlags(f);
  const objects::PointShell vertices = f.points == "vertices" ? objects::VertexPoints(obj.mesh()) : objects::PointShell{};
  const auto& shell = f.points == "vertices" ? vertices : obj.shell();
  {
    std::ostringstream o;
    if (ext == ".ply") {
      o << "ply\nformat ascii 1.0\ncomment graspmap point shell of " << obj.name() << ", inward normals\n";
      o << "element vertex " << shell.size() << "\nproperty float x\nproperty float y\nproperty float z\n";
      o << "property float nx\nproperty float ny\nproperty float nz\nend_header\n";
      for (std::size_t i = 0; i < shell.size(); ++i) {
        o << fmt::format("{:.9g} {:.9g} {:.9g} {:.9g} {:.9g} {:.9g}\n", shell.p_O[i].x(), shell.p_O[i].y(), shell.p_O[i].z(),
                         shell.n_O[i].x(), shell.n_O[i].y(), shell.n_O[i].z());
      }
    } else {
      nlohmann::json pts = nlohmann::json::array();
      for (std::size_t i = 0; i < shell.size(); ++i) {
        std::vector<int> nb(shell.neighbors.begin() + shell.neighbor_begin[i], shell.neighbors.begin() + shell.neighbor_begin[i + 1]);
        pts.push_back({{"p", VecJson(shell.p_O[i])}, {"n", VecJson(shell.n_O[i])}, {"s", VecJson(shell.s_O[i])}, {"neighbors", nb}});
      }
      o << nlohmann::json{{"object", obj.name()}, {"spacing", shell.spacing}, {"frame", "object"},
                          {"normals", "inward; t = n x s"}, {"points", pts}}.dump() << "\n";
    }
    WriteFileAtomically(out, o.str());
  }
  nlohmann::json j{{"object", obj.name()}, {"points", shell.size()}, {"spacing", shell.spacing}, {"out", f.out}};
  if (f.json) {
    PrintJson(j);
  } else {
    fmt::print("wrote {} points of {} to {}\n", shell.size(), obj.name(), f.out);
  }
}

}  // namespace


Eigen::Vector3d Vec3Flag(const std::string& text, const std::string& flag) {
  const auto v = ParseNumberList(text, flag);
  Require(v.size() == 3, "{} = {}: {} numbers; need 3 (comma-separated)", flag, text, v.size());
  return {v[0], v[1], v[2]};
}
double NumberFlag(const std::string& text, const std::string& flag) {
  const auto v = ParseNumberList(text, flag);
  Require(v.size() == 1, "{} = {}: need one number", flag, text);
  return v[0];
}

void AddObjectOptions(CLI::App* cmd, ObjectFlags& f, bool positional) {
  const char* help =
      "cylinder | box | sphere | ellipsoid (with size flags or spec cylinder:r=..,h=..), ycb:NAME, or a mesh (STL/OBJ/PLY/OFF) or object .toml";
  cmd->add_option(positional ? "OBJ" : "--object", f.spec, help)->required();
  cmd->add_option("--radius", f.radius, "Cylinder or sphere radius (m)");
  cmd->add_option("--height", f.height, "Cylinder height (m)");
  cmd->add_option("--size", f.size, "Box size x,y,z (m)");
  cmd->add_option("--radii", f.radii, "Ellipsoid semi-axes a,b,c (m)");
  cmd->add_option("--mass", f.mass, "Override the mass (kg)");
  cmd->add_option("--com", f.com, "Override the centre of mass x,y,z (object frame, m)");
  cmd->add_option("--gravity", f.gravity, "Gravity direction in the object frame (default 0,0,-1)");
  cmd->add_option("--spacing", f.spacing, "Point shell spacing (m)")->capture_default_str();
  cmd->add_option("--seed", f.seed, "Seed of the point shell sampling")->capture_default_str();
  cmd->add_option("--scale", f.scale, "Mesh unit in metres (0.001: a mesh in millimetres)")->capture_default_str();
  cmd->add_option("--name", f.name, "Object name (default: the file's stem, or its folder for textured.obj and the like)");
  cmd->add_option("--decimate", f.decimate, "Simplify the mesh to about this many triangles first (0: off)")
      ->capture_default_str();
}

namespace {

std::pair<objects::ObjectSource, objects::ObjectParams> SourceAndParams(const ObjectOptions& o, const std::string& prefix) {
  objects::ObjectSource source = objects::ParseObjectSpec(o.spec);
  auto need_prim = [&](const char* option, bool ok) {
    Require(ok, "{}{} does not apply to object {}", prefix, option, o.spec);
  };
  using objects::PrimitiveKind;
  if (o.radius) {
    need_prim("radius", source.primitive == PrimitiveKind::kCylinder || source.primitive == PrimitiveKind::kSphere);
    source.radius = *o.radius;
  }
  if (o.height) {
    need_prim("height", source.primitive == PrimitiveKind::kCylinder);
    source.height = *o.height;
  }
  if (o.size) {
    need_prim("size", source.primitive == PrimitiveKind::kBox);
    source.box_size = *o.size;
  }
  if (o.radii) {
    need_prim("radii", source.primitive == PrimitiveKind::kEllipsoid);
    source.semi_axes = *o.radii;
  }
  objects::ObjectParams params;
  params.point_spacing = o.spacing;
  params.seed = o.seed;
  params.decimate_triangles = o.decimate;
  params.scale = o.scale;
  if (!o.name.empty()) source.name = o.name;
  params.mass = o.mass;
  params.com_O = o.com;
  if (o.gravity) params.gravity_O = *o.gravity;
  return {source, params};
}

ObjectOptions OptionsOfFlags(const ObjectFlags& f) {
  ObjectOptions o;
  o.spec = f.spec;
  if (!f.radius.empty()) o.radius = NumberFlag(f.radius, "--radius");
  if (!f.height.empty()) o.height = NumberFlag(f.height, "--height");
  if (!f.size.empty()) o.size = Vec3Flag(f.size, "--size");
  if (!f.radii.empty()) o.radii = Vec3Flag(f.radii, "--radii");
  if (!f.mass.empty()) o.mass = NumberFlag(f.mass, "--mass");
  if (!f.com.empty()) o.com = Vec3Flag(f.com, "--com");
  if (!f.gravity.empty()) o.gravity = Vec3Flag(f.gravity, "--gravity");
  o.name = f.name;
  o.scale = f.scale;
  o.spacing = f.spacing;
  o.seed = f.seed;
  o.decimate = f.decimate;
  return o;
}

}  // namespace

ObjectModel LoadObjectWith(const ObjectOptions& o, const std::string& prefix) {
  const auto [source, params] = SourceAndParams(o, prefix);
  return objects::LoadObject(source, params);
}

ObjectModel LoadFromFlags(const ObjectFlags& f) { return LoadObjectWith(OptionsOfFlags(f), "--"); }

objects::SurfaceMesh LoadSurfaceFromFlags(const ObjectFlags& f) {
  const auto [source, params] = SourceAndParams(OptionsOfFlags(f), "--");
  return objects::LoadSurfaceMesh(source, params);
}

void RegisterObjectCommands(CLI::App& app) {
  auto* object = app.add_subcommand("object", "Inspect objects: meshes, primitives and bundled YCB objects");
  object->require_subcommand(1);
  auto info_flags = std::make_shared<ObjectFlags>();
  auto* info = object->add_subcommand("info", "Volume, mass, CM, bbox, inscribed cylinder, watertightness, point count");
  AddObjectOptions(info, *info_flags, true);
  info->add_flag("--json", info_flags->json, "Print JSON");
  info->callback([info_flags] { Info(*info_flags); });

  auto sample_flags = std::make_shared<ObjectFlags>();
  auto* sample = object->add_subcommand("sample", "Write the point shell (p, n, s and neighbours) to PLY or JSON");
  AddObjectOptions(sample, *sample_flags, true);
  sample->add_option("--out,-o", sample_flags->out, "Output file, .ply or .json")->required();
  sample->add_option("--points", sample_flags->points,
                     "shell (the point shell) or vertices (the mesh's own vertices, normals from adjacent faces)")
      ->capture_default_str();
  sample->add_flag("--json", sample_flags->json, "Print a JSON summary");
  sample->callback([sample_flags] { Sample(*sample_flags); });
}

}  // namespace graspmap::cli
