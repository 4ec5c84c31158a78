#pragma once
// The query engine of the server (thesis 4.3.1, 4.3.3): maps in memory, the online rating
// of target grasp poses, and the grasps near a pose. No gRPC in here: the service
// (service.h) is a thin adapter over these functions. Depends on store/ (and core) only.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "graspmap/core/error.h"
#include "graspmap/core/hand_tree.h"
#include "graspmap/core/inscribed_cylinder.h"
#include "graspmap/core/mesh.h"
#include "graspmap/pipeline/ray_shooting.h"
#include "graspmap/store/map_file.h"
#include "graspmap/store/map_stats.h"

namespace graspmap::server {

// A request's own mistake (a field out of range, not finite, not a unit quaternion):
// INVALID_ARGUMENT. Any other Error on a call is the map's or ours: INTERNAL.
class RequestError : public Error {
 public:
  using Error::Error;
};

// Throws RequestError with the formatted message (naming the field and value) when
// `condition` is false.
template <typename... Args>
void RequireRequest(bool condition, fmt::format_string<Args...> format, Args&&... args) {
  if (!condition) throw RequestError(fmt::format(format, std::forward<Args>(args)...));
}

// A map lacks what a request needs (a scene without /hand): FAILED_PRECONDITION, not a
// bad request.
class MapPreconditionError : public Error {
 public:
  using Error::Error;
};

// The request's deadline passed while it was computed (issue 43, finding 5: work went on
// past expired deadlines): DEADLINE_EXCEEDED.
class DeadlineError : public Error {
 public:
  using Error::Error;
};

// The scene around the object (issue 21), world frame: support planes (the obstacle is
// the half-space n . x <= offset: a table top at height h has n = +z, offset = h) and
// oriented boxes. A candidate is skipped when its hand meets one, open at every point of
// its approach (the last approach_distance along the approach axis to the pose) or
// closed at q_goal, by the map's sphere cover (conservative: never a pose whose hand
// meets an obstacle; at most cover_overshoot of false alarms).
struct SupportPlane {
  Eigen::Vector3d n_W = Eigen::Vector3d::UnitZ();  // unit, out of the obstacle
  double offset = 0.0;
};
struct ObstacleBox {
  Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();
  Eigen::Vector3d half_extents = Eigen::Vector3d::Zero();  // >= 0
};
struct Scene {
  std::vector<SupportPlane> planes;
  std::vector<ObstacleBox> boxes;
  double approach_distance = 0.10;  // m
};
inline constexpr int kMaxSceneObstacles = 256;  // planes and boxes, each
inline constexpr double kQuatTolerance = 1e-3;  // | |q| - 1 | accepted in requests

// The scene in the object frame, as ServedMap::CollidesWithScene takes it.
struct LocalScene {
  std::vector<SupportPlane> planes;  // n_O, offset in O
  std::vector<Eigen::Isometry3d> X_BO;  // per box: object frame to box frame
  std::vector<Eigen::Vector3d> half_extents;
  std::vector<Eigen::Vector4d> box_bounds;  // per box: centre in O and circumscribed radius
  double approach_distance = 0.0;
};
LocalScene ToObjectFrame(const Scene& scene, const Eigen::Isometry3d& X_WO);
void ToObjectFrame(const Scene& scene, const Eigen::Isometry3d& X_WO, LocalScene& out);  // reusing out's buffers
// Throws Error naming the field: a non-unit plane normal, negative box extents, NaN.
void Validate(const Scene& scene);

// Buffers of one weight computation (Alg. 6 at a stored pose).
struct WeightScratch {
  Eigen::VectorXd q;  // the pose's q_goal
  std::vector<Eigen::Isometry3d> X_PL;
  Eigen::Matrix3Xd J_P;
  std::vector<pipeline::FingerContact> contacts;
  std::vector<std::span<const int>> contact_dofs;  // the dofs of each contact's finger (ShareTorqueLimits)
  pipeline::RayShootingScratch ray;
  pipeline::RayShootingResult result;
  std::vector<int> hand_planes, hand_boxes;  // scene obstacles the hand's bounding sphere meets
  std::vector<int> planes_hit, boxes_hit;    // those a link's bounding sphere meets
  std::vector<Eigen::Vector4d> link_bounds_P;
  // Those obstacles in the link's frame, and the ones a sphere cluster's bound meets
  // (indices into them), for CollidesWithScene.
  struct LinkPlane {
    Eigen::Vector3d n_L;  // the swept sphere (c_L, r) meets the half-space when n_L . c_L + k <= r
    double k = 0.0;
  };
  struct LinkBox {
    Eigen::Isometry3d X_BL;  // link frame to box frame
    Eigen::Vector3d sweep_B, inv_sweep_B, half_extents;  // inv_sweep_B: 1 / -sweep_B per axis (inf for 0)
    double half_sweep = 0.0;  // |sweep| / 2
  };
  std::vector<LinkPlane> link_planes;
  std::vector<LinkBox> link_boxes;
  std::vector<int> cluster_planes, cluster_boxes;
};

// Which of a pose's weights the rating and its filters use (issue 39): safe_weight, the
// map's liftable promise (Alg. 6 at mu / friction_safety), or max_weight (Alg. 6 at mu,
// the thesis's f3).
enum class WeightKind { kSafe, kMax };
const char* ToString(WeightKind kind);

// One map as served: the stored data plus what the rating derives from it once.
class ServedMap {
 public:
  // Throws Error naming the file when the map lacks what serving needs (a map written
  // before the /object group existed: rebuild it).
  ServedMap(std::string id, std::filesystem::path file, store::MapData data);

  const std::string& id() const { return id_; }
  const std::filesystem::path& file() const { return file_; }
  const store::MapData& data() const { return data_; }
  const store::MapSummary& summary() const { return summary_; }  // Table 4.1 rows, computed once
  const Eigen::AlignedBox3d& box_O() const { return box_O_; }  // BB_map
  const Eigen::Vector3d& com_O() const { return com_O_; }
  const Eigen::Vector3d& approach_axis_P() const { return approach_axis_P_; }
  double d1() const { return d1_; }  // inscribed-sphere radius of BB_map
  double d2() const { return d2_; }  // circumscribed radius - d1
  const Eigen::Quaterniond& R_OP(std::uint32_t orientation) const { return R_OP_[orientation]; }
  Eigen::Vector3d VoxelCenter(std::int64_t v) const;
  // The palm's move from pose row to its grasp (coupled jaws centre the object), O frame.
  Eigen::Vector3d PalmOffset(std::uint32_t row) const {
    return {data_.palm_offset[3 * row], data_.palm_offset[3 * row + 1], data_.palm_offset[3 * row + 2]};
  }
  // The voxel containing p_O, or -1 outside the grid.
  std::int64_t VoxelAt(const Eigen::Vector3d& p_O) const;
  // The cylinder for this gravity direction (object frame): the stored one when it is the
  // map's gravity, else computed from the stored surface points (cached).
  GravityCylinder Cylinder(const Eigen::Vector3d& up_O) const;
  // Whether the map has /hand (schema 5): the weight under another gravity and the hand's
  // geometry need it.
  bool has_hand() const { return tree_.has_value(); }
  // The weight kind a request for `kind` gets: kMax when the map has no safe_weight
  // (written before schema 6).
  WeightKind Served(WeightKind kind) const { return data_.has_safe_weight() ? kind : WeightKind::kMax; }
  // The torque-limited weight (N, Alg. 6) pose `row` holds along gravity_O (unit, object
  // frame), of kind Served(kind) (safe: at mu / friction_safety): the stored value for
  // the map's own gravity; else computed from the stored contacts, normals and q_goal
  // with the /hand kinematics (each row once per direction and kind, cached); the stored
  // value when the map has no /hand.
  double WeightAlong(std::uint32_t row, const Eigen::Vector3d& gravity_O, WeightKind kind, WeightScratch& scratch) const;
  // The same, computed now, never cached (tests and benchmarks).
  double ComputeWeight(std::uint32_t row, const Eigen::Vector3d& gravity_O, WeightKind kind, WeightScratch& scratch) const;
  // Whether pose `row`'s hand meets the scene (see Scene). Throws MapPreconditionError
  // naming the file for a map without /hand.
  bool CollidesWithScene(std::uint32_t row, const LocalScene& scene, WeightScratch& scratch) const;
  std::size_t memory_bytes() const;

 private:
  std::string id_;
  std::filesystem::path file_;
  store::MapData data_;
  VoxelGrid grid_;  // data_.grid(), once
  store::MapSummary summary_;
  Eigen::AlignedBox3d box_O_;
  Eigen::Vector3d com_O_, approach_axis_P_;
  double d1_ = 0.0, d2_ = 0.0;
  std::vector<Eigen::Quaterniond> R_OP_;
  GravityCylinder stored_cylinder_;
  // Points on the stored mesh (3 mm), sampled once, for cylinders of other gravity.
  std::vector<Eigen::Vector3d> surface_O_;
  // The last few cylinders of other gravity directions. Lock-free: a request reads a
  // snapshot, and one that computes a new cylinder publishes a new snapshot by
  // compare-and-swap, so that no request ever waits for another's computation.
  using CylinderCache = std::vector<GravityCylinder>;
  mutable std::atomic<std::shared_ptr<const CylinderCache>> cylinders_;
  // /hand, converted once.
  std::optional<HandTree> tree_;
  std::vector<std::vector<int>> finger_dofs_;  // [F] the dofs of each finger, ascending
  pipeline::GraspParams grasp_;
  pipeline::RayShootingParams ray_;
  // Weights along other gravity directions, per row (NaN: not yet computed), for the
  // last few directions; published like the cylinders (lock-free snapshots).
  struct WeightTable {
    Eigen::Vector3d gravity_O;
    WeightKind kind = WeightKind::kMax;
    std::unique_ptr<std::atomic<float>[]> weight;
  };
  using WeightCache = std::vector<std::shared_ptr<WeightTable>>;
  mutable std::atomic<std::shared_ptr<const WeightCache>> weights_;
  // The sphere cover per tree link (centre in the link frame, radius), ordered by
  // clusters of nearby spheres, each cluster's and each link's bounding sphere (radius
  // < 0: no geometry), and the links' palm-frame poses at the open configuration.
  struct SphereCluster {
    Eigen::Vector4d bound;
    std::uint32_t begin = 0, end = 0;  // range in link_spheres_[link]
  };
  std::vector<std::vector<Eigen::Vector4d>> link_spheres_;
  std::vector<std::vector<SphereCluster>> link_clusters_;
  std::vector<Eigen::Vector4d> link_bounds_;
  std::vector<Eigen::Isometry3d> X_PL_open_;
  Eigen::Vector4d open_bound_P_ = Eigen::Vector4d::Zero();  // the open hand's bounding sphere, palm frame
  // Throws Error naming the file when the stored object does not fit the grid (below).
  void CheckObjectGeometry(const store::ObjectGeometry& object, const TriangleMesh& mesh) const;
  // The bounding sphere (palm frame) of the links' bounds at link poses X_PL.
  Eigen::Vector4d HandBound(const std::vector<Eigen::Isometry3d>& X_PL, std::vector<Eigen::Vector4d>& buffer) const;
};

// Rating weights of eq. 4.13 (thesis Fig. 4.9: w4 = w6 = 2, w5 = 1).
struct RatingWeights {
  double w4 = 2.0, w5 = 1.0, w6 = 2.0;
};

struct RateRequest {
  Eigen::Isometry3d X_WO = Eigen::Isometry3d::Identity();
  Eigen::Vector3d gravity_W{0.0, 0.0, -1.0};
  Eigen::Isometry3d X_WE = Eigen::Isometry3d::Identity();
  Eigen::Vector3d v_user_W = Eigen::Vector3d::Zero();
  Eigen::Quaterniond R_init_W = Eigen::Quaterniond::Identity();
  RatingWeights weights;
  int max_candidates = 0;  // ranked candidates to return besides the target
  std::optional<std::pair<std::uint32_t, std::uint32_t>> current;  // (voxel, orientation)
  std::optional<Scene> scene;  // skip candidates whose hand meets it
  // f3's weight and min_weight's (a map without safe_weight serves kMax).
  WeightKind weight_kind = WeightKind::kSafe;
  // Poses that fail these are left out (after rating); RateTargetPose takes min_weight,
  // GraspsNear all three.
  double min_weight = 0.0;  // N along the request's gravity, of weight_kind
  std::optional<std::pair<Eigen::Vector3d, double>> approach_cone_W;  // unit axis, max angle (rad) of the hand's approach axis
  std::uint32_t required_fingers = 0;  // finger bits every pose must use
  // Rating stops with DeadlineError once this passes (checked every few candidates).
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
};

// kBelowMinWeight: the approach's candidates exist, but none holds min_weight.
enum class RateReason { kTargetFound, kOutsideMovingAway, kOutsideNotMoving, kNoValidPoses, kBelowMinWeight };
const char* ToString(RateReason r);

struct RatingTerms {
  double f1 = 0.0, f2 = 0.0, f3 = 0.0, theta_align = 0.0, theta_tot = 0.0, theta_roll = 0.0;
};

struct RatedPose {
  std::uint32_t row = 0;  // pose row of the map
  double lambda = 0.0;
  double weight = 0.0;  // N the pose holds along the request's gravity (f3's input), of the result's weight kind
  RatingTerms terms;
  int rank = 0;  // 1 = best
};

struct RateResult {
  RateReason reason = RateReason::kNoValidPoses;
  WeightKind weight_kind = WeightKind::kSafe;  // the kind f3 used
  std::size_t below_min_weight = 0;            // candidates left out by min_weight
  RatedPose target;
  Eigen::Isometry3d X_WT = Eigen::Isometry3d::Identity();
  std::size_t candidate_count = 0;
  std::vector<RatedPose> ranked;  // best first, up to max_candidates
  std::size_t scene_skipped = 0;  // better-rated candidates skipped because their hand meets the scene
  Eigen::Vector3d p_o_W = Eigen::Vector3d::Zero(), p_out_W = Eigen::Vector3d::Zero();
  std::optional<RatedPose> current;
};

// Buffers reused across calls (one per thread or stream): no allocation per call once warm.
struct RateScratch {
  std::vector<std::int64_t> voxels;
  std::vector<RatedPose> candidates;
  WeightScratch weight;
  LocalScene scene;              // the request's scene in the object frame
  std::vector<RatedPose> clear;  // candidates clear of it, best first
};

// Checks a request: finite values, unit quaternions within 1e-3, non-zero gravity,
// non-negative weights. Throws Error naming the field and value.
void Validate(const RateRequest& request);

// Thesis 4.3.1: the point of interest p_o (eq. 4.8); the approach line from p_out (where
// v_user enters BB_map, or the hand position inside it) to p_o, sampled at the map's
// resolution; for each sample its voxel, or the precomputed nearest valid voxel (4.3.3);
// every valid pose of those voxels rated with lambda (eq. 4.9-4.14); the best is the
// target.
RateResult RateTargetPose(const ServedMap& map, const RateRequest& request, RateScratch& scratch);

// The valid poses of the voxel nearest X_WE's position (or, when it has none, of its
// nearest valid voxel), rated as RateTargetPose rates candidates, best first.
struct NearResult {
  WeightKind weight_kind = WeightKind::kSafe;  // the kind f3 and min_weight used
  std::int64_t voxel = -1;
  double distance = 0.0;
  std::vector<RatedPose> ranked;
  std::size_t scene_skipped = 0;
};
NearResult GraspsNear(const ServedMap& map, const RateRequest& request, RateScratch& scratch);

// The row of (voxel, orientation) in the map, or -1 when the voxel is out of range or has
// no such pose.
std::int64_t FindRow(const store::MapData& d, std::uint32_t voxel, std::uint32_t orientation);

// The target pose of a map row: X_WO * (voxel centre, R_OP).
Eigen::Isometry3d PoseOfRow(const ServedMap& map, const Eigen::Isometry3d& X_WO, std::uint32_t row);

// A stored grasp as replies show it (the gRPC GraspRecord, Python's and the CLI's JSON):
// one place for the fields, so that the adapters only spell them. Built per reply, not in
// the rating's loops.
struct GraspContactView {
  std::size_t finger = 0;  // index into the map's finger names
  Eigen::Vector3d p_O = Eigen::Vector3d::Zero(), n_O = Eigen::Vector3d::Zero();
  std::uint32_t region_size = 0;
};
struct GraspView {
  std::uint32_t row = 0, voxel = 0, orientation = 0;
  double epsilon = 0.0, max_weight = 0.0;   // N along the map's gravity
  double safe_weight = std::numeric_limits<double>::quiet_NaN();  // N along the map's gravity; NaN before schema 6
  std::uint32_t region_size_sum = 0;        // over every finger, grasp or not
  std::vector<GraspContactView> contacts;   // the grasp fingers, in finger order
  std::span<const float> q_goal;            // the map's joints (into the map's data)
};
GraspView ViewGrasp(const ServedMap& map, std::uint32_t row);

// The maps a server holds. Reload rereads every file and swaps the set at once; calls
// holding the old set (a shared_ptr) finish on it.
// A program that reads a map file and exits 0 only when it is sound (`graspmap map
// check`): run as {command..., FILE} in a child process before this process reads the
// file, so that a file that crashes or hangs the reader cannot take the server down.
struct MapChecker {
  std::vector<std::string> command;  // empty: no child check
  double timeout_seconds = 600.0;
};

class MapRegistry {
 public:
  struct Entry {
    std::string id;  // empty: HAND/OBJECT from the file
    std::filesystem::path file;
  };
  using Checker = MapChecker;
  explicit MapRegistry(std::vector<Entry> entries, Checker checker = {});
  using Set = std::vector<std::shared_ptr<const ServedMap>>;
  std::shared_ptr<const Set> maps() const;
  // Null when no map has this id.
  std::shared_ptr<const ServedMap> Find(const std::string& id) const;
  // Rereads all files (each checked by the checker first); on any failure, an exception of
  // any kind included, keeps the current set and throws Error naming the file. One reload
  // runs at a time (issue 43, finding 10: 16 concurrent ones ran 16 checks and peaked at
  // 18 x a map's memory): a call while one runs waits, and all such calls are answered by
  // the one reload that starts after it, which reads the files as they are then.
  void Reload();
  // Reloads run so far (for tests).
  std::uint64_t reloads_run() const;

 private:
  void ReloadNow();
  std::vector<Entry> entries_;
  Checker checker_;
  mutable std::mutex mutex_;
  std::shared_ptr<const Set> maps_;
  // The reload queue: calls take tickets; a run answers every ticket issued before it
  // started.
  mutable std::mutex reload_mutex_;
  std::condition_variable reload_done_;
  bool reload_running_ = false;
  std::uint64_t tickets_ = 0, answered_ = 0, runs_ = 0;
  std::exception_ptr last_error_;
};

}  // namespace graspmap::server
