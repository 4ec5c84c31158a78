// Pages for graspmap view and compare --html (viewer_page.h). The page format is
// documented in viewer/README.md.
#include "viewer_page.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

#include <fmt/format.h>
#include <openssl/evp.h>

#include "graspmap/core/markup.h"
#include "graspmap/core/atomic_file.h"
#include "graspmap/core/error.h"
#include "graspmap/core/paths.h"
#include "graspmap/hands/hand_model.h"
#include "graspmap/jobs/job.h"
#include "graspmap/store/export.h"
#include "viewer/assets.h"
#include "commands.h"

extern char** environ;

namespace graspmap::cli {
namespace {

using nlohmann::json;

// {dtype, b64}: the array's little-endian bytes in base64 (viewer/src/data.js decodes it).
template <typename T>
json Typed(const char* dtype, const std::vector<T>& values) {
  const auto* bytes = reinterpret_cast<const unsigned char*>(values.data());
  const std::size_t n = values.size() * sizeof(T);
  std::string out(4 * ((n + 2) / 3) + 1, '\0');
  const int written = n == 0 ? 0 : EVP_EncodeBlock(reinterpret_cast<unsigned char*>(out.data()), bytes, static_cast<int>(n));
  Require(written >= 0 && n < (std::size_t{1} << 31), "cannot encode an array of {} bytes for the page", n);
  out.resize(static_cast<std::size_t>(written));
  return {{"dtype", dtype}, {"b64", std::move(out)}};
}

json Rows12(const Eigen::Isometry3d& X) {
  json a = json::array();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) a.push_back(X.matrix()(r, c));
  return a;
}

json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// The hand's kinematic tree and collision shapes, for drawing it at q_goal
// (viewer/src/kinematics.js mirrors hands::ForwardKinematics on it).
json HandPayload(const hands::HandModel& hand) {
  json links = json::array();
  for (const hands::Link& link : hand.links()) {
    json shapes = json::array();
    for (const hands::CollisionShape& s : link.collisions) {
      json j = {{"X_LG", Rows12(s.X_LG)}, {"size", Vec(s.size)}};
      switch (s.kind) {
        case hands::CollisionShape::Kind::kBox: j["kind"] = "box"; break;
        case hands::CollisionShape::Kind::kCylinder: j["kind"] = "cylinder"; break;
        case hands::CollisionShape::Kind::kSphere: j["kind"] = "sphere"; break;
        case hands::CollisionShape::Kind::kMesh: {
          if (!s.mesh) continue;
          j["kind"] = "mesh";
          std::vector<float> v;
          v.reserve(s.mesh->vertices.size() * 3);
          for (const auto& p : s.mesh->vertices) v.insert(v.end(), {static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z())});
          std::vector<std::uint32_t> t;
          t.reserve(s.mesh->triangles.size() * 3);
          for (const auto& tri : s.mesh->triangles)
            for (int k : tri) t.push_back(static_cast<std::uint32_t>(k));
          j["vertices"] = Typed("f32", v);
          j["triangles"] = Typed("u32", t);
          break;
        }
      }
      shapes.push_back(std::move(j));
    }
    links.push_back({{"name", link.name}, {"parent_joint", link.parent_joint}, {"shapes", std::move(shapes)}});
  }
  json joints = json::array();
  for (const hands::Joint& j : hand.joints())
    joints.push_back({{"name", j.name},
                      {"type", std::string(hands::JointTypeName(j.type))},
                      {"parent_link", j.parent_link},
                      {"child_link", j.child_link},
                      {"X_PJ", Rows12(j.X_PJ)},
                      {"axis", Vec(j.axis_J)},
                      {"dof", j.dof},
                      {"coeff", j.coeff},
                      {"offset", j.offset}});
  json fingers = json::array();
  for (const hands::Finger& f : hand.fingers())
    fingers.push_back({{"name", f.name}, {"tip_link", f.tip_link}, {"p_LC", Vec(f.p_LC)}, {"radius", f.radius}});
  return {{"name", hand.name()}, {"palm_link", hand.palm_link()}, {"link_order", hand.link_order()},
          {"links", std::move(links)}, {"joints", std::move(joints)}, {"fingers", std::move(fingers)}};
}

std::vector<std::string> Split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  for (std::string x; std::getline(in, x, ',');) out.push_back(x);
  return out;
}

// The hand of the map, when it can be found and fits the map's columns; else a note.
std::optional<hands::HandModel> FindHand(const store::MapData& m, const std::string& file, const std::string& requested,
                                         std::vector<std::string>& notes, std::string& hand_note) {
  std::optional<hands::HandModel> hand;
  try {
    hand = hands::LoadHand(hands::ResolveHandPath(MapHandSpec(m, file, requested)));
  } catch (const Error& e) {
    hand_note = fmt::format("hand not shown: {}{}", e.what(),
                            requested.empty() ? "; pass --hand SIDECAR.toml with the hand this map was built with" : "");
    notes.push_back(hand_note);
    return std::nullopt;
  }
  std::vector<std::string> dofs, fingers;
  for (int j : hand->dof_joints()) dofs.push_back(hand->joints()[static_cast<std::size_t>(j)].name);
  for (const auto& f : hand->fingers()) fingers.push_back(f.name);
  if (dofs != m.attrs.joint_names || fingers != m.attrs.finger_names) {
    hand_note = fmt::format("hand not shown: {} has joints [{}] and fingers [{}], but {} has joints [{}] and fingers [{}]",
                            hand->name(), fmt::join(dofs, ","), fmt::join(fingers, ","), file,
                            fmt::join(m.attrs.joint_names, ","), fmt::join(m.attrs.finger_names, ","));
    notes.push_back(hand_note);
    return std::nullopt;
  }
  if (jobs::HandSha256(*hand) != m.attrs.hand_sha256) {
    hand_note = fmt::format("hand {} ({}) differs from the files {} was built with (hand_sha256); the hand drawn may not match "
                            "the stored joints", hand->name(), hand->sidecar_path().string(), file);
    notes.push_back(hand_note);
  }
  return hand;
}

// Text inside <script> must not contain "</": JSON may write it as "<\/", and the bundle
// (minified three.js) has none, which is checked.
std::string ScriptSafeJson(const json& data) {
  std::string s = data.dump(-1, ' ', false, json::error_handler_t::replace);
  std::string out;
  out.reserve(s.size() + 16);
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '<' && i + 1 < s.size() && s[i + 1] == '/') {
      out += "<\\/";
      ++i;
    } else {
      out += s[i];
    }
  }
  return out;
}

std::string PageHtml(const std::string& title, const json& data) {
  const std::string_view bundle = viewer::ViewerBundle();
  Require(!bundle.empty(),
          "this graspmap was built without the viewer bundle (viewer/node_modules was missing at configure time): run "
          "`npm ci --prefix viewer` in the source tree (tools/setup.sh does), then re-run cmake and rebuild");
  Require(bundle.find("</script") == std::string_view::npos, "the viewer bundle contains \"</script\"; it cannot be inlined");
  std::string html;
  html.reserve(bundle.size() + 4096);
  html += "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width\">\n";
  html += fmt::format("<meta name=\"generator\" content=\"graspmap {}\">\n<title>{}</title>\n</head>\n<body>\n", Version(),
                      EscapeMarkup(title));
  html += "<script type=\"application/json\" id=\"graspmap-data\">";
  html += ScriptSafeJson(data);
  html += "</script>\n<script>\n";
  html += bundle;
  html += "\n</script>\n</body>\n</html>\n";
  return html;
}

void WriteAtomically(const std::filesystem::path& out, const std::string& text) { WriteFileAtomically(out, text); }

bool Executable(const std::filesystem::path& p) { return ::access(p.c_str(), X_OK) == 0 && !std::filesystem::is_directory(p); }

std::filesystem::path FindChromium() {
  if (const char* env = std::getenv("GRASPMAP_CHROMIUM"); env && *env) {
    Require(Executable(env), "GRASPMAP_CHROMIUM = {} is not an executable file", env);
    return env;
  }
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path ? path : "/usr/bin:/bin");
  std::vector<std::filesystem::path> search;
  for (std::string d; std::getline(dirs, d, ':');)
    if (!d.empty()) search.emplace_back(d);
  for (const char* name : {"chromium", "chromium-browser", "google-chrome", "google-chrome-stable"})
    for (const auto& d : search)
      if (Executable(d / name)) return d / name;
  Fail("--png needs Chromium, and none was found (chromium, chromium-browser, google-chrome on PATH, or GRASPMAP_CHROMIUM). "
       "On Debian: apt-get install chromium");
}

// A temporary directory removed with everything in it when this goes out of scope.
struct TempDir {
  std::filesystem::path path;
  TempDir() {
    std::string tmpl = (std::filesystem::temp_directory_path() / "graspmap-png-XXXXXX").string();
    Require(::mkdtemp(tmpl.data()) != nullptr, "cannot make a temporary directory under {}", std::filesystem::temp_directory_path().string());
    path = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
};

// Runs argv with stdout and stderr to `log`; returns the exit status, or -1 on timeout.
int Run(const std::vector<std::string>& argv, const std::filesystem::path& log, std::chrono::seconds timeout) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = 0;
  const int rc = ::posix_spawn(&pid, argv[0].c_str(), &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  Require(rc == 0, "cannot start {}: {}", argv[0], std::strerror(rc));
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  int status = 0;
  for (;;) {
    const pid_t w = ::waitpid(pid, &status, WNOHANG);
    if (w == pid) break;
    if (std::chrono::steady_clock::now() > deadline) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      return -1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

std::string LastLines(const std::filesystem::path& log, int n) {
  std::ifstream in(log);
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  std::string out;
  for (std::size_t i = lines.size() > static_cast<std::size_t>(n) ? lines.size() - static_cast<std::size_t>(n) : 0; i < lines.size(); ++i)
    out += "\n  " + lines[i];
  return out;
}

}  // namespace

std::array<int, 2> ParseSize(const std::string& text, const std::string& flag) {
  int w = 0, h = 0;
  char x = 0, extra = 0;
  std::istringstream in(text);
  const bool ok = static_cast<bool>(in >> w >> x >> h) && (x == 'x' || x == 'X') && !(in >> extra);
  Require(ok && w >= 64 && h >= 64 && w <= 8192 && h <= 8192, "{} = {}; need WIDTHxHEIGHT, each 64..8192 pixels, e.g. 1200x900", flag, text);
  return {w, h};
}

std::array<double, 3> ParseCamera(const std::string& text, const std::string& flag) {
  std::vector<double> v;
  for (const std::string& s : Split(text)) {
    char* end = nullptr;
    const double d = std::strtod(s.c_str(), &end);
    Require(!s.empty() && end && *end == '\0' && std::isfinite(d), "{} = {}: \"{}\" is not a number; need AZIMUTH,ELEVATION[,DISTANCE]", flag, text, s);
    v.push_back(d);
  }
  Require(v.size() == 2 || v.size() == 3, "{} = {}; need AZIMUTH,ELEVATION[,DISTANCE] (degrees, degrees, metres)", flag, text);
  Require(v[1] >= -90.0 && v[1] <= 90.0, "{} = {}: elevation {} deg; need -90..90", flag, text, v[1]);
  if (v.size() == 3) Require(v[2] > 0.0, "{} = {}: distance {} m; need > 0", flag, text, v[2]);
  return {v[0], v[1], v.size() == 3 ? v[2] : 0.0};
}

void CheckPageOptions(const PageOptions& page, const store::MapData& m, const std::string& file) {
  static const std::vector<std::string> kColors{"count", "icr", "epsilon", "weight"}, kMaps{"jet", "viridis", "coolwarm"};
  Require(std::find(kColors.begin(), kColors.end(), page.color) != kColors.end(), "--color = {}; need count, icr, epsilon or weight",
          page.color);
  Require(std::find(kMaps.begin(), kMaps.end(), page.colormap) != kMaps.end(), "--colormap = {}; need jet, viridis or coolwarm",
          page.colormap);
  Require(std::isfinite(page.min_share) && page.min_share >= 0.0 && page.min_share <= 1.0, "--min-share = {}; need 0..1", page.min_share);
  Require(page.pose >= -1, "--pose = {}; need a pose row, 0..{}", page.pose, static_cast<std::int64_t>(m.num_poses()) - 1);
  Require(page.voxel >= -1, "--voxel = {}; need a voxel index, 0..{}", page.voxel, m.num_voxels() - 1);
  if (page.pose >= 0)
    Require(static_cast<std::size_t>(page.pose) < m.num_poses(), "--pose = {}; {} has {} valid poses (rows 0..{})", page.pose, file,
            m.num_poses(), static_cast<std::int64_t>(m.num_poses()) - 1);
  if (page.voxel >= 0) {
    Require(page.voxel < m.num_voxels(), "--voxel = {}; {} has {} voxels (0..{})", page.voxel, file, m.num_voxels(), m.num_voxels() - 1);
    Require(m.valid_count[static_cast<std::size_t>(page.voxel)] > 0, "--voxel = {}: that voxel of {} has no valid pose (nearest with one: {})",
            page.voxel, file, m.nearest_valid[static_cast<std::size_t>(page.voxel)]);
  }
}

json MapPayload(const std::string& file, const store::MapData& m, const PayloadOptions& options, std::vector<std::string>& notes) {
  Require(m.object.has_value(), "{}: no /object group (the map was written before graspmap stored object meshes); rebuild it to view it",
          file);
  const std::size_t P = m.num_poses(), F = static_cast<std::size_t>(m.num_fingers), Q = static_cast<std::size_t>(m.num_joints);
  Require(!options.poses || P <= options.max_poses,
          "{} has {} valid poses, more than --max-poses {} (about {} MB of page); raise --max-poses, or pass --no-poses to show "
          "the voxels only", file, P, options.max_poses, P * (14 + 2 * F + 4 * Q + 12 * F) * 4 / 3 / 1000000);
  // Valid voxels, in index order, with their metrics and the CSR start of their poses.
  const store::VoxelMetrics metrics = store::ComputeVoxelMetrics(m);
  std::vector<std::uint32_t> index, first;
  std::vector<float> center, count, icr, eps, weight;
  for (std::int64_t v = 0; v < m.num_voxels(); ++v) {
    const auto u = static_cast<std::size_t>(v);
    if (m.valid_count[u] == 0) continue;
    index.push_back(static_cast<std::uint32_t>(v));
    first.push_back(m.first_pose[u]);
    const auto c = m.grid().Center(v);
    center.insert(center.end(), {static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2])});
    count.push_back(metrics.count[u]);
    icr.push_back(metrics.icr[u]);
    eps.push_back(metrics.epsilon[u]);
    weight.push_back(metrics.weight[u]);
  }
  first.push_back(static_cast<std::uint32_t>(P));
  json poses = nullptr;
  if (options.poses)
    poses = {{"count", P},
             {"orientation", Typed("u16", m.orientation)},
             {"epsilon", Typed("f32", m.epsilon)},
             {"max_weight", Typed("f32", m.max_weight)},
             {"region_size", Typed("u16", m.region_size)},
             {"finger_mask", Typed("u16", m.finger_mask)},
             {"q_goal", Typed("f32", m.q_goal)},
             {"palm_offset", Typed("f32", m.palm_offset)},
             {"contact_p", Typed("f32", m.contact_p)}};
  json hand = nullptr;
  std::optional<hands::HandModel> model;
  std::string hand_note;
  if (options.poses) model = FindHand(m, file, options.hand, notes, hand_note);
  if (model) hand = HandPayload(*model);
  std::array<double, 3> axis{0.0, 0.0, 1.0};
  if (m.attrs.approach_axis_P) {
    axis = *m.attrs.approach_axis_P;
  } else if (model) {
    axis = {model->approach_axis_P().x(), model->approach_axis_P().y(), model->approach_axis_P().z()};
  } else {
    notes.push_back(fmt::format("{} does not store approach_axis_P; the arrows assume the palm's +z", file));
  }
  const auto& g = m.attrs.gravity_O;
  const double gn = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
  const std::array<double, 3> up = gn > 0 ? std::array<double, 3>{-g[0] / gn, -g[1] / gn, -g[2] / gn} : std::array<double, 3>{0, 0, 1};
  return {{"file", file},
          {"hand", m.attrs.hand_name},
          {"object", m.attrs.object_name},
          {"finger_names", m.attrs.finger_names},
          {"joint_names", m.attrs.joint_names},
          {"resolution", m.resolution},
          {"n", m.n},
          {"k_z", m.attrs.k_z},
          {"k_xy", m.attrs.k_xy},
          {"mu", m.attrs.mu},
          {"alpha", m.attrs.alpha},
          {"inclusion", m.attrs.inclusion},
          {"com_O", m.attrs.com_O},
          {"up", up},
          {"approach_axis_P", axis},
          {"stats", {{"potential", m.stats.potential}, {"valid", m.stats.valid}, {"collision", m.stats.collision},
                     {"unreachable", m.stats.unreachable}, {"one_finger", m.stats.one_finger}, {"no_fc", m.stats.no_fc},
                     {"goal_collision", m.stats.goal_collision}}},
          {"object_mesh", {{"vertices", Typed("f32", m.object->vertices)}, {"triangles", Typed("u32", m.object->triangles)}}},
          {"orientations", Typed("f32", m.orientations)},
          {"voxels", {{"index", Typed("u32", index)}, {"first_pose", Typed("u32", first)}, {"center", Typed("f32", center)},
                      {"count", Typed("f32", count)}, {"icr", Typed("f32", icr)}, {"epsilon", Typed("f32", eps)},
                      {"weight", Typed("f32", weight)}}},
          {"poses", std::move(poses)},
          {"hand_model", std::move(hand)},
          {"hand_note", hand_note}};
}

json PageOptionsJson(const PageOptions& page, const store::MapData& m) {
  // The page lists valid voxels only: its voxel index is the rank among them.
  std::int64_t voxel = -1;
  if (page.voxel >= 0) {
    voxel = 0;
    for (std::int64_t v = 0; v < page.voxel; ++v) voxel += m.valid_count[static_cast<std::size_t>(v)] > 0 ? 1 : 0;
  }
  json camera = json::object();
  if (page.camera) {
    camera = {{"azimuth", (*page.camera)[0]}, {"elevation", (*page.camera)[1]}};
    if ((*page.camera)[2] > 0) camera["distance"] = (*page.camera)[2];
  }
  return {{"color", page.color}, {"colormap", page.colormap}, {"min_share", page.min_share}, {"camera", camera},
          {"voxel", voxel}, {"pose", page.pose}, {"capture", page.capture}};
}

void WritePage(const std::filesystem::path& out, const std::string& title, const json& data) {
  WriteAtomically(out, PageHtml(title, data));
}

void RenderPng(const std::string& title, const json& data, const std::filesystem::path& png, int width, int height) {
  const std::filesystem::path chromium = FindChromium();
  const std::string html = PageHtml(title, data);
  TempDir dir;
  const auto page = dir.path / "page.html", shot = dir.path / "shot.png", log = dir.path / "chromium.log";
  WriteAtomically(page, html);
  // As the tests run it: headless, no sandbox (root), software WebGL opted into for this
  // trusted local page, no background network, a fresh profile.
  const std::vector<std::string> argv{chromium.string(), "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                                      "--disable-background-networking", "--disable-component-update", "--disable-sync",
                                      "--disable-default-apps", "--no-first-run", "--hide-scrollbars", "--mute-audio",
                                      "--user-data-dir=" + (dir.path / "profile").string(),
                                      fmt::format("--window-size={},{}", width, height), "--screenshot=" + shot.string(),
                                      "file://" + page.string()};
  const int rc = Run(argv, log, std::chrono::seconds(120));
  Require(rc != -1, "{} did not finish in 120 s rendering {}{}", chromium.string(), png.string(), LastLines(log, 5));
  std::error_code ec;
  Require(rc == 0 && std::filesystem::file_size(shot, ec) > 0 && !ec, "{} failed (exit {}) rendering {}:{}", chromium.string(), rc,
          png.string(), LastLines(log, 8));
  std::ifstream in(shot, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  WriteAtomically(png, bytes);
}

}  // namespace graspmap::cli
