#include "graspmap/objects/object_model.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <map>
#include <set>

#include <fcl/fcl.h>
#include <toml++/toml.h>

#include <spdlog/spdlog.h>

#include "cgal_mesh.h"
#include "graspmap/core/error.h"
#include "graspmap/core/inscribed_cylinder.h"
#include "graspmap/core/hash.h"
#include "graspmap/core/names.h"
#include "graspmap/core/paths.h"

namespace graspmap::objects {

ObjectModel::ObjectModel() = default;
ObjectModel::~ObjectModel() = default;
ObjectModel::ObjectModel(ObjectModel&&) noexcept = default;
ObjectModel& ObjectModel::operator=(ObjectModel&&) noexcept = default;

bool ObjectModel::IsInside(const Eigen::Vector3d& p_O) const { return inside_->Inside(p_O); }

void Validate(const ObjectParams& p) {
  Require(std::isfinite(p.point_spacing) && p.point_spacing >= 1e-4 && p.point_spacing <= 0.1,
          "point_spacing = {}; need 0.0001..0.1 m", p.point_spacing);
  Require(p.decimate_triangles == 0 || p.decimate_triangles >= 8, "decimate_triangles = {}; need 0 (off) or >= 8",
          p.decimate_triangles);
  Require(std::isfinite(p.neighbor_radius) && p.neighbor_radius >= 1.0 && p.neighbor_radius <= 4.0,
          "neighbor_radius = {}; need 1..4 (units of point_spacing)", p.neighbor_radius);
  Require(std::isfinite(p.candidate_factor) && p.candidate_factor >= 2.0 && p.candidate_factor <= 50.0,
          "candidate_factor = {}; need 2..50", p.candidate_factor);
  Require(p.gravity_O.allFinite() && p.gravity_O.norm() > 1e-9, "gravity = [{}, {}, {}]; need a finite non-zero vector",
          p.gravity_O.x(), p.gravity_O.y(), p.gravity_O.z());
  Require(!p.mass || (std::isfinite(*p.mass) && *p.mass > 0.0), "mass = {}; need a finite mass > 0 kg", p.mass.value_or(0.0));
  Require(!p.com_O || p.com_O->allFinite(), "com has a non-finite coordinate");
  Require(std::isfinite(p.density) && p.density > 0.0, "density = {}; need > 0 kg/m^3", p.density);
  Require(std::isfinite(p.scale) && p.scale >= 1e-6 && p.scale <= 1e3, "scale = {}; need 1e-06..1000", p.scale);
}

namespace {

double ParseSpecNumber(std::string_view spec, std::string_view key, std::string_view text) {
  double v = 0.0;
  const auto* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, v);
  if (ec != std::errc() || ptr != end || !std::isfinite(v)) Fail("object spec {}: {} = {} is not a finite number", spec, key, text);
  return v;
}

// Scanned-object datasets name every file alike (YCB: NAME/google_16k/textured.obj), so
// that two maps would share a name and a server id.
std::string NameOfMeshPath(const std::filesystem::path& path) {
  static const std::set<std::string> kGeneric{"textured", "nontextured", "textured_simple", "model", "model_normalized",
                                              "mesh", "meshes", "google_16k", "google_64k", "google_512k", "tsdf",
                                              "poisson", "scan", "object"};
  auto generic = [&](std::string n) {
    std::transform(n.begin(), n.end(), n.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return kGeneric.count(n) > 0;
  };
  std::string name = path.stem().string();
  if (!generic(name)) return name;
  for (auto dir = std::filesystem::absolute(path).parent_path(); dir.has_filename(); dir = dir.parent_path())
    if (!generic(dir.filename().string())) return dir.filename().string();
  return name;
}

}  // namespace

ObjectSource ParseObjectSpec(std::string_view spec) {
  ObjectSource s;
  s.name = std::string(spec);
  const auto colon = spec.find(':');
  const std::string_view head = spec.substr(0, colon);
  const std::string_view args = colon == std::string_view::npos ? std::string_view() : spec.substr(colon + 1);
  static const std::map<std::string_view, PrimitiveKind> kinds{
      {"cylinder", PrimitiveKind::kCylinder}, {"box", PrimitiveKind::kBox}, {"sphere", PrimitiveKind::kSphere}, {"ellipsoid", PrimitiveKind::kEllipsoid}};
  if (head == "ycb") {
    const auto dir = BundledDataDir("objects") / "ycb" / std::string(args);
    const auto sidecar = dir / (std::string(args) + ".toml");
    std::error_code ec;
    if (args.empty() || !std::filesystem::is_regular_file(sidecar, ec)) {
      std::string names;
      for (const auto& n : BundledObjectNames()) names += (names.empty() ? "" : ", ") + n;
      Fail("object {}: no such bundled object (have: {})", spec, names);
    }
    s.path = sidecar;
    return s;
  }
  const auto kind = kinds.find(head);
  if (kind == kinds.end()) {
    s.path = std::filesystem::path(spec);
    s.name = NameOfMeshPath(s.path);
    return s;
  }
  s.primitive = kind->second;
  if (s.primitive == PrimitiveKind::kSphere) s.radius = 0.04;
  std::size_t pos = 0;
  while (pos < args.size()) {
    const auto comma = args.find(',', pos);
    const std::string_view item = args.substr(pos, comma == std::string_view::npos ? std::string_view::npos : comma - pos);
    pos = comma == std::string_view::npos ? args.size() : comma + 1;
    const auto eq = item.find('=');
    if (eq == std::string_view::npos) Fail("object spec {}: item \"{}\" is not key=value", spec, item);
    const std::string_view key = item.substr(0, eq);
    const double v = ParseSpecNumber(spec, key, item.substr(eq + 1));
    const bool cyl = s.primitive == PrimitiveKind::kCylinder, sph = s.primitive == PrimitiveKind::kSphere;
    if ((cyl || sph) && key == "r") s.radius = v;
    else if (cyl && key == "h") s.height = v;
    else if (s.primitive == PrimitiveKind::kBox && (key == "x" || key == "y" || key == "z")) s.box_size[key[0] - 'x'] = v;
    else if (s.primitive == PrimitiveKind::kEllipsoid && (key == "a" || key == "b" || key == "c")) s.semi_axes[key[0] - 'a'] = v;
    else if (key == "n") s.tessellation = static_cast<int>(v);
    else Fail("object spec {}: unknown key {} for {} (cylinder: r,h; box: x,y,z; sphere: r; ellipsoid: a,b,c; all: n)", spec, key, head);
  }
  return s;
}

std::vector<std::string> BundledObjectNames() {
  std::vector<std::string> names{"cylinder", "box", "sphere", "ellipsoid"};
  std::error_code ec;
  const auto dir = BundledDataDir("objects") / "ycb";
  std::vector<std::string> ycb;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
    if (e.is_directory()) ycb.push_back("ycb:" + e.path().filename().string());
  }
  std::sort(ycb.begin(), ycb.end());
  names.insert(names.end(), ycb.begin(), ycb.end());
  return names;
}

MassProperties ComputeMassProperties(const TriangleMesh& mesh, double density) {
  // Divergence theorem over tetrahedra (origin, a, b, c): volume det/6, first moment
  // det (a+b+c)/24, second moment (covariance) det A C0 A^T with C0 = [2 1 1;1 2 1;1 1 2]/120.
  // The origin is shifted to a vertex first to limit cancellation.
  const Eigen::Vector3d o = mesh.vertices.empty() ? Eigen::Vector3d::Zero() : mesh.vertices.front();
  Eigen::Matrix3d C0;
  C0 << 2, 1, 1, 1, 2, 1, 1, 1, 2;
  C0 /= 120.0;
  double volume = 0.0;
  Eigen::Vector3d moment = Eigen::Vector3d::Zero();
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& t : mesh.triangles) {
    Eigen::Matrix3d A;
    A.col(0) = mesh.vertices[static_cast<std::size_t>(t[0])] - o;
    A.col(1) = mesh.vertices[static_cast<std::size_t>(t[1])] - o;
    A.col(2) = mesh.vertices[static_cast<std::size_t>(t[2])] - o;
    const double det = A.determinant();
    volume += det / 6.0;
    moment += det * (A.col(0) + A.col(1) + A.col(2)) / 24.0;
    cov += det * A * C0 * A.transpose();
  }
  MassProperties m;
  m.volume = volume;
  const Eigen::Vector3d c = moment / volume;
  m.uniform_com_O = c + o;
  m.com_O = m.uniform_com_O;
  m.mass = density * volume;
  const Eigen::Matrix3d cov_com = cov - volume * c * c.transpose();
  m.inertia_com = density * (cov_com.trace() * Eigen::Matrix3d::Identity() - cov_com);
  return m;
}

TriangleMesh DisplayMesh(const ObjectModel& object, int max_triangles) {
  const TriangleMesh& mesh = object.mesh();
  if (max_triangles <= 0 || static_cast<int>(mesh.triangles.size()) <= max_triangles) return mesh;
  try {
    TriangleMesh small = DecimateMesh(mesh, max_triangles);
    if (!small.empty()) return small;
  } catch (const std::exception& e) {
    spdlog::info("{}: keeping the full mesh for display: decimation failed: {}", object.name(), e.what());
  }
  return mesh;
}

GravityCylinder ComputeInscribedCylinder(const TriangleMesh& mesh, const PointShell& shell, const Eigen::Vector3d& com_O,
                                           const Eigen::Vector3d& gravity_O) {
  // Surface samples (mesh vertices and shell points) are the obstacles.
  std::vector<Eigen::Vector3d> points(mesh.vertices.begin(), mesh.vertices.end());
  points.insert(points.end(), shell.p_O.begin(), shell.p_O.end());
  return graspmap::InscribedCylinder(points, com_O, -gravity_O);
}

namespace {
template <class BV>
std::shared_ptr<fcl::CollisionGeometry<double>> MakeHierarchy(const TriangleMesh& mesh) {
  auto bvh = std::make_shared<fcl::BVHModel<BV>>();
  std::vector<fcl::Triangle> tris;
  tris.reserve(mesh.triangles.size());
  for (const auto& t : mesh.triangles) tris.emplace_back(t[0], t[1], t[2]);
  bvh->beginModel();
  bvh->addSubModel(mesh.vertices, tris);
  bvh->endModel();
  bvh->computeLocalAABB();
  return bvh;
}
}  // namespace

std::shared_ptr<fcl::CollisionGeometry<double>> MakeBvh(const TriangleMesh& mesh) { return MakeHierarchy<fcl::OBBRSSd>(mesh); }
std::shared_ptr<fcl::CollisionGeometry<double>> MakeObbBvh(const TriangleMesh& mesh) { return MakeHierarchy<fcl::OBBd>(mesh); }

const std::shared_ptr<fcl::CollisionGeometry<double>>& ObjectModel::collision_geometry_for(
    const fcl::CollisionGeometry<double>& other) const {
  return other.getObjectType() == fcl::OT_BVH ? bvh_ : obb_bvh_;
}

namespace {

struct Sidecar {
  std::filesystem::path mesh;
  std::optional<double> mass;
  std::optional<Eigen::Vector3d> com;
  std::string name;
  double scale = 1.0;
};

Sidecar ReadObjectSidecar(const std::filesystem::path& path) {
  toml::table t;
  try {
    t = toml::parse_file(path.string());
  } catch (const toml::parse_error& e) {
    Fail("{}:{}:{}: TOML syntax error: {}", path.string(), e.source().begin.line, e.source().begin.column, e.description());
  }
  const std::string file = path.filename().string();
  // Unknown keys are refused, as in job files: a typo (`mas = 5.0`) must not fall back to
  // the default silently.
  constexpr std::array<std::string_view, 6> kKnown = {"format", "name", "mesh", "mass", "com", "scale"};
  for (const auto& [key, value] : t)
    if (std::find(kKnown.begin(), kKnown.end(), key.str()) == kKnown.end())
      Fail("{}: unknown key \"{}\" in the object sidecar; known: {}{}", path.string(), key.str(), fmt::join(kKnown, ", "),
           DidYouMean(key.str(), std::vector<std::string>(kKnown.begin(), kKnown.end())));
  if (const toml::node* f = t.get("format")) {
    const auto v = f->value<std::int64_t>();
    if (!v || *v != 1) Fail("format in {} must be 1 (the only object sidecar format so far)", file);
  }
  Sidecar s;
  const auto mesh = t["mesh"].value<std::string>();
  if (!mesh) Fail("{}: missing string field mesh", path.string());
  s.mesh = (path.parent_path() / *mesh).lexically_normal();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(s.mesh, ec))
    Fail("{}: mesh = \"{}\": {} not found (the mesh is relative to the sidecar's folder)", path.string(), *mesh, s.mesh.string());
  s.name = t["name"].value_or(path.stem().string());
  if (const toml::node* m = t.get("mass")) {
    const auto v = m->value<double>();
    if (!v || !std::isfinite(*v) || *v <= 0.0) Fail("mass = {} in {}; need a finite mass > 0 kg", v ? fmt::format("{}", *v) : "(not a number)", file);
    s.mass = *v;
  }
  if (const toml::node* c = t.get("scale")) {
    const auto v = c->value<double>();
    if (!v || !std::isfinite(*v) || *v < 1e-6 || *v > 1e3)
      Fail("scale = {} in {}; need 1e-06..1000 (the mesh's unit in metres: 0.001 for millimetres)",
           v ? fmt::format("{}", *v) : "(not a number)", file);
    s.scale = *v;
  }
  if (const toml::node* c = t.get("com")) {
    const auto* arr = c->as_array();
    if (arr == nullptr || arr->size() != 3) Fail("com in {} must be an array of 3 numbers", file);
    Eigen::Vector3d v;
    for (int i = 0; i < 3; ++i) {
      const auto x = arr->get(static_cast<std::size_t>(i))->value<double>();
      if (!x || !std::isfinite(*x)) Fail("com[{}] in {} is not a finite number", i, file);
      v[i] = *x;
    }
    s.com = v;
  }
  return s;
}

}  // namespace

namespace {

// The mesh an object is made of, as read: a primitive's, or a mesh file's (through its
// sidecar), scaled to metres; the sidecar's mass, CM and name.
struct InputMesh {
  TriangleMesh mesh;
  std::string file;                  // for messages: the mesh path, or the primitive's name
  std::filesystem::path mesh_path;   // empty for primitives
  double scale = 1.0;                // the sidecar's, times params.scale
  std::optional<double> mass;
  // Plain flag + value: GCC 12 warns spuriously on std::optional<Eigen::Vector3d> here.
  bool has_com = false;
  Eigen::Vector3d com = Eigen::Vector3d::Zero();
  std::string name;
};

InputMesh ReadInputMesh(const ObjectSource& source, const ObjectParams& params, Hasher& hasher) {
  InputMesh in;
  in.name = source.name;
  in.mass = params.mass;
  in.has_com = params.com_O.has_value();
  in.com = params.com_O.value_or(Eigen::Vector3d::Zero());
  if (source.primitive != PrimitiveKind::kNone) {
    Require(params.scale == 1.0, "scale = {} applies to mesh files; object {} is a primitive, sized by its spec", params.scale,
            source.name);
    in.mesh = MakePrimitiveMesh(source);
    in.file = source.name;
    return in;
  }
  std::filesystem::path mesh_path = source.path;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(source.path, ec)) Fail("{}: object file not found", source.path.string());
  if (source.path.extension() == ".toml") {
    const Sidecar side = ReadObjectSidecar(source.path);
    hasher.UpdateFile(source.path);
    mesh_path = side.mesh;
    in.scale = side.scale;
    if (!in.mass) in.mass = side.mass;
    if (!in.has_com && side.com) {
      in.has_com = true;
      in.com = *side.com;
    }
    if (in.name.rfind("ycb:", 0) != 0) in.name = side.name;
  }
  in.mesh_path = mesh_path;
  in.file = mesh_path.string();
  in.mesh = LoadMeshFile(mesh_path);
  in.scale *= params.scale;
  if (in.scale != 1.0)
    for (auto& v : in.mesh.vertices) v *= in.scale;
  // A graspable object fits in a few metres; larger means the file is in other units.
  constexpr double kMaxObjectSize = 3.0;  // m
  Eigen::AlignedBox3d box;
  for (const auto& v : in.mesh.vertices) box.extend(v);
  if (!box.isEmpty() && box.sizes().maxCoeff() > kMaxObjectSize) {
    const double size = box.sizes().maxCoeff();
    const double hint = size / 1000.0 <= kMaxObjectSize ? 0.001 : std::pow(10.0, -std::ceil(std::log10(size / kMaxObjectSize)));
    Fail("{}: the mesh's bounding box is {:.4g} x {:.4g} x {:.4g} m{}; meshes are read in metres and a graspable object is "
         "at most {} m: give its unit, e.g. --scale {} (scale = {} in an object sidecar or [object_params])",
         in.file, box.sizes().x(), box.sizes().y(), box.sizes().z(), in.scale != 1.0 ? fmt::format(" after scale {}", in.scale) : "",
         kMaxObjectSize, hint, hint);
  }
  return in;
}

}  // namespace

SurfaceMesh LoadSurfaceMesh(const ObjectSource& source, const ObjectParams& params) {
  Validate(params);
  Hasher hasher;
  InputMesh in = ReadInputMesh(source, params, hasher);
  SurfaceMesh out;
  out.name = in.name;
  out.source = in.mesh_path;
  out.scale = in.scale;
  out.mesh = RepairMesh(in.mesh, in.file, out.report, /*allow_open=*/true);
  out.bbox_O = Bounds(out.mesh);
  double area = 0.0;
  Eigen::Vector3d moment = Eigen::Vector3d::Zero();
  for (const auto& t : out.mesh.triangles) {
    const auto& a = out.mesh.vertices[static_cast<std::size_t>(t[0])];
    const auto& b = out.mesh.vertices[static_cast<std::size_t>(t[1])];
    const auto& c = out.mesh.vertices[static_cast<std::size_t>(t[2])];
    const double A = 0.5 * (b - a).cross(c - a).norm();
    area += A;
    moment += A * (a + b + c) / 3.0;
  }
  out.centroid_O = area > 0.0 ? Eigen::Vector3d(moment / area) : out.bbox_O.center();
  return out;
}

ObjectModel LoadObject(const ObjectSource& source, const ObjectParams& params) {
  Validate(params);
  ObjectModel model;
  model.params_ = params;
  Hasher hasher;
  InputMesh in = ReadInputMesh(source, params, hasher);
  model.name_ = in.name;
  model.source_path_ = in.mesh_path;
  model.mesh_scale_ = in.scale;
  const std::optional<double> mass = in.mass;
  const bool has_com = in.has_com;
  const Eigen::Vector3d com = in.com;
  model.mesh_ = RepairMesh(in.mesh, in.file, model.report_);
  if (params.decimate_triangles > 0 && static_cast<int>(model.mesh_.triangles.size()) > params.decimate_triangles) {
    model.report_.decimated_from = static_cast<int>(model.mesh_.triangles.size());
    model.mesh_ = DecimateMesh(model.mesh_, params.decimate_triangles);
    model.report_.triangles = static_cast<int>(model.mesh_.triangles.size());
    model.report_.notes.push_back(fmt::format("decimated from {} to {} triangles", model.report_.decimated_from,
                                              model.mesh_.triangles.size()));
  }
  for (const auto& v : model.mesh_.vertices) {
    hasher.Update(v.data(), sizeof(double) * 3);
  }
  for (const auto& t : model.mesh_.triangles) hasher.Update(t.data(), sizeof(int) * 3);

  if (source.primitive != PrimitiveKind::kNone && !model.report_.decimated_from) {
    model.primitive_.kind = source.primitive;
    switch (source.primitive) {
      case PrimitiveKind::kCylinder: model.primitive_.semi_extents = {source.radius, source.radius, 0.5 * source.height}; break;
      case PrimitiveKind::kBox: model.primitive_.semi_extents = 0.5 * source.box_size; break;
      case PrimitiveKind::kSphere: model.primitive_.semi_extents.setConstant(source.radius); break;
      case PrimitiveKind::kEllipsoid: model.primitive_.semi_extents = source.semi_axes; break;
      case PrimitiveKind::kNone: break;
    }
  }
  model.mass_ = ComputeMassProperties(model.mesh_, params.density);
  if (mass) {
    model.mass_.inertia_com *= *mass / model.mass_.mass;
    model.mass_.mass = *mass;
    model.mass_.mass_overridden = true;
  }
  if (has_com) {
    // Inertia stays the uniform-density one about the uniform CM, shifted by parallel axes.
    const Eigen::Vector3d d = com - model.mass_.uniform_com_O;
    model.mass_.inertia_com -= model.mass_.mass * (d.squaredNorm() * Eigen::Matrix3d::Identity() - d * d.transpose());
    model.mass_.com_O = com;
    model.mass_.com_overridden = true;
  }
  model.bbox_O_ = Bounds(model.mesh_);
  model.area_ = 0.0;
  for (const auto& t : model.mesh_.triangles) {
    const auto& a = model.mesh_.vertices[static_cast<std::size_t>(t[0])];
    model.area_ += 0.5 * (model.mesh_.vertices[static_cast<std::size_t>(t[1])] - a).cross(model.mesh_.vertices[static_cast<std::size_t>(t[2])] - a).norm();
  }
  model.shell_ = SamplePointShell(model.mesh_, params);
  model.cylinder_ = ComputeInscribedCylinder(model.mesh_, model.shell_, model.mass_.com_O, params.gravity_O);

  model.bvh_ = MakeBvh(model.mesh_);
  model.obb_bvh_ = MakeObbBvh(model.mesh_);
  model.inside_ = std::make_unique<InsideTester>(model.mesh_);

  hasher.UpdateValue(model.mass_.mass);
  hasher.Update(model.mass_.com_O.data(), sizeof(double) * 3);
  hasher.UpdateValue(params.point_spacing);
  hasher.UpdateValue(params.decimate_triangles);
  hasher.UpdateValue(params.neighbor_radius);
  hasher.UpdateValue(params.candidate_factor);
  hasher.UpdateValue(params.seed);
  model.content_hash_ = hasher.HexDigest();
  return model;
}

ObjectModel TransformObject(const ObjectModel& model, const Eigen::Isometry3d& X_NO) {
  Require(X_NO.matrix().allFinite() && (X_NO.linear().transpose() * X_NO.linear() - Eigen::Matrix3d::Identity()).norm() < 1e-9 &&
              X_NO.linear().determinant() > 0,
          "TransformObject: X_NO is not a finite rigid transform");
  const Eigen::Matrix3d R = X_NO.linear();
  ObjectModel out;
  out.name_ = model.name_;
  out.source_path_ = model.source_path_;
  out.mesh_scale_ = model.mesh_scale_;
  out.report_ = model.report_;
  out.params_ = model.params_;
  out.params_.gravity_O = R * model.params_.gravity_O;
  if (out.params_.com_O) out.params_.com_O = X_NO * *out.params_.com_O;
  out.mesh_ = model.mesh_;
  for (auto& v : out.mesh_.vertices) v = X_NO * v;
  out.mass_ = model.mass_;
  out.primitive_ = model.primitive_;
  out.primitive_.X_OS = X_NO * model.primitive_.X_OS;
  out.mass_.com_O = X_NO * model.mass_.com_O;
  out.mass_.uniform_com_O = X_NO * model.mass_.uniform_com_O;
  out.mass_.inertia_com = R * model.mass_.inertia_com * R.transpose();
  out.bbox_O_ = Bounds(out.mesh_);
  out.area_ = model.area_;
  out.shell_ = model.shell_;
  for (std::size_t k = 0; k < out.shell_.size(); ++k) {
    out.shell_.p_O[k] = X_NO * model.shell_.p_O[k];
    out.shell_.n_O[k] = R * model.shell_.n_O[k];
    out.shell_.s_O[k] = R * model.shell_.s_O[k];
    out.shell_.t_O[k] = R * model.shell_.t_O[k];
  }
  out.cylinder_ = model.cylinder_;
  out.cylinder_.up_O = R * model.cylinder_.up_O;
  out.bvh_ = MakeBvh(out.mesh_);
  out.obb_bvh_ = MakeObbBvh(out.mesh_);
  out.inside_ = std::make_unique<InsideTester>(out.mesh_);
  Hasher hasher;
  hasher.Update(model.content_hash_.data(), model.content_hash_.size());
  hasher.Update(X_NO.matrix().data(), sizeof(double) * 16);
  out.content_hash_ = hasher.HexDigest();
  return out;
}

}  // namespace graspmap::objects
