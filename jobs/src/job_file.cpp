// Job files (TOML), parsed only here; everything else sees plain structs.
#include <cctype>
#include <cmath>
#include <fstream>
#include <sstream>
#include <limits>
#include <set>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <toml++/toml.h>

#include "graspmap/core/error.h"
#include "graspmap/core/names.h"
#include "graspmap/jobs/job.h"

namespace graspmap::jobs {
namespace {

class JobReader {
 public:
  JobReader(const toml::table& root, std::filesystem::path file, std::string label = {})
      : root_(root), file_(std::move(file)), label_(std::move(label)) {}
  // The file, and for a job of a list which one ("study.toml [[job]] 2").
  std::string name() const {
    const std::string f = file_.empty() ? std::string("job") : file_.filename().string();
    return label_.empty() ? f : fmt::format("{} {}", f, label_);
  }
  std::string Where(std::string_view table) const {
    return table.empty() ? name() : fmt::format("{} [{}]", name(), table);
  }

  static std::string TableName(std::string_view table) {
    return table.empty() ? std::string("the top level") : fmt::format("[{}]", table);
  }
  // Rejects keys the table does not know (a typo would otherwise be silently ignored).
  void Keys(const toml::table& t, std::string_view table, std::initializer_list<std::string_view> known) const {
    for (const auto& [key, node] : t) {
      bool ok = false;
      for (const auto k : known) ok = ok || key.str() == k;
      if (!ok) {
        Fail("{}: unknown key \"{}\" in {}; known: {}{}", name(), key.str(), TableName(table), fmt::join(known, ", "),
             DidYouMean(key.str(), std::vector<std::string>(known.begin(), known.end())));
      }
    }
  }
  const toml::table* Table(std::string_view key) const {
    const toml::node* n = root_.get(key);
    if (!n) return nullptr;
    Require(n->is_table(), "{}: {} must be a table ([{}])", name(), key, key);
    return n->as_table();
  }
  std::string String(const toml::table& t, std::string_view table, std::string_view key, bool required) const {
    const toml::node* n = t.get(key);
    if (!n) {
      Require(!required, "{}: {} is missing in {}", name(), key, TableName(table));
      return {};
    }
    const auto v = n->value<std::string>();
    Require(v.has_value() && n->is_string(), "{}: {} in {} must be a string", name(), key, Where(table));
    return *v;
  }
  // A number within [lo, hi], or the default when absent.
  double Number(const toml::table& t, std::string_view table, std::string_view key, double fallback, double lo, double hi) const {
    const toml::node* n = t.get(key);
    if (!n) return fallback;
    Require(n->is_number(), "{} in {} must be a number", key, Where(table));
    const double v = n->value<double>().value();
    Require(std::isfinite(v) && v >= lo && v <= hi, "{} = {} in {}; need {}..{}", key, v, Where(table), lo, hi);
    return v;
  }
  std::int64_t Integer(const toml::table& t, std::string_view table, std::string_view key, std::int64_t fallback,
                       std::int64_t lo, std::int64_t hi) const {
    const toml::node* n = t.get(key);
    if (!n) return fallback;
    Require(n->is_integer(), "{} in {} must be an integer", key, Where(table));
    const std::int64_t v = n->value<std::int64_t>().value();
    Require(v >= lo && v <= hi, "{} = {} in {}; need {}..{}", key, v, Where(table), lo, hi);
    return v;
  }
  std::filesystem::path Path(const std::string& value) const {
    std::filesystem::path p(value);
    if (p.is_relative() && !file_.empty()) p = file_.parent_path() / p;
    return p;
  }

 private:
  const toml::table& root_;
  std::filesystem::path file_;
  std::string label_;
};

// A hand or object given as a path relative to the job file stays relative to it; a
// bundled name ("dlr_hit2_like", "cylinder", "ycb:...") is kept as it is.
std::string MaybeRelative(const JobReader& r, const std::string& value) {
  if (value.find('/') == std::string::npos && value.find('.') == std::string::npos) return value;
  if (value.rfind("ycb:", 0) == 0 || value.find(':') != std::string::npos) return value;
  return r.Path(value).string();
}

toml::table ParseToml(const std::string& text, const std::filesystem::path& file) {
  try {
    return toml::parse(text, file.string());
  } catch (const toml::parse_error& e) {
    Fail("{}:{}:{}: TOML syntax error: {}", file.string(), e.source().begin.line, e.source().begin.column, e.description());
  }
}

// "ycb:006_mustard_bottle" -> "ycb_006_mustard_bottle": a file-name part.
std::string FileNamePart(const std::string& s) {
  const std::string base = s.find('/') != std::string::npos ? std::filesystem::path(s).stem().string() : s;
  std::string out;
  for (const char c : base) out += std::isalnum(static_cast<unsigned char>(c)) || c == '-' ? c : '_';
  return out;
}

// One job from a table with the job file's keys. `default_output`: the output when the
// table names none.
JobSpec ParseJobTable(const toml::table& root, const std::filesystem::path& file, const std::string& label,
                      const std::string& default_output) {
  const JobReader r(root, file, label);
  r.Keys(root, "", {"hand", "object", "object_name", "output", "object_params", "workspace", "map", "grasp", "closing", "run"});
  JobSpec job;
  job.file = file;
  job.hand = MaybeRelative(r, r.String(root, "", "hand", true));
  job.object = MaybeRelative(r, r.String(root, "", "object", true));
  job.object_name = r.String(root, "", "object_name", false);
  const std::string output = r.String(root, "", "output", false);
  job.output = r.Path(output.empty() ? default_output : output);

  if (const auto* t = r.Table("object_params")) {
    r.Keys(*t, "object_params", {"point_spacing", "seed", "mass", "decimate_triangles", "scale"});
    auto& p = job.object_params;
    p.point_spacing = r.Number(*t, "object_params", "point_spacing", p.point_spacing, 1e-4, 0.1);
    p.seed = static_cast<std::uint64_t>(r.Integer(*t, "object_params", "seed", static_cast<std::int64_t>(p.seed), 0,
                                                  std::numeric_limits<std::int64_t>::max()));
    if (t->get("mass")) p.mass = r.Number(*t, "object_params", "mass", 0.0, 1e-6, 1e6);
    p.decimate_triangles = static_cast<int>(r.Integer(*t, "object_params", "decimate_triangles", 0, 0, 10'000'000));
    p.scale = r.Number(*t, "object_params", "scale", p.scale, 1e-6, 1e3);
  }
  if (const auto* t = r.Table("workspace")) {
    r.Keys(*t, "workspace", {"resolution", "max_samples", "max_refine_rounds"});
    auto& w = job.workspace;
    w.resolution = r.Number(*t, "workspace", "resolution", w.resolution, 1e-4, 0.05);
    w.max_samples = static_cast<std::uint64_t>(
        r.Integer(*t, "workspace", "max_samples", static_cast<std::int64_t>(w.max_samples), 1 << 16, std::int64_t{1} << 31));
    w.max_refine_rounds = static_cast<int>(r.Integer(*t, "workspace", "max_refine_rounds", w.max_refine_rounds, 0, 100000));
  }
  auto& m = job.map;
  if (const auto* t = r.Table("map")) {
    r.Keys(*t, "map", {"resolution", "k_z", "k_xy", "l_hand", "seed", "cull"});
    m.resolution = r.Number(*t, "map", "resolution", m.resolution, 1e-4, 1.0);
    m.k_z = static_cast<int>(r.Integer(*t, "map", "k_z", m.k_z, 14, 65535));
    m.k_xy = static_cast<int>(r.Integer(*t, "map", "k_xy", m.k_xy, 1, 360));
    m.l_hand = r.Number(*t, "map", "l_hand", m.l_hand, 0.0, 10.0);
    m.seed = static_cast<std::uint64_t>(r.Integer(*t, "map", "seed", static_cast<std::int64_t>(m.seed), 0,
                                                  std::numeric_limits<std::int64_t>::max()));
    if (const toml::node* n = t->get("cull")) {
      Require(n->is_boolean(), "cull in {} must be true or false", r.Where("map"));
      m.cull = n->value<bool>().value();
    }
  }
  auto& g = m.planner;
  if (const auto* t = r.Table("grasp")) {
    r.Keys(*t, "grasp", {"mu", "cone_edges", "alpha", "inclusion", "max_tries", "contact_model", "goal_collision", "contact_tolerance",
                            "friction_safety"});
    g.grasp.mu = r.Number(*t, "grasp", "mu", g.grasp.mu, 0.0, 10.0);
    g.grasp.cone_edges = static_cast<int>(r.Integer(*t, "grasp", "cone_edges", g.grasp.cone_edges,
                                                    std::numeric_limits<int>::min(), std::numeric_limits<int>::max()));
    g.icr.alpha = r.Number(*t, "grasp", "alpha", g.icr.alpha, 0.0, 1.0);
    g.friction_safety = r.Number(*t, "grasp", "friction_safety", g.friction_safety, 1.0, 10.0);
    g.max_tries = static_cast<int>(r.Integer(*t, "grasp", "max_tries", g.max_tries, 1, 1'000'000));
    if (const toml::node* n = t->get("goal_collision")) {
      Require(n->is_boolean(), "goal_collision in {} must be true or false", r.Where("grasp"));
      g.check_goal_collision = n->value<bool>().value();
    }
    g.goal_collision.tolerance = r.Number(*t, "grasp", "contact_tolerance", g.goal_collision.tolerance, 0.0, 0.01);
    const std::string inc = r.String(*t, "grasp", "inclusion", false);
    if (!inc.empty()) g.icr.inclusion = pipeline::ParseInclusionTest(inc, r.Where("grasp"));
    const std::string cm = r.String(*t, "grasp", "contact_model", false);
    if (!cm.empty()) {
      Require(cm == "frictionless" || cm == "point" || cm == "soft", "contact_model = \"{}\" in {}; need frictionless, point or soft",
              cm, r.Where("grasp"));
      g.grasp.contact_model = pipeline::ParseContactModel(cm);
    }
  }
  // Closing fingers (pipeline/README.md, "Closing fingers"); ranges from Validate below.
  if (const auto* t = r.Table("closing")) {
    r.Keys(*t, "closing", {"stop_distance", "patch_distance", "patch_angle_deg", "patch_separation", "max_contacts", "max_steps",
                              "sample_spacing", "field_resolution", "field_margin", "swept_resolution", "swept_times"});
    auto& c = g.closing;
    constexpr double kHuge = 1e9;  // the finite-number check here; Validate gives the ranges
    c.stop_distance = r.Number(*t, "closing", "stop_distance", c.stop_distance, -kHuge, kHuge);
    c.patch_distance = r.Number(*t, "closing", "patch_distance", c.patch_distance, -kHuge, kHuge);
    c.patch_angle_deg = r.Number(*t, "closing", "patch_angle_deg", c.patch_angle_deg, -kHuge, kHuge);
    c.patch_separation = r.Number(*t, "closing", "patch_separation", c.patch_separation, -kHuge, kHuge);
    c.max_contacts = static_cast<int>(r.Integer(*t, "closing", "max_contacts", c.max_contacts, 1, pipeline::kMaxClosingContacts));
    c.max_steps = static_cast<int>(r.Integer(*t, "closing", "max_steps", c.max_steps, 1, 100000));
    c.sample_spacing = r.Number(*t, "closing", "sample_spacing", c.sample_spacing, -kHuge, kHuge);
    c.field_resolution = r.Number(*t, "closing", "field_resolution", c.field_resolution, -kHuge, kHuge);
    c.field_margin = r.Number(*t, "closing", "field_margin", c.field_margin, -kHuge, kHuge);
    c.swept_resolution = r.Number(*t, "closing", "swept_resolution", c.swept_resolution, -kHuge, kHuge);
    if (const toml::node* n = t->get("swept_times")) {
      Require(n->is_boolean(), "swept_times in {} must be true or false", r.Where("closing"));
      c.swept_times = n->value<bool>().value();
    }
    pipeline::Validate(c, r.Where("closing"));
  }
  if (const auto* t = r.Table("run")) {
    r.Keys(*t, "run", {"chunk_voxels", "compression"});
    job.chunk_voxels = static_cast<int>(r.Integer(*t, "run", "chunk_voxels", 0, 0, 1'000'000));
    const std::string c = r.String(*t, "run", "compression", false);
    if (!c.empty()) {
      const auto parsed = store::ParseCompression(c);
      Require(parsed.has_value(), "compression = \"{}\" in {}; need auto, deflate or blosc", c, r.Where("run"));
      job.compression = *parsed;
    }
  }
  // Ranges of the structs' own validation, reported against the job's tables.
  pipeline::Validate(g.grasp, r.Where("grasp"));
  pipeline::Validate(g.icr, r.Where("grasp"));
  pipeline::Validate(m, r.Where("map"));
  hands::Validate(job.workspace);
  objects::Validate(job.object_params);
  return job;
}

// `over` merged into a copy of `base`, table by table (a job's [job.map] keys over the
// list's [map] keys).
toml::table Merged(const toml::table& base, const toml::table& over) {
  toml::table out = base;
  for (const auto& entry : over) {  // (not a structured binding: clang 14 cannot capture one)
    const auto& key = entry.first;
    const auto& node = entry.second;
    const toml::node* b = out.get(key);
    if (b && b->is_table() && node.is_table())
      out.insert_or_assign(key, Merged(*b->as_table(), *node.as_table()));
    else
      node.visit([&](const auto& v) { out.insert_or_assign(key, v); });
  }
  return out;
}

std::string ReadText(const std::filesystem::path& file) {
  std::error_code ec;
  Require(std::filesystem::is_regular_file(file, ec), "{}: job file not found", file.string());
  std::ifstream in(file);
  Require(static_cast<bool>(in), "{}: cannot read the job file", file.string());
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

JobSpec ParseJobText(const std::string& text, const std::filesystem::path& file) {
  const toml::table root = ParseToml(text, file);
  Require(!root.contains("job"), "{}: a job list ([[job]] tables); run it with graspmap build, which takes lists",
          file.string());
  return ParseJobTable(root, file, "", file.stem().string() + ".h5");
}

JobSpec ParseJobFile(const std::filesystem::path& file) { return ParseJobText(ReadText(file), file); }

namespace {
// One spelling per file: `dup.h5`, `./dup.h5` and a path through a symlinked directory
// name the same map.
std::filesystem::path CanonicalOutput(const std::filesystem::path& p) {
  std::error_code ec;
  const std::filesystem::path a = std::filesystem::absolute(p, ec).lexically_normal();
  const std::filesystem::path c = std::filesystem::weakly_canonical(a, ec);
  return ec ? a : c;
}
}  // namespace

std::vector<JobSpec> ParseJobListText(const std::string& text, const std::filesystem::path& file) {
  const toml::table root = ParseToml(text, file);
  const toml::node* list = root.get("job");
  if (!list) return {ParseJobTable(root, file, "", file.stem().string() + ".h5")};
  const std::string name = file.filename().string();
  Require(list->is_array_of_tables() && !list->as_array()->empty(),
          "{}: job must be a list of tables ([[job]] ... [[job]]), one per hand-object pair", name);
  toml::table defaults = root;
  defaults.erase("job");
  std::vector<JobSpec> jobs;
  const auto& array = *list->as_array();
  for (std::size_t i = 0; i < array.size(); ++i) {
    const toml::table job = Merged(defaults, *array[i].as_table());
    const std::string label = fmt::format("[[job]] {}", i + 1);
    std::string fallback;
    if (const auto h = job["hand"].value<std::string>(), o = job["object"].value<std::string>(); h && o)
      fallback = FileNamePart(*h) + "_" + FileNamePart(*o) + ".h5";
    jobs.push_back(ParseJobTable(job, file, label, fallback));
    for (std::size_t k = 0; k + 1 < jobs.size(); ++k)
      Require(CanonicalOutput(jobs[k].output) != CanonicalOutput(jobs.back().output),
              "{}: [[job]] {} and [[job]] {} both write {}; give each its own output", name, k + 1, i + 1,
              jobs[k].output == jobs.back().output ? jobs.back().output.string()
                                                   : fmt::format("{} ({} and {})", CanonicalOutput(jobs[k].output).string(),
                                                                 jobs[k].output.string(), jobs.back().output.string()));
  }
  return jobs;
}

std::vector<JobSpec> ParseJobList(const std::filesystem::path& file) { return ParseJobListText(ReadText(file), file); }

}  // namespace graspmap::jobs
