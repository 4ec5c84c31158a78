#pragma once
// CGAL-backed mesh checks and repair, and the inside test. Kept in one translation unit
// of its own target: CGAL compiles slowly and adds -frounding-math.
#include <memory>
#include <string>

#include "graspmap/core/mesh.h"
#include "graspmap/objects/object_model.h"

namespace graspmap::objects {

// Merges duplicate points, drops degenerate and duplicate triangles, orients the soup,
// stitches borders, fills small holes, splits non-manifold vertices and orients faces
// outward. Throws Error naming `file` when the result is still open (unless allow_open:
// then it is returned open, report.watertight false) or encloses no volume.
TriangleMesh RepairMesh(const TriangleMesh& input, const std::string& file, MeshReport& report, bool allow_open = false);

// Simplifies a closed mesh to about target_triangles by edge collapse (no-op when it has
// fewer already).
TriangleMesh DecimateMesh(const TriangleMesh& closed_mesh, int target_triangles);

class InsideTester {
 public:
  explicit InsideTester(const TriangleMesh& closed_mesh);
  ~InsideTester();
  bool Inside(const Eigen::Vector3d& p) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace graspmap::objects
