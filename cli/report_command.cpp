// graspmap report: any number of maps as a hands x objects comparison (thesis 4.2.3 "compare
// hands via map statistics", for more than two maps): a matrix of measures, per-object
// rankings, per-hand totals, histograms over each object's maps and, in the HTML page, the
// 3-D maps of one object side by side on demand.
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>

#include <fmt/format.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/store/map_stats.h"
#include "viewer_page.h"

namespace graspmap::cli {
namespace {

using nlohmann::json;

struct ReportFlags {
  std::vector<std::string> maps;
  std::string html;
  bool json = false;
  bool no_3d = false;
  PageOptions page;
};

// One map's cell of the matrix.
struct Cell {
  std::string file, hand, object;
  std::int64_t valid = 0, voxels_with_valid = 0, potential = 0;
  double median_epsilon = 0.0;
  double median_liftable = 0.0;  // N: safe_weight (max_weight in maps before schema 6)
  double direction_share = 0.0;  // approach directions with a valid pose / k_z
  std::int64_t holding = 0;      // valid poses whose liftable weight is at least the object's weight
  double hold_share = 0.0;       // holding / valid
  double object_weight = 0.0;    // N
  std::string parameters;        // r, k_z x k_xy, mu, friction_safety: what must agree to compare
};

// The measures of the matrix: key, label, and how to print a cell.
struct Measure {
  const char* key;
  const char* label;
  double (*value)(const Cell&);
  int digits;  // shown in the page
};
const std::array<Measure, 7> kMeasures{{
    {"valid", "valid poses", [](const Cell& c) { return static_cast<double>(c.valid); }, 0},
    {"holding", "valid poses that hold the object's weight", [](const Cell& c) { return static_cast<double>(c.holding); }, 0},
    {"voxels_with_valid", "voxels with valid poses", [](const Cell& c) { return static_cast<double>(c.voxels_with_valid); }, 0},
    {"median_epsilon", "median epsilon", [](const Cell& c) { return c.median_epsilon; }, 5},
    {"median_liftable_N", "median liftable weight [N]", [](const Cell& c) { return c.median_liftable; }, 2},
    {"direction_share", "share of approach directions with a valid pose", [](const Cell& c) { return c.direction_share; }, 2},
    {"hold_share", "share of valid poses that hold the object's weight", [](const Cell& c) { return c.hold_share; }, 2},
}};

// Per-pose values of one map for the histograms: epsilon, rICR size over all fingers, and
// the liftable weight.
std::array<std::vector<double>, 3> PerPose(const store::MapData& m) {
  std::array<std::vector<double>, 3> out;
  const std::size_t P = m.num_poses(), F = static_cast<std::size_t>(m.num_fingers);
  for (auto& v : out) v.reserve(P);
  for (std::size_t r = 0; r < P; ++r) {
    out[0].push_back(m.epsilon[r]);
    double icr = 0.0;
    for (std::size_t f = 0; f < F; ++f) icr += m.region_size[r * F + f];
    out[1].push_back(icr);
    out[2].push_back(m.liftable_weight(r));
  }
  return out;
}

// Histograms of one quantity of several maps over shared bins, as shares of each map's
// valid poses (hands' pose counts differ by orders of magnitude, thesis Fig. 4.5/4.6).
json SharedHistogram(const std::vector<const std::vector<double>*>& series, int bins) {
  double lo = INFINITY, hi = -INFINITY;
  for (const auto* s : series)
    for (const double v : *s) {
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  if (!std::isfinite(lo)) lo = hi = 0.0;
  const double width = hi > lo ? (hi - lo) / bins : 1.0;
  json shares = json::array();
  for (const auto* s : series) {
    std::vector<double> h(static_cast<std::size_t>(bins), 0.0);
    for (const double v : *s) h[static_cast<std::size_t>(std::min(bins - 1, static_cast<int>((v - lo) / width)))] += 1.0;
    if (!s->empty())
      for (double& x : h) x /= static_cast<double>(s->size());
    shares.push_back(h);
  }
  return {{"min", lo}, {"max", hi}, {"shares", shares}};
}

// One map's measures.
Cell CellOf(const std::string& file, const store::MapData& m) {
  const store::MapSummary s = store::Summarize(m);
  Cell c;
  c.file = file;
  c.hand = m.attrs.hand_name;
  c.object = m.attrs.object_name;
  c.valid = s.valid;
  c.voxels_with_valid = s.voxels_with_valid;
  c.potential = s.potential;
  // A map without valid poses has no median and no share (null in JSON, "-" printed).
  constexpr double kNone = std::numeric_limits<double>::quiet_NaN();
  c.median_epsilon = s.valid > 0 ? s.epsilon.p50 : kNone;
  c.median_liftable = s.valid > 0 ? (m.has_safe_weight() ? s.safe_weight.p50 : s.max_weight.p50) : kNone;
  std::int64_t directions = 0;
  for (const auto n : s.valid_per_direction) directions += n > 0;
  c.direction_share = s.k_z > 0 ? static_cast<double>(directions) / s.k_z : 0.0;
  c.object_weight = m.attrs.object_mass * objects::kStandardGravity;
  for (std::size_t r = 0; r < m.num_poses(); ++r) c.holding += m.liftable_weight(r) >= c.object_weight;
  c.hold_share = c.valid > 0 ? static_cast<double>(c.holding) / static_cast<double>(c.valid) : kNone;
  c.parameters = fmt::format("r {} m, {} x {} orientations, mu {}, friction_safety {}", m.resolution, m.attrs.k_z, m.attrs.k_xy,
                             m.attrs.mu, m.has_safe_weight() ? fmt::format("{}", m.attrs.friction_safety) : "none (max_weight)");
  return c;
}

// The maps as a hands x objects grid (hands and objects in the order the files give them).
struct Grid {
  std::vector<store::MapData> data;  // per file
  std::vector<Cell> cells;           // per file
  std::vector<std::string> hands, objects, notes;
  std::map<std::pair<std::string, std::string>, std::size_t> at;  // (hand, object) -> file
  const Cell* cell(const std::string& hand, const std::string& object) const {
    const auto it = at.find({hand, object});
    return it == at.end() ? nullptr : &cells[it->second];
  }
};

Grid ReadGrid(const std::vector<std::string>& files) {
  Grid g;
  for (const auto& file : files) {
    store::MapData m = store::ReadMap(file);
    Cell c = CellOf(file, m);
    const auto [it, fresh] = g.at.emplace(std::pair{c.hand, c.object}, g.cells.size());
    Require(fresh, "graspmap report: {} and {} are both maps of {} on {}; give one map per hand and object",
            g.cells[it->second].file, file, c.hand, c.object);
    if (std::find(g.hands.begin(), g.hands.end(), c.hand) == g.hands.end()) g.hands.push_back(c.hand);
    if (std::find(g.objects.begin(), g.objects.end(), c.object) == g.objects.end()) g.objects.push_back(c.object);
    if (!m.has_safe_weight())
      g.notes.push_back(fmt::format("{} stores no safe_weight (schema {}): its liftable weight is max_weight", file, m.schema_version));
    if (const auto thin = ThinMapWarning(m.stats, m.attrs.evaluated_poses))
      g.notes.push_back(fmt::format("{} ({} on {}): {}", file, c.hand, c.object, *thin));
    g.cells.push_back(std::move(c));
    g.data.push_back(std::move(m));
  }
  // Maps built with other parameters do not compare like with like: say which differ.
  std::map<std::string, std::vector<std::string>> by_parameters;
  for (const auto& c : g.cells) by_parameters[c.parameters].push_back(c.file);
  if (by_parameters.size() > 1) {
    g.notes.push_back("the maps were built with different parameters; their counts do not compare like with like");
    for (const auto& [p, list] : by_parameters) g.notes.push_back(fmt::format("built with {}: {}", p, fmt::join(list, ", ")));
  }
  return g;
}

// Per object: hands ranked by valid poses that hold the object's weight, then by valid poses.
std::map<std::string, std::vector<std::string>> RankHands(const Grid& g) {
  std::map<std::string, std::vector<std::string>> ranking;
  for (const auto& o : g.objects) {
    auto& r = ranking[o];
    for (const auto& h : g.hands)
      if (g.cell(h, o)) r.push_back(h);
    std::stable_sort(r.begin(), r.end(), [&](const std::string& a, const std::string& b) {
      const Cell &x = *g.cell(a, o), &y = *g.cell(b, o);
      return x.holding != y.holding ? x.holding > y.holding : x.valid > y.valid;
    });
  }
  return ranking;
}

struct Total {
  int objects = 0, first = 0, with_poses = 0;
  std::int64_t valid = 0, holding = 0;
  double direction_share = 0.0;  // mean over the hand's objects
  double hold_share = 0.0;       // mean over those where it has valid poses
};

std::map<std::string, Total> HandTotals(const Grid& g, const std::map<std::string, std::vector<std::string>>& ranking) {
  std::map<std::string, Total> totals;
  for (const auto& h : g.hands) {
    Total& t = totals[h];
    for (const auto& o : g.objects) {
      const Cell* c = g.cell(h, o);
      if (!c) continue;
      ++t.objects;
      t.valid += c->valid;
      t.holding += c->holding;
      t.direction_share += c->direction_share;
      if (c->valid > 0) {
        t.hold_share += c->hold_share;
        ++t.with_poses;
      }
      t.first += ranking.at(o).front() == h;
    }
    t.direction_share /= std::max(1, t.objects);
    t.hold_share = t.with_poses > 0 ? t.hold_share / t.with_poses : std::numeric_limits<double>::quiet_NaN();
  }
  return totals;
}

// What --json prints; the page embeds the same.
json ReportJson(const Grid& g, const std::map<std::string, std::vector<std::string>>& ranking,
                const std::map<std::string, Total>& totals) {
  json matrix = json::object();
  for (const auto& m : kMeasures) {
    json rows = json::array();
    for (const auto& h : g.hands) {
      json row = json::array();
      for (const auto& o : g.objects) {
        const Cell* c = g.cell(h, o);
        row.push_back(c ? json(m.value(*c)) : json());
      }
      rows.push_back(row);
    }
    matrix[m.key] = {{"label", m.label}, {"values", rows}};
  }
  json maps = json::array();
  for (const auto& c : g.cells)
    maps.push_back({{"file", c.file}, {"hand", c.hand}, {"object", c.object}, {"potential", c.potential}, {"valid", c.valid},
                    {"holding", c.holding}, {"voxels_with_valid", c.voxels_with_valid}, {"median_epsilon", c.median_epsilon},
                    {"median_liftable_N", c.median_liftable}, {"direction_share", c.direction_share}, {"hold_share", c.hold_share},
                    {"object_weight_N", c.object_weight}, {"parameters", c.parameters}});
  json hand_totals = json::array();
  for (const auto& h : g.hands) {
    const Total& t = totals.at(h);
    hand_totals.push_back({{"hand", h}, {"objects", t.objects}, {"valid", t.valid}, {"holding", t.holding},
                           {"mean_direction_share", t.direction_share}, {"mean_hold_share", t.hold_share}, {"first_places", t.first}});
  }
  json rankings = json::object();
  for (const auto& o : g.objects) rankings[o] = ranking.at(o);
  return {{"hands", g.hands}, {"objects", g.objects}, {"maps", maps}, {"matrix", matrix}, {"rankings", rankings},
          {"hand_totals", hand_totals}, {"notes", g.notes}};
}

// The page: the report, per object the histograms over its maps (shared bins, series in
// hand order), and unless no_3d the maps' voxels for the 3-D views.
void WriteReportPage(const ReportFlags& f, Grid& g, const json& report) {
  CheckPageOptions(f.page, g.data.front(), f.maps.front());
  json histograms = json::object();
  std::vector<std::array<std::vector<double>, 3>> per_pose;
  per_pose.reserve(g.data.size());
  for (const auto& m : g.data) per_pose.push_back(PerPose(m));
  for (const auto& o : g.objects) {
    std::vector<std::string> in_hand_order;
    for (const auto& hand : g.hands)
      if (g.cell(hand, o)) in_hand_order.push_back(hand);
    json h = {{"hands", in_hand_order}};
    const char* keys[] = {"epsilon", "icr", "liftable"};
    for (int q = 0; q < 3; ++q) {
      std::vector<const std::vector<double>*> series;
      for (const auto& hand : in_hand_order) series.push_back(&per_pose[g.at.at({hand, o})][static_cast<std::size_t>(q)]);
      h[keys[q]] = SharedHistogram(series, 20);
    }
    histograms[o] = h;
  }
  json payloads = json::array();
  if (!f.no_3d) {
    // Voxels and the object only: the hands' meshes and per-pose data would make a page of
    // many maps too large, and `graspmap view` shows one map's poses.
    PayloadOptions po;
    po.poses = false;
    for (std::size_t i = 0; i < g.data.size(); ++i) payloads.push_back(MapPayload(f.maps[i], g.data[i], po, g.notes));
  }
  PageOptions page = f.page;
  page.voxel = page.pose = -1;
  json measures = json::array();
  for (const auto& m : kMeasures) measures.push_back({{"key", m.key}, {"label", m.label}, {"digits", m.digits}});
  const std::string title = fmt::format("{} hands x {} objects", g.hands.size(), g.objects.size());
  json r = report;
  r["title"] = title;
  r["measures"] = measures;
  r["cells"] = r["maps"];
  r.erase("maps");
  r["histograms"] = histograms;
  r["notes"] = g.notes;
  WritePage(f.html, "graspmap report: " + title,
            {{"format", "graspmap-page-1"}, {"mode", "report"}, {"maps", payloads}, {"options", PageOptionsJson(page, g.data.front())},
             {"report", r}});
}

// Text: the headline matrix (valid poses, and the share that holds the weight), objects
// down and hands across, so that long object names stay whole; rankings; totals.
void PrintReport(const Grid& g, const std::map<std::string, std::vector<std::string>>& ranking,
                 const std::map<std::string, Total>& totals) {
  std::size_t wo = 6;
  for (const auto& o : g.objects) wo = std::max(wo, o.size());
  std::vector<std::size_t> wh;
  for (const auto& h : g.hands) wh.push_back(std::max<std::size_t>(h.size(), 13));
  fmt::print("{} hands x {} objects: valid poses (share that holds the object's weight)\n", g.hands.size(), g.objects.size());
  fmt::print("  {:<{}}", "", wo);
  for (std::size_t i = 0; i < g.hands.size(); ++i) fmt::print(" {:>{}}", g.hands[i], wh[i]);
  fmt::print("\n");
  for (const auto& o : g.objects) {
    fmt::print("  {:<{}}", o, wo);
    for (std::size_t i = 0; i < g.hands.size(); ++i) {
      const Cell* c = g.cell(g.hands[i], o);
      fmt::print(" {:>{}}", !c ? "-" : c->valid > 0 ? fmt::format("{} ({:.2f})", c->valid, c->hold_share) : "0", wh[i]);
    }
    fmt::print("\n");
  }
  fmt::print("per object, hands by valid poses that hold the weight:\n");
  for (const auto& o : g.objects) {
    std::vector<std::string> items;
    for (const auto& h : ranking.at(o)) items.push_back(fmt::format("{} {}", h, g.cell(h, o)->holding));
    fmt::print("  {}: {}\n", o, fmt::join(items, " > "));
  }
  std::size_t w = 4;
  for (const auto& h : g.hands) w = std::max(w, h.size());
  fmt::print("per hand: objects, valid poses, poses that hold, mean direction share, mean hold share, first places\n");
  for (const auto& h : g.hands) {
    const Total& t = totals.at(h);
    fmt::print("  {:<{}} {:>3} {:>9} {:>9} {:>6.2f} {:>6} {:>3}\n", h, w, t.objects, t.valid, t.holding, t.direction_share,
               std::isnan(t.hold_share) ? "-" : fmt::format("{:.2f}", t.hold_share), t.first);
  }
}

void Report(const ReportFlags& f) {
  Require(!f.maps.empty(), "graspmap report: give one or more map files");
  Grid g = ReadGrid(f.maps);
  for (const auto& n : g.notes) fmt::print(stderr, "graspmap report: note: {}\n", n);
  const auto ranking = RankHands(g);
  const auto totals = HandTotals(g, ranking);
  json report = ReportJson(g, ranking, totals);
  if (!f.html.empty()) WriteReportPage(f, g, report);
  if (f.json) {
    report["notes"] = g.notes;  // with the page's notes
    report["html"] = f.html.empty() ? json() : json(f.html);
    PrintJson(report);
    return;
  }
  PrintReport(g, ranking, totals);
  if (!f.html.empty()) fmt::print("wrote {}\n", f.html);
}

}  // namespace

void RegisterReportCommand(CLI::App& app) {
  auto f = std::make_shared<ReportFlags>();
  auto* cmd = app.add_subcommand("report", "Many maps as a hands x objects comparison: matrix, rankings, totals, histograms");
  cmd->add_option("maps", f->maps, "Map files, one per hand and object (a job list of hands x objects builds them)")->required();
  cmd->add_option("--html", f->html, "Also write a self-contained HTML report (3-D maps of an object side by side on demand)");
  cmd->add_flag("--json", f->json, "Print JSON");
  cmd->add_flag("--no-3d", f->no_3d, "HTML: leave out the 3-D maps (a much smaller page)");
  cmd->add_option("--color", f->page.color, "HTML: colour voxels by count | icr | epsilon | weight")->capture_default_str();
  cmd->add_option("--colormap", f->page.colormap, "HTML: jet | viridis | coolwarm")->capture_default_str();
  cmd->add_option("--min-share", f->page.min_share, "HTML: voxels at or above this share of each map's maximum")->capture_default_str();
  cmd->callback([f] { Report(*f); });
}

}  // namespace graspmap::cli
