// Point shell (thesis 3.2): uniform samples on the surface by weighted sample
// elimination (Yuksel 2015) over area-weighted random candidates, with inward normals,
// tangents and a radius neighbour graph.
#include <algorithm>
#include <cmath>
#include <numbers>
#include <queue>
#include <random>

#include <nanoflann.hpp>

#include "graspmap/core/error.h"
#include "graspmap/core/process.h"
#include "graspmap/objects/object_model.h"

namespace graspmap::objects {
namespace {

struct Cloud {
  const std::vector<Eigen::Vector3d>* pts;
  std::size_t kdtree_get_point_count() const { return pts->size(); }
  double kdtree_get_pt(std::size_t i, std::size_t d) const { return (*pts)[i][static_cast<Eigen::Index>(d)]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const { return false; }
};
using KdTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Cloud>, Cloud, 3>;

// All pairs within `radius`, as CSR lists (excluding self), neighbours ascending.
void RadiusNeighbors(const std::vector<Eigen::Vector3d>& pts, double radius, std::vector<int>& begin,
                     std::vector<int>& list, std::vector<double>* dist = nullptr) {
  Cloud cloud{&pts};
  KdTree tree(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  tree.buildIndex();
  begin.assign(1, 0);
  list.clear();
  if (dist) dist->clear();
  std::vector<std::pair<unsigned, double>> matches;
  nanoflann::SearchParams sp(32, 0.0, false);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    matches.clear();
    tree.radiusSearch(pts[i].data(), radius * radius, matches, sp);
    std::sort(matches.begin(), matches.end());
    for (const auto& [j, d2] : matches) {
      if (j == i) continue;  // NOLINT
      list.push_back(static_cast<int>(j));
      if (dist) dist->push_back(std::sqrt(d2));
    }
    begin.push_back(static_cast<int>(list.size()));
  }
}

}  // namespace

PointShell SamplePointShell(const TriangleMesh& mesh, const ObjectParams& params) {
  const double d = params.point_spacing;
  // Triangle areas and outward unit normals.
  std::vector<double> area(mesh.triangles.size());
  std::vector<Eigen::Vector3d> normal(mesh.triangles.size());
  double total = 0.0;
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    const auto& t = mesh.triangles[f];
    const Eigen::Vector3d& a = mesh.vertices[static_cast<std::size_t>(t[0])];
    const Eigen::Vector3d c = (mesh.vertices[static_cast<std::size_t>(t[1])] - a).cross(mesh.vertices[static_cast<std::size_t>(t[2])] - a);
    area[f] = 0.5 * c.norm();
    normal[f] = area[f] > 0 ? c.normalized() : Eigen::Vector3d::UnitZ();
    total += area[f];
  }
  // Hexagonal packing at spacing h covers (sqrt(3)/2) h^2 per point. Sample elimination
  // gives blue noise whose median nearest-neighbour distance is kBlueNoiseRatio h (measured
  // on primitives and YCB meshes: 0.73, with 90 % of points within +-20 %), so the count
  // is set for h = d / kBlueNoiseRatio: "spacing d" means the median nearest-neighbour
  // distance is d.
  constexpr double kBlueNoiseRatio = 0.733;
  const double h = d / kBlueNoiseRatio;
  const double per_point = std::sqrt(3.0) / 2.0 * h * h;
  const auto target = static_cast<std::size_t>(std::llround(total / per_point));
  Require(target >= 8, "point_spacing = {} m gives {} points on a surface of {} m^2; need a spacing small enough for >= 8 points",
          d, target, total);
  Require(target <= 5'000'000, "point_spacing = {} m gives {} points; need <= 5e6 (choose a coarser spacing)", d, target);
  // Peak memory of the sampling and of the shell's per-point data, measured: 2.7-2.9 KB
  // per point (`object info cylinder --radius 0.05 --height 0.1 --spacing 0.0005` and
  // 0.0003: 342 MB for 117k points, 899 MB for 325k). Refused before the work when it
  // would not fit (issue 43, finding 11: 4.7 M points ran 115 s into bad_alloc).
  constexpr double kBytesPerShellPoint = 3000.0;
  const double need = kBytesPerShellPoint * static_cast<double>(target), have = UsableMemoryBytes();
  Require(need <= 0.8 * have,
          "point_spacing = {} m gives {} points, which need about {:.1f} GB; this process may use {:.1f} GB (available memory, "
          "cgroup and rlimit): choose a coarser spacing",
          d, target, need / 1e9, have / 1e9);

  // Area-weighted candidates; one seeded stream, consumed in triangle order.
  std::mt19937_64 rng(params.seed * 0x9E3779B97F4A7C15ull + 0x5851F42D4C957F2Dull);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const double density = params.candidate_factor * static_cast<double>(target) / total;
  std::vector<Eigen::Vector3d> cand;
  std::vector<int> cand_face;
  cand.reserve(static_cast<std::size_t>(params.candidate_factor * static_cast<double>(target) * 1.1));
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    const double expected = area[f] * density;
    auto count = static_cast<long>(std::floor(expected));
    if (uni(rng) < expected - static_cast<double>(count)) ++count;
    const auto& t = mesh.triangles[f];
    const Eigen::Vector3d& a = mesh.vertices[static_cast<std::size_t>(t[0])];
    const Eigen::Vector3d& b = mesh.vertices[static_cast<std::size_t>(t[1])];
    const Eigen::Vector3d& c = mesh.vertices[static_cast<std::size_t>(t[2])];
    for (long k = 0; k < count; ++k) {
      const double r1 = std::sqrt(uni(rng)), r2 = uni(rng);
      cand.push_back((1 - r1) * a + r1 * (1 - r2) * b + r1 * r2 * c);
      cand_face.push_back(static_cast<int>(f));
    }
  }
  Require(cand.size() >= target, "point shell: only {} candidates for {} points", cand.size(), target);

  // Weighted sample elimination: r_max for a 2-D domain of area A is sqrt(A / (2 sqrt(3) N)).
  const double r_max = std::sqrt(total / (2.0 * std::sqrt(3.0) * static_cast<double>(target)));
  std::vector<int> nb_begin, nb;
  std::vector<double> nb_dist;
  RadiusNeighbors(cand, 2.0 * r_max, nb_begin, nb, &nb_dist);
  auto w = [&](double dist) { return std::pow(1.0 - dist / (2.0 * r_max), 8.0); };
  std::vector<double> weight(cand.size(), 0.0);
  for (std::size_t i = 0; i < cand.size(); ++i) {
    for (int k = nb_begin[i]; k < nb_begin[i + 1]; ++k) weight[i] += w(nb_dist[static_cast<std::size_t>(k)]);
  }
  std::priority_queue<std::pair<double, int>> heap;
  for (std::size_t i = 0; i < cand.size(); ++i) heap.emplace(weight[i], static_cast<int>(i));
  std::vector<char> removed(cand.size(), 0);
  std::size_t alive = cand.size();
  while (alive > target && !heap.empty()) {
    const auto [wt, i] = heap.top();
    heap.pop();
    if (removed[static_cast<std::size_t>(i)] || wt != weight[static_cast<std::size_t>(i)]) continue;
    removed[static_cast<std::size_t>(i)] = 1;
    --alive;
    for (int k = nb_begin[static_cast<std::size_t>(i)]; k < nb_begin[static_cast<std::size_t>(i) + 1]; ++k) {
      const int j = nb[static_cast<std::size_t>(k)];
      if (removed[static_cast<std::size_t>(j)]) continue;
      weight[static_cast<std::size_t>(j)] -= w(nb_dist[static_cast<std::size_t>(k)]);
      heap.emplace(weight[static_cast<std::size_t>(j)], j);
    }
  }

  PointShell shell;
  shell.spacing = d;
  for (std::size_t i = 0; i < cand.size(); ++i) {
    if (removed[i]) continue;
    const Eigen::Vector3d n = -normal[static_cast<std::size_t>(cand_face[i])];  // inward
    // s perpendicular to n, built from the coordinate axis least aligned with n; t = n x s
    // so that s x t = n (thesis 3.2).
    const Eigen::Vector3d s = ShellTangent(n);
    shell.p_O.push_back(cand[i]);
    shell.n_O.push_back(n);
    shell.s_O.push_back(s);
    shell.t_O.push_back(n.cross(s));
  }
  // Neighbour graph within neighbor_radius * d; points whose normals differ by more than
  // 120 deg are not linked, so the graph does not jump across thin walls. A point left
  // without neighbours (a gap in the blue noise) is linked to its nearest compatible point
  // within twice that radius, in both directions, so region growing can reach it.
  std::vector<int> begin, list;
  std::vector<double> dist;
  const double radius = params.neighbor_radius * d;
  RadiusNeighbors(shell.p_O, 2.0 * radius, begin, list, &dist);
  std::vector<std::vector<int>> adj(shell.size());
  for (std::size_t i = 0; i < shell.size(); ++i) {
    int nearest = -1;
    double nearest_d = 0.0;
    for (int k = begin[i]; k < begin[i + 1]; ++k) {
      const int j = list[static_cast<std::size_t>(k)];
      if (shell.n_O[i].dot(shell.n_O[static_cast<std::size_t>(j)]) < -0.5) continue;
      const double dij = dist[static_cast<std::size_t>(k)];
      if (dij <= radius) adj[i].push_back(j);
      if (nearest < 0 || dij < nearest_d) {
        nearest = j;
        nearest_d = dij;
      }
    }
    if (adj[i].empty() && nearest >= 0) {
      adj[i].push_back(nearest);
      adj[static_cast<std::size_t>(nearest)].push_back(static_cast<int>(i));
    }
  }
  shell.neighbor_begin.assign(1, 0);
  for (auto& a : adj) {
    std::sort(a.begin(), a.end());
    a.erase(std::unique(a.begin(), a.end()), a.end());
    shell.neighbors.insert(shell.neighbors.end(), a.begin(), a.end());
    shell.neighbor_begin.push_back(static_cast<int>(shell.neighbors.size()));
  }
  return shell;
}

PointShell VertexPoints(const TriangleMesh& mesh) {
  // Area-weighted face normals: the cross product of two edges is 2 A n (outward).
  // A vertex on a fold (its faces nearly cancel) falls back to its largest face's normal.
  const std::size_t nv = mesh.vertices.size();
  std::vector<Eigen::Vector3d> sum(nv, Eigen::Vector3d::Zero()), largest(nv, Eigen::Vector3d::Zero());
  std::vector<double> area(nv, 0.0);
  std::vector<int> index(nv, -1);
  for (const auto& t : mesh.triangles) {
    const Eigen::Vector3d& a = mesh.vertices[static_cast<std::size_t>(t[0])];
    const Eigen::Vector3d w = (mesh.vertices[static_cast<std::size_t>(t[1])] - a).cross(mesh.vertices[static_cast<std::size_t>(t[2])] - a);
    for (const int v : t) {
      const auto vv = static_cast<std::size_t>(v);
      sum[vv] += w;
      area[vv] += w.norm();
      if (w.squaredNorm() > largest[vv].squaredNorm()) largest[vv] = w;
    }
  }
  for (const auto& t : mesh.triangles)
    for (const int v : t) index[static_cast<std::size_t>(v)] = 0;
  PointShell pts;
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    if (index[v] < 0) continue;
    index[v] = static_cast<int>(pts.p_O.size());
    const Eigen::Vector3d& w = sum[v].norm() > 1e-3 * area[v] ? sum[v] : largest[v];
    Require(w.norm() > 0.0, "mesh vertex {} has only degenerate faces; no normal", v);
    const Eigen::Vector3d n = -w.normalized();  // inward
    const Eigen::Vector3d s = ShellTangent(n);
    pts.p_O.push_back(mesh.vertices[v]);
    pts.n_O.push_back(n);
    pts.s_O.push_back(s);
    pts.t_O.push_back(n.cross(s));
  }
  // Neighbours: the mesh edges, each once per direction, ascending.
  std::vector<std::vector<int>> adj(pts.p_O.size());
  std::vector<double> lengths;
  for (const auto& t : mesh.triangles)
    for (int e = 0; e < 3; ++e) {
      const int a = index[static_cast<std::size_t>(t[static_cast<std::size_t>(e)])];
      const int b = index[static_cast<std::size_t>(t[static_cast<std::size_t>((e + 1) % 3)])];
      adj[static_cast<std::size_t>(a)].push_back(b);
      adj[static_cast<std::size_t>(b)].push_back(a);
      if (a < b) lengths.push_back((pts.p_O[static_cast<std::size_t>(a)] - pts.p_O[static_cast<std::size_t>(b)]).norm());
    }
  pts.neighbor_begin.assign(1, 0);
  for (auto& list : adj) {
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
    pts.neighbors.insert(pts.neighbors.end(), list.begin(), list.end());
    pts.neighbor_begin.push_back(static_cast<int>(pts.neighbors.size()));
  }
  if (!lengths.empty()) {
    std::nth_element(lengths.begin(), lengths.begin() + static_cast<std::ptrdiff_t>(lengths.size() / 2), lengths.end());
    pts.spacing = lengths[lengths.size() / 2];
  }
  return pts;
}

Eigen::Vector3d ShellTangent(const Eigen::Vector3d& n) {
  Eigen::Index axis = 0;
  n.cwiseAbs().minCoeff(&axis);
  return n.cross(Eigen::Vector3d::Unit(axis)).normalized();
}

std::vector<int> FileVertexPoints(const ObjectModel& object, const PointShell& vertex_points) {
  Require(!object.source_path().empty(), "object {} is a primitive: its vertices have no file order", object.name());
  return FileVertexPoints(object.source_path(), object.mesh_scale(), object.bbox_O().diagonal().norm(), vertex_points);
}

std::vector<int> FileVertexPoints(const std::filesystem::path& mesh_file, double scale, double size,
                                  const PointShell& vertex_points) {
  std::vector<Eigen::Vector3d> file = ReadFileVertices(mesh_file);
  for (auto& v : file) v *= scale;  // as LoadObject read them
  const double tol = kFileVertexTolerance * size;
  Cloud cloud{&vertex_points.p_O};
  KdTree tree(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  tree.buildIndex();
  std::vector<int> out(file.size(), -1);
  for (std::size_t k = 0; k < file.size(); ++k) {
    unsigned nearest = 0;
    double d2 = 0.0;
    if (vertex_points.p_O.empty() || tree.knnSearch(file[k].data(), 1, &nearest, &d2) == 0) continue;
    if (d2 <= tol * tol) out[k] = static_cast<int>(nearest);
  }
  return out;
}

}  // namespace graspmap::objects
