#pragma once
// A 3-D convex hull by Qhull (qhull_r), shared by the physics model (MuJoCo collides
// meshes by their hulls) and the closing fingers' link geometry (closing.h), so that both
// see the same shapes.
#include <cstdio>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <fmt/format.h>
#include <libqhull_r/qhull_ra.h>

namespace graspmap::pipeline {

// Its volume, its vertices, its facets' planes (n . x + offset <= 0 inside) and, as
// triangles over `vertices`, its facets (Qhull's Qt: triangulated, outward).
struct Hull3 {
  double volume = 0.0;
  std::vector<Eigen::Vector3d> vertices;
  std::vector<Eigen::Vector4d> planes;
  std::vector<std::array<int, 3>> triangles;
};

// tolerance > 0: points within it of the hull are left out (Qhull's W option), so the
// vertices are a subset whose hull is within about that of every point.
inline std::optional<Hull3> ConvexHull3(std::span<const Eigen::Vector3d> points, double tolerance = 0.0) {
  if (points.size() < 4) return std::nullopt;
  std::vector<double> coords;
  coords.reserve(3 * points.size());
  for (const auto& p : points) coords.insert(coords.end(), {p.x(), p.y(), p.z()});
  qhT qh;
  FILE* devnull = std::fopen("/dev/null", "w");
  qh_zero(&qh, devnull);
  std::string command = tolerance > 0.0 ? fmt::format("qhull Qt FA W{:.9g}", tolerance) : std::string("qhull Qt FA");
  const int rc = qh_new_qhull(&qh, 3, static_cast<int>(points.size()), coords.data(), False, command.data(), nullptr, devnull);
  std::optional<Hull3> hull;
  if (rc == 0) {
    hull.emplace();
    hull->volume = qh.totvol;
    std::vector<int> index_of(static_cast<std::size_t>(qh.vertex_id) + 1, -1);
    for (vertexT* v = qh.vertex_list; v && v->next; v = v->next) {
      index_of[v->id] = static_cast<int>(hull->vertices.size());
      hull->vertices.emplace_back(v->point[0], v->point[1], v->point[2]);
    }
    for (facetT* f = qh.facet_list; f && f->next; f = f->next) {
      hull->planes.emplace_back(f->normal[0], f->normal[1], f->normal[2], f->offset);
      if (qh_setsize(&qh, f->vertices) != 3) continue;
      std::array<int, 3> t{};
      for (int k = 0; k < 3; ++k) t[static_cast<std::size_t>(k)] = index_of[static_cast<vertexT*>(f->vertices->e[k].p)->id];
      // Qhull's facet vertices are not in a consistent order: make the triangle face out.
      const Eigen::Vector3d& a = hull->vertices[static_cast<std::size_t>(t[0])];
      const Eigen::Vector3d& b = hull->vertices[static_cast<std::size_t>(t[1])];
      const Eigen::Vector3d& c = hull->vertices[static_cast<std::size_t>(t[2])];
      if ((b - a).cross(c - a).dot(Eigen::Vector3d(f->normal[0], f->normal[1], f->normal[2])) < 0.0) std::swap(t[1], t[2]);
      hull->triangles.push_back(t);
    }
  }
  qh_freeqhull(&qh, !qh_ALL);
  int curlong = 0, totlong = 0;
  qh_memfreeshort(&qh, &curlong, &totlong);
  if (devnull) std::fclose(devnull);
  return hull;
}

}  // namespace graspmap::pipeline
