#pragma once
// The inscribed cylinder of thesis eq. 4.8: coaxial with the gravity line through the
// centre of mass, clear of the object's surface, of maximal volume. Shared by the object
// model (from its mesh and point shell) and the server (from a map's stored mesh, for a
// gravity direction other than the map's), so it lives here, on plain points.
#include <span>

#include <Eigen/Core>

#include "graspmap/core/mesh.h"

namespace graspmap {

// The one cylinder type: the object model's (its map's gravity), the server's (any
// gravity) and what the store's /object holds.
struct GravityCylinder {
  Eigen::Vector3d up_O = Eigen::Vector3d::UnitZ();  // unit, against gravity, object frame
  double r_c = 0.0;  // radius
  double h_t = 0.0;  // from the CM up to the top face
  double h_b = 0.0;  // from the CM down to the bottom face
  bool operator==(const GravityCylinder& o) const {
    return up_O == o.up_O && r_c == o.r_c && h_t == o.h_t && h_b == o.h_b;
  }
};

// Surface samples are the obstacles: the result is exact up to their spacing.
GravityCylinder InscribedCylinder(std::span<const Eigen::Vector3d> surface_points, const Eigen::Vector3d& com,
                                    const Eigen::Vector3d& up);

// The mesh's vertices plus points on each triangle at about `spacing` (a barycentric
// grid), for InscribedCylinder on a mesh with large triangles.
std::vector<Eigen::Vector3d> SurfaceSamples(const TriangleMesh& mesh, double spacing);

}  // namespace graspmap
