#pragma once
// Immutable hand model: a URDF kinematic tree plus graspmap's sidecar (palm, approach
// axis, fingertip spheres and pads, torque overrides, open configuration). See
// hands/README.md for the sidecar format. Frames: P is the palm link, L a link, J a
// joint frame (equal to its child link frame), C a fingertip sphere centre.
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "graspmap/core/mesh.h"

namespace fcl {
template <typename S>
class CollisionGeometry;
}

namespace graspmap::hands {

// Largest number of independent joints one finger may have (fixed-size hot loops).
inline constexpr int kMaxFingerDofs = 8;

enum class JointType { kRevolute, kContinuous, kPrismatic, kFixed };
std::string_view JointTypeName(JointType type);

struct Joint {
  std::string name;
  JointType type = JointType::kFixed;
  int parent_link = -1;
  int child_link = -1;
  Eigen::Isometry3d X_PJ = Eigen::Isometry3d::Identity();  // origin in the parent link frame
  Eigen::Vector3d axis_J = Eigen::Vector3d::UnitX();       // unit, in the joint frame
  double lower = 0.0;   // position limits (rad or m); continuous joints use [-pi, pi]
  double upper = 0.0;
  double effort = 0.0;  // torque (Nm) or force (N) limit, after sidecar overrides
  std::string mimic_of;  // URDF mimic target, empty if none
  double mimic_multiplier = 1.0;  // raw URDF <mimic> terms
  double mimic_offset = 0.0;
  // Resolved coupling: value = coeff * q[dof] + offset; dof = -1 for fixed joints.
  int dof = -1;
  double coeff = 0.0;
  double offset = 0.0;
  bool independent() const { return type != JointType::kFixed && mimic_of.empty(); }
};

struct CollisionShape {
  enum class Kind { kBox, kCylinder, kSphere, kMesh };
  Kind kind = Kind::kBox;
  Eigen::Isometry3d X_LG = Eigen::Isometry3d::Identity();  // geometry frame in the link frame
  Eigen::Vector3d size = Eigen::Vector3d::Zero();  // box: dims; cylinder: (radius, length, 0); sphere: (radius, 0, 0)
  std::filesystem::path mesh_path;                 // resolved file, for kMesh
  std::shared_ptr<const TriangleMesh> mesh;        // link-frame-free vertices (scale applied), for kMesh
  std::shared_ptr<fcl::CollisionGeometry<double>> fcl_geometry;
};

struct Link {
  std::string name;
  int parent_joint = -1;  // -1 for the root
  std::vector<CollisionShape> collisions;
};

// One joint along a finger chain from the palm to the tip link.
struct ChainStep {
  int joint = -1;
  JointType type = JointType::kFixed;
  Eigen::Isometry3d X_PJ = Eigen::Isometry3d::Identity();
  Eigen::Vector3d axis_J = Eigen::Vector3d::UnitX();
  int local_dof = -1;  // index into Finger::dofs, -1 if fixed
  double coeff = 0.0;
  double offset = 0.0;
  double lower = 0.0;  // the joint's own limits, checked for mimic joints
  double upper = 0.0;
  // For fast kinematics: X_PJ's rotation is exactly the identity; axis_J is exactly the
  // unit axis e_k (k = 0, 1, 2), or -1.
  bool rotation_identity = false;
  int unit_axis = -1;
};

// How a finger finds its contact (pipeline/README.md, "Closing fingers"): kIcr aims its
// fingertip sphere at object points inside its workspace (thesis 3.5, reachable ICRs);
// kClose closes its joints from the preshape until a link touches the object.
enum class GraspMethod { kIcr, kClose };
std::string_view GraspMethodName(GraspMethod method);  // "icr", "close"

struct Finger {
  std::string name;
  int tip_link = -1;
  Eigen::Vector3d p_LC = Eigen::Vector3d::Zero();  // sphere centre in the tip link frame
  double radius = 0.0;
  Eigen::Vector3d pad_axis_L = Eigen::Vector3d::UnitX();  // unit, tip link frame
  double pad_half_angle = 0.0;                             // rad
  std::vector<int> dofs;        // hand dofs (indices into q) that move this finger, ascending
  std::vector<ChainStep> chain;  // palm -> tip link
  // Method, and why (the sidecar's `method`, or the rule of hands/README.md "Grasp
  // methods"): the rank of the tip centre's Jacobian over the finger's own joints (those
  // no other finger shares), the dimension of its reachable set.
  GraspMethod method = GraspMethod::kIcr;
  bool method_given = false;  // set in the sidecar
  int reach_dimension = 3;
  std::string method_reason;
  // Closing fingers only, per entry of `dofs`: +1 closes towards the joint's upper limit,
  // -1 towards its lower limit, 0 holds it at the preshape's value.
  std::vector<int> closing;
};

// A preshape: the configuration closing fingers start from (thesis outlook; Barrett
// spreads, SDH finger arrangements). Only the held joints (closing 0) differ from q_open.
struct Preshape {
  std::string name;
  Eigen::VectorXd q;  // independent joints
};

// Most preshapes a hand may list (a map stores the index in 8 bits).
inline constexpr int kMaxPreshapes = 16;

class HandModel {
 public:
  const std::string& name() const { return name_; }
  const std::filesystem::path& sidecar_path() const { return sidecar_path_; }
  const std::filesystem::path& urdf_path() const { return urdf_path_; }
  // XXH3-128 of the sidecar, the URDF and every mesh they name.
  const std::string& content_hash() const { return content_hash_; }

  const std::vector<Link>& links() const { return links_; }
  const std::vector<Joint>& joints() const { return joints_; }
  const std::vector<Finger>& fingers() const { return fingers_; }
  // Links in topological order (parents before children).
  const std::vector<int>& link_order() const { return link_order_; }
  int palm_link() const { return palm_link_; }
  const Eigen::Vector3d& approach_axis_P() const { return approach_axis_P_; }

  // Independent joints, in URDF file order; q has one entry per dof.
  int num_dofs() const { return static_cast<int>(dof_joints_.size()); }
  const std::vector<int>& dof_joints() const { return dof_joints_; }
  const Eigen::VectorXd& q_open() const { return q_open_; }
  // At least one; a hand without closing fingers has the one preshape "open" = q_open.
  const std::vector<Preshape>& preshapes() const { return preshapes_; }
  bool has_closing_fingers() const;
  Eigen::VectorXd q_lower() const;
  Eigen::VectorXd q_upper() const;

  // What loading noticed but accepted, e.g. a torque limit given for a mimic joint (the
  // CLI prints these as warnings).
  const std::vector<std::string>& warnings() const { return warnings_; }

  int FindLink(std::string_view name) const;   // -1 if absent
  int FindJoint(std::string_view name) const;  // -1 if absent
  int FindFinger(std::string_view name) const;  // -1 if absent

 private:
  friend class HandLoader;
  std::string name_;
  std::filesystem::path sidecar_path_;
  std::filesystem::path urdf_path_;
  std::string content_hash_;
  std::vector<Link> links_;
  std::vector<Joint> joints_;
  std::vector<Finger> fingers_;
  std::vector<int> link_order_;
  std::vector<std::string> warnings_;
  int palm_link_ = -1;
  Eigen::Vector3d approach_axis_P_ = Eigen::Vector3d::UnitZ();
  std::vector<int> dof_joints_;
  Eigen::VectorXd q_open_;
  std::vector<Preshape> preshapes_;
};

struct HandLoadOptions {
  // Extra roots for package://NAME/... mesh URIs, searched after the sidecar's own.
  std::vector<std::filesystem::path> package_paths;
  // Skip loading collision meshes (kinematics only).
  bool load_collision = true;
  // The URDF's links and joints only (graspmap hand init): no fingers, palm_link and
  // approach_axis optional (default: the root link, +z), the open configuration.
  bool tree_only = false;
};

// Loads a hand from its sidecar TOML. Throws Error with a one-line message naming the
// file, field and value for any problem: missing or broken URDF, missing mesh, unknown
// link, non-finite numbers, limits out of range.
HandModel LoadHand(const std::filesystem::path& sidecar, const HandLoadOptions& options = {});

// Whether a hand argument names a bundled hand rather than a file (no '/', no '.').
inline bool IsBundledHandName(std::string_view name_or_path) {
  return name_or_path.find('/') == std::string_view::npos && name_or_path.find('.') == std::string_view::npos;
}
// A bundled hand name (e.g. "dlr_hit2_like") or a path to a sidecar file -> sidecar path.
std::filesystem::path ResolveHandPath(std::string_view name_or_path);
std::vector<std::string> BundledHandNames();

// Joint value of every joint (fixed joints 0) for independent joint values q.
Eigen::VectorXd FullJointValues(const HandModel& model, const Eigen::VectorXd& q);

}  // namespace graspmap::hands
