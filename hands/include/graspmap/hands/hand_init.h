#pragma once
// A sidecar from a URDF (graspmap hand init) and the checks of a sidecar's contact
// geometry against its links (graspmap hand check); hands/README.md, "A new hand".
//
// The fingertip sphere is what the planner aims (Alg. 3-4) and what its goal rule checks:
// a tip link may touch the object only inside the sphere + contact_tolerance
// (pipeline/finger_collision.h). So the sphere must hold the link's surface where the pad
// can touch, and lie close to it. Both are properties of the link's support function
// h(n) = max over its geometry of p . n (link frame), for the directions n the pad may
// touch along (the cone of pad_half_angle around pad_axis): the link reaches
// h(n) - c . n - r beyond the sphere (c, r) along n, and the sphere lies that much off
// the link where it is negative.
#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "graspmap/hands/hand_model.h"

namespace graspmap::hands {

// max over the link's collision shapes of p . n_L (link frame; exact for boxes, spheres,
// cylinders and mesh vertices); -inf for a link without collision geometry.
double LinkSupport(const Link& link, const Eigen::Vector3d& n_L);

// Unit directions within half_angle (rad) of axis, spread evenly (a Fibonacci cap).
std::vector<Eigen::Vector3d> ConeDirections(const Eigen::Vector3d& axis, double half_angle, int count);

// The pad's core: directions within this of pad_axis (and of pad_half_angle), where
// fingertip contacts cluster. A finger's body lies beyond its tip sphere in directions
// near the wide cone's rim (towards its proximal end): contacts there are rejected by the
// goal rule, as they should be, so only the core is fitted and checked.
inline constexpr double kPadCoreHalfAngleDeg = 45.0;

struct ContactGeometryCheck {
  bool has_geometry = false;  // the tip link has collision geometry
  double reach_beyond = 0.0;  // m: the most the link reaches beyond the sphere over the pad's core
  double reach_beyond_cone = 0.0;  // m: the same over the whole pad cone (pad_half_angle)
  double gap_median = 0.0;    // m: how far the sphere lies off the link (median, max over the cone)
  double gap_max = 0.0;
};
ContactGeometryCheck CheckContactGeometry(const HandModel& hand, const Finger& finger);

// The sphere over a pad's core that holds the link there and lies closest to it: least
// squares of h(n) = c . n + r over the core's directions, refined to the centre with the
// least largest gap, and r the largest h(n) - c . n (so nothing reaches beyond). `fallback_c` when the fit is degenerate (a
// radius outside 1 mm .. the link's bounding radius).
struct SphereFit {
  Eigen::Vector3d p_LC = Eigen::Vector3d::Zero();
  double radius = 0.0;
  bool fitted = false;  // false: the fallback centre was used
};
SphereFit FitFingertipSphere(const Link& tip, const Eigen::Vector3d& pad_axis_L, double half_angle,
                             const Eigen::Vector3d& fallback_c);

struct SidecarDraftOptions {
  std::string palm_link;            // empty: where the movable chains branch
  std::string name;                 // empty: the URDF's robot name, else its file stem
  double pad_half_angle_deg = 70.0;  // as the bundled hands
  double default_effort = 1.0;      // Nm (N) for joints whose URDF effort is <= 0 (a guess, said so)
  std::vector<std::filesystem::path> package_paths;  // extra roots for package:// meshes
};

struct FingerDraft {
  std::string name;
  std::string tip_link;
  std::vector<std::string> joints;  // independent joints, palm to tip
  Eigen::Vector3d p_LC = Eigen::Vector3d::Zero();
  double radius = 0.0;
  Eigen::Vector3d pad_axis_L = Eigen::Vector3d::UnitZ();
  bool fitted = false;
  std::string method;  // as the loader chooses it for the written sidecar
  ContactGeometryCheck check;
};

struct SidecarDraft {
  std::string name;
  std::filesystem::path urdf;       // as written: relative to the sidecar's directory
  std::string palm_link;
  bool palm_guessed = true;
  Eigen::Vector3d approach_axis_P = Eigen::Vector3d::UnitZ();
  std::vector<std::string> wrist_joints;   // movable joints above the palm (no finger moves them)
  std::vector<std::string> zero_effort;    // joints given default_effort
  std::vector<std::string> package_path;   // as written
  double default_effort = 1.0;
  double pad_half_angle_deg = 70.0;
  std::vector<FingerDraft> fingers;
  std::vector<std::string> notes;          // what was guessed, and what to check
  std::string text;                        // the sidecar TOML, with comments
};

// The sidecar for `urdf`, to be written at `sidecar` (paths in it are relative to that
// file's directory). Loads the result to check it (throws Error naming the cause, e.g. a
// URDF with no movable joints, or a finger whose distal links have no collision geometry).
SidecarDraft DraftSidecar(const std::filesystem::path& urdf, const std::filesystem::path& sidecar,
                          const SidecarDraftOptions& options = {});

}  // namespace graspmap::hands
