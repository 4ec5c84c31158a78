#pragma once
// Loading meshes from files (STL, OBJ, PLY, OFF, DAE via assimp): the graspmap::mesh_io
// library, kept apart from core so that the server and the store, which use meshes but
// never read mesh files, do not link assimp.
#include <filesystem>
#include <vector>

#include <Eigen/Core>

#include "graspmap/core/mesh.h"

namespace graspmap {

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

}  // namespace graspmap
