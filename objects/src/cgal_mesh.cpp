#include "cgal_mesh.h"

#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/connected_components.h>
#include <CGAL/Polygon_mesh_processing/manifoldness.h>
#include <CGAL/Polygon_mesh_processing/measure.h>
#include <CGAL/Polygon_mesh_processing/orient_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/orientation.h>
#include <CGAL/Polygon_mesh_processing/polygon_soup_to_polygon_mesh.h>
#include <CGAL/Polygon_mesh_processing/repair_degeneracies.h>
#include <CGAL/Polygon_mesh_processing/repair_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Polygon_mesh_processing/stitch_borders.h>
#include <CGAL/Polygon_mesh_processing/triangulate_hole.h>
#include <CGAL/Side_of_triangle_mesh.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/Count_stop_predicate.h>
#include <CGAL/Surface_mesh_simplification/edge_collapse.h>
#include <CGAL/boost/graph/helpers.h>

#include <cmath>
#include <set>

#include "graspmap/core/error.h"

namespace graspmap::objects {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using Mesh = CGAL::Surface_mesh<Point>;
namespace PMP = CGAL::Polygon_mesh_processing;

Mesh ToSurfaceMesh(const TriangleMesh& input) {
  Mesh mesh;
  std::vector<Mesh::Vertex_index> v;
  v.reserve(input.vertices.size());
  for (const auto& p : input.vertices) v.push_back(mesh.add_vertex(Point(p.x(), p.y(), p.z())));
  for (const auto& t : input.triangles) mesh.add_face(v[static_cast<std::size_t>(t[0])], v[static_cast<std::size_t>(t[1])], v[static_cast<std::size_t>(t[2])]);
  return mesh;
}

TriangleMesh FromSurfaceMesh(const Mesh& mesh) {
  TriangleMesh out;
  std::vector<int> index(mesh.number_of_vertices() + mesh.number_of_removed_vertices(), -1);
  for (auto v : mesh.vertices()) {
    index[v.idx()] = static_cast<int>(out.vertices.size());
    const Point& p = mesh.point(v);
    out.vertices.emplace_back(p.x(), p.y(), p.z());
  }
  for (auto f : mesh.faces()) {
    std::array<int, 3> t{};
    int k = 0;
    for (auto v : CGAL::vertices_around_face(mesh.halfedge(f), mesh)) {
      if (k < 3) t[static_cast<std::size_t>(k)] = index[v.idx()];
      ++k;
    }
    if (k == 3) out.triangles.push_back(t);
  }
  return out;
}

}  // namespace

TriangleMesh RepairMesh(const TriangleMesh& input, const std::string& file, MeshReport& report, bool allow_open) {
  report.input_vertices = static_cast<int>(input.vertices.size());
  report.input_triangles = static_cast<int>(input.triangles.size());
  if (input.triangles.empty()) Fail("{}: mesh has no triangles", file);

  std::vector<Point> points;
  points.reserve(input.vertices.size());
  for (const auto& p : input.vertices) points.emplace_back(p.x(), p.y(), p.z());
  std::vector<std::vector<std::size_t>> polygons;
  polygons.reserve(input.triangles.size());
  for (const auto& t : input.triangles) {
    polygons.push_back({static_cast<std::size_t>(t[0]), static_cast<std::size_t>(t[1]), static_cast<std::size_t>(t[2])});
  }
  const std::size_t points_before = points.size(), polygons_before = polygons.size();
  PMP::repair_polygon_soup(points, polygons);
  report.merged_vertices = static_cast<int>(points_before - points.size());
  report.removed_triangles = static_cast<int>(polygons_before - polygons.size());
  if (report.merged_vertices > 0) report.notes.push_back(fmt::format("merged or dropped {} duplicate/isolated vertices", report.merged_vertices));
  if (report.removed_triangles > 0) report.notes.push_back(fmt::format("removed {} degenerate or duplicate triangles", report.removed_triangles));
  if (polygons.empty()) Fail("{}: mesh has no non-degenerate triangles", file);

  const std::size_t before_orient = points.size();
  if (!PMP::orient_polygon_soup(points, polygons)) {
    report.non_manifold_vertices += static_cast<int>(points.size() - before_orient);
    report.notes.push_back(fmt::format("split {} non-manifold vertices while orienting", points.size() - before_orient));
  }
  Mesh mesh;
  PMP::polygon_soup_to_polygon_mesh(points, polygons, mesh);

  if (!CGAL::is_closed(mesh)) {
    report.stitched_edges = static_cast<int>(PMP::stitch_borders(mesh));
    if (report.stitched_edges > 0) report.notes.push_back(fmt::format("stitched {} border edge pairs", report.stitched_edges));
  }
  // Zero-area triangles (collinear, distinct vertices) break normals; collapse them.
  const std::size_t faces_before = mesh.number_of_faces();
  PMP::remove_degenerate_faces(mesh);
  mesh.collect_garbage();
  if (mesh.number_of_faces() != faces_before) {
    const auto removed = faces_before - mesh.number_of_faces();
    report.removed_triangles += static_cast<int>(removed);
    report.notes.push_back(fmt::format("collapsed {} zero-area triangles", removed));
  }
  const std::size_t split = PMP::duplicate_non_manifold_vertices(mesh);
  // Holes up to kMaxHoleShare of the bbox diagonal in perimeter (a missing triangle or a
  // patch a scanner did not see) are filled as CGAL fills them: triangulated, refined to
  // the surrounding density and faired (Liepa 2003), so the patch follows the surface;
  // plain triangulation if fairing fails. Larger holes mean the mesh is really open.
  constexpr double kMaxHoleShare = 0.1;
  double largest_open = 0.0;
  std::size_t largest_open_edges = 0;
  int open_holes = 0;
  if (!CGAL::is_closed(mesh)) {
    const auto box = CGAL::Polygon_mesh_processing::bbox(mesh);
    const double diag = std::sqrt(std::pow(box.xmax() - box.xmin(), 2) + std::pow(box.ymax() - box.ymin(), 2) + std::pow(box.zmax() - box.zmin(), 2));
    struct Hole {
      Mesh::Halfedge_index h;
      double perimeter;
      std::size_t edges;
    };
    std::vector<Hole> holes;
    std::set<Mesh::Halfedge_index> seen;
    for (auto h : mesh.halfedges()) {
      if (!mesh.is_border(h) || seen.count(h)) continue;
      Hole hole{h, 0.0, 0};
      for (auto b : CGAL::halfedges_around_face(h, mesh)) {
        seen.insert(b);
        hole.perimeter += std::sqrt(CGAL::squared_distance(mesh.point(mesh.source(b)), mesh.point(mesh.target(b))));
        ++hole.edges;
      }
      holes.push_back(hole);
    }
    int filled = 0, faired = 0, added = 0;
    double largest_filled = 0.0;
    for (const auto& hole : holes) {
      if (hole.perimeter > kMaxHoleShare * diag) {
        ++open_holes;
        if (hole.perimeter > largest_open) {
          largest_open = hole.perimeter;
          largest_open_edges = hole.edges;
        }
        continue;
      }
      std::vector<Mesh::Face_index> faces;
      std::vector<Mesh::Vertex_index> vertices;
      const bool fair = std::get<0>(PMP::triangulate_refine_and_fair_hole(mesh, hole.h, std::back_inserter(faces),
                                                                          std::back_inserter(vertices)));
      if (faces.empty()) PMP::triangulate_hole(mesh, hole.h, std::back_inserter(faces));
      ++filled;
      faired += fair;
      added += static_cast<int>(faces.size());
      largest_filled = std::max(largest_filled, hole.perimeter);
    }
    if (filled > 0)
      report.notes.push_back(fmt::format("filled {} holes with {} triangles ({} faired; the largest {:.3g} mm around, within the "
                                         "limit of {:.0f} % of the bbox diagonal, {:.3g} mm)",
                                         filled, added, faired, 1e3 * largest_filled, 100 * kMaxHoleShare, 1e3 * kMaxHoleShare * diag));
    report.filled_holes = filled;
    if (open_holes > 0 && allow_open)
      report.notes.push_back(fmt::format("left open: {} holes larger than {:.0f} % of the bbox diagonal; the largest is {:.3g} mm "
                                         "around ({} border edges)", open_holes, 100 * kMaxHoleShare, 1e3 * largest_open,
                                         largest_open_edges));
    if (open_holes > 0 && !allow_open)
      Fail("{}: open mesh: {} holes larger than {:.0f} % of the bbox diagonal ({:.3g} mm around) cannot be filled; the largest is "
           "{:.3g} mm around ({} border edges); graspmap needs a closed surface (only `icr --points vertices` takes an open one)",
           file, open_holes, 100 * kMaxHoleShare, 1e3 * kMaxHoleShare * diag, 1e3 * largest_open, largest_open_edges);
  }
  if (split > 0) {
    report.non_manifold_vertices += static_cast<int>(split);
    report.notes.push_back(fmt::format("split {} non-manifold vertices", split));
  }
  auto fcc = mesh.add_property_map<Mesh::Face_index, std::size_t>("f:cc").first;
  report.components = static_cast<int>(PMP::connected_components(mesh, fcc));
  if (!CGAL::is_closed(mesh)) {
    std::size_t border = 0;
    for (auto h : mesh.halfedges()) border += mesh.is_border(h) ? 1 : 0;
    if (!allow_open) Fail("{}: open mesh: {} border edges remain after stitching; graspmap needs a closed surface (only `icr --points vertices` takes an open one)", file, border);
    // Outward has no meaning for an open surface: orient it so that the volume it bounds
    // about its centroid is positive (outward for a scan with holes, a bowl's outside for a
    // shell), consistently over the components that orient_polygon_soup joined.
    Kernel::Vector_3 c(0, 0, 0);
    for (auto v : mesh.vertices()) c += mesh.point(v) - CGAL::ORIGIN;
    const Point centroid = CGAL::ORIGIN + c / static_cast<double>(mesh.number_of_vertices());
    double signed_volume = 0.0;
    for (auto f : mesh.faces()) {
      std::array<Point, 3> p;
      int k = 0;
      for (auto v : CGAL::vertices_around_face(mesh.halfedge(f), mesh)) p[static_cast<std::size_t>(k++ % 3)] = mesh.point(v);
      signed_volume += CGAL::scalar_product(p[0] - centroid, CGAL::cross_product(p[1] - centroid, p[2] - centroid)) / 6.0;
    }
    if (signed_volume < 0.0) {
      PMP::reverse_face_orientations(mesh);
      report.reoriented = true;
    }
    report.notes.push_back(fmt::format("open surface: {} border edges; no volume, mass or inside", border));
    report.watertight = false;
    TriangleMesh out = FromSurfaceMesh(mesh);
    report.triangles = static_cast<int>(out.triangles.size());
    return out;
  }
  if (!PMP::is_outward_oriented(mesh)) {
    PMP::reverse_face_orientations(mesh);
    report.reoriented = true;
    report.notes.push_back("reversed face orientation to point outward");
  }
  const double volume = PMP::volume(mesh);
  if (!(volume > 0.0)) Fail("{}: closed mesh encloses no volume (volume = {} m^3)", file, volume);
  report.self_intersecting = PMP::does_self_intersect(mesh);
  if (report.self_intersecting) report.notes.push_back("self-intersecting: volume and inside tests are approximate");
  report.watertight = true;
  TriangleMesh out = FromSurfaceMesh(mesh);
  report.triangles = static_cast<int>(out.triangles.size());
  return out;
}

struct InsideTester::Impl {
  using Primitive = CGAL::AABB_face_graph_triangle_primitive<Mesh>;
  using Traits = CGAL::AABB_traits<Kernel, Primitive>;
  using Tree = CGAL::AABB_tree<Traits>;
  explicit Impl(const TriangleMesh& m) : mesh(ToSurfaceMesh(m)), tree(faces(mesh).first, faces(mesh).second, mesh) {
    tree.build();
    side = std::make_unique<CGAL::Side_of_triangle_mesh<Mesh, Kernel>>(tree);
  }
  Mesh mesh;
  Tree tree;
  std::unique_ptr<CGAL::Side_of_triangle_mesh<Mesh, Kernel>> side;
};

InsideTester::InsideTester(const TriangleMesh& closed_mesh) : impl_(std::make_unique<Impl>(closed_mesh)) {}
InsideTester::~InsideTester() = default;

bool InsideTester::Inside(const Eigen::Vector3d& p) const {
  return (*impl_->side)(Point(p.x(), p.y(), p.z())) == CGAL::ON_BOUNDED_SIDE;
}

TriangleMesh DecimateMesh(const TriangleMesh& closed_mesh, int target_triangles) {
  if (target_triangles <= 0 || static_cast<int>(closed_mesh.triangles.size()) <= target_triangles) return closed_mesh;
  Mesh mesh = ToSurfaceMesh(closed_mesh);
  // Edge collapse with CGAL's default Lindstrom-Turk cost and placement; it keeps the
  // topology (link condition), so a closed mesh stays closed. A closed triangle mesh has
  // 3F/2 edges.
  namespace SMS = CGAL::Surface_mesh_simplification;
  SMS::Count_stop_predicate<Mesh> stop(static_cast<std::size_t>(target_triangles) * 3 / 2);
  SMS::edge_collapse(mesh, stop);
  mesh.collect_garbage();
  return FromSurfaceMesh(mesh);
}

}  // namespace graspmap::objects
