#pragma once
// Collision of the fingers' links at a goal configuration and along the closing motion
// from the open hand (not in the thesis, which checks the open hand only, Alg. 9 line 3).
// A goal is sound when, at q_goal and at configurations interpolated from q_open to
// q_goal (at most closing_step in every joint between two checks):
//   - no moving link of the finger other than its tip link intersects the object;
//   - the tip link touches the object only inside the ball B(c, r + tolerance) around its
//     fingertip sphere (the modelled contact), and the sphere shrunk to r - tolerance does
//     not touch the object at all, so no part of the fingertip sinks in by more than the
//     tolerance;
//   - at q_goal, the finger's links do not intersect another finger's links at its goal
//     (link pairs that already intersect at q_open, such as shared knuckles, are exempt).
// Every test is an exact FCL boolean test; the allowed region is cut out of the tip
// link's geometry once, when the collider is built (see pipeline/README.md).
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/kinematics.h"
#include "graspmap/objects/object_model.h"

namespace fcl {
template <typename S>
class CollisionObject;
}

namespace graspmap::pipeline {

struct FingerColliderParams {
  double tolerance = 5e-4;                    // m: how far a fingertip may sink in at its contact
  double closing_step = 2.0 * 3.14159265358979323846 / 180.0;  // rad (m for prismatic joints) between checks
  double trim_size = 2.5e-4;                  // m: triangle size where the allowed ball is cut out
};
void Validate(const FingerColliderParams& params, std::string_view where);

enum class FingerCollision {
  kClear,
  kLinkInObject,   // a link other than the tip link intersects the object
  kTipInObject,    // the tip link touches the object outside its contact ball, or sinks in
  kTouchesFinger,  // a link touches another finger's link at the goal
};
std::string_view FingerCollisionName(FingerCollision result);

// Immutable, built once per hand (and shared by the threads of a map build).
class FingerCollider {
 public:
  FingerCollider(const hands::HandModel& hand, const FingerColliderParams& params);

  struct Shape {
    int link = -1;
    std::shared_ptr<fcl::CollisionGeometry<double>> geometry;
    Eigen::Isometry3d X_LG = Eigen::Isometry3d::Identity();
    Eigen::Vector3d center_L = Eigen::Vector3d::Zero();  // bounding sphere in the link frame
    double radius = 0.0;
  };
  struct FingerShapes {
    std::vector<int> body;     // shapes of the moving links except the tip link (index into shapes())
    std::vector<int> tip;      // the tip link's shapes with the contact ball cut out
    std::vector<int> whole;    // every moving link's original shapes, for finger-finger tests
    std::vector<int> links;    // the moving links
    std::vector<int> kinematics;  // hands::KinematicSubset of `links`: what their poses need
    double shrunk_radius = 0.0;  // r - tolerance (<= 0: no sphere test)
  };

  const FingerColliderParams& params() const { return params_; }
  const std::string& hand_hash() const { return hand_hash_; }
  const std::vector<Shape>& shapes() const { return shapes_; }
  const FingerShapes& finger(int f) const { return fingers_[static_cast<std::size_t>(f)]; }
  int num_fingers() const { return static_cast<int>(fingers_.size()); }
  // Finger-finger shape pairs exempt from the test (they intersect at q_open).
  bool Exempt(int shape_a, int shape_b) const {
    return exempt_[static_cast<std::size_t>(shape_a) * shapes_.size() + static_cast<std::size_t>(shape_b)] != 0;
  }
  std::size_t trimmed_triangles() const { return trimmed_triangles_; }

 private:
  FingerColliderParams params_;
  std::string hand_hash_;
  std::vector<Shape> shapes_;
  std::vector<FingerShapes> fingers_;
  std::vector<std::uint8_t> exempt_;
  std::size_t trimmed_triangles_ = 0;
};

// Per-thread state: FCL objects made once (constructing one recomputes a mesh's AABB).
struct FingerColliderScratch {
  FingerColliderScratch();
  ~FingerColliderScratch();
  FingerColliderScratch(FingerColliderScratch&&) noexcept;
  FingerColliderScratch& operator=(FingerColliderScratch&&) noexcept;
  const FingerCollider* collider = nullptr;
  const void* object_geometry = nullptr;
  std::vector<std::unique_ptr<fcl::CollisionObject<double>>> shapes;
  std::vector<std::unique_ptr<fcl::CollisionObject<double>>> spheres;  // per finger, radius shrunk_radius
  std::unique_ptr<fcl::CollisionObject<double>> object;      // for meshes
  std::unique_ptr<fcl::CollisionObject<double>> object_obb;  // for primitives (collision_geometry_for)
  std::vector<fcl::CollisionObject<double>*> against;       // per shape, object or object_obb
  Eigen::VectorXd q;
  hands::HandData data;
  int hit_link = -1;  // the link of the last collision CheckFingerAt found
};

// Finger f at its joints q_f (the other fingers open): its links against the object.
FingerCollision CheckFingerAt(const FingerCollider& collider, const hands::HandModel& hand,
                              const objects::ObjectModel& object, const Eigen::Isometry3d& X_OP, int f,
                              const hands::FingerQ& q_f, FingerColliderScratch& scratch);

// The closing motion of finger f from q_open to q_f, q_f included: CheckFingerAt at every
// step of at most closing_step per joint; the first collision found.
FingerCollision CheckClosingMotion(const FingerCollider& collider, const hands::HandModel& hand,
                                   const objects::ObjectModel& object, const Eigen::Isometry3d& X_OP, int f,
                                   const hands::FingerQ& q_f, FingerColliderScratch& scratch);

// The deepest any vertex of `link`'s collision geometry (meshes' vertices, primitives'
// circumscribed meshes') lies inside the object, finger f at q_f (the rest open): a lower
// bound of the link's penetration (m; 0 when no vertex is inside). For messages.
double LinkPenetration(const hands::HandModel& hand, const objects::ObjectModel& object, const Eigen::Isometry3d& X_OP, int f,
                       const hands::FingerQ& q_f, int link);

// Finger f at q_f against finger g at q_g (palm frame; exempt pairs skipped).
bool FingersTouch(const FingerCollider& collider, const hands::HandModel& hand, int f, const hands::FingerQ& q_f, int g,
                  const hands::FingerQ& q_g, FingerColliderScratch& scratch);

// Mesh utilities used by the collider, exposed for tests. A closed triangle mesh that
// contains the primitive (box, cylinder, sphere; planes within max_gap of its surface).
TriangleMesh CircumscribedMesh(const hands::CollisionShape& shape, double max_gap);
// The triangles of `mesh` with at least one point outside the ball (c, R): triangles
// wholly inside are dropped, those crossing the sphere split until their edges are below
// `size` and then kept unless wholly inside.
TriangleMesh CutOutBall(const TriangleMesh& mesh, const Eigen::Vector3d& c, double R, double size);

}  // namespace graspmap::pipeline
