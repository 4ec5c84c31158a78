#pragma once
// One graspability map per HDF5 file (schema: store/SCHEMA.md). Plain column data, with
// no dependency on the pipeline, so that the server links this, core and HDF5 only.
#include <array>
#include <limits>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "graspmap/core/inscribed_cylinder.h"
#include "graspmap/core/map_stats.h"
#include "graspmap/core/voxel_grid.h"

namespace graspmap::store {

constexpr int kSchemaVersion = 8;  // 2: /stats goal_collision, chunk_stats [K, 7]; 3: root inclusion;
                                   // 4: HDF5 1.10 format (checksummed metadata), content_digest;
                                   // 5: /hand (kinematic tree, torque limits, fingertips)
                                   // 6: /poses/safe_weight, friction_safety
                                   // 7: closing fingers: /poses preshape, contact_link, patch_*;
                                   //    /hand finger_method, preshape_names, preshape_q
                                   // 8: root hand_source, object_source

// Further contacts a closing finger stores besides its first (/poses/patch_*).
inline constexpr int kPatchContacts = 3;

struct MapAttributes {
  // Identity.
  std::string hand_name, hand_sha256, object_name, object_sha256;
  std::vector<std::string> finger_names;  // F
  std::vector<std::string> joint_names;   // Q, the hand's independent joints in q order
  // Parameters.
  double mu = 0.0, alpha = 0.0, resolution = 0.0, l_hand = 0.0, object_mass = 0.0;
  // Goal link checks (finger_collision.h): the contact tolerance (m), -1 when they were
  // off; NaN in maps of schema 1 (written before the checks existed).
  double contact_tolerance = std::numeric_limits<double>::quiet_NaN();
  // The ICR inclusion test (pipeline InclusionTestName): "thesis" for maps of schema 1-2,
  // which predate the choice.
  std::string inclusion = "thesis";
  int cone_edges = 0, k_z = 0, k_xy = 0, max_tries = 0;
  // safe_weight is Alg. 6 at mu / friction_safety; 0 when the map has no safe_weight.
  double friction_safety = 0.0;
  std::uint64_t seed = 0;
  std::array<double, 3> gravity_O{0.0, 0.0, -1.0};
  std::array<double, 3> com_O{0.0, 0.0, 0.0};
  // Provenance.
  std::string software_version, git_commit, created_utc;
  // Schema 8: where the hand and object came from (the sidecar's absolute path or a bundled
  // name; the object spec, files absolute), so that verify, view and plan find them.
  // Empty in older maps.
  std::string hand_source, object_source;
  double compute_seconds = 0.0;
  std::int64_t evaluated_poses = 0;  // potential poses not culled; -1 when the file does not say
  // The hand's approach axis (palm towards fingertips) in its palm frame P: a_hand of
  // eq. 4.9 is R_OP times it. Unset in files written before it was stored.
  std::optional<std::array<double, 3>> approach_axis_P;
};

// /object: the object as the server and viewers need it, without the geometry libraries.
struct ObjectGeometry {
  std::vector<float> vertices;            // [V, 3], object frame
  std::vector<std::uint32_t> triangles;   // [T, 3]
  std::int64_t decimated_from = 0;        // triangles of the analysed mesh when decimated for display; 0: not
  std::array<double, 3> bbox_min{0.0, 0.0, 0.0}, bbox_max{0.0, 0.0, 0.0};
  // Inscribed cylinder along the map's gravity (eq. 4.8), from the full mesh and shell.
  GravityCylinder cylinder;
};

// /hand (schema 5): what the server needs of the hand without the hands library: the
// kinematic tree (core HandTree in columns; links parents first), the joint torque
// limits and fingertip spheres, and the grasp parameters max_weight was computed with
// (Alg. 6), so that it can be recomputed for another gravity.
struct HandGeometry {
  std::vector<std::string> link_names;        // [L]
  std::vector<std::int32_t> link_parent;      // [L]; -1 for link 0 (the root) only
  std::vector<double> joint_origin;           // [L, 7]: x y z qw qx qy qz of the joint frame in the parent link
  std::vector<double> joint_axis;             // [L, 3], unit
  std::vector<std::int32_t> joint_kind;       // [L]: 0 fixed, 1 revolute, 2 prismatic
  std::vector<std::int32_t> joint_dof;        // [L]: column of q_goal moving it, -1 for fixed joints
  std::vector<double> joint_coeff, joint_offset;  // [L]: value = coeff q[dof] + offset (mimic couplings)
  std::int32_t palm_link = 0;                 // frame P
  std::vector<double> dof_lower, dof_upper;   // [Q] position limits
  std::vector<double> dof_effort;             // [Q] torque (Nm) or force (N) limit
  std::vector<double> q_open;                 // [Q] the open configuration
  std::vector<std::int32_t> tip_link;         // [F] fingertip link
  std::vector<double> tip_center;             // [F, 3] fingertip sphere centre in the tip link frame
  std::vector<double> tip_radius;             // [F]
  std::vector<std::uint16_t> finger_dofs;     // [F, Q]: 1 when dof q moves finger f
  // Schema 7 (older maps: every finger icr, the one preshape "open" = q_open): how each
  // finger grasps (0 icr: aims its fingertip; 1 close: closes until contact), and the
  // preshapes closing fingers start from.
  std::vector<std::int32_t> finger_method;    // [F]
  std::vector<std::string> preshape_names;    // [S]
  std::vector<double> preshape_q;             // [S, Q]
  // Conservative sphere cover of every link's collision geometry (hands/sphere_cover.h):
  // the spheres of a link contain its shapes; none reaches more than cover_overshoot
  // beyond them. Radii are rounded up on write so that the f32 centres stay conservative.
  std::vector<std::int32_t> sphere_link;      // [S] link index
  std::vector<float> sphere_center;           // [S, 3] link frame
  std::vector<float> sphere_radius;           // [S]
  double cover_overshoot = 0.0;               // m
  // The grasp and ray-shooting parameters of max_weight.
  std::string contact_model = "point";
  double torsion_coefficient = 0.005, torque_scale = 1.0;
  std::int32_t ray_rings = 3, ray_max_iterations = 1000;
  double ray_tolerance = 1e-6, ray_max_normal_force = 1000.0;
  std::size_t num_links() const { return link_names.size(); }
};

using graspmap::MapStats;  // core/map_stats.h; /stats and each shard chunk's row

// One computed chunk of a sharded build: voxels [first_voxel, last_voxel).
struct ShardChunk {
  std::int64_t first_voxel = 0, last_voxel = 0;
  MapStats stats;
  std::int64_t evaluated = 0;
  double seconds = 0.0;
};

// A shard (`graspmap build --shard I/N`) holds the poses of its chunks only; its /voxels
// index and /stats cover those poses. `graspmap merge` joins all N into the whole map.
struct ShardInfo {
  int index = 0, count = 1;
  std::string job_fingerprint;  // every input of the job (jobs/ runner); equal in all shards
  std::int64_t chunk_voxels = 0;
  std::vector<ShardChunk> chunks;  // sorted by first_voxel
};

struct MapData {
  int schema_version = kSchemaVersion;
  MapAttributes attrs;
  // /grid: n, p_min (lower corner of voxel 0, object frame), resolution.
  std::array<std::int32_t, 3> n{1, 1, 1};
  std::array<double, 3> p_min{0.0, 0.0, 0.0};
  double resolution = 0.0;
  std::vector<float> orientations;  // [O, 4] qw qx qy qz of R_OP
  int num_fingers = 0, num_joints = 0;
  // /poses, P rows sorted by (voxel, orientation, preshape).
  std::vector<std::uint32_t> voxel;
  std::vector<std::uint16_t> orientation;
  std::vector<float> epsilon;
  std::vector<std::uint16_t> region_size;  // [P, F]
  std::vector<float> q_goal;               // [P, Q]
  std::vector<float> contact_p, contact_n;  // [P, F, 3]
  std::vector<float> max_weight;
  // [P] when attrs.friction_safety > 0, else empty (maps before schema 6): Alg. 6 at
  // mu / friction_safety, the weight the map promises as liftable (pipeline
  // PlannerParams::friction_safety).
  std::vector<float> safe_weight;
  std::vector<std::uint16_t> finger_mask;
  // Schema 7 (filled on read of older maps: preshape 0, the tip link, no further contacts):
  // the preshape of each pose (an index into hand->preshape_names), the /hand link each
  // grasp finger's contact is on (-1 outside the grasp, and in maps without /hand), and
  // the closing fingers' further contacts (NaN and -1 where unused).
  std::vector<std::uint8_t> preshape;       // [P]
  std::vector<std::int16_t> contact_link;   // [P, F]
  std::vector<float> patch_p, patch_n;      // [P, F, kPatchContacts, 3]
  std::vector<std::int16_t> patch_link;     // [P, F, kPatchContacts]
  // Coupled jaws that centre the object: the palm's move from the pose to the grasp
  // (object frame; the grasp's contacts and q_goal are at the moved palm). Zero otherwise.
  std::vector<float> palm_offset;           // [P, 3]
  // /voxels.
  std::vector<std::uint16_t> valid_count;   // [n0, n1, n2]
  std::vector<std::uint32_t> first_pose;    // n_c + 1
  std::vector<std::int32_t> nearest_valid;  // n_c
  MapStats stats;
  std::optional<ObjectGeometry> object;  // /object: unset in files written before it was stored
  std::optional<HandGeometry> hand;      // /hand: unset in files before schema 5
  std::optional<ShardInfo> shard;  // /shard: set in shard files only

  std::int64_t num_voxels() const { return static_cast<std::int64_t>(n[0]) * n[1] * n[2]; }
  VoxelGrid grid() const {  // /grid as the one voxel rule (core/voxel_grid.h)
    return {Eigen::Vector3i(n[0], n[1], n[2]), Eigen::Vector3d(p_min[0], p_min[1], p_min[2]), resolution};
  }
  std::size_t num_poses() const { return voxel.size(); }
  std::size_t num_orientations() const { return orientations.size() / 4; }
  std::size_t num_preshapes() const { return hand && !hand->preshape_names.empty() ? hand->preshape_names.size() : 1; }
  bool has_safe_weight() const { return attrs.friction_safety > 0.0; }
  // The weight the map promises for row: safe_weight, or max_weight in older maps.
  float liftable_weight(std::size_t row) const { return has_safe_weight() ? safe_weight[row] : max_weight[row]; }
  // Bytes of the pose and voxel arrays (what the file holds, uncompressed).
  std::size_t data_bytes() const;
};

enum class Compression {
  kAuto,     // blosc-zstd when the HDF5 filter plugin is available, else deflate
  kDeflate,  // shuffle + deflate
  kBlosc,    // blosc with zstd (fails when the plugin is missing)
};

// "auto", "deflate" or "blosc"; empty for anything else (callers name the field).
std::optional<Compression> ParseCompression(const std::string& name);

struct WriteOptions {
  Compression compression = Compression::kAuto;
  int level = 9;                  // deflate 1..9 / blosc-zstd clevel (maps are small: favour size)
  std::size_t chunk_rows = 1 << 16;  // pose rows per chunk
};

// Checks that the arrays fit together (sizes, sorted poses, CSR); throws Error naming
// the field and values. WriteMap calls it.
void CheckConsistent(const MapData& map, const std::string& where);

// Fills the schema-7 columns that a map assembled without closing fingers lacks, as
// ReadMap does for older files: preshape 0, each grasp finger's contact on its tip link
// (-1 without /hand), no further contacts, and in /hand every finger icr with the one
// preshape "open" = q_open. Columns already filled are kept.
void FillSingleContactColumns(MapData& map);

// q_goal as stored: rounded to a multiple of 2^-16 rad (see WriteMap).
float RoundJoint(float q);

// Writes to a temporary file beside `path` and renames it over `path`, so that a crash
// never leaves a partial file under the final name. Chunked, fletcher32-checksummed;
// q_goal is stored rounded (RoundJoint).
// Returns the compression used.
Compression WriteMap(const MapData& map, const std::filesystem::path& path, const WriteOptions& options = {});

struct ReadOptions {
  bool allow_shard = false;  // a shard is not a whole map: refused unless asked for
  // Memory the arrays may take, checked against the shapes the file claims before any
  // allocation (a crafted extent of 2^32 poses is refused, not attempted).
  std::size_t max_bytes = std::size_t{16} << 30;
};

// Opens, checks the schema name and version and every dataset's shape, and reads all.
// Throws Error naming the file, the HDF5 path and the value for anything wrong.
MapData ReadMap(const std::filesystem::path& path, const ReadOptions& options = {});

// Bitwise differences of the grid, orientations, /poses, /voxels, /stats and the
// identity and parameter attributes (not provenance: time, build, compute seconds); one
// line per differing field, empty when the maps are the same.
std::vector<std::string> DiffMaps(const MapData& a, const MapData& b);

// Whether the blosc filter (id 32001) can be used by this HDF5 library.
bool BloscAvailable();

}  // namespace graspmap::store
