#pragma once
// Indexed triangle meshes and the geometry on them (Eigen only; loading from files is
// in mesh_file.h, the graspmap::mesh_io library, which links assimp).
#include <array>
#include <filesystem>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace graspmap {

struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<std::array<int, 3>> triangles;

  bool empty() const { return triangles.empty(); }
};

// Axis-aligned bounds of the vertices; {+inf, -inf} for an empty mesh.
Eigen::AlignedBox3d Bounds(const TriangleMesh& mesh);

// Meshes made by code, centred at the origin, faces outward (counter-clockwise).
TriangleMesh BoxMesh(const Eigen::Vector3d& size);
// An icosahedron subdivided `levels` times (each triangle into four), every vertex
// projected onto the unit sphere.
TriangleMesh UnitIcosphere(int levels);

// The point of triangle abc closest to p (Ericson, Real-Time Collision Detection, 5.1.5).
Eigen::Vector3d ClosestPointOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                       const Eigen::Vector3d& c);

// Welds vertices with identical coordinates and drops triangles that reference a
// vertex twice. Returns the number of triangles dropped.
int WeldExactDuplicates(TriangleMesh& mesh);

}  // namespace graspmap
