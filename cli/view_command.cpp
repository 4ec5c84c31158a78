// graspmap view: a map as one self-contained HTML page (three.js inlined), or a PNG of it
// rendered by headless Chromium (thesis Fig. 4.4-4.6 pictures).
#include <fmt/format.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/store/map_file.h"
#include "viewer_page.h"

namespace graspmap::cli {
namespace {

struct ViewFlags {
  std::string map, html, png, camera, size = "1200x900";
  PageOptions page;
  PayloadOptions payload;
  bool no_poses = false, json = false;
};

void View(ViewFlags& f) {
  Require(!f.html.empty() || !f.png.empty(), "graspmap view {}: nothing to write; give -o PAGE.html and/or --png PICTURE.png", f.map);
  const auto size = ParseSize(f.size, "--size");
  if (!f.camera.empty()) f.page.camera = ParseCamera(f.camera, "--camera");
  f.payload.poses = !f.no_poses;
  Require(f.payload.max_poses > 0, "--max-poses = 0; need >= 1");
  const store::MapData m = store::ReadMap(f.map);
  CheckPageOptions(f.page, m, f.map);
  Require(f.payload.poses || (f.page.pose < 0 && f.page.voxel < 0), "--pose and --voxel need the per-pose data; drop --no-poses");
  std::vector<std::string> notes;
  nlohmann::json map = MapPayload(f.map, m, f.payload, notes);
  const std::string title = fmt::format("graspmap: {} on {}", m.attrs.hand_name, m.attrs.object_name);
  for (const auto& n : notes) std::fprintf(stderr, "graspmap view: note: %s\n", n.c_str());
  nlohmann::json data = {{"format", "graspmap-page-1"}, {"mode", "map"}, {"maps", nlohmann::json::array({std::move(map)})}};
  if (!f.html.empty()) {
    data["options"] = PageOptionsJson(f.page, m);
    WritePage(f.html, title, data);
  }
  if (!f.png.empty()) {
    PageOptions capture = f.page;
    capture.capture = true;
    data["options"] = PageOptionsJson(capture, m);
    RenderPng(title, data, f.png, size[0], size[1]);
  }
  if (f.json) {
    PrintJson({{"map", f.map}, {"html", f.html.empty() ? nlohmann::json() : nlohmann::json(f.html)},
               {"png", f.png.empty() ? nlohmann::json() : nlohmann::json(f.png)}, {"notes", notes}});
  } else {
    if (!f.html.empty()) fmt::print("wrote {}\n", f.html);
    if (!f.png.empty()) fmt::print("wrote {}\n", f.png);
  }
}

}  // namespace

void RegisterViewCommand(CLI::App& app) {
  auto f = std::make_shared<ViewFlags>();
  auto* cmd = app.add_subcommand("view", "A map as one self-contained HTML page (object, voxels, orientations, hand), or a PNG of it");
  cmd->add_option("map", f->map, "Map file (.h5)")->required();
  cmd->add_option("-o,--output", f->html, "HTML page to write (opens offline in any browser)");
  cmd->add_option("--png", f->png, "PNG picture to render with headless Chromium");
  cmd->add_option("--color", f->page.color, "Colour voxels by count | icr | epsilon | weight")->capture_default_str();
  cmd->add_option("--colormap", f->page.colormap, "jet (thesis Fig. 4.4) | viridis | coolwarm")->capture_default_str();
  cmd->add_option("--min-share", f->page.min_share, "Show voxels at or above this share of the metric's maximum (0..1)")->capture_default_str();
  cmd->add_option("--camera", f->camera, "AZIMUTH,ELEVATION[,DISTANCE]: degrees about -gravity, metres (default 35,25, fit)");
  cmd->add_option("--size", f->size, "PNG size WIDTHxHEIGHT in pixels")->capture_default_str();
  cmd->add_option("--voxel", f->page.voxel, "Start with this voxel (map index) picked: its approach arrows");
  cmd->add_option("--pose", f->page.pose, "Start with this pose row picked: the hand at q_goal and its contacts");
  cmd->add_option("--hand", f->payload.hand, "Hand sidecar or bundled name to draw (default: the map's hand)");
  cmd->add_flag("--no-poses", f->no_poses, "Voxels only: no per-pose data (for very large maps)");
  cmd->add_option("--max-poses", f->payload.max_poses, "Refuse maps with more valid poses than this unless --no-poses")->capture_default_str();
  cmd->add_flag("--json", f->json, "Print what was written as JSON");
  cmd->callback([f] { View(*f); });
}

}  // namespace graspmap::cli
