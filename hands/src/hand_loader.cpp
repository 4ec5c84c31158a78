// Hand loading: sidecar TOML (toml++) + URDF (urdfdom, with tinyxml2 for file order).
#include <cmath>
#include <fstream>
#include <map>
#include <unordered_map>
#include <numbers>
#include <set>
#include <sstream>

#include <Eigen/SVD>
#include <console_bridge/console.h>
#include <tinyxml2.h>
#include <toml++/toml.h>
#include <urdf_parser/urdf_parser.h>

#include "collision_geometry.h"
#include "graspmap/core/error.h"
#include "graspmap/core/hash.h"
#include "graspmap/core/mesh_file.h"
#include "graspmap/core/names.h"
#include "graspmap/core/paths.h"
#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/kinematics.h"

namespace graspmap::hands {

std::string_view GraspMethodName(GraspMethod method) {
  switch (method) {
    case GraspMethod::kIcr: return "icr";
    case GraspMethod::kClose: return "close";
  }
  return "?";
}

bool HandModel::has_closing_fingers() const {
  return std::any_of(fingers_.begin(), fingers_.end(), [](const Finger& f) { return f.method == GraspMethod::kClose; });
}

std::string_view JointTypeName(JointType type) {
  switch (type) {
    case JointType::kRevolute: return "revolute";
    case JointType::kContinuous: return "continuous";
    case JointType::kPrismatic: return "prismatic";
    case JointType::kFixed: return "fixed";
  }
  return "?";
}

int HandModel::FindLink(std::string_view name) const {
  for (std::size_t i = 0; i < links_.size(); ++i) {
    if (links_[i].name == name) return static_cast<int>(i);
  }
  return -1;
}
int HandModel::FindJoint(std::string_view name) const {
  for (std::size_t i = 0; i < joints_.size(); ++i) {
    if (joints_[i].name == name) return static_cast<int>(i);
  }
  return -1;
}
int HandModel::FindFinger(std::string_view name) const {
  for (std::size_t i = 0; i < fingers_.size(); ++i) {
    if (fingers_[i].name == name) return static_cast<int>(i);
  }
  return -1;
}
Eigen::VectorXd HandModel::q_lower() const {
  Eigen::VectorXd q(num_dofs());
  for (int i = 0; i < num_dofs(); ++i) q[i] = joints_[dof_joints_[i]].lower;
  return q;
}
Eigen::VectorXd HandModel::q_upper() const {
  Eigen::VectorXd q(num_dofs());
  for (int i = 0; i < num_dofs(); ++i) q[i] = joints_[dof_joints_[i]].upper;
  return q;
}

Eigen::VectorXd FullJointValues(const HandModel& model, const Eigen::VectorXd& q) {
  Require(q.size() == model.num_dofs(), "hand {}: got {} joint values, need {} (independent joints)",
          model.name(), q.size(), model.num_dofs());
  Eigen::VectorXd full = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(model.joints().size()));
  for (std::size_t j = 0; j < model.joints().size(); ++j) {
    const Joint& joint = model.joints()[j];
    if (joint.dof >= 0) full[static_cast<Eigen::Index>(j)] = joint.coeff * q[joint.dof] + joint.offset;
  }
  return full;
}

namespace {

constexpr std::uintmax_t kMaxUrdfBytes = std::uintmax_t{64} << 20;
constexpr std::size_t kMaxUrdfElements = 10000;

}  // namespace

namespace {

// Collects urdfdom's console_bridge messages so that they end up in our error text
// instead of on stderr.
class CaptureHandler : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_WARN && last_.empty()) last_ = text;
  }
  std::string last_;
};

class Sidecar {
 public:
  explicit Sidecar(std::filesystem::path path) : path_(std::move(path)) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path_, ec)) Fail("{}: hand sidecar file not found", path_.string());
    try {
      table_ = toml::parse_file(path_.string());
    } catch (const toml::parse_error& e) {
      Fail("{}:{}:{}: TOML syntax error: {}", path_.string(), e.source().begin.line, e.source().begin.column,
           e.description());
    }
  }
  const std::filesystem::path& path() const { return path_; }
  const toml::table& table() const { return table_; }
  std::string file() const { return path_.filename().string(); }

  // Unknown keys are refused, as in job files: `[fingersx]` must not drop a finger silently.
  void Keys(const toml::table& t, std::string_view where, std::initializer_list<std::string_view> known) const {
    for (const auto& [key, value] : t)
      if (std::find(known.begin(), known.end(), key.str()) == known.end())
        Fail("{}: unknown key \"{}\" in {}; known: {}{}", path_.string(), key.str(), where, fmt::join(known, ", "),
             DidYouMean(key.str(), std::vector<std::string>(known.begin(), known.end())));
  }

  std::string String(const toml::table& t, std::string_view key, std::string_view where, bool required = true) const {
    const toml::node* node = t.get(key);
    if (node == nullptr) {
      if (required) Fail("{}: missing field {} in {}", path_.string(), key, where);
      return {};
    }
    const auto* s = node->as_string();
    if (s == nullptr) Fail("{}: field {} in {} must be a string", path_.string(), key, where);
    return s->get();
  }

  double Number(const toml::node& node, std::string_view key, std::string_view where) const {
    double value = 0.0;
    if (const auto* f = node.as_floating_point()) {
      value = f->get();
    } else if (const auto* i = node.as_integer()) {
      value = static_cast<double>(i->get());
    } else {
      Fail("{}: field {} in {} must be a number", path_.string(), key, where);
    }
    if (!std::isfinite(value)) Fail("{} = {} in {} [{}]; need a finite number", key, value, file(), where);
    return value;
  }

  double Number(const toml::table& t, std::string_view key, std::string_view where) const {
    const toml::node* node = t.get(key);
    if (node == nullptr) Fail("{}: missing field {} in [{}]", path_.string(), key, where);
    return Number(*node, key, where);
  }

  Eigen::Vector3d Vector3(const toml::table& t, std::string_view key, std::string_view where) const {
    const toml::node* node = t.get(key);
    if (node == nullptr) Fail("{}: missing field {} in [{}]", path_.string(), key, where);
    const auto* arr = node->as_array();
    if (arr == nullptr || arr->size() != 3) Fail("{}: field {} in [{}] must be an array of 3 numbers", path_.string(), key, where);
    Eigen::Vector3d v;
    for (int i = 0; i < 3; ++i) v[i] = Number(*arr->get(static_cast<std::size_t>(i)), key, where);
    return v;
  }

  Eigen::Vector3d UnitVector3(const toml::table& t, std::string_view key, std::string_view where) const {
    const Eigen::Vector3d v = Vector3(t, key, where);
    // stableNorm, and a scaled copy where the plain norm overflows: [1e308, 1e308, 0] must
    // not normalise to zero (other vectors keep the plain arithmetic, bit for bit).
    if (v.stableNorm() < 1e-9) Fail("{} = [{}, {}, {}] in {} [{}]; need a non-zero vector", key, v.x(), v.y(), v.z(), file(), where);
    return std::isfinite(v.norm()) ? v.normalized() : (v / v.cwiseAbs().maxCoeff()).normalized();
  }

 private:
  std::filesystem::path path_;
  toml::table table_;
};

Eigen::Isometry3d ToIsometry(const urdf::Pose& pose) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = Eigen::Vector3d(pose.position.x, pose.position.y, pose.position.z);
  X.linear() = Eigen::Quaterniond(pose.rotation.w, pose.rotation.x, pose.rotation.y, pose.rotation.z)
                   .normalized()
                   .toRotationMatrix();
  return X;
}

}  // namespace

class HandLoader {
 public:
  HandLoader(const std::filesystem::path& sidecar_path, const HandLoadOptions& options)
      : sidecar_(std::filesystem::absolute(sidecar_path)), options_(options) {}

  HandModel Load() {
    hasher_.UpdateFile(sidecar_.path());
    const toml::table& t = sidecar_.table();
    sidecar_.Keys(t, "the top level",
                  {"format", "name", "urdf", "palm_link", "approach_axis", "package_path", "torque_limits", "fingers", "open",
                   "closing", "preshapes"});
    if (const toml::node* f = t.get("format")) {
      const auto* i = f->as_integer();
      if (i == nullptr || i->get() != 1) Fail("format in {} must be 1 (the only sidecar format so far)", sidecar_.file());
    }
    model_.sidecar_path_ = sidecar_.path();
    model_.name_ = sidecar_.String(t, "name", "the top level");
    const std::string urdf_rel = sidecar_.String(t, "urdf", "the top level");
    model_.urdf_path_ = (sidecar_.path().parent_path() / urdf_rel).lexically_normal();
    ReadPackagePaths();
    ParseUrdf();
    ResolveMimics();
    ApplyTorqueLimits();
    if (options_.tree_only && !t.get("palm_link")) {
      model_.palm_link_ = 0;
      for (std::size_t l = 0; l < model_.links_.size(); ++l)
        if (model_.links_[l].parent_joint < 0) model_.palm_link_ = static_cast<int>(l);
      model_.approach_axis_P_ = Eigen::Vector3d::UnitZ();
      ReadOpenConfiguration();
      model_.content_hash_ = hasher_.HexDigest();
      return std::move(model_);
    }
    const std::string palm = sidecar_.String(t, "palm_link", "the top level");
    model_.palm_link_ = model_.FindLink(palm);
    if (model_.palm_link_ < 0)
      Fail("palm_link = \"{}\" in {}: no such link in {}{}", palm, sidecar_.file(), model_.urdf_path_.string(),
           DidYouMean(palm, LinkNames()));
    model_.approach_axis_P_ = sidecar_.UnitVector3(t, "approach_axis", "top level");
    ReadFingers();
    ReadOpenConfiguration();
    ChooseMethods();
    ReadClosing();
    ReadPreshapes();
    model_.content_hash_ = hasher_.HexDigest();
    return std::move(model_);
  }

 private:
  void ReadPackagePaths() {
    if (const toml::node* node = sidecar_.table().get("package_path")) {
      const auto* arr = node->as_array();
      if (arr == nullptr) Fail("{}: package_path must be an array of directory strings", sidecar_.path().string());
      for (const auto& item : *arr) {
        const auto* s = item.as_string();
        if (s == nullptr) Fail("{}: package_path must be an array of directory strings", sidecar_.path().string());
        package_paths_.push_back(sidecar_.path().parent_path() / s->get());
      }
    }
    for (const auto& p : options_.package_paths) package_paths_.push_back(p);
    for (const char* var : {"GRASPMAP_PACKAGE_PATH", "ROS_PACKAGE_PATH"}) {
      if (const char* env = std::getenv(var); env != nullptr) {
        std::stringstream ss(env);
        std::string item;
        while (std::getline(ss, item, ':')) {
          if (!item.empty()) package_paths_.emplace_back(item);
        }
      }
    }
  }

  std::filesystem::path ResolveMeshPath(const std::string& uri, const std::string& link) const {
    const std::string prefix = "package://";
    if (uri.rfind(prefix, 0) == 0) {
      const std::string rest = uri.substr(prefix.size());
      const auto slash = rest.find('/');
      if (slash == std::string::npos) Fail("{}: link {}: malformed mesh URI {}", model_.urdf_path_.string(), link, uri);
      const std::string package = rest.substr(0, slash);
      const std::string relative = rest.substr(slash + 1);
      for (const auto& root : package_paths_) {
        for (const auto& candidate : {root / package / relative, root / relative}) {
          std::error_code ec;
          if (std::filesystem::is_regular_file(candidate, ec)) return candidate.lexically_normal();
        }
      }
      Fail("{}: link {}: mesh {} not found in the package path ({} roots; set package_path in the sidecar or GRASPMAP_PACKAGE_PATH)",
           model_.urdf_path_.string(), link, uri, package_paths_.size());
    }
    std::string path = uri;
    if (path.rfind("file://", 0) == 0) path = path.substr(7);
    std::filesystem::path p(path);
    if (p.is_relative()) p = model_.urdf_path_.parent_path() / p;
    std::error_code ec;
    if (!std::filesystem::is_regular_file(p, ec)) {
      Fail("{}: link {}: mesh file {} not found", model_.urdf_path_.string(), link, p.lexically_normal().string());
    }
    return p.lexically_normal();
  }

  void ParseUrdf() {
    const std::string urdf_name = model_.urdf_path_.string();
    std::error_code ec;
    if (!std::filesystem::is_regular_file(model_.urdf_path_, ec)) {
      Fail("{}: URDF file not found (urdf = \"{}\" in {})", urdf_name, sidecar_.String(sidecar_.table(), "urdf", ""), sidecar_.file());
    }
    // Size limits (issue 22 item 8: 10^6 fixed joints took 38 s and 3.7 GB to accept). A
    // real hand is a few hundred kB and under a hundred links.
    const auto bytes = std::filesystem::file_size(model_.urdf_path_, ec);
    if (!ec && bytes > kMaxUrdfBytes)
      Fail("{}: URDF of {} bytes; the limit is {} ({} MiB)", urdf_name, bytes, kMaxUrdfBytes, kMaxUrdfBytes >> 20);
    std::ifstream in(model_.urdf_path_, std::ios::binary);
    std::stringstream buffer;
    buffer << in.rdbuf();
    const std::string xml = buffer.str();
    hasher_.Update(xml);

    tinyxml2::XMLDocument doc;
    if (doc.Parse(xml.c_str(), xml.size()) != tinyxml2::XML_SUCCESS) {
      Fail("{}:{}: broken URDF: {}", urdf_name, doc.ErrorLineNum(), doc.ErrorStr() ? doc.ErrorStr() : "XML error");
    }
    const tinyxml2::XMLElement* robot = doc.FirstChildElement("robot");
    if (robot == nullptr) Fail("{}: broken URDF: no <robot> element", urdf_name);
    std::size_t links = 0, joints = 0;
    for (auto* e = robot->FirstChildElement("link"); e != nullptr; e = e->NextSiblingElement("link")) ++links;
    for (auto* e = robot->FirstChildElement("joint"); e != nullptr; e = e->NextSiblingElement("joint")) ++joints;
    if (links > kMaxUrdfElements || joints > kMaxUrdfElements)
      Fail("{}: URDF with {} links and {} joints; the limit is {} of each", urdf_name, links, joints, kMaxUrdfElements);
    std::vector<std::string> joint_order;
    for (auto* e = robot->FirstChildElement("joint"); e != nullptr; e = e->NextSiblingElement("joint")) {
      const char* n = e->Attribute("name");
      if (n != nullptr) joint_order.emplace_back(n);
    }
    // <collision> elements per link in the file: urdfdom drops every collision element of
    // a link when one fails to parse (a NaN radius or scale) and only logs it.
    std::map<std::string, std::size_t> file_collisions;
    for (auto* e = robot->FirstChildElement("link"); e != nullptr; e = e->NextSiblingElement("link")) {
      const char* n = e->Attribute("name");
      if (n == nullptr) continue;
      std::size_t count = 0;
      for (auto* c = e->FirstChildElement("collision"); c != nullptr; c = c->NextSiblingElement("collision")) ++count;
      file_collisions[n] = count;
    }

    CaptureHandler handler;
    console_bridge::useOutputHandler(&handler);
    urdf::ModelInterfaceSharedPtr urdf = urdf::parseURDF(xml);
    console_bridge::noOutputHandler();
    console_bridge::restorePreviousOutputHandler();
    if (!urdf) {
      Fail("{}: broken URDF: {}", urdf_name, handler.last_.empty() ? std::string("urdfdom rejected it") : handler.last_);
    }
    urdf::LinkConstSharedPtr root = urdf->getRoot();
    if (!root) Fail("{}: broken URDF: no root link", urdf_name);
    for (const auto& [name, count] : file_collisions) {
      const urdf::LinkConstSharedPtr link = urdf->getLink(name);
      if (!link) continue;
      const std::size_t kept = !link->collision_array.empty() ? link->collision_array.size() : link->collision ? 1 : 0;
      if (kept != count)
        Fail("{}: link {}: {} <collision> elements in the file, but urdfdom read {}: {}", urdf_name, name, count, kept,
             handler.last_.empty() ? std::string("a value it cannot parse (NaN, a missing size?)") : handler.last_);
    }

    // Links in topological order, children of each link in URDF joint order.
    std::map<std::string, int> joint_rank;
    for (std::size_t i = 0; i < joint_order.size(); ++i) joint_rank[joint_order[i]] = static_cast<int>(i);
    std::vector<urdf::LinkConstSharedPtr> queue{root};
    std::map<std::string, int> link_index;
    for (std::size_t head = 0; head < queue.size(); ++head) {
      const auto& link = queue[head];
      if (!link) Fail("{}: broken URDF: a joint's child link does not exist", urdf_name);
      // A link reached twice is a loop (urdfdom does not always refuse one).
      if (!link_index.emplace(link->name, static_cast<int>(head)).second)
        Fail("{}: broken URDF: link {} is reached twice from the root {} (a kinematic loop)", urdf_name, link->name, root->name);
      std::vector<urdf::JointSharedPtr> children = link->child_joints;
      std::sort(children.begin(), children.end(),
                [&](const auto& a, const auto& b) { return joint_rank[a->name] < joint_rank[b->name]; });
      for (const auto& j : children) queue.push_back(urdf->getLink(j->child_link_name));
    }
    model_.links_.resize(queue.size());
    for (std::size_t i = 0; i < queue.size(); ++i) {
      model_.links_[i].name = queue[i]->name;
      model_.link_order_.push_back(static_cast<int>(i));
    }
    // Joints in URDF file order.
    for (const std::string& name : joint_order) {
      urdf::JointConstSharedPtr uj = urdf->getJoint(name);
      if (!uj) continue;
      Joint joint;
      joint.name = name;
      for (const std::string* l : {&uj->parent_link_name, &uj->child_link_name})
        if (!link_index.count(*l))
          Fail("{}: broken URDF: joint {} connects link {}, which the root {} does not reach (a loop or a second tree)",
               urdf_name, name, *l, root->name);
      joint.parent_link = link_index.at(uj->parent_link_name);
      joint.child_link = link_index.at(uj->child_link_name);
      joint.X_PJ = ToIsometry(uj->parent_to_joint_origin_transform);
      if (!joint.X_PJ.matrix().allFinite()) Fail("{}: joint {}: non-finite <origin>", urdf_name, name);
      const Eigen::Vector3d axis(uj->axis.x, uj->axis.y, uj->axis.z);
      switch (uj->type) {
        case urdf::Joint::REVOLUTE: joint.type = JointType::kRevolute; break;
        case urdf::Joint::CONTINUOUS: joint.type = JointType::kContinuous; break;
        case urdf::Joint::PRISMATIC: joint.type = JointType::kPrismatic; break;
        case urdf::Joint::FIXED: joint.type = JointType::kFixed; break;
        default: Fail("{}: joint {}: type {} is not supported (revolute, continuous, prismatic, fixed)", urdf_name, name, static_cast<int>(uj->type));
      }
      if (joint.type != JointType::kFixed) {
        if (!axis.allFinite() || axis.norm() < 1e-9) Fail("{}: joint {}: axis = ({}, {}, {}); need a finite non-zero vector", urdf_name, name, axis.x(), axis.y(), axis.z());
        joint.axis_J = axis.normalized();
      }
      if (joint.type == JointType::kContinuous) {
        joint.lower = -std::numbers::pi;
        joint.upper = std::numbers::pi;
        joint.effort = uj->limits ? uj->limits->effort : 0.0;
      } else if (joint.type != JointType::kFixed) {
        if (!uj->limits) Fail("{}: joint {}: {} joint without <limit>", urdf_name, name, JointTypeName(joint.type));
        joint.lower = uj->limits->lower;
        joint.upper = uj->limits->upper;
        joint.effort = uj->limits->effort;
        if (!std::isfinite(joint.lower) || !std::isfinite(joint.upper) || joint.lower > joint.upper) {
          Fail("{}: joint {}: limits [{}, {}]; need finite lower <= upper", urdf_name, name, joint.lower, joint.upper);
        }
      }
      if (!std::isfinite(joint.effort)) Fail("{}: joint {}: effort = {}; need a finite number", urdf_name, name, joint.effort);
      if (uj->mimic) {
        joint.mimic_of = uj->mimic->joint_name;
        joint.mimic_multiplier = uj->mimic->multiplier;
        joint.mimic_offset = uj->mimic->offset;
        if (!std::isfinite(joint.mimic_multiplier) || !std::isfinite(joint.mimic_offset)) Fail("{}: joint {}: non-finite mimic multiplier or offset", urdf_name, name);
      }
      model_.links_[static_cast<std::size_t>(joint.child_link)].parent_joint = static_cast<int>(model_.joints_.size());
      model_.joints_.push_back(std::move(joint));
    }
    if (options_.load_collision) {
      for (std::size_t i = 0; i < queue.size(); ++i) ReadCollisions(*queue[i], model_.links_[i]);
    }
  }

  void ReadCollisions(const urdf::Link& ulink, Link& link) {
    std::vector<urdf::CollisionSharedPtr> collisions = ulink.collision_array;
    if (collisions.empty() && ulink.collision) collisions.push_back(ulink.collision);
    for (const auto& c : collisions) {
      if (!c || !c->geometry) continue;
      CollisionShape shape;
      shape.X_LG = ToIsometry(c->origin);
      const auto& g = *c->geometry;
      const std::string where = model_.urdf_path_.string() + ": link " + link.name;
      switch (g.type) {
        case urdf::Geometry::BOX: {
          const auto& b = static_cast<const urdf::Box&>(g);
          shape.kind = CollisionShape::Kind::kBox;
          shape.size = Eigen::Vector3d(b.dim.x, b.dim.y, b.dim.z);
          break;
        }
        case urdf::Geometry::CYLINDER: {
          const auto& cy = static_cast<const urdf::Cylinder&>(g);
          shape.kind = CollisionShape::Kind::kCylinder;
          shape.size = Eigen::Vector3d(cy.radius, cy.length, 0.0);
          break;
        }
        case urdf::Geometry::SPHERE: {
          const auto& s = static_cast<const urdf::Sphere&>(g);
          shape.kind = CollisionShape::Kind::kSphere;
          shape.size = Eigen::Vector3d(s.radius, 0.0, 0.0);
          break;
        }
        case urdf::Geometry::MESH: {
          const auto& m = static_cast<const urdf::Mesh&>(g);
          shape.kind = CollisionShape::Kind::kMesh;
          shape.mesh_path = ResolveMeshPath(m.filename, link.name);
          hasher_.UpdateFile(shape.mesh_path);
          MeshLoadOptions mesh_options;
          mesh_options.scale = Eigen::Vector3d(m.scale.x, m.scale.y, m.scale.z);
          shape.mesh = std::make_shared<const TriangleMesh>(LoadMeshFile(shape.mesh_path, mesh_options));
          break;
        }
      }
      if (!shape.size.allFinite() || !shape.X_LG.matrix().allFinite()) Fail("{}: non-finite collision geometry", where);
      if (shape.kind != CollisionShape::Kind::kMesh && shape.size.maxCoeff() <= 0.0) {
        Fail("{}: collision primitive with non-positive size", where);
      }
      shape.fcl_geometry = MakeFclGeometry(shape);
      link.collisions.push_back(std::move(shape));
    }
  }

  void ResolveMimics() {
    const std::string urdf_name = model_.urdf_path_.string();
    for (std::size_t j = 0; j < model_.joints_.size(); ++j) {
      Joint& joint = model_.joints_[j];
      if (joint.independent()) {
        joint.dof = static_cast<int>(model_.dof_joints_.size());
        joint.coeff = 1.0;
        joint.offset = 0.0;
        model_.dof_joints_.push_back(static_cast<int>(j));
      }
    }
    // Each mimic joint resolved once, through its target's resolution (memoised, so a
    // chain of n mimics costs O(n), not O(n^2) walks with O(n) name lookups each).
    std::unordered_map<std::string_view, int> by_name;
    for (std::size_t j = 0; j < model_.joints_.size(); ++j) by_name.emplace(model_.joints_[j].name, static_cast<int>(j));
    enum : std::uint8_t { kOpen, kOnPath, kResolved };
    std::vector<std::uint8_t> state(model_.joints_.size(), kOpen);
    for (std::size_t j = 0; j < model_.joints_.size(); ++j)
      if (model_.joints_[j].independent()) state[j] = kResolved;
    std::vector<int> path;
    for (std::size_t j = 0; j < model_.joints_.size(); ++j) {
      const Joint& start = model_.joints_[j];
      if (start.mimic_of.empty() || start.type == JointType::kFixed || state[j] == kResolved) continue;
      path.clear();
      int cur = static_cast<int>(j);
      while (state[static_cast<std::size_t>(cur)] != kResolved) {
        const Joint& cj = model_.joints_[static_cast<std::size_t>(cur)];
        if (state[static_cast<std::size_t>(cur)] == kOnPath)
          Fail("{}: joint {}: mimic cycle through {}", urdf_name, start.name, cj.name);
        state[static_cast<std::size_t>(cur)] = kOnPath;
        path.push_back(cur);
        const auto it = by_name.find(cj.mimic_of);
        if (it == by_name.end()) Fail("{}: joint {} mimics unknown joint {}", urdf_name, cj.name, cj.mimic_of);
        if (model_.joints_[static_cast<std::size_t>(it->second)].type == JointType::kFixed)
          Fail("{}: joint {} mimics fixed joint {}", urdf_name, cj.name, cj.mimic_of);
        cur = it->second;
      }
      // value = c_j (coeff_t q + offset_t) + o_j, from the resolved end of the path back.
      for (auto k = path.rbegin(); k != path.rend(); ++k) {
        Joint& pj = model_.joints_[static_cast<std::size_t>(*k)];
        const Joint& tj = model_.joints_[static_cast<std::size_t>(by_name.at(pj.mimic_of))];
        pj.dof = tj.dof;
        pj.offset = pj.mimic_multiplier * tj.offset + pj.mimic_offset;
        pj.coeff = pj.mimic_multiplier * tj.coeff;
        Require(std::isfinite(pj.coeff) && std::isfinite(pj.offset),
                "{}: joint {}: mimic multiplier {} and offset {} through {} give a non-finite coupling", urdf_name,
                pj.name, pj.mimic_multiplier, pj.mimic_offset, tj.name);
        state[static_cast<std::size_t>(*k)] = kResolved;
      }
    }
  }

  std::vector<std::string> LinkNames() const {
    std::vector<std::string> names;
    for (const auto& l : model_.links_) names.push_back(l.name);
    return names;
  }

  void ApplyTorqueLimits() {
    std::map<std::string, double> overrides;
    double fallback = -1.0;
    if (const toml::node* node = sidecar_.table().get("torque_limits")) {
      const auto* table = node->as_table();
      if (table == nullptr) Fail("{}: [torque_limits] must be a table of joint = Nm", sidecar_.path().string());
      for (const auto& [key, value] : *table) {
        const double v = sidecar_.Number(value, key.str(), "torque_limits");
        if (v <= 0.0) Fail("{} = {} in {} [torque_limits]; need > 0", key.str(), v, sidecar_.file());
        if (key.str() == "default") {
          fallback = v;
        } else {
          if (model_.FindJoint(key.str()) < 0) {
            std::vector<std::string> names;
            for (const auto& j : model_.joints_) names.push_back(j.name);
            Fail("{} in {} [torque_limits]: no such joint in {}{}", key.str(), sidecar_.file(), model_.urdf_path_.string(),
                 DidYouMean(key.str(), names));
          }
          overrides[std::string(key.str())] = v;
        }
      }
    }
    for (Joint& joint : model_.joints_) {
      if (auto it = overrides.find(joint.name); it != overrides.end()) {
        // Only independent joints are actuated and limited (Alg. 6, the simulator's servos):
        // a limit on a mimic or fixed joint would be dropped without a word.
        if (!joint.independent()) {
          const std::string carrier =
              joint.dof >= 0 ? model_.joints_[static_cast<std::size_t>(model_.dof_joints_[static_cast<std::size_t>(joint.dof)])].name
                             : std::string();
          model_.warnings_.push_back(
              carrier.empty()
                  ? fmt::format("{} = {} in {} [torque_limits] is not used: {} is a fixed joint", joint.name, it->second,
                                sidecar_.file(), joint.name)
                  : fmt::format("{} = {} in {} [torque_limits] is not used: {} mimics {}, and the limit is the independent "
                                "joint's; set {} = <Nm> instead", joint.name, it->second, sidecar_.file(), joint.name, carrier,
                                carrier));
        }
        joint.effort = it->second;
      } else if (joint.effort <= 0.0 && fallback > 0.0) {
        joint.effort = fallback;
      }
      if (joint.independent() && joint.effort <= 0.0 && !options_.tree_only) {  // (hand init reports them)
        Fail("{}: joint {}: effort = {} and no override; set {} = <Nm> or default = <Nm> under [torque_limits] in {}",
             model_.urdf_path_.string(), joint.name, joint.effort, joint.name, sidecar_.file());
      }
    }
  }

  void ReadFingers() {
    const toml::node* node = sidecar_.table().get("fingers");
    const toml::array* fingers = node ? node->as_array() : nullptr;
    if (fingers == nullptr || fingers->empty()) Fail("{}: need at least one [[fingers]] entry", sidecar_.path().string());
    for (std::size_t f = 0; f < fingers->size(); ++f) {
      const auto* t = fingers->get(f)->as_table();
      if (t == nullptr) Fail("{}: [[fingers]] entry {} is not a table", sidecar_.path().string(), f);
      sidecar_.Keys(*t, fmt::format("[[fingers]] entry {}", f),
                    {"name", "tip_link", "sphere_center", "sphere_radius", "pad_axis", "pad_half_angle_deg", "method"});
      Finger finger;
      finger.name = sidecar_.String(*t, "name", fmt::format("[[fingers]] entry {}", f));
      const std::string where = "fingers." + finger.name;
      if (model_.FindFinger(finger.name) >= 0) Fail("{}: duplicate finger name {}", sidecar_.path().string(), finger.name);
      const std::string tip = sidecar_.String(*t, "tip_link", where);
      finger.tip_link = model_.FindLink(tip);
      if (finger.tip_link < 0)
        Fail("tip_link = \"{}\" in {} [{}]: no such link in {}{}", tip, sidecar_.file(), where, model_.urdf_path_.string(),
             DidYouMean(tip, LinkNames()));
      finger.p_LC = sidecar_.Vector3(*t, "sphere_center", where);
      finger.radius = sidecar_.Number(*t, "sphere_radius", where);
      if (finger.radius <= 0.0 || finger.radius > 0.1) Fail("sphere_radius = {} in {} [{}]; need 0 < r <= 0.1 m", finger.radius, sidecar_.file(), where);
      finger.pad_axis_L = sidecar_.UnitVector3(*t, "pad_axis", where);
      const double half_deg = sidecar_.Number(*t, "pad_half_angle_deg", where);
      if (half_deg <= 0.0 || half_deg > 180.0) Fail("pad_half_angle_deg = {} in {} [{}]; need 0 < angle <= 180", half_deg, sidecar_.file(), where);
      finger.pad_half_angle = half_deg * std::numbers::pi / 180.0;
      const std::string method = t->get("method") ? sidecar_.String(*t, "method", where) : "auto";
      if (method == "icr" || method == "close") {
        finger.method = method == "icr" ? GraspMethod::kIcr : GraspMethod::kClose;
        finger.method_given = true;
      } else if (method != "auto") {
        Fail("method = \"{}\" in {} [{}]; need \"icr\", \"close\" or \"auto\"", method, sidecar_.file(), where);
      }
      BuildChain(finger, tip);
      model_.fingers_.push_back(std::move(finger));
    }
  }

  void BuildChain(Finger& finger, const std::string& tip) {
    std::vector<int> joints;  // tip -> palm
    int link = finger.tip_link;
    while (link != model_.palm_link_) {
      const int j = model_.links_[static_cast<std::size_t>(link)].parent_joint;
      if (j < 0) Fail("tip_link = \"{}\" in {} [fingers.{}] is not below palm_link {}", tip, sidecar_.file(), finger.name, model_.links_[static_cast<std::size_t>(model_.palm_link_)].name);
      joints.push_back(j);
      link = model_.joints_[static_cast<std::size_t>(j)].parent_link;
    }
    std::reverse(joints.begin(), joints.end());
    if (joints.size() > 32) Fail("finger {} in {}: {} joints between palm and tip; at most 32 supported", finger.name, sidecar_.file(), joints.size());
    std::set<int> dofs;
    for (int j : joints) {
      if (model_.joints_[static_cast<std::size_t>(j)].dof >= 0) dofs.insert(model_.joints_[static_cast<std::size_t>(j)].dof);
    }
    finger.dofs.assign(dofs.begin(), dofs.end());
    if (finger.dofs.empty()) Fail("finger {} in {}: no movable joint between palm and tip link {}", finger.name, sidecar_.file(), tip);
    if (static_cast<int>(finger.dofs.size()) > kMaxFingerDofs) Fail("finger {} in {}: {} independent joints; at most {} supported", finger.name, sidecar_.file(), finger.dofs.size(), kMaxFingerDofs);
    for (int j : joints) {
      const Joint& joint = model_.joints_[static_cast<std::size_t>(j)];
      ChainStep step;
      step.joint = j;
      step.type = joint.type;
      step.X_PJ = joint.X_PJ;
      step.axis_J = joint.axis_J;
      step.coeff = joint.coeff;
      step.offset = joint.offset;
      step.lower = joint.lower;
      step.upper = joint.upper;
      step.rotation_identity = joint.X_PJ.linear() == Eigen::Matrix3d::Identity();
      for (int k = 0; k < 3; ++k)
        if (joint.axis_J == Eigen::Vector3d::Unit(k)) step.unit_axis = k;
      if (joint.dof >= 0) {
        step.local_dof = static_cast<int>(std::find(finger.dofs.begin(), finger.dofs.end(), joint.dof) - finger.dofs.begin());
      }
      finger.chain.push_back(step);
    }
  }

  void ReadOpenConfiguration() {
    model_.q_open_ = Eigen::VectorXd::Zero(model_.num_dofs());
    for (int i = 0; i < model_.num_dofs(); ++i) {
      const Joint& joint = model_.joints_[static_cast<std::size_t>(model_.dof_joints_[static_cast<std::size_t>(i)])];
      model_.q_open_[i] = std::clamp(0.0, joint.lower, joint.upper);
    }
    const toml::node* node = sidecar_.table().get("open");
    if (node == nullptr) return;
    const auto* table = node->as_table();
    if (table == nullptr) Fail("{}: [open] must be a table of joint = value", sidecar_.path().string());
    for (const auto& [key, value] : *table) {
      const double v = sidecar_.Number(value, key.str(), "open");
      const int j = model_.FindJoint(key.str());
      if (j < 0) Fail("{} in {} [open]: no such joint in {}", key.str(), sidecar_.file(), model_.urdf_path_.string());
      const Joint& joint = model_.joints_[static_cast<std::size_t>(j)];
      if (!joint.independent()) Fail("{} in {} [open]: not an independent joint (fixed or mimic)", key.str(), sidecar_.file());
      if (v < joint.lower || v > joint.upper) Fail("{} = {} in {} [open]; need {}..{}", key.str(), v, sidecar_.file(), joint.lower, joint.upper);
      model_.q_open_[joint.dof] = v;
      open_given_.insert(joint.dof);
    }
  }

  // How many fingers each independent joint moves.
  std::vector<int> DofUsers() const {
    std::vector<int> users(static_cast<std::size_t>(model_.num_dofs()), 0);
    for (const auto& f : model_.fingers_)
      for (const int d : f.dofs) ++users[static_cast<std::size_t>(d)];
    return users;
  }

  // The dimension of the fingertip centre's reachable set under the joints `own` (local
  // indices): the largest rank, over 32 configurations spread over their limits (Halton
  // points; the other joints open), of the Jacobian with unit columns, counting singular
  // values above kRankShare of the largest. A planar finger has 2, a 1-DoF finger 1.
  int ReachDimension(const Finger& finger, const std::vector<int>& own) const {
    if (own.empty()) return 0;
    constexpr int kConfigurations = 32;
    constexpr double kRankShare = 0.1;
    constexpr std::array<int, 8> kPrimes = {2, 3, 5, 7, 11, 13, 17, 19};
    auto radical_inverse = [](int i, int base) {
      double f = 1.0, r = 0.0;
      for (; i > 0; i /= base) {
        f /= base;
        r += f * (i % base);
      }
      return r;
    };
    int best = 0;
    FingerQ q = FingerJointValues(finger, model_.q_open_);
    for (int c = 1; c <= kConfigurations; ++c) {
      for (std::size_t k = 0; k < own.size(); ++k) {
        const int dof = finger.dofs[static_cast<std::size_t>(own[k])];
        const Joint& joint = model_.joints_[static_cast<std::size_t>(model_.dof_joints_[static_cast<std::size_t>(dof)])];
        q[own[k]] = joint.lower + radical_inverse(c, kPrimes[k % kPrimes.size()]) * (joint.upper - joint.lower);
      }
      FingertipState st;
      FingerJacobian J;
      FingertipKinematics(finger, q, st, &J);
      Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, kMaxFingerDofs> A(3, static_cast<Eigen::Index>(own.size()));
      int cols = 0;
      for (const int k : own)
        if (J.col(k).norm() > 1e-9) A.col(cols++) = J.col(k).normalized();
      if (cols == 0) continue;
      const Eigen::JacobiSVD<Eigen::MatrixXd> svd(A.leftCols(cols));
      const auto& sv = svd.singularValues();
      int rank = 0;
      for (Eigen::Index i = 0; i < sv.size(); ++i) rank += sv[i] > kRankShare * sv[0] ? 1 : 0;
      best = std::max(best, rank);
    }
    return best;
  }

  // hands/README.md "Grasp methods": a finger whose fingertip centre moves in fewer than
  // three dimensions under its own joints (those no other finger shares) closes until
  // contact; one that shares a joint with a closing finger closes too, so that the
  // preshape holds the shared joint for both.
  void ChooseMethods() {
    const std::vector<int> users = DofUsers();
    for (auto& f : model_.fingers_) {
      std::vector<int> own;
      for (std::size_t k = 0; k < f.dofs.size(); ++k)
        if (users[static_cast<std::size_t>(f.dofs[k])] == 1) own.push_back(static_cast<int>(k));
      f.reach_dimension = ReachDimension(f, own);
      if (f.method_given) {
        f.method_reason = fmt::format("method = \"{}\" in the sidecar", GraspMethodName(f.method));
        continue;
      }
      f.method = f.reach_dimension >= 3 ? GraspMethod::kIcr : GraspMethod::kClose;
      f.method_reason = own.empty() ? std::string("every joint of it moves another finger too")
                                    : fmt::format("its {} own joint{} move{} the fingertip in {} dimension{}", own.size(),
                                                  own.size() == 1 ? "" : "s", own.size() == 1 ? "s" : "", f.reach_dimension,
                                                  f.reach_dimension == 1 ? "" : "s");
    }
    for (bool changed = true; changed;) {
      changed = false;
      for (int d = 0; d < model_.num_dofs(); ++d) {
        if (users[static_cast<std::size_t>(d)] < 2) continue;
        const Finger* closer = nullptr;
        for (const auto& f : model_.fingers_)
          if (f.method == GraspMethod::kClose && std::find(f.dofs.begin(), f.dofs.end(), d) != f.dofs.end()) closer = &f;
        if (closer == nullptr) continue;
        const std::string& joint = model_.joints_[static_cast<std::size_t>(model_.dof_joints_[static_cast<std::size_t>(d)])].name;
        for (auto& f : model_.fingers_) {
          if (f.method != GraspMethod::kIcr || std::find(f.dofs.begin(), f.dofs.end(), d) == f.dofs.end()) continue;
          if (f.method_given)
            Fail("method = \"icr\" in {} [fingers.{}], but joint {} also moves closing finger {}, which holds it at the "
                 "preshape; give both fingers the same method", sidecar_.file(), f.name, joint, closer->name);
          f.method = GraspMethod::kClose;
          f.method_reason = fmt::format("it shares joint {} with closing finger {}", joint, closer->name);
          changed = true;
        }
      }
    }
  }

  // Closing directions (hands/README.md "Grasp methods"): per joint of a closing finger,
  // +1 or -1 when it moves the fingertip centre within 60 degrees of the pad axis (or
  // against it) at the open configuration, else 0 (held at the preshape's value, as are
  // joints shared by fingers); [closing] overrides by joint name.
  void ReadClosing() {
    std::map<int, int> given;
    if (const toml::node* node = sidecar_.table().get("closing")) {
      const auto* table = node->as_table();
      if (table == nullptr) Fail("{}: [closing] must be a table of joint = -1, 0 or 1", sidecar_.path().string());
      for (const auto& [key, value] : *table) {
        const int j = model_.FindJoint(key.str());
        if (j < 0) {
          std::vector<std::string> names;
          for (const auto& jt : model_.joints_) names.push_back(jt.name);
          Fail("{} in {} [closing]: no such joint in {}{}", key.str(), sidecar_.file(), model_.urdf_path_.string(),
               DidYouMean(key.str(), names));
        }
        const Joint& joint = model_.joints_[static_cast<std::size_t>(j)];
        if (!joint.independent()) Fail("{} in {} [closing]: not an independent joint (fixed or mimic)", key.str(), sidecar_.file());
        const auto* i = value.as_integer();
        if (i == nullptr || i->get() < -1 || i->get() > 1)
          Fail("{} = {} in {} [closing]; need -1, 0 or 1 (close towards the lower or upper limit, or hold)", key.str(),
               value.as_integer() ? std::to_string(value.as_integer()->get()) : std::string("a non-integer"), sidecar_.file());
        const bool closes = std::any_of(model_.fingers_.begin(), model_.fingers_.end(), [&](const Finger& f) {
          return f.method == GraspMethod::kClose && std::find(f.dofs.begin(), f.dofs.end(), joint.dof) != f.dofs.end();
        });
        if (!closes) Fail("{} in {} [closing]: the joint moves no closing finger (method icr)", key.str(), sidecar_.file());
        given[joint.dof] = static_cast<int>(i->get());
      }
    }
    constexpr double kPadCos = 0.5;  // cos 60 degrees
    // Each closing finger's own view of each of its joints, then one sign per joint: a
    // joint that several closing fingers share closes only where they all agree on its
    // sign (a gripper's coupled jaws), else it is held (a Barrett spread).
    std::map<int, std::vector<int>> votes;
    for (auto& f : model_.fingers_) {
      if (f.method != GraspMethod::kClose) continue;
      FingertipState st;
      FingerJacobian J;
      FingertipKinematics(f, FingerJointValues(f, model_.q_open_), st, &J);
      for (std::size_t k = 0; k < f.dofs.size(); ++k) {
        const Eigen::Vector3d v = J.col(static_cast<Eigen::Index>(k));
        const double c = v.norm() > 1e-9 ? v.dot(st.pad_axis_P) / v.norm() : 0.0;
        votes[f.dofs[k]].push_back(c >= kPadCos ? 1 : c <= -kPadCos ? -1 : 0);
      }
    }
    for (auto& f : model_.fingers_) {
      if (f.method != GraspMethod::kClose) continue;
      f.closing.assign(f.dofs.size(), 0);
      for (std::size_t k = 0; k < f.dofs.size(); ++k) {
        const int dof = f.dofs[k];
        if (const auto it = given.find(dof); it != given.end()) {
          f.closing[k] = it->second;
          continue;
        }
        const auto& v = votes[dof];
        f.closing[k] = std::all_of(v.begin(), v.end(), [&](int x) { return x == v.front(); }) ? v.front() : 0;
      }
      // Open is the widest aperture: a closing joint the sidecar does not open starts at the
      // limit it closes away from (the preshapes and the open hand start there).
      for (std::size_t k = 0; k < f.dofs.size(); ++k) {
        const int dof = f.dofs[k];
        if (f.closing[k] == 0 || open_given_.count(dof)) continue;
        const Joint& joint = model_.joints_[static_cast<std::size_t>(model_.dof_joints_[static_cast<std::size_t>(dof)])];
        if (joint.type != JointType::kContinuous) model_.q_open_[dof] = f.closing[k] > 0 ? joint.lower : joint.upper;
      }
      if (std::all_of(f.closing.begin(), f.closing.end(), [](int c) { return c == 0; })) {
        if (f.method_given)
          Fail("finger {} in {} closes until contact (method close: {}), but none of its joints moves its fingertip along "
               "its pad axis; name the closing joints in [closing] (joint = 1 or -1) or check pad_axis",
               f.name, sidecar_.file(), f.method_reason);
        // The rule's choice cannot close onto anything with its pad: it aims instead.
        f.method = GraspMethod::kIcr;
        f.closing.clear();
        f.method_reason += ", but none of its joints moves it along its pad axis, so it aims (method icr)";
        model_.warnings_.push_back(fmt::format(
            "finger {} in {}: {}; set method = \"close\" and name the closing joints in [closing] to close it", f.name,
            sidecar_.file(), f.method_reason));
      }
    }
  }

  // Preshapes: [[preshapes]] (name, joints = {held joint = value}), else the held joints
  // at their lower limits, midway and at their upper limits (hands/README.md).
  void ReadPreshapes() {
    std::set<int> held;
    for (const auto& f : model_.fingers_)
      for (std::size_t k = 0; k < f.closing.size(); ++k)
        if (f.closing[k] == 0) held.insert(f.dofs[k]);
    auto joint_of = [&](int dof) -> const Joint& {
      return model_.joints_[static_cast<std::size_t>(model_.dof_joints_[static_cast<std::size_t>(dof)])];
    };
    const toml::node* node = sidecar_.table().get("preshapes");
    if (node == nullptr) {
      if (held.empty()) {
        model_.preshapes_.push_back({"open", model_.q_open_});
        return;
      }
      for (const auto& [name, t] : {std::pair<const char*, double>{"lower", 0.0}, {"middle", 0.5}, {"upper", 1.0}}) {
        Preshape p{name, model_.q_open_};
        for (const int d : held) p.q[d] = joint_of(d).lower + t * (joint_of(d).upper - joint_of(d).lower);
        model_.preshapes_.push_back(std::move(p));
      }
      return;
    }
    const auto* list = node->as_array();
    if (list == nullptr || list->empty()) Fail("{}: preshapes must be a non-empty array of tables ([[preshapes]])", sidecar_.path().string());
    if (!model_.has_closing_fingers())
      Fail("{}: [[preshapes]] given, but no finger closes until contact (every finger has method icr); preshapes set the "
           "joints closing fingers hold", sidecar_.path().string());
    if (list->size() > static_cast<std::size_t>(kMaxPreshapes))
      Fail("{}: {} [[preshapes]]; at most {}", sidecar_.path().string(), list->size(), kMaxPreshapes);
    for (std::size_t i = 0; i < list->size(); ++i) {
      const auto* t = list->get(i)->as_table();
      if (t == nullptr) Fail("{}: [[preshapes]] entry {} is not a table", sidecar_.path().string(), i);
      const std::string at = fmt::format("[[preshapes]] entry {}", i);
      sidecar_.Keys(*t, at, {"name", "joints"});
      Preshape p{sidecar_.String(*t, "name", at), model_.q_open_};
      for (const auto& other : model_.preshapes_)
        if (other.name == p.name) Fail("{}: duplicate preshape name {}", sidecar_.path().string(), p.name);
      if (const toml::node* jn = t->get("joints")) {
        const auto* joints = jn->as_table();
        if (joints == nullptr) Fail("{}: joints in [preshapes.{}] must be a table of joint = value", sidecar_.path().string(), p.name);
        const std::string where = "preshapes." + p.name;
        for (const auto& [key, value] : *joints) {
          const double v = sidecar_.Number(value, key.str(), where);
          const int j = model_.FindJoint(key.str());
          if (j < 0) Fail("{} in {} [{}]: no such joint in {}", key.str(), sidecar_.file(), where, model_.urdf_path_.string());
          const Joint& joint = model_.joints_[static_cast<std::size_t>(j)];
          if (!joint.independent() || !held.count(joint.dof))
            Fail("{} in {} [{}]: not a held joint; a preshape sets only the joints closing fingers hold ({})", key.str(),
                 sidecar_.file(), where,
                 held.empty() ? std::string("none")
                              : fmt::format("{}", fmt::join([&] {
                                  std::vector<std::string> n;
                                  for (const int d : held) n.push_back(joint_of(d).name);
                                  return n;
                                }(), ", ")));
          if (v < joint.lower || v > joint.upper)
            Fail("{} = {} in {} [{}]; need {}..{}", key.str(), v, sidecar_.file(), where, joint.lower, joint.upper);
          p.q[joint.dof] = v;
        }
      }
      model_.preshapes_.push_back(std::move(p));
    }
  }

  std::set<int> open_given_;  // dofs with an [open] value
  Sidecar sidecar_;
  HandLoadOptions options_;
  HandModel model_;
  Hasher hasher_;
  std::vector<std::filesystem::path> package_paths_;
};

HandModel LoadHand(const std::filesystem::path& sidecar, const HandLoadOptions& options) {
  return HandLoader(sidecar, options).Load();
}

std::vector<std::string> BundledHandNames() {
  std::vector<std::string> names;
  std::error_code ec;
  const auto dir = BundledDataDir("hands");
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    if (entry.is_directory() && std::filesystem::exists(entry.path() / (entry.path().filename().string() + ".toml"))) {
      names.push_back(entry.path().filename().string());
    }
  }
  std::sort(names.begin(), names.end());
  return names;
}

std::filesystem::path ResolveHandPath(std::string_view name_or_path) {
  const std::filesystem::path p(name_or_path);
  std::error_code ec;
  if (std::filesystem::is_regular_file(p, ec)) return p;
  if (std::filesystem::is_directory(p, ec)) {
    const auto candidate = p / (std::filesystem::absolute(p).lexically_normal().filename().string() + ".toml");
    if (std::filesystem::is_regular_file(candidate, ec)) return candidate;
  }
  if (IsBundledHandName(name_or_path)) {
    const auto candidate = BundledDataDir("hands") / p / (std::string(name_or_path) + ".toml");
    if (std::filesystem::is_regular_file(candidate, ec)) return candidate;
    const auto names = BundledHandNames();
    Fail("hand {}: not a bundled hand ({}) nor a sidecar file", name_or_path, fmt::join(names, ", "));
  }
  Fail("{}: hand sidecar file not found", name_or_path);
}

}  // namespace graspmap::hands
