#pragma once
// Self-contained HTML pages of graspability maps (graspmap view, graspmap compare --html):
// the map data as JSON with base64 arrays, and the viewer bundle (three.js + viewer/src)
// inlined, so that the file opens offline. PNG pictures come from headless Chromium.
#include <array>
#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "graspmap/store/map_file.h"

namespace graspmap::cli {

// What the page starts with; the user changes all of it in the page.
struct PageOptions {
  std::string color = "count";      // count | icr | epsilon | weight
  std::string colormap = "jet";     // jet | viridis | coolwarm
  double min_share = 0.0;           // voxels at or above this share of the metric's maximum
  std::optional<std::array<double, 3>> camera;  // azimuth, elevation (deg), distance (m; 0: fit)
  std::int64_t voxel = -1;          // map voxel index to pick, -1: none
  std::int64_t pose = -1;           // map pose row to pick (shows the hand), -1: none
  bool capture = false;             // hide the controls (pictures)
};

struct PayloadOptions {
  bool poses = true;                    // per-pose data (arrows, hand); large for big maps
  std::size_t max_poses = 500000;       // refuse beyond this unless poses = false
  std::string hand;                     // hand name or sidecar; empty: the map's hand name
};

// Checks PageOptions against the map; throws Error naming the flag and value.
void CheckPageOptions(const PageOptions& page, const store::MapData& map, const std::string& file);

// One map for the page. Notes (e.g. why the hand is not shown) are appended to `notes`.
nlohmann::json MapPayload(const std::string& file, const store::MapData& map, const PayloadOptions& options,
                          std::vector<std::string>& notes);

// The page's options block; voxel and pose are translated to the page's own indices.
nlohmann::json PageOptionsJson(const PageOptions& page, const store::MapData& map);

// Writes the page (mode "map" or "compare") atomically: a temporary file, then a rename.
// Throws Error when the viewer bundle was not built, naming how to build it.
void WritePage(const std::filesystem::path& out, const std::string& title, const nlohmann::json& data);

// Renders a page to a PNG of width x height pixels in headless Chromium (no network, a
// fresh profile). Throws Error when Chromium is missing (saying how to install it) or fails.
void RenderPng(const std::string& title, const nlohmann::json& data, const std::filesystem::path& png, int width, int height);

// "1200x900" -> {1200, 900}; "AZ,EL[,DIST]" -> camera. Throw Error naming the flag.
std::array<int, 2> ParseSize(const std::string& text, const std::string& flag);
std::array<double, 3> ParseCamera(const std::string& text, const std::string& flag);

}  // namespace graspmap::cli
