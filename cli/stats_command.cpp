// graspmap stats / compare: thesis Table 4.1 rows and quality distributions of map files,
// and two hands side by side (thesis 4.2.3).
#include <algorithm>
#include <filesystem>
#include <numeric>

#include <fmt/format.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/store/map_stats.h"
#include "viewer_page.h"

namespace graspmap::cli {
namespace {

using nlohmann::json;

json DistributionJson(const store::Distribution& d) {
  return {{"count", d.count}, {"min", d.min}, {"max", d.max}, {"mean", d.mean}, {"std", d.std},
          {"p10", d.p10}, {"p50", d.p50}, {"p90", d.p90}, {"histogram", d.histogram}};
}

json SummaryJson(const std::string& file, const store::MapData& m, const store::MapSummary& s) {
  const auto thin = ThinMapWarning(m.stats, m.attrs.evaluated_poses);
  return {{"file", file},
          {"warnings", thin ? json::array({*thin}) : json::array()},
          {"hand", m.attrs.hand_name},
          {"object", m.attrs.object_name},
          {"table_4_1",
           {{"resolution", s.resolution},
            {"voxels", s.voxels},
            {"k_z", s.k_z},
            {"k_xy", s.k_xy},
            {"poses_per_voxel", s.poses_per_voxel},
            {"potential_poses", s.potential},
            {"valid_fc_poses", s.valid},
            {"voxels_with_valid_poses", s.voxels_with_valid},
            {"max_valid_per_voxel", s.max_valid_per_voxel},
            {"mean_valid_per_voxel", s.mean_valid_per_voxel},
            {"std_valid_per_voxel", s.std_valid_per_voxel}}},
          {"rejected",
           {{"collision", s.stats.collision}, {"unreachable", s.stats.unreachable}, {"one_finger", s.stats.one_finger},
            {"no_fc", s.stats.no_fc}, {"goal_collision", s.stats.goal_collision}}},
          {"epsilon", DistributionJson(s.epsilon)},
          {"region_size", DistributionJson(s.region_size)},
          {"max_weight_N", DistributionJson(s.max_weight)},
          {"safe_weight_N", m.has_safe_weight() ? DistributionJson(s.safe_weight) : json()},
          {"friction_safety", m.has_safe_weight() ? json(m.attrs.friction_safety) : json()},
          {"fingers_in_grasp", DistributionJson(s.fingers)},
          {"valid_per_direction", s.valid_per_direction}};
}

std::string Dist(const store::Distribution& d, const char* format) {
  if (d.count == 0) return "-";
  return fmt::format(fmt::runtime(std::string(format) + " (" + format + "), median " + format + ", " + format + ".." + format),
                     d.mean, d.std, d.p50, d.min, d.max);
}

struct StatsFlags {
  std::string map;
  bool json = false;
};

void Stats(const StatsFlags& f) {
  const store::MapData m = store::ReadMap(f.map);
  const store::MapSummary s = store::Summarize(m);
  if (f.json) {
    PrintJson(SummaryJson(f.map, m, s));
    return;
  }
  fmt::print("{}: {} on {}\n", f.map, m.attrs.hand_name, m.attrs.object_name);
  if (const auto thin = ThinMapWarning(m.stats, m.attrs.evaluated_poses)) fmt::print(stderr, "graspmap stats: warning: {}\n", *thin);
  fmt::print("  resolution r [m]                  {}\n", s.resolution);
  fmt::print("  number of voxels n_c              {}\n", s.voxels);
  fmt::print("  k_z x k_xy                        {} x {}\n", s.k_z, s.k_xy);
  fmt::print("  poses per voxel                   {}\n", s.poses_per_voxel);
  fmt::print("  total potential poses             {}\n", s.potential);
  fmt::print("  valid FC poses                    {}\n", s.valid);
  fmt::print("  voxels with valid poses           {}\n", s.voxels_with_valid);
  fmt::print("  maximum of valid poses per voxel  {}\n", s.max_valid_per_voxel);
  fmt::print("  mean (std) valid poses per voxel  {:.2f} ({:.2f})\n", s.mean_valid_per_voxel, s.std_valid_per_voxel);
  fmt::print("  rejected: {} collision, {} unreachable, {} one finger, {} no force closure, {} goal collision\n",
             s.stats.collision, s.stats.unreachable, s.stats.one_finger, s.stats.no_fc, s.stats.goal_collision);
  fmt::print("  epsilon           {}\n", Dist(s.epsilon, "{:.5f}"));
  fmt::print("  region size       {}\n", Dist(s.region_size, "{:.1f}"));
  fmt::print("  max weight [N]    {}\n", Dist(s.max_weight, "{:.2f}"));
  if (m.has_safe_weight())
    fmt::print("  safe weight [N]   {} (mu / {})\n", Dist(s.safe_weight, "{:.2f}"), m.attrs.friction_safety);
  fmt::print("  fingers in grasp  {}\n", Dist(s.fingers, "{:.2f}"));
}

struct CompareFlags {
  std::string a, b, html;
  bool json = false;
  int top = 5;
  PageOptions page;
  std::size_t max_poses = PayloadOptions{}.max_poses;
};

// The rows of the side-by-side table (text and HTML).
std::vector<std::array<std::string, 3>> CompareRows(const store::MapSummary& sa, const store::MapSummary& sb) {
  auto i = [](std::int64_t v) { return std::to_string(v); };
  return {{"resolution r [m], k_z x k_xy", fmt::format("{}, {}x{}", sa.resolution, sa.k_z, sa.k_xy),
           fmt::format("{}, {}x{}", sb.resolution, sb.k_z, sb.k_xy)},
          {"number of voxels", i(sa.voxels), i(sb.voxels)},
          {"total potential poses", i(sa.potential), i(sb.potential)},
          {"valid FC poses", i(sa.valid), i(sb.valid)},
          {"voxels with valid poses", i(sa.voxels_with_valid), i(sb.voxels_with_valid)},
          {"maximum of valid poses per voxel", i(sa.max_valid_per_voxel), i(sb.max_valid_per_voxel)},
          {"mean (std) valid poses per voxel", fmt::format("{:.2f} ({:.2f})", sa.mean_valid_per_voxel, sa.std_valid_per_voxel),
           fmt::format("{:.2f} ({:.2f})", sb.mean_valid_per_voxel, sb.std_valid_per_voxel)},
          {"median epsilon", fmt::format("{:.5f}", sa.epsilon.p50), fmt::format("{:.5f}", sb.epsilon.p50)},
          {"median region size", fmt::format("{:.1f}", sa.region_size.p50), fmt::format("{:.1f}", sb.region_size.p50)},
          {"median max weight [N]", fmt::format("{:.2f}", sa.max_weight.p50), fmt::format("{:.2f}", sb.max_weight.p50)}};
}

std::string DirectionText(const std::array<double, 3>& u) { return fmt::format("({:+.2f}, {:+.2f}, {:+.2f})", u[0], u[1], u[2]); }

void Compare(const CompareFlags& f) {
  const store::MapData ma = store::ReadMap(f.a), mb = store::ReadMap(f.b);
  if (!f.html.empty()) {
    CheckPageOptions(f.page, ma, f.a);
    CheckPageOptions(f.page, mb, f.b);
  }
  const store::MapSummary sa = store::Summarize(ma), sb = store::Summarize(mb);
  std::vector<std::string> notes;
  if (ma.attrs.object_sha256 != mb.attrs.object_sha256) {
    notes.push_back(fmt::format("{} and {} are maps of different objects ({}, {})", f.a, f.b, ma.attrs.object_name, mb.attrs.object_name));
    std::fprintf(stderr, "graspmap compare: warning: %s\n", notes.back().c_str());
  }
  const bool same_directions = sa.k_z == sb.k_z && !sa.valid_per_direction.empty();
  // Directions where each hand has more valid poses (the difference, largest first).
  std::vector<int> order(same_directions ? static_cast<std::size_t>(sa.k_z) : 0);
  std::iota(order.begin(), order.end(), 0);
  auto diff = [&](int d) {
    return sa.valid_per_direction[static_cast<std::size_t>(d)] - sb.valid_per_direction[static_cast<std::size_t>(d)];
  };
  std::stable_sort(order.begin(), order.end(), [&](int x, int y) { return diff(x) > diff(y); });
  // The top directions for each hand, as (direction, valid in A, valid in B).
  std::vector<int> top_a, top_b;
  for (int k = 0; k < f.top && k < static_cast<int>(order.size()) && diff(order[static_cast<std::size_t>(k)]) > 0; ++k)
    top_a.push_back(order[static_cast<std::size_t>(k)]);
  for (int k = 0; k < f.top && k < static_cast<int>(order.size()) && diff(order[order.size() - 1 - static_cast<std::size_t>(k)]) < 0; ++k)
    top_b.push_back(order[order.size() - 1 - static_cast<std::size_t>(k)]);
  // Column labels: the hands, or the files when both maps are of one hand.
  const bool same_hand = ma.attrs.hand_name == mb.attrs.hand_name;
  const std::string la = same_hand ? std::filesystem::path(f.a).filename().string() : ma.attrs.hand_name;
  const std::string lb = same_hand ? std::filesystem::path(f.b).filename().string() : mb.attrs.hand_name;
  const std::vector<std::array<std::string, 3>> rows = CompareRows(sa, sb);
  auto valid = [&](const store::MapSummary& s, int d) { return std::to_string(s.valid_per_direction[static_cast<std::size_t>(d)]); };
  if (!f.html.empty()) {
    PayloadOptions payload;
    payload.max_poses = f.max_poses;
    json maps = json::array({MapPayload(f.a, ma, payload, notes), MapPayload(f.b, mb, payload, notes)});
    // Two groups: the directions where A has more valid poses, then where B has.
    json directions = json::array();
    for (const auto& [top, label] : {std::pair{&top_a, &la}, std::pair{&top_b, &lb}}) {
      json rows_d = json::array();
      for (int d : *top) rows_d.push_back({DirectionText(sa.directions[static_cast<std::size_t>(d)]), valid(sa, d), valid(sb, d)});
      directions.push_back({{"title", fmt::format("where {} has more valid poses", *label)}, {"rows", std::move(rows_d)}});
    }
    PageOptions page = f.page;
    page.voxel = page.pose = -1;
    json data = {{"format", "graspmap-page-1"},
                 {"mode", "compare"},
                 {"maps", std::move(maps)},
                 {"options", PageOptionsJson(page, ma)},
                 {"compare", {{"title", fmt::format("{} vs {} on {}", la, lb, ma.attrs.object_name)},
                              {"subtitle", fmt::format("{} and {}", f.a, f.b)},
                              {"labels", {la, lb}},
                              {"rows", rows},
                              {"directions", std::move(directions)},
                              {"notes", notes}}}};
    WritePage(f.html, fmt::format("graspmap: {} vs {} on {}", la, lb, ma.attrs.object_name), data);
  }
  if (f.json) {
    json directions = json::array();
    for (int d = 0; same_directions && d < sa.k_z; ++d)
      directions.push_back({{"direction", sa.directions[static_cast<std::size_t>(d)]},
                            {"valid_a", sa.valid_per_direction[static_cast<std::size_t>(d)]},
                            {"valid_b", sb.valid_per_direction[static_cast<std::size_t>(d)]}});
    PrintJson({{"a", SummaryJson(f.a, ma, sa)},
               {"b", SummaryJson(f.b, mb, sb)},
               {"directions", same_directions ? directions : json()},
               {"html", f.html.empty() ? json() : json(f.html)}});
    return;
  }
  fmt::print("{} vs {} on {}\n", la, lb, ma.attrs.object_name);
  auto row = [](const std::string& name, const std::string& x, const std::string& y) {
    fmt::print("  {:<34} {:>18} {:>18}\n", name, x, y);
  };
  row("", la, lb);
  for (const auto& r : rows) row(r[0], r[1], r[2]);
  if (!same_directions) {
    fmt::print("  (approach directions differ: k_z {} vs {}; no per-direction comparison)\n", sa.k_z, sb.k_z);
  } else {
    // A heading with nothing under it read as a bug: say "none" instead.
    auto list = [&](const std::string& who, const std::vector<int>& top, const char* heading) {
      if (top.empty()) {
        fmt::print("  {} has more valid poses in no approach direction\n", who);
        return;
      }
      fmt::print(fmt::runtime(heading), who);
      for (int d : top) fmt::print("    {}: {} vs {}\n", DirectionText(sa.directions[static_cast<std::size_t>(d)]), valid(sa, d), valid(sb, d));
    };
    list(la, top_a, "  approach directions (object frame) where {} has more valid poses:\n");
    list(lb, top_b, "  approach directions where {} has more valid poses:\n");
  }
  if (!f.html.empty()) fmt::print("wrote {}\n", f.html);
}

}  // namespace

void RegisterStatsCommands(CLI::App& app) {
  auto f = std::make_shared<StatsFlags>();
  auto* stats = app.add_subcommand("stats", "Thesis Table 4.1 rows and quality distributions of a map file");
  stats->add_option("map", f->map, "Map file (.h5)")->required();
  stats->add_flag("--json", f->json, "Print JSON (with histograms and valid poses per approach direction)");
  stats->callback([f] { Stats(*f); });
  auto c = std::make_shared<CompareFlags>();
  auto* compare = app.add_subcommand("compare", "Two maps side by side (two hands on one object, thesis 4.2.3)");
  compare->add_option("a", c->a, "First map file")->required();
  compare->add_option("b", c->b, "Second map file")->required();
  compare->add_option("--top", c->top, "Approach directions to list for each hand")->capture_default_str();
  compare->add_flag("--json", c->json, "Print JSON");
  compare->add_option("--html", c->html, "Also write a self-contained HTML report: tables, histograms, both maps in 3D");
  compare->add_option("--color", c->page.color, "HTML: colour voxels by count | icr | epsilon | weight")->capture_default_str();
  compare->add_option("--colormap", c->page.colormap, "HTML: jet | viridis | coolwarm")->capture_default_str();
  compare->add_option("--min-share", c->page.min_share, "HTML: voxels at or above this share of each map's maximum")->capture_default_str();
  compare->add_option("--max-poses", c->max_poses, "HTML: refuse maps with more valid poses than this")->capture_default_str();
  compare->callback([c] { Compare(*c); });
}

}  // namespace graspmap::cli
