#pragma once
// Immutable object model (thesis 3.2): a checked, repaired, closed triangle mesh in the
// object frame O (the mesh file's frame; primitives are centred at their CM), its mass
// properties, a point shell with inward normals n and tangents s, t (n = s x t), the
// neighbour graph for region growing, the inscribed cylinder of eq. 4.8, an FCL BVH and
// an inside/outside test.
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "graspmap/core/inscribed_cylinder.h"
#include "graspmap/core/mesh.h"
#include "graspmap/core/mesh_file.h"

namespace fcl {
template <typename S>
class CollisionGeometry;
}

namespace graspmap::objects {

// m/s^2: an object's weight is its mass times this (Alg. 6's load, verify's gravity).
inline constexpr double kStandardGravity = 9.81;

enum class PrimitiveKind { kNone, kCylinder, kBox, kSphere, kEllipsoid };

// Where an object comes from: a primitive made by code, a bundled object ("ycb:NAME"),
// a mesh file, or an object sidecar (.toml naming a mesh, mass and CM).
struct ObjectSource {
  PrimitiveKind primitive = PrimitiveKind::kNone;
  std::filesystem::path path;  // mesh or sidecar, when primitive == kNone
  // Primitive sizes (m). Cylinder: radius, height (axis z). Box: size. Sphere: radius.
  // Ellipsoid: semi-axes. Defaults give the thesis cylinder (bbox 0.05 x 0.05 x 0.1245).
  double radius = 0.025;
  double height = 0.1245;
  Eigen::Vector3d box_size{0.05, 0.05, 0.1245};
  Eigen::Vector3d semi_axes{0.03, 0.025, 0.06};
  int tessellation = 256;  // segments around a cylinder; sphere subdivision is derived
  // Display name and the map's object name. For a mesh path: its stem, or the first
  // parent folder that is not a generic name when the stem is one (`textured`, `model`,
  // `mesh`, `nontextured`, YCB's `google_16k`, ...): ycb/004_sugar_box/google_16k/textured.obj
  // is "004_sugar_box".
  std::string name;
};

// "cylinder", "cylinder:r=0.03,h=0.1", "box:x=0.05,y=0.06,z=0.1", "sphere:r=0.04",
// "ellipsoid:a=0.03,b=0.02,c=0.05", "ycb:006_mustard_bottle", or a path.
ObjectSource ParseObjectSpec(std::string_view spec);
std::vector<std::string> BundledObjectNames();  // "ycb:..." names

struct ObjectParams {
  double point_spacing = 0.003;      // target nearest-neighbour spacing of the point shell (m)
  double neighbor_radius = 1.5;      // neighbour graph radius, in units of point_spacing
  double candidate_factor = 6.0;     // candidates per final point for sample elimination
  std::uint64_t seed = 1;            // every random choice derives from it
  Eigen::Vector3d gravity_O{0.0, 0.0, -1.0};  // direction, normalised on use
  std::optional<double> mass;        // kg; default: sidecar mass, else density * volume
  std::optional<Eigen::Vector3d> com_O;  // overrides the uniform-density CM
  double density = 1000.0;           // kg/m^3 when no mass is given
  // > 0: simplify the repaired mesh to about this many triangles (CGAL edge collapse)
  // before anything else is computed from it. 0 keeps the mesh as it is.
  int decimate_triangles = 0;
  // Mesh files are read in metres; a mesh in millimetres needs 0.001 (times a sidecar's
  // own scale). Primitives are not scaled.
  double scale = 1.0;
};
void Validate(const ObjectParams& params);

struct MeshReport {
  int input_vertices = 0;
  int input_triangles = 0;
  int triangles = 0;              // after repair
  int merged_vertices = 0;        // exact duplicates welded
  int removed_triangles = 0;      // degenerate or duplicate
  int non_manifold_vertices = 0;  // split by the repair
  int stitched_edges = 0;
  int filled_holes = 0;           // small holes closed (triangulated, refined, faired)
  bool reoriented = false;        // face orientation made outward
  bool self_intersecting = false;  // reported, not repaired
  int components = 0;
  int decimated_from = 0;         // triangles before decimation, 0 if not decimated
  bool watertight = false;        // closed 2-manifold after repair
  std::vector<std::string> notes;  // one line per repair made
};

struct MassProperties {
  double volume = 0.0;  // m^3
  double mass = 0.0;    // kg
  Eigen::Vector3d com_O = Eigen::Vector3d::Zero();
  Eigen::Matrix3d inertia_com = Eigen::Matrix3d::Zero();  // about the CM, object axes (kg m^2)
  Eigen::Vector3d uniform_com_O = Eigen::Vector3d::Zero();  // CM at uniform density
  bool mass_overridden = false;
  bool com_overridden = false;
};

struct PointShell {
  std::vector<Eigen::Vector3d> p_O;  // points on the surface
  std::vector<Eigen::Vector3d> n_O;  // unit inward normals
  std::vector<Eigen::Vector3d> s_O;  // unit tangents, n = s x t
  std::vector<Eigen::Vector3d> t_O;
  std::vector<int> neighbor_begin;   // CSR: neighbours of i are neighbors[begin[i] .. begin[i+1])
  std::vector<int> neighbors;
  double spacing = 0.0;              // target spacing used
  std::size_t size() const { return p_O.size(); }
};


// The exact shape a primitive object's mesh tessellates. Semi-extents along the shape's
// axes: cylinder (r, r, h / 2) about z, box half sizes, sphere (r, r, r), ellipsoid
// semi-axes; X_OS places its centre and axes in the object frame (identity unless moved by
// TransformObject). Physics collides it exactly instead of by its mesh's hull.
struct PrimitiveShape {
  PrimitiveKind kind = PrimitiveKind::kNone;  // kNone: a mesh object (or a decimated primitive)
  Eigen::Vector3d semi_extents = Eigen::Vector3d::Zero();
  Eigen::Isometry3d X_OS = Eigen::Isometry3d::Identity();
};

class InsideTester;

class ObjectModel {
 public:
  ObjectModel();
  ~ObjectModel();
  ObjectModel(ObjectModel&&) noexcept;
  ObjectModel& operator=(ObjectModel&&) noexcept;

  const std::string& name() const { return name_; }
  const std::filesystem::path& source_path() const { return source_path_; }
  // The factor the mesh file's coordinates were multiplied by (ObjectParams::scale times a
  // sidecar's scale); 1 for primitives.
  double mesh_scale() const { return mesh_scale_; }
  const std::string& content_hash() const { return content_hash_; }
  const TriangleMesh& mesh() const { return mesh_; }
  const MeshReport& report() const { return report_; }
  const MassProperties& mass() const { return mass_; }
  const PrimitiveShape& primitive() const { return primitive_; }
  const Eigen::AlignedBox3d& bbox_O() const { return bbox_O_; }
  const PointShell& shell() const { return shell_; }
  // Largest cylinder coaxial with the gravity line through the CM that stays clear of the
  // surface (max volume), r_c, h_t, h_b of eq. 4.8 (core/inscribed_cylinder.h).
  const GravityCylinder& inscribed_cylinder() const { return cylinder_; }
  const ObjectParams& params() const { return params_; }
  double surface_area() const { return area_; }
  std::shared_ptr<fcl::CollisionGeometry<double>> collision_geometry() const { return bvh_; }
  // The geometry to collide `other` with: collision_geometry() for a mesh (FCL collides
  // two hierarchies of one bounding-volume type), and for an FCL primitive the same mesh
  // in an OBB hierarchy. FCL bounds a primitive in the tree's volume type on every call,
  // an OBB in closed form and an OBBRSS by an eigen decomposition of its bound vertices
  // (10 % of a map build). The answer is the same: the volumes only prune triangle tests.
  const std::shared_ptr<fcl::CollisionGeometry<double>>& collision_geometry_for(const fcl::CollisionGeometry<double>& other) const;
  const std::shared_ptr<fcl::CollisionGeometry<double>>& obb_collision_geometry() const { return obb_bvh_; }
  // Strictly inside the closed mesh (exact predicates; points on the surface are outside).
  bool IsInside(const Eigen::Vector3d& p_O) const;

 private:
  friend ObjectModel LoadObject(const ObjectSource&, const ObjectParams&);
  friend ObjectModel TransformObject(const ObjectModel&, const Eigen::Isometry3d&);
  std::string name_;
  std::filesystem::path source_path_;
  double mesh_scale_ = 1.0;
  std::string content_hash_;
  TriangleMesh mesh_;
  MeshReport report_;
  MassProperties mass_;
  PrimitiveShape primitive_;
  Eigen::AlignedBox3d bbox_O_;
  PointShell shell_;
  GravityCylinder cylinder_;
  ObjectParams params_;
  double area_ = 0.0;
  std::shared_ptr<fcl::CollisionGeometry<double>> bvh_;
  std::shared_ptr<fcl::CollisionGeometry<double>> obb_bvh_;  // the mesh as BVHModel<OBB>
  std::unique_ptr<InsideTester> inside_;
};

// Loads, checks and repairs the mesh, and computes everything above. Throws Error naming
// the file and reason for a missing or unreadable file, a mesh with no triangles, an
// open mesh that stitching cannot close, or one with no enclosed volume.
ObjectModel LoadObject(const ObjectSource& source, const ObjectParams& params = {});

// The same object expressed in another frame N, given X_NO: mesh, shell (same point
// order), mass properties, inscribed cylinder, gravity and BVH all moved rigidly, so that
// anything computed on it equals what is computed on `model` in frame O. Used by the
// frame-invariance tests; a sampled shell is not frame independent, so moving the object
// and loading it again would not give the same points.
ObjectModel TransformObject(const ObjectModel& model, const Eigen::Isometry3d& X_NO);

// The point shell's tangent for an inward normal n: n x e_k for the coordinate axis k
// least aligned with n (so the contact frame of a stored contact can be rebuilt from n).
Eigen::Vector3d ShellTangent(const Eigen::Vector3d& n_O);

// Building blocks, exposed for tests.
TriangleMesh MakePrimitiveMesh(const ObjectSource& source);
MassProperties ComputeMassProperties(const TriangleMesh& closed_outward_mesh, double density);
PointShell SamplePointShell(const TriangleMesh& mesh, const ObjectParams& params);
// The mesh's own vertices as contact points (those used by a triangle, in index order):
// inward normals from the area-weighted adjacent faces, tangents as for the point shell,
// and the mesh edges as neighbours. spacing is the median edge length.
PointShell VertexPoints(const TriangleMesh& closed_outward_mesh);
// The mesh as an FCL bounding-volume hierarchy (OBBRSS), as the object's collision
// geometry is built; shared with the finger collider's cut-out tip meshes.
std::shared_ptr<fcl::CollisionGeometry<double>> MakeBvh(const TriangleMesh& mesh);
// The mesh as an OBB hierarchy (ObjectModel::collision_geometry_for).
std::shared_ptr<fcl::CollisionGeometry<double>> MakeObbBvh(const TriangleMesh& mesh);
// For each vertex record of the object's mesh file, in the file's order
// (ReadFileVertices), the index of the VertexPoints point at its position (within
// kFileVertexTolerance of the bounding-box diagonal), or -1 when no point of the loaded
// mesh is there (a vertex on no face, or removed by repair). Duplicated file vertices
// map to the same point. Throws Error for primitives and for unsupported formats.
inline constexpr double kFileVertexTolerance = 1e-6;
std::vector<int> FileVertexPoints(const ObjectModel& object, const PointShell& vertex_points);
// The same for a mesh file read at `scale`; `size` is the loaded mesh's bbox diagonal.
std::vector<int> FileVertexPoints(const std::filesystem::path& mesh_file, double scale, double size,
                                  const PointShell& vertex_points);

// A mesh read for its surface only (`graspmap icr --points vertices`, where no volume is
// needed): repaired and its holes filled as LoadObject does, but left open where it cannot
// be closed, with no mass, shell or inside test. A closed surface is oriented outward; an
// open one so that the volume it bounds about its centroid is positive (report.notes says
// so, report.watertight is false).
struct SurfaceMesh {
  std::string name;
  std::filesystem::path source;  // the mesh file; empty for primitives
  double scale = 1.0;            // as ObjectModel::mesh_scale
  TriangleMesh mesh;
  MeshReport report;
  Eigen::Vector3d centroid_O = Eigen::Vector3d::Zero();  // area-weighted, of the surface
  Eigen::AlignedBox3d bbox_O;
};
SurfaceMesh LoadSurfaceMesh(const ObjectSource& source, const ObjectParams& params = {});
// The object's mesh with at most max_triangles triangles (edge-collapse decimation), for
// map files and viewers; the mesh itself when it is small enough or cannot be decimated.
TriangleMesh DisplayMesh(const ObjectModel& object, int max_triangles);
GravityCylinder ComputeInscribedCylinder(const TriangleMesh& mesh, const PointShell& shell,
                                           const Eigen::Vector3d& com_O, const Eigen::Vector3d& gravity_O);

}  // namespace graspmap::objects
