#pragma once
// The inscribed cylinder of thesis eq. 4.8: coaxial with the gravity line through the
// centre of mass, clear of the object's surface, of maximal volume. Shared by the object
// model (from its mesh and point shell) and the server (from a map's stored mesh, for a
// gravity direction other than the map's), so it lives here, on plain points.
#include <span>

#include <Eigen/Core>

#include "graspmap/core/mesh.h"

namespace graspmap {

struct CylinderAlongAxis {
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();  // unit, against gravity
  double r_c = 0.0;  // radius
  double h_t = 0.0;  // from the CM up to the top face
  double h_b = 0.0;  // from the CM down to the bottom face
};

// Surface samples are the obstacles: the result is exact up to their spacing.
CylinderAlongAxis InscribedCylinder(std::span<const Eigen::Vector3d> surface_points, const Eigen::Vector3d& com,
                                    const Eigen::Vector3d& up);

// The mesh's vertices plus points on each triangle at about `spacing` (a barycentric
// grid), for InscribedCylinder on a mesh with large triangles.
std::vector<Eigen::Vector3d> SurfaceSamples(const TriangleMesh& mesh, double spacing);

}  // namespace graspmap
