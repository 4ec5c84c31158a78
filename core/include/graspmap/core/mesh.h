#pragma once
// Indexed triangle meshes and their loading (STL, OBJ, PLY, OFF, DAE via assimp).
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

struct MeshLoadOptions {
  // Per-axis scale applied to the vertices (URDF <mesh scale="...">).
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();
};

// Loads every triangle of every mesh in the file, with node transforms applied and
// vertices welded by exact position (STL stores a triangle soup; OBJ splits vertices by
// normal). COLLADA files keep their own axes: the <up_axis> is ignored, as URDF
// consumers expect link-frame coordinates. Throws Error naming the file when it is
// missing, unreadable or holds no triangles.
TriangleMesh LoadMeshFile(const std::filesystem::path& path, const MeshLoadOptions& options = {});

// The vertex records of an OBJ, OFF or PLY file in the file's order (vertex k is the
// file's k-th vertex, used by a face or not, duplicates kept), unscaled. The loaded mesh
// renumbers vertices; this keeps the user's ids. Throws Error naming the file, the
// record and the value for other formats and malformed records.
std::vector<Eigen::Vector3d> ReadFileVertices(const std::filesystem::path& path);
// PLY and OFF headers: every element count against the bytes the file has for it (each
// record takes a few at least), so that a corrupt count is refused before any parser
// allocates for it. Other formats pass. Throws Error naming the file and the counts.
void CheckMeshHeader(const std::filesystem::path& path);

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
