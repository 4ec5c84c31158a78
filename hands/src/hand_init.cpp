#include "graspmap/hands/hand_init.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <numbers>
#include <random>
#include <set>
#include <sstream>

#include <Eigen/Dense>
#include <fmt/format.h>
#include <fmt/ranges.h>

#include "graspmap/core/error.h"
#include "graspmap/hands/kinematics.h"

namespace graspmap::hands {

double LinkSupport(const Link& link, const Eigen::Vector3d& n_L) {
  double best = -std::numeric_limits<double>::infinity();
  for (const CollisionShape& s : link.collisions) {
    const Eigen::Vector3d n_G = s.X_LG.linear().transpose() * n_L;
    double h = s.X_LG.translation().dot(n_L);
    switch (s.kind) {
      case CollisionShape::Kind::kBox:
        h += 0.5 * (s.size.x() * std::abs(n_G.x()) + s.size.y() * std::abs(n_G.y()) + s.size.z() * std::abs(n_G.z()));
        break;
      case CollisionShape::Kind::kSphere:
        h += s.size.x();
        break;
      case CollisionShape::Kind::kCylinder:  // URDF cylinders lie along their frame's z
        h += s.size.x() * std::sqrt(std::max(0.0, 1.0 - n_G.z() * n_G.z())) + 0.5 * s.size.y() * std::abs(n_G.z());
        break;
      case CollisionShape::Kind::kMesh: {
        if (!s.mesh || s.mesh->vertices.empty()) continue;
        double m = -std::numeric_limits<double>::infinity();
        for (const auto& v : s.mesh->vertices) m = std::max(m, v.dot(n_G));
        h += m;
        break;
      }
    }
    best = std::max(best, h);
  }
  return best;
}

std::vector<Eigen::Vector3d> ConeDirections(const Eigen::Vector3d& axis, double half_angle, int count) {
  const Eigen::Vector3d a = axis.normalized();
  const Eigen::Vector3d u = a.unitOrthogonal(), v = a.cross(u);
  const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
  const double span = 1.0 - std::cos(half_angle);
  std::vector<Eigen::Vector3d> out;
  out.reserve(static_cast<std::size_t>(count));
  for (int i = 0; i < count; ++i) {
    const double z = 1.0 - span * (i + 0.5) / count;
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    const double phi = golden * i;
    out.push_back((z * a + r * std::cos(phi) * u + r * std::sin(phi) * v).normalized());
  }
  return out;
}

namespace {

constexpr int kConeDirections = 256;

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// The radius of a ball about the link's box centre that holds its geometry.
double BoundingRadius(const Link& link, Eigen::Vector3d* centre = nullptr) {
  Eigen::Vector3d lo, hi;
  for (int k = 0; k < 3; ++k) {
    hi[k] = LinkSupport(link, Eigen::Vector3d::Unit(k));
    lo[k] = -LinkSupport(link, -Eigen::Vector3d::Unit(k));
  }
  if (centre) *centre = 0.5 * (lo + hi);
  return 0.5 * (hi - lo).norm();
}

}  // namespace

ContactGeometryCheck CheckContactGeometry(const HandModel& hand, const Finger& finger) {
  ContactGeometryCheck out;
  const Link& link = hand.links()[static_cast<std::size_t>(finger.tip_link)];
  out.has_geometry = !link.collisions.empty();
  if (!out.has_geometry) return out;
  const double core = std::min(finger.pad_half_angle, kPadCoreHalfAngleDeg * std::numbers::pi / 180.0);
  std::vector<double> gaps;
  out.reach_beyond = -std::numeric_limits<double>::infinity();
  for (const auto& n : ConeDirections(finger.pad_axis_L, core, kConeDirections)) {
    const double e = LinkSupport(link, n) - finger.p_LC.dot(n) - finger.radius;
    out.reach_beyond = std::max(out.reach_beyond, e);
    gaps.push_back(std::max(0.0, -e));
  }
  out.gap_median = Median(gaps);
  out.gap_max = *std::max_element(gaps.begin(), gaps.end());
  out.reach_beyond_cone = out.reach_beyond;
  for (const auto& n : ConeDirections(finger.pad_axis_L, finger.pad_half_angle, kConeDirections))
    out.reach_beyond_cone = std::max(out.reach_beyond_cone, LinkSupport(link, n) - finger.p_LC.dot(n) - finger.radius);
  return out;
}

SphereFit FitFingertipSphere(const Link& tip, const Eigen::Vector3d& pad_axis_L, double half_angle,
                             const Eigen::Vector3d& fallback_c) {
  const auto dirs = ConeDirections(pad_axis_L, std::min(half_angle, kPadCoreHalfAngleDeg * std::numbers::pi / 180.0), kConeDirections);
  Eigen::MatrixXd A(static_cast<Eigen::Index>(dirs.size()), 4);
  Eigen::VectorXd b(static_cast<Eigen::Index>(dirs.size()));
  for (std::size_t i = 0; i < dirs.size(); ++i) {
    A.row(static_cast<Eigen::Index>(i)) << dirs[i].transpose(), 1.0;
    b[static_cast<Eigen::Index>(i)] = LinkSupport(tip, dirs[i]);
  }
  auto cover = [&](const Eigen::Vector3d& c) {  // the least radius about c that nothing reaches beyond
    double r = -std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < dirs.size(); ++i) r = std::max(r, b[static_cast<Eigen::Index>(i)] - c.dot(dirs[i]));
    return r;
  };
  constexpr double kMinRadius = 1e-3;  // m: below this the fit found no cap
  const double bound = BoundingRadius(tip);
  SphereFit fit;
  const Eigen::Vector4d x = A.colPivHouseholderQr().solve(b);
  fit.p_LC = x.head<3>();
  // Then the centre with the least largest gap (r = the largest h(n) - c . n, so the gap
  // along n is r - (h(n) - c . n); its largest is the spread of h(n) - c . n, convex in
  // c): compass search from the least-squares centre, 2 mm steps down to 1 um.
  auto spread = [&](const Eigen::Vector3d& c) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (std::size_t i = 0; i < dirs.size(); ++i) {
      const double g = b[static_cast<Eigen::Index>(i)] - c.dot(dirs[i]);
      lo = std::min(lo, g);
      hi = std::max(hi, g);
    }
    return hi - lo;
  };
  if (fit.p_LC.allFinite()) {
    double best = spread(fit.p_LC);
    for (double step = 2e-3; step >= 1e-6;) {
      bool moved = false;
      for (int k = 0; k < 3; ++k)
        for (const double sgn : {1.0, -1.0}) {
          const Eigen::Vector3d c = fit.p_LC + sgn * step * Eigen::Vector3d::Unit(k);
          const double v = spread(c);
          if (v < best) best = v, fit.p_LC = c, moved = true;
        }
      if (!moved) step *= 0.5;
    }
  }
  fit.radius = cover(fit.p_LC);
  fit.fitted = x.allFinite() && fit.radius >= kMinRadius && fit.radius <= bound;
  if (!fit.fitted) {
    fit.p_LC = fallback_c;
    fit.radius = std::max(kMinRadius, cover(fallback_c));
  }
  return fit;
}

namespace {

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool LooksLikeThumb(const std::string& name) {
  const std::string n = Lower(name);
  return n.find("thumb") != std::string::npos || n.rfind("th", 0) == 0 || n.find("_th") != std::string::npos;
}

std::string Vec(const Eigen::Vector3d& v, int digits) {
  auto num = [&](double x) {
    std::string s = fmt::format("{:.{}f}", std::abs(x) < 0.5 * std::pow(10.0, -digits) ? 0.0 : x, digits);
    return s;
  };
  return fmt::format("[{}, {}, {}]", num(v.x()), num(v.y()), num(v.z()));
}

std::string Quoted(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

struct Analysis {
  int palm = -1;
  std::vector<int> wrist_joints;
  struct End {
    int end_link = -1;   // the child of the chain's last movable joint
    int tip_link = -1;   // the distal link with collision geometry farthest from the palm
    std::vector<int> dofs;  // independent joints, palm to tip
  };
  std::vector<End> ends;
  std::vector<std::string> skipped;  // chain ends with no collision geometry
};

std::filesystem::path TempSidecar(const std::filesystem::path& dir, const std::string& stem) {
  std::random_device rd;
  for (int i = 0; i < 100; ++i) {
    const auto p = dir / fmt::format(".{}.{:08x}.init.toml", stem, rd());
    std::error_code ec;
    if (!std::filesystem::exists(p, ec)) return p;
  }
  Fail("{}: cannot find a free temporary file name", dir.string());
}

// Writes `text` to a temporary sidecar beside `dir`, loads it, removes it.
HandModel LoadText(const std::string& text, const std::filesystem::path& dir, const std::string& stem, const HandLoadOptions& options) {
  const auto path = TempSidecar(dir, stem);
  {
    std::ofstream out(path);
    Require(static_cast<bool>(out), "{}: cannot write (hand init needs to try the sidecar beside its destination)", path.string());
    out << text;
  }
  struct Remove {
    std::filesystem::path p;
    ~Remove() {
      std::error_code ec;
      std::filesystem::remove(p, ec);
    }
  } remove{path};
  return LoadHand(path, options);
}

Analysis Analyse(const HandModel& tree, const HandData& data, const SidecarDraftOptions& options, const std::string& urdf) {
  const auto& links = tree.links();
  const auto& joints = tree.joints();
  const std::size_t L = links.size();
  std::vector<std::vector<int>> children(L);  // child joints
  for (std::size_t j = 0; j < joints.size(); ++j) children[static_cast<std::size_t>(joints[j].parent_link)].push_back(static_cast<int>(j));
  std::vector<char> movable_below(L, 0);  // a movable joint in the link's subtree
  for (auto it = tree.link_order().rbegin(); it != tree.link_order().rend(); ++it) {
    for (const int j : children[static_cast<std::size_t>(*it)]) {
      const auto c = static_cast<std::size_t>(joints[static_cast<std::size_t>(j)].child_link);
      if (joints[static_cast<std::size_t>(j)].type != JointType::kFixed || movable_below[c]) movable_below[static_cast<std::size_t>(*it)] = 1;
    }
  }
  Analysis a;
  int root = 0;
  for (std::size_t l = 0; l < L; ++l)
    if (links[l].parent_joint < 0) root = static_cast<int>(l);
  Require(movable_below[static_cast<std::size_t>(root)], "{}: no movable joint (revolute, continuous or prismatic); a hand needs fingers that move",
          urdf);
  if (!options.palm_link.empty()) {
    a.palm = tree.FindLink(options.palm_link);
    Require(a.palm >= 0, "--palm {}: no such link in {}", options.palm_link, urdf);
    Require(movable_below[static_cast<std::size_t>(a.palm)], "--palm {}: no movable joint below that link in {}", options.palm_link, urdf);
    for (int l = a.palm; links[static_cast<std::size_t>(l)].parent_joint >= 0;) {
      const Joint& j = joints[static_cast<std::size_t>(links[static_cast<std::size_t>(l)].parent_joint)];
      if (j.type != JointType::kFixed) a.wrist_joints.insert(a.wrist_joints.begin(), links[static_cast<std::size_t>(l)].parent_joint);
      l = j.parent_link;
    }
  } else {
    // The palm: down from the root while a single child subtree moves (wrist joints on the
    // way are not finger joints), to the link where the movable chains branch.
    // The child joints of a link that move or lead to something that moves.
    auto moving_children = [&](int link) {
      std::vector<int> out;
      for (const int j : children[static_cast<std::size_t>(link)]) {
        const Joint& x = joints[static_cast<std::size_t>(j)];
        if (x.type != JointType::kFixed || movable_below[static_cast<std::size_t>(x.child_link)]) out.push_back(j);
      }
      return out;
    };
    int cur = root;
    for (;;) {
      const std::vector<int> moving = moving_children(cur);
      if (moving.size() != 1) break;
      const Joint& jt = joints[static_cast<std::size_t>(moving[0])];
      // A single chain all the way down (one finger): its first link is the palm.
      if (jt.type != JointType::kFixed && !movable_below[static_cast<std::size_t>(jt.child_link)]) break;
      if (jt.type != JointType::kFixed) {
        // A movable joint whose subtree still branches later: a wrist, unless nothing
        // branches at all (then the chain is one finger and cur is the palm).
        int probe = jt.child_link;
        bool branches = false;
        for (;;) {
          const std::vector<int> m = moving_children(probe);
          if (m.size() >= 2) branches = true;
          if (m.size() != 1) break;
          probe = joints[static_cast<std::size_t>(m[0])].child_link;
        }
        if (!branches) break;
        a.wrist_joints.push_back(moving[0]);
      }
      cur = jt.child_link;
    }
    a.palm = cur;
  }
  // Chain ends in the palm's subtree: children of a movable joint with nothing movable below.
  std::vector<int> stack = {a.palm};
  std::vector<int> ends;
  while (!stack.empty()) {
    const int l = stack.back();
    stack.pop_back();
    const int pj = links[static_cast<std::size_t>(l)].parent_joint;
    if (l != a.palm && pj >= 0 && joints[static_cast<std::size_t>(pj)].type != JointType::kFixed && !movable_below[static_cast<std::size_t>(l)]) {
      ends.push_back(l);
      continue;
    }
    const auto& ch = children[static_cast<std::size_t>(l)];
    for (auto it = ch.rbegin(); it != ch.rend(); ++it) stack.push_back(joints[static_cast<std::size_t>(*it)].child_link);
  }
  for (const int e : ends) {
    Analysis::End end;
    end.end_link = e;
    // The distal group: e and its fixed descendants; the tip is the one with collision
    // geometry whose box centre lies farthest from the palm.
    std::vector<int> group = {e};
    for (std::size_t i = 0; i < group.size(); ++i)
      for (const int j : children[static_cast<std::size_t>(group[i])]) group.push_back(joints[static_cast<std::size_t>(j)].child_link);
    double best = -1.0;
    for (const int l : group) {
      if (links[static_cast<std::size_t>(l)].collisions.empty()) continue;
      Eigen::Vector3d c;
      BoundingRadius(links[static_cast<std::size_t>(l)], &c);
      const double d = (data.X_PL[static_cast<std::size_t>(l)] * c).norm();
      if (d > best) best = d, end.tip_link = l;
    }
    if (end.tip_link < 0) {
      a.skipped.push_back(links[static_cast<std::size_t>(e)].name);
      continue;
    }
    for (int l = e; l != a.palm;) {
      const Joint& j = joints[static_cast<std::size_t>(links[static_cast<std::size_t>(l)].parent_joint)];
      if (j.type != JointType::kFixed) {
        const int dof = tree.dof_joints()[static_cast<std::size_t>(j.dof)];
        if (std::find(end.dofs.begin(), end.dofs.end(), dof) == end.dofs.end()) end.dofs.insert(end.dofs.begin(), dof);
      }
      l = j.parent_link;
    }
    a.ends.push_back(std::move(end));
  }
  Require(!a.ends.empty(), "{}: no finger below link {} has collision geometry on its last links ({}); a fingertip needs it",
          urdf, links[static_cast<std::size_t>(a.palm)].name, fmt::join(a.skipped, ", "));
  return a;
}

}  // namespace

SidecarDraft DraftSidecar(const std::filesystem::path& urdf_in, const std::filesystem::path& sidecar, const SidecarDraftOptions& options) {
  std::error_code ec;
  Require(std::filesystem::is_regular_file(urdf_in, ec), "{}: URDF file not found", urdf_in.string());
  Require(std::isfinite(options.pad_half_angle_deg) && options.pad_half_angle_deg > 0.0 && options.pad_half_angle_deg <= 90.0,
          "pad_half_angle_deg = {}; need 0 < angle <= 90", options.pad_half_angle_deg);
  Require(std::isfinite(options.default_effort) && options.default_effort > 0.0, "default effort = {}; need > 0", options.default_effort);
  const auto urdf = std::filesystem::absolute(urdf_in).lexically_normal();
  const auto out_path = std::filesystem::absolute(sidecar).lexically_normal();
  const auto dir = out_path.parent_path();
  Require(std::filesystem::is_directory(dir, ec), "{}: the sidecar's directory does not exist", dir.string());
  SidecarDraft d;
  d.name = options.name.empty() ? urdf.stem().string() : options.name;
  // Relative where the URDF lies below the sidecar's directory or one above, else absolute.
  d.urdf = std::filesystem::relative(urdf, dir, ec);
  if (ec || d.urdf.empty() || d.urdf.generic_string().rfind("../..", 0) == 0) d.urdf = urdf;
  d.default_effort = options.default_effort;
  d.pad_half_angle_deg = options.pad_half_angle_deg;
  // package:// meshes: the URDF's directory and two above it, the usual ROS layouts.
  {
    std::ifstream in(urdf);
    std::stringstream ss;
    ss << in.rdbuf();
    if (ss.str().find("package://") != std::string::npos) {
      std::vector<std::filesystem::path> roots;
      for (const auto& p : options.package_paths) roots.push_back(std::filesystem::absolute(p).lexically_normal());
      for (const auto& p : {urdf.parent_path(), urdf.parent_path().parent_path(), urdf.parent_path().parent_path().parent_path()})
        roots.push_back(p);
      for (const auto& root : roots) {
        auto rel = std::filesystem::relative(root, dir, ec);
        const bool far = ec || rel.empty() || rel.generic_string().rfind("../..", 0) == 0;
        d.package_path.push_back((far ? root : rel).generic_string());
      }
      d.notes.push_back("package:// meshes resolve against package_path: the --package-path roots given, then the URDF's "
                        "directory and the two above it; edit it if your meshes live elsewhere");
    }
  }
  HandLoadOptions lo;
  lo.package_paths = options.package_paths;
  auto header = [&](const std::string& palm) {
    std::string t = fmt::format("format = 1\nname = {}\nurdf = {}\n", Quoted(d.name), Quoted(d.urdf.generic_string()));
    if (!palm.empty()) t += fmt::format("palm_link = {}\n", Quoted(palm));
    if (!d.package_path.empty()) {
      std::vector<std::string> q;
      for (const auto& p : d.package_path) q.push_back(Quoted(p));
      t += fmt::format("package_path = [{}]\n", fmt::join(q, ", "));
    }
    return t;
  };
  HandLoadOptions tree_options = lo;
  tree_options.tree_only = true;
  const HandModel tree = LoadText(header(""), dir, d.name, tree_options);
  HandData data;
  const HandModel* model = &tree;
  // Poses relative to the root first, for the palm search; then in the palm frame.
  ForwardKinematics(tree, tree.q_open(), data);
  Analysis a = Analyse(tree, data, options, urdf.string());
  const auto& links = tree.links();
  const auto& joints = tree.joints();
  d.palm_link = links[static_cast<std::size_t>(a.palm)].name;
  d.palm_guessed = options.palm_link.empty();
  for (const int j : a.wrist_joints) d.wrist_joints.push_back(joints[static_cast<std::size_t>(j)].name);
  const Eigen::Isometry3d X_PR = data.X_PL[static_cast<std::size_t>(a.palm)].inverse();
  for (auto& X : data.X_PL) X = X_PR * X;
  for (const auto& s : a.skipped)
    d.notes.push_back(fmt::format("the chain ending at link {} has no collision geometry on its last links: not a finger", s));
  // Thumbs first (the map's columns and the server's f3 name the thumb first), then URDF order.
  std::stable_sort(a.ends.begin(), a.ends.end(), [&](const Analysis::End& x, const Analysis::End& y) {
    return LooksLikeThumb(links[static_cast<std::size_t>(x.tip_link)].name) > LooksLikeThumb(links[static_cast<std::size_t>(y.tip_link)].name);
  });
  // Each dof's users, for the flexion joint (a finger's own last joint).
  std::vector<int> users(static_cast<std::size_t>(tree.num_dofs()), 0);
  for (const auto& e : a.ends)
    for (const int j : e.dofs) ++users[static_cast<std::size_t>(joints[static_cast<std::size_t>(j)].dof)];
  Eigen::Vector3d approach = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> flex_L(a.ends.size()), distal_L(a.ends.size()), centre_L(a.ends.size());
  Eigen::Vector3d tips_sum_P = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> finger_dirs;
  for (std::size_t i = 0; i < a.ends.size(); ++i) {
    BoundingRadius(links[static_cast<std::size_t>(a.ends[i].tip_link)], &centre_L[i]);
    const Eigen::Vector3d tip_P = data.X_PL[static_cast<std::size_t>(a.ends[i].tip_link)] * centre_L[i];
    tips_sum_P += tip_P;
    // The approach: from the palm origin to the fingers' first joints and on to their tips
    // (the mean of both directions), so that fingers lying sideways at the open hand (a
    // Barrett's) or a thumb out to the side lean it less.
    const Joint& first = joints[static_cast<std::size_t>(a.ends[i].dofs.front())];
    const Eigen::Vector3d base_P = (data.X_PL[static_cast<std::size_t>(first.parent_link)] * first.X_PJ).translation();
    if (base_P.norm() > 1e-6) approach += base_P.normalized();
    if ((tip_P - base_P).norm() > 1e-6) {
      approach += (tip_P - base_P).normalized();
      finger_dirs.push_back((tip_P - base_P).normalized());
    }
  }
  // A palm axis most fingers point along (within 30 degrees) wins over the mean (an
  // Allegro's thumb lies sideways at the open hand).
  constexpr double kAlongCos = 0.8660254037844386;  // cos 30 degrees
  for (int k = 0; k < 3 && !finger_dirs.empty(); ++k)
    for (const double sgn : {1.0, -1.0}) {
      const auto along = std::count_if(finger_dirs.begin(), finger_dirs.end(),
                                       [&](const Eigen::Vector3d& v) { return v.dot(sgn * Eigen::Vector3d::Unit(k)) >= kAlongCos; });
      // (Not when another finger points back against it: fingers lying flat and opposed at
      // the open hand, a Barrett's, say nothing about the approach.)
      const bool opposed = std::any_of(finger_dirs.begin(), finger_dirs.end(),
                                       [&](const Eigen::Vector3d& v) { return v.dot(sgn * Eigen::Vector3d::Unit(k)) < -0.5; });
      if (2 * static_cast<std::size_t>(along) > finger_dirs.size() && !opposed) approach = sgn * Eigen::Vector3d::Unit(k);
    }
  const Eigen::Vector3d tips_mean_P = tips_sum_P / static_cast<double>(a.ends.size());
  for (std::size_t i = 0; i < a.ends.size(); ++i) {
    const auto& e = a.ends[i];
    const Eigen::Isometry3d& X_PT = data.X_PL[static_cast<std::size_t>(e.tip_link)];
    const Eigen::Vector3d c_L = centre_L[i];
    // Distal: from the chain's last movable joint to the tip geometry's centre.
    const Joint& last = joints[static_cast<std::size_t>(links[static_cast<std::size_t>(e.end_link)].parent_joint)];
    const Eigen::Vector3d joint_P = (data.X_PL[static_cast<std::size_t>(last.parent_link)] * last.X_PJ).translation();
    Eigen::Vector3d dist = c_L - X_PT.inverse() * joint_P;
    if (dist.norm() < 1e-6) dist = X_PT.linear().transpose() * (X_PT * c_L).normalized();
    distal_L[i] = dist.normalized();
    // Flexion: how the tip centre moves under the finger's own last joint, towards the
    // other fingertips where that is clear (a gripper's jaws, an opposed thumb), else
    // towards the side of the joint's larger range from the open value (fingers flex
    // further than they extend).
    int k = -1;
    for (const int j : e.dofs)
      if (users[static_cast<std::size_t>(joints[static_cast<std::size_t>(j)].dof)] == 1) k = j;
    if (k < 0) k = e.dofs.back();
    const Joint& fj = joints[static_cast<std::size_t>(k)];
    const double q0 = tree.q_open()[fj.dof];
    constexpr double kDelta = 1e-4;
    Eigen::VectorXd q = tree.q_open();
    q[fj.dof] = q0 + (q0 + kDelta <= fj.upper ? kDelta : -kDelta);
    HandData moved;
    ForwardKinematics(tree, q, moved);
    const Eigen::Isometry3d X_PR2 = moved.X_PL[static_cast<std::size_t>(a.palm)].inverse();
    Eigen::Vector3d v_P = X_PR2 * moved.X_PL[static_cast<std::size_t>(e.tip_link)] * c_L - X_PT * c_L;
    if (q[fj.dof] < q0) v_P = -v_P;  // the motion for increasing q
    const Eigen::Vector3d to_others = tips_mean_P - X_PT * c_L;
    constexpr double kClearCos = 0.2;
    const double cos_others = v_P.norm() > 0.0 && to_others.norm() > 1e-6 ? v_P.dot(to_others) / (v_P.norm() * to_others.norm()) : 0.0;
    const double sign = std::abs(cos_others) > kClearCos ? (cos_others > 0.0 ? 1.0 : -1.0)
                                                          : ((fj.upper - q0) >= (q0 - fj.lower) ? 1.0 : -1.0);
    Eigen::Vector3d v_L = sign * (X_PT.linear().transpose() * v_P);
    Eigen::Vector3d f = v_L - v_L.dot(distal_L[i]) * distal_L[i];
    flex_L[i] = f.norm() > 1e-3 * v_L.norm() && f.norm() > 0.0 ? f.normalized() : distal_L[i].unitOrthogonal();
  }
  d.approach_axis_P = approach.norm() > 1e-6 ? approach.normalized() : Eigen::Vector3d::UnitZ();
  // Palm frames are usually laid out along the hand: a mean within 20 degrees of a palm
  // axis is that axis (the fingertips' mean leans towards the thumb side).
  constexpr double kSnapCos = 0.9396926207859084;  // cos 20 degrees
  for (int k = 0; k < 3; ++k)
    for (const double sgn : {1.0, -1.0})
      if (d.approach_axis_P.dot(sgn * Eigen::Vector3d::Unit(k)) >= kSnapCos) d.approach_axis_P = sgn * Eigen::Vector3d::Unit(k);
  for (const int j : std::set<int>(tree.dof_joints().begin(), tree.dof_joints().end()))
    if (joints[static_cast<std::size_t>(j)].effort <= 0.0) d.zero_effort.push_back(joints[static_cast<std::size_t>(j)].name);
  const double half = options.pad_half_angle_deg * std::numbers::pi / 180.0;
  // Fit and write, load (the loader picks each finger's method), refit the closing
  // fingers with their pads along the closing direction, write and load again.
  std::vector<bool> closing(a.ends.size(), false);
  HandModel loaded;
  for (int round = 0; round < 2; ++round) {  // (the methods do not depend on the pads)
    d.fingers.clear();
    for (std::size_t i = 0; i < a.ends.size(); ++i) {
      const auto& e = a.ends[i];
      FingerDraft fd;
      fd.tip_link = links[static_cast<std::size_t>(e.tip_link)].name;
      fd.name = fd.tip_link;
      for (const int j : e.dofs) fd.joints.push_back(joints[static_cast<std::size_t>(j)].name);
      // Round 0: every pad along the flexion, so that a closing finger's closing joints move
      // along it (hands/README.md, "Grasp methods"); then aiming fingers' pads between
      // flexion and the finger's length, as the bundled hands' (palmar and forward).
      fd.pad_axis_L = round == 0 || closing[i] ? flex_L[i] : (flex_L[i] + distal_L[i]).normalized();
      const SphereFit fit = FitFingertipSphere(links[static_cast<std::size_t>(e.tip_link)], fd.pad_axis_L, half, centre_L[i]);
      // As written (10 um digits): the centre rounded, the radius raised by the most that
      // moves it and rounded up, so that the written sphere still holds the link.
      constexpr double kDigit = 1e-5;
      fd.p_LC = (fit.p_LC / kDigit).array().round().matrix() * kDigit;
      fd.radius = std::ceil((fit.radius + (fd.p_LC - fit.p_LC).norm()) / kDigit - 1e-9) * kDigit;
      fd.fitted = fit.fitted;
      d.fingers.push_back(std::move(fd));
    }
    std::string t = "# Written by `graspmap hand init` (hands/README.md, \"A new hand\"). Lines marked GUESSED are\n"
                    "# choices to check; `graspmap hand check` measures the contact geometry against the links.\n";
    t += header(d.palm_link);
    t += fmt::format("# palm_link{}: where the movable chains branch{}.\n", d.palm_guessed ? " GUESSED" : "",
                     d.wrist_joints.empty() ? std::string()
                                            : fmt::format("; the joints above it ({}) move no finger and stay at 0",
                                                          fmt::join(d.wrist_joints, ", ")));
    t += fmt::format("approach_axis = {}   # GUESSED: palm -> finger bases -> tips, mean at the open hand (a palm axis within 20 deg)\n",
                     Vec(d.approach_axis_P, 4));
    if (!d.zero_effort.empty()) {
      t += fmt::format("\n[torque_limits]\ndefault = {}   # GUESSED: Nm (N for prismatic joints) for the {} joint(s) whose URDF "
                       "effort is <= 0: {}\n",
                       d.default_effort, d.zero_effort.size(), fmt::join(d.zero_effort, ", "));
    }
    for (std::size_t i = 0; i < d.fingers.size(); ++i) {
      const FingerDraft& fd = d.fingers[i];
      t += fmt::format("\n[[fingers]]\nname = {}   # the tip link's name; rename freely\ntip_link = {}\n", Quoted(fd.name), Quoted(fd.tip_link));
      t += fmt::format("# joints: {}\n", fmt::join(fd.joints, ", "));
      t += fmt::format("sphere_center = {}   # fitted to the tip link's surface over the pad cone{}\n", Vec(fd.p_LC, 5),
                       fd.fitted ? "" : " (GUESSED: the fit was degenerate; centre of the link's box)");
      t += fmt::format("sphere_radius = {:.5f}\n", fd.radius);
      t += fmt::format("pad_axis = {}   # GUESSED: {}\n", Vec(fd.pad_axis_L, 4),
                       closing[i] ? "the direction the finger closes in"
                                  : "between the direction the finger flexes in and along the finger");
      t += fmt::format("pad_half_angle_deg = {}\n", d.pad_half_angle_deg);
    }
    d.text = t;
    loaded = LoadText(d.text, dir, d.name, lo);
    for (std::size_t i = 0; i < a.ends.size(); ++i) closing[i] = loaded.fingers()[i].method == GraspMethod::kClose;
  }
  model = &loaded;
  for (std::size_t i = 0; i < d.fingers.size(); ++i) {
    d.fingers[i].method = std::string(GraspMethodName(model->fingers()[i].method));
    d.fingers[i].check = CheckContactGeometry(*model, model->fingers()[i]);
  }
  if (!d.zero_effort.empty())
    d.notes.push_back(fmt::format("{} joint(s) have no effort limit in the URDF; they get {} (torque_limits default): set the real "
                                  "values, the map's weights scale with them", d.zero_effort.size(), d.default_effort));
  for (const auto& w : model->warnings()) d.notes.push_back(w);
  return d;
}

}  // namespace graspmap::hands
