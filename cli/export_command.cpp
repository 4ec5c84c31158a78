// graspmap export: a map for other tools. XDMF (ParaView opens the voxels and poses with
// their metrics), coloured PLY points, and CSV, one row per valid pose.
#include <cmath>
#include <fstream>

#include <fmt/format.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/store/export.h"
#include "graspmap/store/map_file.h"

namespace graspmap::cli {
namespace {

struct ExportFlags {
  std::string map, xdmf, ply, csv, color = "count";
  double min_share = 0.0;
};

std::ofstream Open(const std::string& path) {
  std::ofstream out(path);
  Require(static_cast<bool>(out), "{}: cannot write", path);
  return out;
}

// XDMF 3: the voxels as a curvilinear grid whose corner coordinates are written in the
// map's index order (x slowest), so that ParaView places every cell where it is, with
// the map's own /voxels/valid_count and the sidecar's per-voxel means as cell data; and
// the valid poses as points with the map's /poses columns. Geometry and means live in a
// sidecar HDF5 file beside the XDMF file.
void WriteXdmf(const store::MapData& m, const std::string& map_file, const std::string& xdmf) {
  const std::filesystem::path x(xdmf);
  const std::filesystem::path sidecar = x.parent_path() / (x.stem().string() + ".export.h5");
  const auto n0 = static_cast<std::uint64_t>(m.n[0]), n1 = static_cast<std::uint64_t>(m.n[1]), n2 = static_cast<std::uint64_t>(m.n[2]);
  std::vector<float> corners;
  corners.reserve((n0 + 1) * (n1 + 1) * (n2 + 1) * 3);
  for (std::uint64_t i = 0; i <= n0; ++i)
    for (std::uint64_t j = 0; j <= n1; ++j)
      for (std::uint64_t k = 0; k <= n2; ++k)
        corners.insert(corners.end(), {static_cast<float>(m.p_min[0] + static_cast<double>(i) * m.resolution),
                                       static_cast<float>(m.p_min[1] + static_cast<double>(j) * m.resolution),
                                       static_cast<float>(m.p_min[2] + static_cast<double>(k) * m.resolution)});
  std::vector<float> points;
  points.reserve(m.num_poses() * 3);
  for (std::size_t i = 0; i < m.num_poses(); ++i) {
    const auto c = m.grid().Center(m.voxel[i]);
    points.insert(points.end(), {static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2])});
  }
  const store::VoxelMetrics v = store::ComputeVoxelMetrics(m);
  const std::uint64_t P = m.num_poses();
  store::WriteFloatArrays(sidecar, {{"/voxels/corners", {(n0 + 1) * (n1 + 1) * (n2 + 1), 3}, corners},
                                    {"/voxels/mean_icr", {n0, n1, n2}, v.icr},
                                    {"/voxels/mean_epsilon", {n0, n1, n2}, v.epsilon},
                                    {"/voxels/mean_weight", {n0, n1, n2}, v.weight},
                                    {"/poses/position", {P, 3}, points}});
  // Paths relative to the XDMF file where it can be, so that the three files move together.
  auto rel = [&](const std::filesystem::path& p) {
    std::error_code ec;
    const auto r = std::filesystem::relative(std::filesystem::absolute(p), std::filesystem::absolute(x).parent_path(), ec);
    return ec || r.empty() ? std::filesystem::absolute(p).string() : r.string();
  };
  const std::string mf = rel(map_file), sf = rel(sidecar);
  auto item = [](const std::string& file, const std::string& path, const std::string& dims, const std::string& type,
                 int precision) {
    return fmt::format("<DataItem Format=\"HDF\" NumberType=\"{}\" Precision=\"{}\" Dimensions=\"{}\">{}:{}</DataItem>", type,
                       precision, dims, file, path);
  };
  const std::string cells = fmt::format("{} {} {}", n0, n1, n2);
  std::ofstream out = Open(xdmf);
  out << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n <Domain>\n";
  out << fmt::format("  <Grid Name=\"voxels\" GridType=\"Uniform\">\n   <Topology TopologyType=\"3DSMesh\" Dimensions=\"{} {} {}\"/>\n",
                     n0 + 1, n1 + 1, n2 + 1);
  out << "   <Geometry GeometryType=\"XYZ\">" << item(sf, "/voxels/corners", fmt::format("{} 3", (n0 + 1) * (n1 + 1) * (n2 + 1)), "Float", 4)
      << "</Geometry>\n";
  out << "   <Attribute Name=\"valid_count\" AttributeType=\"Scalar\" Center=\"Cell\">" << item(mf, "/voxels/valid_count", cells, "UInt", 2)
      << "</Attribute>\n";
  for (const char* a : {"mean_icr", "mean_epsilon", "mean_weight"})
    out << fmt::format("   <Attribute Name=\"{}\" AttributeType=\"Scalar\" Center=\"Cell\">", a)
        << item(sf, fmt::format("/voxels/{}", a), cells, "Float", 4) << "</Attribute>\n";
  out << "  </Grid>\n";
  out << fmt::format("  <Grid Name=\"poses\" GridType=\"Uniform\">\n   <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{}\"/>\n", P);
  out << "   <Geometry GeometryType=\"XYZ\">" << item(sf, "/poses/position", fmt::format("{} 3", P), "Float", 4) << "</Geometry>\n";
  for (const auto& [a, type, precision] : {std::tuple{"epsilon", "Float", 4}, std::tuple{"max_weight", "Float", 4},
                                           std::tuple{"safe_weight", "Float", 4}, std::tuple{"orientation", "UInt", 2},
                                           std::tuple{"finger_mask", "UInt", 2}})
    if (std::string_view(a) != "safe_weight" || m.has_safe_weight()) out << fmt::format("   <Attribute Name=\"{}\" AttributeType=\"Scalar\" Center=\"Node\">", a)
        << item(mf, fmt::format("/poses/{}", a), std::to_string(P), type, precision) << "</Attribute>\n";
  out << "  </Grid>\n </Domain>\n</Xdmf>\n";
  Require(static_cast<bool>(out), "{}: writing failed", xdmf);
}

const std::vector<float>& Metric(const store::VoxelMetrics& v, const std::string& color) {
  if (color == "count") return v.count;
  if (color == "icr") return v.icr;
  if (color == "epsilon") return v.epsilon;
  if (color == "weight") return v.weight;
  Fail("--color = {}; need count, icr, epsilon or weight", color);
}

// Valid voxel centres whose metric is at least min_share of its maximum, coloured on a
// blue-to-red ramp (thesis Fig. 4.4-4.6 show the voxels above a share of the maximum).
void WritePly(const store::MapData& m, const std::string& ply, const std::string& color, double min_share) {
  const store::VoxelMetrics v = store::ComputeVoxelMetrics(m);
  const auto& metric = Metric(v, color);
  float max = 0.0f;
  for (std::size_t i = 0; i < metric.size(); ++i)
    if (v.count[i] > 0) max = std::max(max, metric[i]);
  std::vector<std::size_t> shown;
  for (std::size_t i = 0; i < metric.size(); ++i)
    if (v.count[i] > 0 && metric[i] >= min_share * max) shown.push_back(i);
  std::ofstream out = Open(ply);
  out << "ply\nformat ascii 1.0\ncomment graspmap " << color << " per valid voxel\n";
  out << "element vertex " << shown.size() << "\nproperty float x\nproperty float y\nproperty float z\n"
      << "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty float " << color << "\nend_header\n";
  for (const auto i : shown) {
    const auto c = m.grid().Center(static_cast<std::int64_t>(i));
    const double s = max > 0 ? metric[i] / max : 0.0;
    const int r = static_cast<int>(std::lround(255 * s)), b = static_cast<int>(std::lround(255 * (1 - s)));
    const int g = static_cast<int>(std::lround(255 * (1 - std::abs(2 * s - 1))));
    out << fmt::format("{:.6f} {:.6f} {:.6f} {} {} {} {}\n", c[0], c[1], c[2], r, g, b, metric[i]);
  }
  Require(static_cast<bool>(out), "{}: writing failed", ply);
}

void WriteCsv(const store::MapData& m, const std::string& csv) {
  std::ofstream out = Open(csv);
  const auto F = static_cast<std::size_t>(m.num_fingers), Q = static_cast<std::size_t>(m.num_joints);
  // safe_weight_N (Alg. 6 at mu / friction_safety) is empty for maps before schema 6.
  out << "row,voxel,orientation,x,y,z,qw,qx,qy,qz,epsilon,max_weight_N,safe_weight_N,finger_mask";
  for (const auto& f : m.attrs.finger_names) out << ",region_" << f;
  for (const auto& j : m.attrs.joint_names) out << ",q_" << j;
  for (const auto& f : m.attrs.finger_names) out << fmt::format(",p_{0}_x,p_{0}_y,p_{0}_z,n_{0}_x,n_{0}_y,n_{0}_z", f);
  out << "\n";
  for (std::size_t i = 0; i < m.num_poses(); ++i) {
    const auto c = m.grid().Center(m.voxel[i]);
    const float* q = &m.orientations[4 * static_cast<std::size_t>(m.orientation[i])];
    out << fmt::format("{},{},{},{:.6f},{:.6f},{:.6f},{},{},{},{},{},{},{},{}", i, m.voxel[i], m.orientation[i], c[0], c[1], c[2],
                       q[0], q[1], q[2], q[3], m.epsilon[i], m.max_weight[i],
                       m.has_safe_weight() ? fmt::format("{}", m.safe_weight[i]) : std::string(), m.finger_mask[i]);
    for (std::size_t f = 0; f < F; ++f) out << "," << m.region_size[i * F + f];
    for (std::size_t j = 0; j < Q; ++j) out << "," << m.q_goal[i * Q + j];
    for (std::size_t f = 0; f < F; ++f)
      for (const auto* col : {&m.contact_p, &m.contact_n})
        for (int k = 0; k < 3; ++k) {
          const float value = (*col)[(i * F + f) * 3 + static_cast<std::size_t>(k)];
          out << "," << (std::isfinite(value) ? fmt::format("{}", value) : std::string());
        }
    out << "\n";
  }
  Require(static_cast<bool>(out), "{}: writing failed", csv);
}

void Export(const ExportFlags& f) {
  Require(!f.xdmf.empty() || !f.ply.empty() || !f.csv.empty(), "graspmap export {}: give --xdmf, --ply and/or --csv", f.map);
  Require(f.min_share >= 0.0 && f.min_share <= 1.0, "--min-share = {}; need 0..1", f.min_share);
  const store::MapData m = store::ReadMap(f.map);
  if (!f.xdmf.empty()) {
    WriteXdmf(m, f.map, f.xdmf);
    fmt::print("wrote {} (with {}): open it in ParaView\n", f.xdmf,
               (std::filesystem::path(f.xdmf).parent_path() / (std::filesystem::path(f.xdmf).stem().string() + ".export.h5")).string());
  }
  if (!f.ply.empty()) {
    WritePly(m, f.ply, f.color, f.min_share);
    fmt::print("wrote {}\n", f.ply);
  }
  if (!f.csv.empty()) {
    WriteCsv(m, f.csv);
    fmt::print("wrote {} ({} poses)\n", f.csv, m.num_poses());
  }
}

}  // namespace

void RegisterExportCommand(CLI::App& app) {
  auto f = std::make_shared<ExportFlags>();
  auto* cmd = app.add_subcommand("export", "Export a map: XDMF for ParaView, coloured PLY points, CSV of the valid poses");
  cmd->add_option("map", f->map, "Map file")->required();
  cmd->add_option("--xdmf", f->xdmf, "XDMF file (a sidecar NAME.export.h5 is written beside it)");
  cmd->add_option("--ply", f->ply, "PLY file: valid voxel centres coloured by --color");
  cmd->add_option("--color", f->color, "count, icr, epsilon or weight (per-voxel mean)")->capture_default_str();
  cmd->add_option("--min-share", f->min_share, "PLY: only voxels at or above this share of the maximum")->capture_default_str();
  cmd->add_option("--csv", f->csv, "CSV file: one row per valid pose");
  cmd->callback([f] { Export(*f); });
}

}  // namespace graspmap::cli
