// graspmap._graspmap: the compiled half of `import graspmap` (python/graspmap/__init__.py
// is the other). Results are what the CLI's --json prints (cli/commands.h builds both),
// converted to Python objects with numeric lists as NumPy arrays; map columns are NumPy
// views of the loaded map, without a copy. Long calls release the GIL.
#include <cmath>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include <fmt/format.h>
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include "cli/commands.h"
#include "graspmap/core/error.h"
#include "graspmap/core/paths.h"
#include "graspmap/pipeline/map.h"
#include "graspmap/server/engine.h"
#include "graspmap/store/map_file.h"

namespace py = pybind11;
using nlohmann::json;

namespace graspmap::python {
namespace {

// JSON to Python: objects to dicts, arrays of numbers to 1-D float64 arrays, arrays of
// equally long arrays of numbers to 2-D ones, everything else as itself.
py::object ToPython(const json& j) {
  switch (j.type()) {
    case json::value_t::null: return py::none();
    case json::value_t::boolean: return py::bool_(j.get<bool>());
    case json::value_t::number_integer: return py::int_(j.get<std::int64_t>());
    case json::value_t::number_unsigned: return py::int_(j.get<std::uint64_t>());
    case json::value_t::number_float: return py::float_(j.get<double>());
    case json::value_t::string: return py::str(j.get<std::string>());
    case json::value_t::object: {
      py::dict d;
      for (const auto& [key, value] : j.items()) d[py::str(key)] = ToPython(value);
      return d;
    }
    case json::value_t::array: {
      const auto numbers = [](const json& a) {
        return !a.empty() && std::all_of(a.begin(), a.end(), [](const json& x) { return x.is_number(); });
      };
      if (numbers(j)) {
        py::array_t<double> out(static_cast<py::ssize_t>(j.size()));
        auto v = out.mutable_unchecked<1>();
        for (std::size_t i = 0; i < j.size(); ++i) v(static_cast<py::ssize_t>(i)) = j[i].get<double>();
        return out;
      }
      if (!j.empty() && j[0].is_array() && numbers(j[0]) &&
          std::all_of(j.begin(), j.end(), [&](const json& row) { return row.is_array() && row.size() == j[0].size() && numbers(row); })) {
        py::array_t<double> out({static_cast<py::ssize_t>(j.size()), static_cast<py::ssize_t>(j[0].size())});
        auto v = out.mutable_unchecked<2>();
        for (std::size_t r = 0; r < j.size(); ++r)
          for (std::size_t c = 0; c < j[0].size(); ++c) v(static_cast<py::ssize_t>(r), static_cast<py::ssize_t>(c)) = j[r][c].get<double>();
        return out;
      }
      py::list l;
      for (const auto& x : j) l.append(ToPython(x));
      return l;
    }
    default: return py::none();
  }
}

// A pose argument: a 4x4 rigid transform or 7 numbers x y z qw qx qy qz, checked as the
// CLI checks --pose (cli ParsePose), so that both refuse the same input with one message.
Eigen::Isometry3d PoseArg(const py::handle& value, const std::string& name) {
  const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(value);
  Require(a && ((a.ndim() == 2 && a.shape(0) == 4 && a.shape(1) == 4) || (a.ndim() == 1 && a.size() == 7)),
          "{}: need a 4x4 matrix or 7 numbers (x y z qw qx qy qz), got {}", name, py::repr(value).cast<std::string>());
  std::string text;
  for (py::ssize_t i = 0; i < a.size(); ++i) text += fmt::format("{}{:.17g}", i ? " " : "", a.data()[i]);
  return cli::ParsePose(text, name);
}

Eigen::Vector3d Vec3Arg(const py::handle& value, const std::string& name) {
  const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(value);
  Require(a && a.size() == 3, "{}: need 3 numbers, got {}", name, py::repr(value).cast<std::string>());
  const Eigen::Vector3d v(a.data()[0], a.data()[1], a.data()[2]);
  Require(v.allFinite(), "{} = ({}, {}, {}): need finite numbers", name, v.x(), v.y(), v.z());
  return v;
}

py::array_t<double> Matrix4(const Eigen::Isometry3d& X) {
  py::array_t<double> out({4, 4});
  auto v = out.mutable_unchecked<2>();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) v(r, c) = X.matrix()(r, c);
  return out;
}

// ---------------------------------------------------------------------------------------
// Hands and objects.

class Hand {
 public:
  explicit Hand(const std::string& name_or_sidecar) {
    py::gil_scoped_release release;
    model_ = std::make_shared<const hands::HandModel>(hands::LoadHand(hands::ResolveHandPath(name_or_sidecar)));
  }
  const hands::HandModel& model() const { return *model_; }
  // The finger workspaces at `resolution`, built or read from the cache once per Hand.
  // Each caller holds its own reference: another thread asking for another resolution
  // replaces the Hand's, never the one a running plan() uses.
  std::shared_ptr<const hands::HandWorkspace> Workspace(double resolution, const std::string& cache_dir) {
    std::lock_guard lock(mutex_);
    if (!workspace_ || workspace_->params.resolution != resolution) {
      hands::WorkspaceParams wp;
      wp.resolution = resolution;
      hands::Validate(wp);
      const auto dir = cache_dir.empty() ? CacheDir() : std::filesystem::path(cache_dir);
      workspace_ = std::make_shared<const hands::HandWorkspace>(hands::LoadOrBuildWorkspace(*model_, wp, dir).workspace);
    }
    return workspace_;
  }

 private:
  std::shared_ptr<const hands::HandModel> model_;
  std::mutex mutex_;
  std::shared_ptr<const hands::HandWorkspace> workspace_;
};

class Object {
 public:
  explicit Object(const cli::ObjectOptions& options) {
    py::gil_scoped_release release;
    model_ = std::make_shared<const objects::ObjectModel>(cli::LoadObjectWith(options, ""));
  }
  const objects::ObjectModel& model() const { return *model_; }

 private:
  std::shared_ptr<const objects::ObjectModel> model_;
};

std::optional<Eigen::Vector3d> OptionalVec3(const py::object& value, const char* name) {
  if (value.is_none()) return std::nullopt;
  return Vec3Arg(value, name);
}

py::dict Points(const objects::PointShell& shell) {
  const auto n = static_cast<py::ssize_t>(shell.size());
  auto vectors = [&](const std::vector<Eigen::Vector3d>& v) {
    py::array_t<double> out({n, py::ssize_t{3}});
    auto a = out.mutable_unchecked<2>();
    for (py::ssize_t i = 0; i < n; ++i)
      for (int c = 0; c < 3; ++c) a(i, c) = v[static_cast<std::size_t>(i)](c);
    return out;
  };
  py::dict d;
  d["p"] = vectors(shell.p_O);
  d["n"] = vectors(shell.n_O);
  d["s"] = vectors(shell.s_O);
  d["neighbor_begin"] = py::array_t<int>(static_cast<py::ssize_t>(shell.neighbor_begin.size()), shell.neighbor_begin.data());
  d["neighbors"] = py::array_t<int>(static_cast<py::ssize_t>(shell.neighbors.size()), shell.neighbors.data());
  d["spacing"] = shell.spacing;
  return d;
}

// ---------------------------------------------------------------------------------------
// Maps.

class Map {
 public:
  explicit Map(const std::string& path) : path_(path) {
    py::gil_scoped_release release;
    data_ = std::make_shared<const store::MapData>(store::ReadMap(path));
  }
  const store::MapData& data() const { return *data_; }
  const std::string& path() const { return path_; }
  // The map as the server holds it, made on first use (the rating's derived data).
  const server::ServedMap& Served() {
    std::lock_guard lock(mutex_);
    if (!served_) served_ = std::make_shared<const server::ServedMap>(data_->attrs.hand_name + "/" + data_->attrs.object_name, path_, *data_);
    return *served_;
  }

 private:
  std::string path_;
  std::shared_ptr<const store::MapData> data_;
  std::mutex mutex_;
  std::shared_ptr<const server::ServedMap> served_;
};

// A read-only NumPy view of a map column, kept alive by the Map object `owner`.
template <typename T>
py::array View(const std::vector<T>& column, std::vector<py::ssize_t> shape, const py::object& owner) {
  py::array_t<T> a(shape, column.data(), owner);
  a.attr("setflags")(py::arg("write") = false);
  return a;
}

py::dict Columns(const py::object& self, bool poses) {
  const Map& map = self.cast<const Map&>();
  const auto& d = map.data();
  const auto P = static_cast<py::ssize_t>(d.num_poses());
  const py::ssize_t F = d.num_fingers, Q = d.num_joints;
  py::dict c;
  if (poses) {
    c["voxel"] = View(d.voxel, {P}, self);
    c["orientation"] = View(d.orientation, {P}, self);
    c["epsilon"] = View(d.epsilon, {P}, self);
    c["region_size"] = View(d.region_size, {P, F}, self);
    c["q_goal"] = View(d.q_goal, {P, Q}, self);
    c["contact_p"] = View(d.contact_p, {P, F, 3}, self);
    c["contact_n"] = View(d.contact_n, {P, F, 3}, self);
    c["max_weight"] = View(d.max_weight, {P}, self);
    if (d.has_safe_weight()) c["safe_weight"] = View(d.safe_weight, {P}, self);
    c["finger_mask"] = View(d.finger_mask, {P}, self);
    // Schema 7 (store/SCHEMA.md): closing fingers' preshape, contact links and patches.
    constexpr py::ssize_t K = store::kPatchContacts;
    c["preshape"] = View(d.preshape, {P}, self);
    c["contact_link"] = View(d.contact_link, {P, F}, self);
    c["patch_p"] = View(d.patch_p, {P, F, K, 3}, self);
    c["patch_n"] = View(d.patch_n, {P, F, K, 3}, self);
    c["patch_link"] = View(d.patch_link, {P, F, K}, self);
    c["palm_offset"] = View(d.palm_offset, {P, 3}, self);
  } else {
    c["valid_count"] = View(d.valid_count, {d.n[0], d.n[1], d.n[2]}, self);
    c["first_pose"] = View(d.first_pose, {static_cast<py::ssize_t>(d.first_pose.size())}, self);
    c["nearest_valid"] = View(d.nearest_valid, {static_cast<py::ssize_t>(d.nearest_valid.size())}, self);
  }
  return c;
}

std::int64_t CheckedVoxel(const store::MapData& d, std::int64_t v) {
  Require(v >= 0 && v < d.num_voxels(), "voxel = {}; the map has voxels 0..{}", v, d.num_voxels() - 1);
  return v;
}
// plan(preshape=): None (the first), a name or an index (Hand.info()['preshapes']).
int PreshapeArg(const hands::HandModel& hand, const py::object& preshape) {
  if (preshape.is_none()) return 0;
  if (py::isinstance<py::int_>(preshape)) {
    const auto i = preshape.cast<std::int64_t>();
    Require(i >= 0 && static_cast<std::size_t>(i) < hand.preshapes().size(), "preshape = {}: hand {} has preshapes 0..{}", i,
            hand.name(), hand.preshapes().size() - 1);
    return static_cast<int>(i);
  }
  Require(py::isinstance<py::str>(preshape), "preshape: need None, a name or an index");
  return cli::ParsePreshape(preshape.cast<std::string>(), hand, "preshape");
}

std::size_t CheckedRow(const store::MapData& d, std::int64_t row) {
  Require(row >= 0 && static_cast<std::size_t>(row) < d.num_poses(), "row = {}; the map has pose rows 0..{}", row,
          static_cast<std::int64_t>(d.num_poses()) - 1);
  return static_cast<std::size_t>(row);
}

// X_OP of a map row: the voxel centre and R_OP (eq. 4.5-4.6).
Eigen::Isometry3d PoseOf(const store::MapData& d, std::size_t row) {
  const float* q = &d.orientations[4 * static_cast<std::size_t>(d.orientation[row])];
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
  X.translation() = d.grid().Center(d.voxel[row]);
  return X;
}

json PoseJson(const Eigen::Isometry3d& X) {
  const Eigen::Quaterniond q(X.linear());
  return {{"p", {X.translation().x(), X.translation().y(), X.translation().z()}}, {"q_wxyz", {q.w(), q.x(), q.y(), q.z()}}};
}

// A rated pose as `graspmap query --json` prints a candidate.
json CandidateJson(const server::ServedMap& map, const Eigen::Isometry3d& X_WO, const server::RatedPose& rp) {
  const server::GraspView v = server::ViewGrasp(map, rp.row);
  json contacts = json::array();
  for (const auto& c : v.contacts)
    contacts.push_back({{"finger", map.data().attrs.finger_names[c.finger]}, {"p_O", {c.p_O.x(), c.p_O.y(), c.p_O.z()}},
                        {"n_O", {c.n_O.x(), c.n_O.y(), c.n_O.z()}}, {"region_size", c.region_size}});
  const auto& t = rp.terms;
  return {{"rank", rp.rank},
          {"lambda", rp.lambda},
          {"row", rp.row},
          {"X_WT", PoseJson(server::PoseOfRow(map, X_WO, rp.row))},
          {"voxel", v.voxel},
          {"orientation", v.orientation},
          {"epsilon", v.epsilon},
          {"max_weight_N", v.max_weight},
          {"safe_weight_N", std::isnan(v.safe_weight) ? json() : json(v.safe_weight)},
          {"weight_N", rp.weight},
          {"region_size_sum", v.region_size_sum},
          {"q_goal", std::vector<double>(v.q_goal.begin(), v.q_goal.end())},
          {"contacts", contacts},
          {"terms", {{"f1", t.f1}, {"f2", t.f2}, {"f3", t.f3}, {"theta_align", t.theta_align}, {"theta_tot", t.theta_tot},
                     {"theta_roll", t.theta_roll}}}};
}

// The scene of `graspmap query --scene` as a dict: planes [{n_W, offset}], boxes
// [{X_WB: {p, q_wxyz}, half_extents}], approach_distance.
server::Scene SceneArg(const py::dict& scene) {
  server::Scene s;
  for (const auto& [key, value] : scene) {
    const auto k = key.cast<std::string>();
    Require(k == "planes" || k == "boxes" || k == "approach_distance", "scene: unknown key \"{}\"; known: planes, boxes, approach_distance", k);
  }
  if (scene.contains("planes")) {
    int i = 0;
    for (const auto& p : scene["planes"].cast<py::list>()) {
      const auto d = p.cast<py::dict>();
      const std::string where = fmt::format("scene.planes[{}]", i++);
      Require(d.contains("n_W") && d.contains("offset"), "{}: need n_W and offset", where);
      s.planes.push_back({Vec3Arg(d["n_W"], where + ".n_W"), d["offset"].cast<double>()});
    }
  }
  if (scene.contains("boxes")) {
    int i = 0;
    for (const auto& b : scene["boxes"].cast<py::list>()) {
      const auto d = b.cast<py::dict>();
      const std::string where = fmt::format("scene.boxes[{}]", i++);
      Require(d.contains("X_WB") && d.contains("half_extents"), "{}: need X_WB and half_extents", where);
      const auto X = d["X_WB"].cast<py::dict>();
      py::list pose;
      for (const auto& x : X["p"]) pose.append(x);
      for (const auto& x : X.contains("q_wxyz") ? py::list(X["q_wxyz"]) : py::list(py::make_tuple(1, 0, 0, 0))) pose.append(x);
      s.boxes.push_back({PoseArg(pose, where + ".X_WB"), Vec3Arg(d["half_extents"], where + ".half_extents")});
    }
  }
  if (scene.contains("approach_distance")) s.approach_distance = scene["approach_distance"].cast<double>();
  server::Validate(s);
  return s;
}

}  // namespace
}  // namespace graspmap::python

PYBIND11_MODULE(_graspmap, m) {
  using namespace graspmap;
  using namespace graspmap::python;
  m.doc() = "graspmap: graspability maps for multi-finger hands (Hertkorn 2015, Ch. 3-4); see python/README.md";
  py::register_exception<Error>(m, "Error", PyExc_ValueError);
  m.attr("__version__") = Version();

  py::class_<Hand, std::shared_ptr<Hand>>(m, "Hand", "A hand model: a bundled hand's name or a sidecar .toml path")
      .def(py::init<const std::string&>(), py::arg("name_or_sidecar"))
      .def_property_readonly("name", [](const Hand& h) { return h.model().name(); })
      .def_property_readonly("dof", [](const Hand& h) { return h.model().num_dofs(); })
      .def_property_readonly("fingers", [](const Hand& h) {
        std::vector<std::string> names;
        for (const auto& f : h.model().fingers()) names.push_back(f.name);
        return names;
      })
      .def_property_readonly("warnings", [](const Hand& h) { return h.model().warnings(); })
      .def("info", [](const Hand& h) { return ToPython(cli::HandInfoJson(h.model())); }, "What `graspmap hand info --json` prints")
      .def(
          "fk",
          [](const Hand& h, const std::optional<std::vector<double>>& q) {
            // Fingers and links in the hand's order (issue 42: a JSON object's keys come
            // sorted, so fingers ran index, little, ... against Hand.fingers' thumb, index, ...).
            const json j = cli::HandFkJson(h.model(), q.value_or(std::vector<double>{}), "q");
            py::dict out = ToPython(j);
            py::dict fingers, links;
            for (const auto& f : h.model().fingers()) fingers[py::str(f.name)] = ToPython(j["fingers"][f.name]);
            for (const auto& l : h.model().links()) links[py::str(l.name)] = ToPython(j["links"][l.name]);
            out["fingers"] = fingers;
            out["links"] = links;
            return out;
          },
          py::arg("q") = py::none(), "Forward kinematics at q (default: open), as `graspmap hand fk --json`")
      .def("__repr__", [](const Hand& h) { return fmt::format("<graspmap.Hand {} ({} dof)>", h.model().name(), h.model().num_dofs()); });

  py::class_<Object, std::shared_ptr<Object>>(m, "Object", "An object: a primitive, ycb:NAME, a mesh file or an object .toml")
      .def(py::init([](const std::string& spec, std::optional<double> radius, std::optional<double> height, const py::object& size,
                       const py::object& radii, std::optional<double> mass, const py::object& com, const py::object& gravity,
                       const std::string& name, double scale, double spacing, std::uint64_t seed, int decimate) {
             cli::ObjectOptions o;
             o.spec = spec;
             o.radius = radius;
             o.height = height;
             o.size = OptionalVec3(size, "size");
             o.radii = OptionalVec3(radii, "radii");
             o.mass = mass;
             o.com = OptionalVec3(com, "com");
             o.gravity = OptionalVec3(gravity, "gravity");
             o.name = name;
             o.scale = scale;
             o.spacing = spacing;
             o.seed = seed;
             o.decimate = decimate;
             return std::make_shared<Object>(o);
           }),
           py::arg("spec"), py::kw_only(), py::arg("radius") = py::none(), py::arg("height") = py::none(),
           py::arg("size") = py::none(), py::arg("radii") = py::none(), py::arg("mass") = py::none(), py::arg("com") = py::none(),
           py::arg("gravity") = py::none(), py::arg("name") = "", py::arg("scale") = 1.0,
           py::arg("spacing") = objects::ObjectParams{}.point_spacing, py::arg("seed") = 1, py::arg("decimate") = 0)
      .def_property_readonly("name", [](const Object& o) { return o.model().name(); })
      .def("info", [](const Object& o) { return ToPython(cli::ObjectInfoJson(o.model())); }, "What `graspmap object info --json` prints")
      .def(
          "sample",
          [](const Object& o, const std::string& points) {
            Require(points == "shell" || points == "vertices", "points = {}; need shell or vertices", points);
            if (points == "shell") return Points(o.model().shell());
            return Points(objects::VertexPoints(o.model().mesh()));
          },
          py::arg("points") = "shell",
          "The point shell (or the mesh vertices) as arrays p, n (inward), s [N, 3] and the neighbour lists (CSR)")
      .def("__repr__", [](const Object& o) { return fmt::format("<graspmap.Object {}>", o.model().name()); });

  m.def(
      "_quality",
      [](const std::string& text) {
        json out;
        {
          py::gil_scoped_release release;
          out = cli::EvaluateQuality(text, "quality()");
        }
        return ToPython(out);
      },
      py::arg("contacts_json"));

  m.def(
      "icr",
      [](const Object& object, const std::vector<double>& contacts, const std::string& points, double mu, int cone_edges,
         const std::string& contact_model, double alpha, const std::string& torque_reference, const std::string& torque_scale,
         const std::string& growth, const std::string& inclusion) {
        cli::IcrOptions o;
        o.points = points;
        o.mu = mu;
        o.cone_edges = cone_edges;
        o.contact_model = contact_model;
        o.alpha = alpha;
        o.torque_reference = torque_reference;
        o.torque_scale = torque_scale;
        o.growth = growth;
        o.inclusion = inclusion;
        json out;
        {
          py::gil_scoped_release release;
          out = cli::IcrJson(object.model(), contacts, o);
        }
        return ToPython(out);
      },
      py::arg("object"), py::arg("contacts"), py::kw_only(), py::arg("points") = "shell",
      py::arg("mu") = cli::IcrOptions{}.mu, py::arg("cone_edges") = cli::IcrOptions{}.cone_edges,
      py::arg("contact_model") = "point", py::arg("alpha") = cli::IcrOptions{}.alpha, py::arg("torque_reference") = "com",
      py::arg("torque_scale") = "1", py::arg("growth") = "bfs", py::arg("inclusion") = cli::IcrOptions{}.inclusion,
      "Independent contact regions of a prototype grasp (point ids), as `graspmap icr --json`");

  m.def(
      "plan",
      [](Hand& hand, const Object& object, const py::object& X_OP, double mu, int cone_edges, double friction_safety,
         double alpha, const std::string& inclusion, std::uint64_t seed, double resolution, const std::string& init,
         const std::vector<std::string>& fingers, bool optimal, const std::string& cache_dir, const py::object& preshape) {
        const Eigen::Isometry3d pose = PoseArg(X_OP, "X_OP");
        pipeline::PlannerParams params;
        params.preshape = PreshapeArg(hand.model(), preshape);
        params.grasp.mu = mu;
        params.grasp.cone_edges = cone_edges;
        params.friction_safety = friction_safety;
        params.icr.alpha = alpha;
        params.icr.inclusion = pipeline::ParseInclusionTest(inclusion, "plan() (inclusion)");
        params.gravity_O = object.model().params().gravity_O;
        params.optimal = optimal;
        std::string names;
        for (const auto& f : fingers) names += (names.empty() ? "" : ",") + f;
        params.fingers = cli::ParseFingerMask(names, hand.model(), "fingers");
        Require(init == "random" || init == "closest", "init = {}; need random (Alg. 10) or closest (Alg. 3)", init);
        params.init = init == "closest" ? pipeline::InitialGrasp::kClosest : pipeline::InitialGrasp::kRandom;
        pipeline::Validate(params, "plan()");
        json out;
        {
          py::gil_scoped_release release;
          const std::shared_ptr<const hands::HandWorkspace> ws = hand.Workspace(resolution, cache_dir);  // held for the call
          pipeline::PlanResult res;
          out = cli::PlanJson(hand.model(), *ws, object.model(), pose, params, seed, res);
        }
        return ToPython(out);
      },
      py::arg("hand"), py::arg("object"), py::arg("X_OP"), py::kw_only(), py::arg("mu") = pipeline::GraspParams{}.mu,
      py::arg("cone_edges") = pipeline::GraspParams{}.cone_edges,
      py::arg("friction_safety") = pipeline::PlannerParams{}.friction_safety, py::arg("alpha") = pipeline::IcrParams{}.alpha,
      py::arg("inclusion") = std::string(pipeline::InclusionTestName(pipeline::IcrParams{}.inclusion)), py::arg("seed") = 1,
      py::arg("resolution") = hands::WorkspaceParams{}.resolution, py::arg("init") = "random",
      py::arg("fingers") = std::vector<std::string>{}, py::arg("optimal") = false, py::arg("cache_dir") = "",
      py::arg("preshape") = py::none(),
      "Plan one palm pose X_OP (object frame): reachable ICRs, goal grasp, weights, as `graspmap plan --json`");

  py::class_<Map, std::shared_ptr<Map>>(m, "Map", "A graspability map file (store/SCHEMA.md), read whole")
      // A str or any os.PathLike (issue 42: Map(Path) was a TypeError); a missing file is
      // FileNotFoundError, as open() says it.
      .def(py::init([](const std::filesystem::path& path) {
             std::error_code ec;
             if (!std::filesystem::exists(path, ec)) {
               PyErr_SetObject(PyExc_FileNotFoundError,
                               py::make_tuple(ENOENT, "map file not found", path.string()).ptr());
               throw py::error_already_set();
             }
             return std::make_shared<Map>(path.string());
           }),
           py::arg("path"))
      .def_property_readonly("path", &Map::path)
      .def_property_readonly("meta", [](const Map& map) { return ToPython(cli::MapInfoJson(map.data(), map.path())); },
                             "What `graspmap map info --json` prints")
      .def_property_readonly("poses", [](const py::object& self) { return Columns(self, true); },
                             "The /poses columns as read-only NumPy views: [P], [P, F], [P, Q] or [P, F, 3]")
      .def_property_readonly("voxels", [](const py::object& self) { return Columns(self, false); },
                             "The /voxels columns: valid_count [n0, n1, n2], first_pose [n + 1], nearest_valid [n]")
      .def_property_readonly("grid", [](const Map& map) {
        const auto& d = map.data();
        py::dict g;
        g["n"] = py::make_tuple(d.n[0], d.n[1], d.n[2]);
        g["p_min"] = py::make_tuple(d.p_min[0], d.p_min[1], d.p_min[2]);
        g["resolution"] = d.resolution;
        return g;
      })
      .def_property_readonly("orientations", [](const py::object& self) {
        const auto& d = self.cast<const Map&>().data();
        return View(d.orientations, {static_cast<py::ssize_t>(d.num_orientations()), 4}, self);
      }, "R_OP of each orientation index as qw qx qy qz [O, 4]")
      .def_property_readonly("num_poses", [](const Map& map) { return map.data().num_poses(); })
      .def("__len__", [](const Map& map) { return map.data().num_poses(); })
      .def(
          "pose_of", [](const Map& map, std::int64_t row) { return Matrix4(PoseOf(map.data(), CheckedRow(map.data(), row))); },
          py::arg("row"), "X_OP of pose row `row`: the palm pose in the object frame, 4x4")
      .def(
          "plan_seed",
          [](const Map& map, std::int64_t row) {
            return cli::PlanSeedOfRow(map.data(), CheckedRow(map.data(), row));
          },
          py::arg("row"), "The seed the build planned row `row` with: plan(..., seed=...) replays it")
      .def(
          "rows_in_voxel",
          [](const Map& map, std::int64_t v) {
            const auto& d = map.data();
            const auto k = static_cast<std::size_t>(CheckedVoxel(d, v));
            return py::module_::import("builtins").attr("range")(d.first_pose[k], d.first_pose[k + 1]);
          },
          py::arg("voxel"), "The pose rows of voxel v (a range)")
      .def(
          "voxel_center", [](const Map& map, std::int64_t v) {
            const Eigen::Vector3d c = map.data().grid().Center(CheckedVoxel(map.data(), v));
            return py::make_tuple(c.x(), c.y(), c.z());
          }, py::arg("voxel"))
      .def("__repr__", [](const Map& map) {
        return fmt::format("<graspmap.Map {} on {}: {} poses ({})>", map.data().attrs.hand_name, map.data().attrs.object_name,
                           map.data().num_poses(), map.path());
      });

  m.def(
      "rate",
      [](Map& map, const py::object& hand_pose, const py::object& velocity, const py::object& object_pose,
         const py::object& gravity, const py::object& init_orientation, int candidates, double w4, double w5, double w6,
         const std::optional<py::dict>& scene, const std::string& weight, double min_weight) {
        server::RateRequest r;
        Require(weight == "safe" || weight == "max", "weight = \"{}\"; need \"safe\" or \"max\"", weight);
        r.weight_kind = weight == "safe" ? server::WeightKind::kSafe : server::WeightKind::kMax;
        r.min_weight = min_weight;
        r.X_WE = PoseArg(hand_pose, "hand_pose");
        r.v_user_W = Vec3Arg(velocity, "velocity");
        r.X_WO = object_pose.is_none() ? Eigen::Isometry3d::Identity() : PoseArg(object_pose, "object_pose");
        r.gravity_W = Vec3Arg(gravity, "gravity");
        r.R_init_W = Eigen::Quaterniond(r.X_WE.linear());
        if (!init_orientation.is_none()) {
          const auto q = py::array_t<double, py::array::forcecast>::ensure(init_orientation);
          Require(q && q.size() == 4, "init_orientation: need 4 numbers (qw qx qy qz)");
          r.R_init_W = Eigen::Quaterniond(q.data()[0], q.data()[1], q.data()[2], q.data()[3]);
        }
        Require(candidates >= 0, "candidates = {}; need >= 0", candidates);
        r.max_candidates = candidates;
        r.weights = {w4, w5, w6};
        if (scene) r.scene = SceneArg(*scene);
        json out;
        {
          py::gil_scoped_release release;
          const auto& served = map.Served();
          server::Validate(r);
          server::RateScratch scratch;
          const server::RateResult res = server::RateTargetPose(served, r, scratch);
          json ranked = json::array();
          out = {{"reason", server::ToString(res.reason)},
                 {"candidate_count", res.candidate_count},
                 {"scene_skipped", res.scene_skipped},
                 {"weight_used", server::ToString(res.weight_kind)},
                 {"below_min_weight", res.below_min_weight},
                 {"p_o_W", {res.p_o_W.x(), res.p_o_W.y(), res.p_o_W.z()}},
                 {"p_out_W", {res.p_out_W.x(), res.p_out_W.y(), res.p_out_W.z()}}};
          if (res.reason == server::RateReason::kTargetFound) {
            out["target"] = CandidateJson(served, r.X_WO, res.target);
            for (const auto& rp : res.ranked) ranked.push_back(CandidateJson(served, r.X_WO, rp));
          }
          out["candidates"] = ranked;
        }
        return ToPython(out);
      },
      py::arg("map"), py::arg("hand_pose"), py::arg("velocity"), py::kw_only(), py::arg("object_pose") = py::none(),
      py::arg("gravity") = py::make_tuple(0.0, 0.0, -1.0), py::arg("init_orientation") = py::none(), py::arg("candidates") = 0,
      py::arg("w4") = server::RatingWeights{}.w4, py::arg("w5") = server::RatingWeights{}.w5,
      py::arg("w6") = server::RatingWeights{}.w6, py::arg("scene") = py::none(), py::arg("weight") = "safe",
      py::arg("min_weight") = 0.0,
      "Rate the target grasp pose for a hand at hand_pose (world) moving at velocity (m/s), in process (thesis 4.3.1), "
      "as `graspmap query --json` prints it. f3 and min_weight (N) use weight: \"safe\" (the map's liftable promise, "
      "safe_weight) or \"max\" (max_weight, the thesis's f3)");
}
