// The batch runner: chunks, checkpoints, the map file.
#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <optional>

#include <fmt/format.h>

#include "graspmap/core/atomic_file.h"
#include "graspmap/core/error.h"
#include "graspmap/core/hash.h"
#include "graspmap/core/paths.h"
#include "graspmap/hands/kinematics.h"
#include "graspmap/hands/sphere_cover.h"
#include "graspmap/jobs/job.h"
#include "runner_internal.h"

namespace graspmap::jobs {
namespace {

using Clock = std::chrono::steady_clock;

constexpr std::uint32_t kCheckpointMagic = 0x4b434d47;  // "GMCK"
constexpr std::uint32_t kCheckpointVersion = 5;  // 3: goal_collision count; 4: safe_weight; 5: preshapes, links, patches
static_assert(pipeline::kMapPatchContacts == store::kPatchContacts, "the map and the store keep as many further contacts");

// Every input that can change a pose's result, so that checkpoints of another job, other
// parameters or another build are never mixed in.
std::string Fingerprint(const JobSpec& job, const hands::HandModel& hand, const hands::HandWorkspace& ws,
                        const objects::ObjectModel& object, const pipeline::MapComputation& computation, int chunk_voxels) {
  Hasher h;
  h.Update(hand.content_hash());
  h.Update(ws.hand_hash);
  h.UpdateValue(ws.params.resolution);
  h.UpdateValue(ws.params.max_poses_per_voxel);
  h.UpdateValue(ws.params.pose_merge_angle_deg);
  h.UpdateValue(ws.params.fixed_samples);
  h.Update(ws.digest);  // the workspace's content (sampling, refinement and storage rules)
  h.Update(object.content_hash());
  const auto& m = job.map;
  h.UpdateValue(m.resolution);
  h.UpdateValue(m.k_z);
  h.UpdateValue(m.k_xy);
  h.UpdateValue(computation.l_hand());
  h.UpdateValue(m.seed);
  const auto& p = m.planner;
  h.UpdateValue(p.grasp.mu);
  h.UpdateValue(p.grasp.cone_edges);
  h.UpdateValue(static_cast<int>(p.grasp.contact_model));
  h.UpdateValue(p.grasp.torsion_coefficient);
  h.UpdateValue(p.grasp.torque_scale);
  h.UpdateValue(p.icr.alpha);
  h.UpdateValue(static_cast<int>(p.icr.inclusion));
  h.UpdateValue(static_cast<int>(p.icr.growth));
  h.UpdateValue(p.ray.rings);
  h.UpdateValue(p.ray.tolerance);
  h.UpdateValue(p.ray.max_iterations);
  h.UpdateValue(p.ray.max_normal_force);
  h.UpdateValue(p.max_tries);
  h.UpdateValue(p.check_goal_collision);
  h.UpdateValue(p.goal_collision.tolerance);
  h.UpdateValue(p.goal_collision.closing_step);
  h.UpdateValue(p.goal_collision.trim_size);
  h.Update(p.gravity_O.data(), sizeof(double) * 3);
  h.UpdateValue(p.ik_tolerance);
  h.UpdateValue(p.ik_iterations);
  h.UpdateValue(p.ik_damping);
  h.UpdateValue(p.fingers);
  h.UpdateValue(p.friction_safety);
  const auto& c = p.closing;  // a hand without closing fingers does not use them, but one fingerprint rule is simpler
  h.UpdateValue(c.stop_distance);
  h.UpdateValue(c.patch_distance);
  h.UpdateValue(c.patch_angle_deg);
  h.UpdateValue(c.patch_separation);
  h.UpdateValue(c.max_contacts);
  h.UpdateValue(c.max_steps);
  h.UpdateValue(c.sample_spacing);
  h.UpdateValue(c.field_resolution);
  h.UpdateValue(c.field_margin);
  h.UpdateValue(c.swept_resolution);
  h.UpdateValue(c.swept_times);
  h.UpdateValue(p.preshape);
  h.UpdateValue(chunk_voxels);
  h.Update(Version());
  h.Update(GitCommit());
  return h.HexDigest();
}

}  // namespace

namespace detail {

constexpr std::size_t kPatch = pipeline::kMapPatchContacts;

std::string SerializeChunk(const PreparedJob& pj, const pipeline::MapChunk& c) {
  const int F = pj.F, Q = pj.Q;
  std::string buf;
  auto put = [&](const void* p, std::size_t n) { buf.append(static_cast<const char*>(p), n); };
  auto put_value = [&](const auto& v) { put(&v, sizeof(v)); };
  put_value(kCheckpointMagic);
  put_value(kCheckpointVersion);
  put(pj.fingerprint.data(), 32);
  put_value(c.first_voxel);
  put_value(c.last_voxel);
  for (const auto v : {c.stats.potential, c.stats.collision, c.stats.unreachable, c.stats.one_finger, c.stats.no_fc,
                       c.stats.valid, c.stats.goal_collision})
    put_value(v);
  put_value(c.evaluated);
  put_value(c.seconds);
  const std::uint64_t P = c.poses.size();
  put_value(P);
  put_value(F);
  put_value(Q);
  for (const auto& p : c.poses) {
    put_value(p.voxel);
    put_value(p.orientation);
    put_value(p.epsilon);
    put_value(p.max_weight);
    put_value(p.safe_weight);
    put_value(p.finger_mask);
    put(p.region_size.data(), sizeof(std::uint16_t) * static_cast<std::size_t>(F));
    put(p.q_goal.data(), sizeof(float) * static_cast<std::size_t>(Q));
    put(p.contact_p.data(), sizeof(float) * 3 * static_cast<std::size_t>(F));
    put(p.contact_n.data(), sizeof(float) * 3 * static_cast<std::size_t>(F));
    put_value(p.preshape);
    put(p.contact_link.data(), sizeof(std::int16_t) * static_cast<std::size_t>(F));
    put(p.patch_p.data(), sizeof(float) * 3 * kPatch * static_cast<std::size_t>(F));
    put(p.patch_n.data(), sizeof(float) * 3 * kPatch * static_cast<std::size_t>(F));
    put(p.patch_link.data(), sizeof(std::int16_t) * kPatch * static_cast<std::size_t>(F));
    put(p.palm_offset.data(), sizeof(float) * 3);
  }
  Hasher h;
  h.Update(buf.data(), buf.size());
  buf += h.HexDigest();
  return buf;
}

std::optional<pipeline::MapChunk> ParseChunk(const PreparedJob& pj, std::string_view buf) {
  const int F = pj.F, Q = pj.Q;
  if (buf.size() < 32 + 8) return std::nullopt;
  Hasher h;
  h.Update(buf.data(), buf.size() - 32);
  if (h.HexDigest() != buf.substr(buf.size() - 32)) return std::nullopt;
  std::size_t at = 0;
  bool ok = true;
  auto get = [&](void* p, std::size_t n) {
    if (at + n > buf.size() - 32) {
      ok = false;
      return;
    }
    std::memcpy(p, buf.data() + at, n);
    at += n;
  };
  auto get_value = [&](auto& v) { get(&v, sizeof(v)); };
  std::uint32_t magic = 0, version = 0;
  get_value(magic);
  get_value(version);
  std::string fp(32, '\0');
  get(fp.data(), 32);
  if (!ok || magic != kCheckpointMagic || version != kCheckpointVersion || fp != pj.fingerprint.substr(0, 32))
    return std::nullopt;
  pipeline::MapChunk c;
  get_value(c.first_voxel);
  get_value(c.last_voxel);
  for (auto* v : {&c.stats.potential, &c.stats.collision, &c.stats.unreachable, &c.stats.one_finger, &c.stats.no_fc,
                  &c.stats.valid, &c.stats.goal_collision})
    get_value(*v);
  get_value(c.evaluated);
  get_value(c.seconds);
  std::uint64_t P = 0;
  int f = 0, q = 0;
  get_value(P);
  get_value(f);
  get_value(q);
  if (!ok || f != F || q != Q || P > buf.size()) return std::nullopt;
  c.poses.resize(P);
  for (auto& p : c.poses) {
    get_value(p.voxel);
    get_value(p.orientation);
    get_value(p.epsilon);
    get_value(p.max_weight);
    get_value(p.safe_weight);
    get_value(p.finger_mask);
    p.region_size.resize(static_cast<std::size_t>(F));
    p.q_goal.resize(static_cast<std::size_t>(Q));
    p.contact_p.resize(static_cast<std::size_t>(F));
    p.contact_n.resize(static_cast<std::size_t>(F));
    get(p.region_size.data(), sizeof(std::uint16_t) * static_cast<std::size_t>(F));
    get(p.q_goal.data(), sizeof(float) * static_cast<std::size_t>(Q));
    get(p.contact_p.data(), sizeof(float) * 3 * static_cast<std::size_t>(F));
    get(p.contact_n.data(), sizeof(float) * 3 * static_cast<std::size_t>(F));
    get_value(p.preshape);
    p.contact_link.resize(static_cast<std::size_t>(F));
    p.patch_p.resize(kPatch * static_cast<std::size_t>(F));
    p.patch_n.resize(kPatch * static_cast<std::size_t>(F));
    p.patch_link.resize(kPatch * static_cast<std::size_t>(F));
    get(p.contact_link.data(), sizeof(std::int16_t) * static_cast<std::size_t>(F));
    get(p.patch_p.data(), sizeof(float) * 3 * kPatch * static_cast<std::size_t>(F));
    get(p.patch_n.data(), sizeof(float) * 3 * kPatch * static_cast<std::size_t>(F));
    get(p.patch_link.data(), sizeof(std::int16_t) * kPatch * static_cast<std::size_t>(F));
    get(p.palm_offset.data(), sizeof(float) * 3);
  }
  if (!ok || at != buf.size() - 32) return std::nullopt;
  c.complete = true;
  return c;
}

std::filesystem::path ChunkPath(const PreparedJob& p, std::int64_t c) {
  return p.checkpoint_dir / fmt::format("chunk-{:06d}.bin", c);
}

void SaveChunk(const PreparedJob& p, std::int64_t c, const std::string& buf) {
  WriteFileAtomically(ChunkPath(p, c), buf);
}

}  // namespace detail

namespace {


}  // namespace

std::string HandSha256(const hands::HandModel& hand) {
  std::vector<std::pair<std::string, std::filesystem::path>> files;
  files.emplace_back(hand.sidecar_path().filename().string(), hand.sidecar_path());
  files.emplace_back(hand.urdf_path().filename().string(), hand.urdf_path());
  std::vector<std::filesystem::path> meshes;
  for (const auto& l : hand.links())
    for (const auto& s : l.collisions)
      if (!s.mesh_path.empty()) meshes.push_back(s.mesh_path);
  std::sort(meshes.begin(), meshes.end());
  meshes.erase(std::unique(meshes.begin(), meshes.end()), meshes.end());
  const auto root = hand.sidecar_path().parent_path();
  for (const auto& m : meshes) files.emplace_back(std::filesystem::relative(m, root).string(), m);
  return Sha256FilesHex(files);
}

std::string ObjectSha256(const objects::ObjectModel& object, const std::string& spec) {
  if (!object.source_path().empty()) return Sha256FileHex(object.source_path());
  Sha256 h;  // a primitive: its spec (sizes are in it or defaults of this version)
  h.Update("primitive:" + spec);
  return h.HexDigest();
}

// /hand (schema 5): the kinematic tree, torque limits and fingertips, and the parameters
// max_weight was computed with, for the server's Alg. 6 under another gravity.
store::HandGeometry ToHandGeometry(const hands::HandModel& hand, const pipeline::PlannerParams& p) {
  store::HandGeometry h;
  std::vector<int> index;
  const HandTree tree = hands::KinematicTree(hand, &index);
  for (const auto& l : tree.links) {
    h.link_names.push_back(l.name);
    h.link_parent.push_back(l.parent);
    const Eigen::Quaterniond q(l.X_PJ.linear());
    const Eigen::Vector3d t = l.X_PJ.translation();
    h.joint_origin.insert(h.joint_origin.end(), {t.x(), t.y(), t.z(), q.w(), q.x(), q.y(), q.z()});
    h.joint_axis.insert(h.joint_axis.end(), {l.axis_J.x(), l.axis_J.y(), l.axis_J.z()});
    h.joint_kind.push_back(static_cast<std::int32_t>(l.kind));
    h.joint_dof.push_back(l.dof);
    h.joint_coeff.push_back(l.coeff);
    h.joint_offset.push_back(l.offset);
  }
  h.palm_link = tree.palm;
  const Eigen::VectorXd lo = hand.q_lower(), hi = hand.q_upper();
  for (int k = 0; k < hand.num_dofs(); ++k) {
    h.dof_lower.push_back(lo[k]);
    h.dof_upper.push_back(hi[k]);
    h.dof_effort.push_back(hand.joints()[static_cast<std::size_t>(hand.dof_joints()[static_cast<std::size_t>(k)])].effort);
    h.q_open.push_back(hand.q_open()[k]);
  }
  for (const auto& f : hand.fingers()) {
    h.tip_link.push_back(index[static_cast<std::size_t>(f.tip_link)]);
    h.tip_center.insert(h.tip_center.end(), {f.p_LC.x(), f.p_LC.y(), f.p_LC.z()});
    h.tip_radius.push_back(f.radius);
    std::vector<std::uint16_t> mask(static_cast<std::size_t>(hand.num_dofs()), 0);
    for (const int k : f.dofs) mask[static_cast<std::size_t>(k)] = 1;
    h.finger_dofs.insert(h.finger_dofs.end(), mask.begin(), mask.end());
    h.finger_method.push_back(f.method == hands::GraspMethod::kClose ? 1 : 0);
  }
  for (const auto& preshape : hand.preshapes()) {
    h.preshape_names.push_back(preshape.name);
    h.preshape_q.insert(h.preshape_q.end(), preshape.q.data(), preshape.q.data() + preshape.q.size());
  }
  // The sphere cover for scene queries. Radii go up by 1 um before rounding to f32, more
  // than the rounding of any centre within 10 m of its link (2^-24 relative).
  constexpr double kCoverOvershoot = 0.003;  // m (issue 21's target)
  constexpr double kCoverSlack = 1e-6;
  const auto covers = hands::CoverHand(hand, hands::SphereCoverParams{kCoverOvershoot});
  h.cover_overshoot = kCoverOvershoot + kCoverSlack;
  for (std::size_t l = 0; l < covers.size(); ++l)
    for (const auto& sphere : covers[l]) {
      h.sphere_link.push_back(index[l]);
      h.sphere_center.insert(h.sphere_center.end(), {static_cast<float>(sphere.c_L.x()), static_cast<float>(sphere.c_L.y()),
                                                     static_cast<float>(sphere.c_L.z())});
      h.sphere_radius.push_back(static_cast<float>(sphere.radius + kCoverSlack));
    }
  h.contact_model = std::string(pipeline::ContactModelName(p.grasp.contact_model));
  h.torsion_coefficient = p.grasp.torsion_coefficient;
  h.torque_scale = p.grasp.torque_scale;
  h.ray_rings = p.ray.rings;
  h.ray_max_iterations = p.ray.max_iterations;
  h.ray_tolerance = p.ray.tolerance;
  h.ray_max_normal_force = p.ray.max_normal_force;
  return h;
}

store::MapData ToMapData(const pipeline::GraspMap& map, const hands::HandModel& hand, const objects::ObjectModel& object,
                         const JobSpec& job, const std::string& hand_sha256, const std::string& object_sha256) {
  store::MapData d;
  auto& a = d.attrs;
  a.hand_name = hand.name();
  a.hand_sha256 = hand_sha256;
  a.object_name = object.name();
  a.object_sha256 = object_sha256;
  // Provenance (schema 8): a bundled hand by its name (the data directory moves between
  // installs), any other by its sidecar's absolute path; an object file absolute, a
  // generated or YCB object by its spec.
  {
    std::error_code ec;
    a.hand_source = hands::IsBundledHandName(job.hand) ? job.hand : std::filesystem::absolute(hand.sidecar_path(), ec).lexically_normal().string();
    a.object_source = std::filesystem::is_regular_file(job.object, ec)
                          ? std::filesystem::absolute(job.object, ec).lexically_normal().string()
                          : job.object;
  }
  for (const auto& f : hand.fingers()) a.finger_names.push_back(f.name);
  for (int dof = 0; dof < hand.num_dofs(); ++dof)
    a.joint_names.push_back(hand.joints()[static_cast<std::size_t>(hand.dof_joints()[static_cast<std::size_t>(dof)])].name);
  const auto& p = job.map.planner;
  a.mu = p.grasp.mu;
  a.alpha = p.icr.alpha;
  a.contact_tolerance = p.check_goal_collision ? p.goal_collision.tolerance : -1.0;
  a.inclusion = std::string(pipeline::InclusionTestName(p.icr.inclusion));
  a.cone_edges = p.grasp.cone_edges;
  a.friction_safety = p.friction_safety;
  a.resolution = job.map.resolution;
  a.k_z = map.k_z;
  a.k_xy = map.k_xy;
  a.max_tries = p.max_tries;
  a.seed = job.map.seed;
  a.l_hand = map.l_hand;
  a.object_mass = object.mass().mass;
  const Eigen::Vector3d g = p.gravity_O.normalized();
  a.gravity_O = {g.x(), g.y(), g.z()};
  a.com_O = {object.mass().com_O.x(), object.mass().com_O.y(), object.mass().com_O.z()};
  a.software_version = Version();
  a.git_commit = GitCommit();
  a.created_utc = detail::UtcNow();
  a.compute_seconds = map.compute_seconds;
  a.evaluated_poses = map.evaluated;
  const Eigen::Vector3d axis = hand.approach_axis_P().normalized();
  a.approach_axis_P = std::array<double, 3>{axis.x(), axis.y(), axis.z()};
  // The object for the server (eq. 4.8 for other gravity directions) and viewers: a mesh
  // of at most kDisplayTriangles, and the inscribed cylinder of the full model.
  constexpr int kDisplayTriangles = 4000;
  store::ObjectGeometry og;
  const TriangleMesh mesh = objects::DisplayMesh(object, kDisplayTriangles);
  og.decimated_from = mesh.triangles.size() < object.mesh().triangles.size()
                          ? static_cast<std::int64_t>(object.mesh().triangles.size())
                          : 0;
  for (const auto& v : mesh.vertices) og.vertices.insert(og.vertices.end(), {float(v.x()), float(v.y()), float(v.z())});
  for (const auto& t : mesh.triangles)
    og.triangles.insert(og.triangles.end(), {std::uint32_t(t[0]), std::uint32_t(t[1]), std::uint32_t(t[2])});
  const auto& box = object.bbox_O();
  og.bbox_min = {box.min().x(), box.min().y(), box.min().z()};
  og.bbox_max = {box.max().x(), box.max().y(), box.max().z()};
  og.cylinder = object.inscribed_cylinder();
  d.object = std::move(og);
  d.hand = ToHandGeometry(hand, p);
  d.n = {map.grid.n.x(), map.grid.n.y(), map.grid.n.z()};
  d.p_min = {map.grid.p_min.x(), map.grid.p_min.y(), map.grid.p_min.z()};
  d.resolution = map.grid.resolution;
  for (const auto& q : map.orientations) {
    d.orientations.push_back(q.w());
    d.orientations.push_back(q.x());
    d.orientations.push_back(q.y());
    d.orientations.push_back(q.z());
  }
  d.num_fingers = map.num_fingers;
  d.num_joints = map.num_joints;
  const std::size_t P = map.poses.size();
  d.voxel.reserve(P);
  std::vector<int> tree_index;
  hands::KinematicTree(hand, &tree_index);
  auto tree_link = [&](std::int16_t l) { return static_cast<std::int16_t>(l < 0 ? -1 : tree_index[static_cast<std::size_t>(l)]); };
  for (const auto& mp : map.poses) {
    d.preshape.push_back(mp.preshape);
    for (const auto l : mp.contact_link) d.contact_link.push_back(tree_link(l));
    for (const auto& c : mp.patch_p) d.patch_p.insert(d.patch_p.end(), c.begin(), c.end());
    for (const auto& c : mp.patch_n) d.patch_n.insert(d.patch_n.end(), c.begin(), c.end());
    for (const auto l : mp.patch_link) d.patch_link.push_back(tree_link(l));
    d.palm_offset.insert(d.palm_offset.end(), mp.palm_offset.begin(), mp.palm_offset.end());
    d.voxel.push_back(mp.voxel);
    d.orientation.push_back(mp.orientation);
    d.epsilon.push_back(mp.epsilon);
    d.region_size.insert(d.region_size.end(), mp.region_size.begin(), mp.region_size.end());
    d.q_goal.insert(d.q_goal.end(), mp.q_goal.begin(), mp.q_goal.end());
    for (const auto& c : mp.contact_p) d.contact_p.insert(d.contact_p.end(), c.begin(), c.end());
    for (const auto& c : mp.contact_n) d.contact_n.insert(d.contact_n.end(), c.begin(), c.end());
    d.max_weight.push_back(mp.max_weight);
    d.safe_weight.push_back(mp.safe_weight);
    d.finger_mask.push_back(mp.finger_mask);
  }
  d.valid_count = map.valid_count;
  d.first_pose = map.first_pose;
  d.nearest_valid = map.nearest_valid;
  d.stats = map.stats;
  return d;
}

std::filesystem::path ShardOutput(const std::filesystem::path& output, int index, int count) {
  std::filesystem::path p = output;
  p.replace_filename(fmt::format("{}.shard-{}-of-{}{}", output.stem().string(), index, count, output.extension().string()));
  return p;
}

namespace detail {

std::string UtcNow() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char s[32];
  std::strftime(s, sizeof(s), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return s;
}

// Issue 22 item 7: a job too large for any run is refused before anything is scanned or
// allocated, naming the estimate (8.5e13 potential poses once spent 10 minutes in the
// checkpoint scan at 4.3 GB without a word).
constexpr std::int64_t kMaxChunks = 1'000'000;
// Bytes per grid voxel the assembly and the writer hold at once (valid_count, first_pose,
// nearest_valid and the distance transform's per-voxel arrays, in both the map and the
// file data), rounded up.
constexpr double kBytesPerVoxel = 48.0;

void CheckJobSize(const PreparedJob& p) {
  const std::string where = p.job.file.empty() ? std::string("the job") : p.job.file.string();
  const double potential = static_cast<double>(p.num_voxels) * p.num_orientations;
  Require(p.num_chunks <= kMaxChunks,
          "{}: {} chunks of {} voxels ({} voxels x {} orientations = {:.3g} potential poses at resolution {} m); need at "
          "most {}: raise [run] chunk_voxels or coarsen [map] resolution",
          where, p.num_chunks, p.chunk_voxels, p.num_voxels, p.num_orientations, potential, p.job.map.resolution, kMaxChunks);
  const double need = kBytesPerVoxel * static_cast<double>(p.num_voxels);
  const double have = static_cast<double>(::sysconf(_SC_PHYS_PAGES)) * static_cast<double>(::sysconf(_SC_PAGE_SIZE));
  Require(have <= 0.0 || need <= 0.8 * have,
          "{}: the map grid of {} voxels (resolution {} m) needs about {:.1f} GB for its voxel arrays alone, more than 80 % "
          "of this machine's {:.1f} GB; coarsen [map] resolution",
          where, p.num_voxels, p.job.map.resolution, need / 1e9, have / 1e9);
}

std::unique_ptr<PreparedJob> Prepare(const JobSpec& job, const RunOptions& options, bool create_dirs) {
  Require(options.shard_count >= 1 && options.shard_index >= 0 && options.shard_index < options.shard_count,
          "shard {}/{}: need 0 <= I < N", options.shard_index, options.shard_count);
  auto hand = hands::LoadHand(hands::ResolveHandPath(job.hand));
  objects::ObjectParams op = job.object_params;
  op.gravity_O = job.map.planner.gravity_O;
  objects::ObjectSource source = objects::ParseObjectSpec(job.object);
  if (!job.object_name.empty()) source.name = job.object_name;
  auto object = objects::LoadObject(source, op);
  const auto cache = options.cache_dir.empty() ? CacheDir() : options.cache_dir;
  if (options.note && !std::filesystem::exists(hands::WorkspaceCachePath(hand, job.workspace, cache)))
    options.note(fmt::format("building the finger workspaces of {} at {} mm (not in the cache yet; once per hand and "
                             "parameters, 10-60 s)", hand.name(), job.workspace.resolution * 1e3));
  auto ws = hands::LoadOrBuildWorkspace(hand, job.workspace, cache).workspace;
  for (const auto& warning : hand.warnings()) std::fprintf(stderr, "graspmap: warning: %s\n", warning.c_str());
  for (const auto& warning : hands::ConvergenceWarnings(hand, ws)) std::fprintf(stderr, "graspmap: warning: %s\n", warning.c_str());
  auto p = std::make_unique<PreparedJob>(job, std::move(hand), std::move(object), std::move(ws));
  p->computation = std::make_unique<pipeline::MapComputation>(p->hand, p->workspace, p->object, job.map);
  p->num_voxels = p->computation->grid().num_voxels();
  p->num_orientations = p->computation->num_orientations();
  p->chunk_voxels = job.chunk_voxels > 0 ? job.chunk_voxels : std::max(1, 200000 / p->num_orientations);
  p->num_chunks = (p->num_voxels + p->chunk_voxels - 1) / p->chunk_voxels;
  CheckJobSize(*p);
  p->F = static_cast<int>(p->hand.fingers().size());
  p->Q = static_cast<int>(p->hand.q_open().size());
  p->fingerprint = Fingerprint(job, p->hand, p->workspace, p->object, *p->computation, p->chunk_voxels);
  const auto base = options.output.empty() ? job.output : options.output;
  p->output = options.shard_count > 1 && options.output.empty()
                  ? ShardOutput(job.output, options.shard_index, options.shard_count)
                  : base;
  p->checkpoint_root = p->output.string() + ".checkpoint";
  // Checkpoints of this job live in a subdirectory named by its fingerprint; another
  // job writing the same output never sees them.
  p->checkpoint_dir = p->checkpoint_root / p->fingerprint.substr(0, 16);
  if (create_dirs) {
    std::error_code ec;
    const auto out_dir = p->output.has_parent_path() ? p->output.parent_path() : std::filesystem::path(".");
    Require(std::filesystem::is_directory(out_dir, ec), "{}: output directory {} does not exist", p->output.string(),
            out_dir.string());
    std::filesystem::create_directories(p->checkpoint_dir, ec);
    Require(!ec, "{}: cannot create the checkpoint directory: {}", p->checkpoint_dir.string(), ec.message());
    p->lock = CheckpointLock(p->checkpoint_root / "lock", p->output);
    // With the lock held no other build writes here: temporaries are a killed build's.
    auto remove_stale = [](const std::filesystem::path& dir, auto&& stale) {
      std::error_code dir_ec;
      for (const auto& e : std::filesystem::directory_iterator(dir, dir_ec))
        if (e.is_regular_file(dir_ec) && stale(e.path())) std::filesystem::remove(e.path(), dir_ec);
    };
    remove_stale(p->checkpoint_dir, [&](const std::filesystem::path& f) {
      const std::string name = f.filename().string();
      return name.find(".bin.tmp-") != std::string::npos;  // ours (.chunk-N.bin.tmp-X) and older (chunk-N.bin.tmp-PID)
    });
    remove_stale(out_dir, [&](const std::filesystem::path& f) { return IsTempFileOf(f, p->output); });
  }
  return p;
}

CheckpointLock::CheckpointLock(const std::filesystem::path& file, const std::filesystem::path& output) {
  fd_ = ::open(file.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0644);
  Require(fd_ >= 0, "{}: cannot open the checkpoint lock {}: {}", output.string(), file.string(), std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    char pid[32] = {};
    const ssize_t n = ::pread(fd_, pid, sizeof(pid) - 1, 0);
    std::string owner = n > 0 ? std::string(pid, static_cast<std::size_t>(n)) : std::string("unknown");
    while (!owner.empty() && (owner.back() == '\n' || owner.back() == ' ')) owner.pop_back();
    ::close(fd_);
    fd_ = -1;
    Fail("{}: another graspmap build (PID {}) is building this map now (lock {}); wait for it to finish or stop it",
         output.string(), owner, file.string());
  }
  const std::string me = fmt::format("{}\n", static_cast<long>(::getpid()));
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, me.data(), me.size(), 0) != static_cast<ssize_t>(me.size())) {
    // (The lock holds without the PID; only the other build's message loses it.)
  }
}

CheckpointLock::~CheckpointLock() {
  if (fd_ >= 0) ::close(fd_);  // releases the flock
}

CheckpointLock& CheckpointLock::operator=(CheckpointLock&& o) noexcept {
  if (this != &o) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = o.fd_;
    o.fd_ = -1;
  }
  return *this;
}

std::vector<std::int64_t> RunChunks(const PreparedJob& p, const RunOptions& options) {
  std::vector<std::int64_t> chunks;
  for (std::int64_t c = options.shard_index; c < p.num_chunks; c += options.shard_count) chunks.push_back(c);
  return chunks;
}

CheckpointScan ScanCheckpoints(const PreparedJob& p, const std::vector<std::int64_t>& chunks) {
  CheckpointScan scan;
  for (const auto c : chunks) {
    std::optional<pipeline::MapChunk> chunk;
    if (std::ifstream in(ChunkPath(p, c), std::ios::binary); in) {
      const std::string buf((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      chunk = ParseChunk(p, buf);
    }
    if (chunk && chunk->first_voxel == p.first_voxel(c) && chunk->last_voxel == p.last_voxel(c))
      scan.done.push_back(std::move(*chunk));
    else
      scan.pending.push_back(c);
  }
  return scan;
}

ProgressTracker::ProgressTracker(const PreparedJob& p, const CheckpointScan& scan, const RunOptions& options)
    : options_(options), t0_(Clock::now()) {
  for (const auto& c : scan.done) {
    done_poses_ += c.stats.potential;
    valid_ += c.stats.valid;
  }
  total_poses_ = done_poses_;
  for (const auto c : scan.pending) total_poses_ += p.potential(c);
  chunks_done_ = chunks_resumed_ = static_cast<int>(scan.done.size());
  chunks_total_ = static_cast<int>(scan.done.size() + scan.pending.size());
}

void ProgressTracker::ChunkDone(const pipeline::MapChunk& chunk) {
  done_poses_ += chunk.stats.potential;
  valid_ += chunk.stats.valid;
  ++chunks_done_;
}

void ProgressTracker::Report(std::int64_t extra_done, std::int64_t extra_valid) const {
  if (!options_.progress) return;
  RunProgress r;
  r.done_poses = done_poses_ + extra_done;
  r.total_poses = total_poses_;
  r.valid = valid_ + extra_valid;
  r.chunks_done = chunks_done_;
  r.chunks_total = chunks_total_;
  r.chunks_resumed = chunks_resumed_;
  r.seconds = std::chrono::duration<double>(Clock::now() - t0_).count();
  options_.progress(r);
}

RunResult Finish(const PreparedJob& p, std::vector<pipeline::MapChunk> done, const RunOptions& options,
                 const ProgressTracker& progress, double seconds_so_far) {
  const auto t0 = Clock::now();
  RunResult result;
  result.output = p.output;
  result.checkpoint_dir = p.checkpoint_root;
  result.chunks_total = progress.chunks_total();
  result.chunks_resumed = progress.chunks_resumed();
  result.chunks_done = static_cast<int>(done.size());
  std::optional<store::ShardInfo> shard;
  if (options.shard_count > 1) {
    // A shard: its chunks, and empty ones for the other shards' voxels, so that the
    // assembled partial map indexes the whole grid.
    shard.emplace();
    shard->index = options.shard_index;
    shard->count = options.shard_count;
    shard->job_fingerprint = p.fingerprint;
    shard->chunk_voxels = p.chunk_voxels;
    std::sort(done.begin(), done.end(), [](const auto& a, const auto& b) { return a.first_voxel < b.first_voxel; });
    for (const auto& c : done)
      shard->chunks.push_back({c.first_voxel, c.last_voxel, c.stats, c.evaluated, c.seconds});
    for (std::int64_t c = 0; c < p.num_chunks; ++c) {
      if (c % options.shard_count == options.shard_index) continue;
      pipeline::MapChunk empty;
      empty.first_voxel = p.first_voxel(c);
      empty.last_voxel = p.last_voxel(c);
      empty.complete = true;
      done.push_back(std::move(empty));
    }
  }
  const pipeline::GraspMap map = p.computation->Assemble(std::move(done));
  result.stats = map.stats;
  result.compute_seconds = map.compute_seconds;
  result.evaluated = map.evaluated;
  store::MapData data = ToMapData(map, p.hand, p.object, p.job, HandSha256(p.hand), ObjectSha256(p.object, p.job.object));
  data.shard = std::move(shard);
  store::WriteOptions wo;
  wo.compression = p.job.compression;
  result.compression = store::WriteMap(data, p.output, wo);
  // The map is safely under its final name: the checkpoints have served their purpose.
  std::error_code ec;
  std::filesystem::remove_all(p.checkpoint_root, ec);
  result.seconds = seconds_so_far + std::chrono::duration<double>(Clock::now() - t0).count();
  return result;
}

}  // namespace detail

RunResult RunJob(const JobSpec& job, const RunOptions& options) {
  const auto t0 = Clock::now();
  const auto p = detail::Prepare(job, options, true);
  detail::CheckpointScan scan = detail::ScanCheckpoints(*p, detail::RunChunks(*p, options));
  detail::ProgressTracker progress(*p, scan, options);
  progress.Report();
  for (const auto c : scan.pending) {
    pipeline::MapBuildOptions bo;
    bo.threads = options.threads;
    bo.cancel = options.cancel;
    bo.progress_interval = options.progress_interval;
    bo.progress = [&](const pipeline::MapProgress& mp) { progress.Report(mp.done_poses, mp.valid); };
    pipeline::MapChunk chunk = p->computation->Compute(p->first_voxel(c), p->last_voxel(c), bo);
    if (!chunk.complete) {  // interrupted: the finished chunks stay on disk
      RunResult result;
      result.status = RunStatus::kCancelled;
      result.output = p->output;
      result.checkpoint_dir = p->checkpoint_root;
      result.chunks_total = progress.chunks_total();
      result.chunks_resumed = progress.chunks_resumed();
      result.chunks_done = progress.chunks_done();
      result.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
      return result;
    }
    detail::SaveChunk(*p, c, detail::SerializeChunk(*p, chunk));
    progress.ChunkDone(chunk);
    scan.done.push_back(std::move(chunk));
    progress.Report();
  }
  return detail::Finish(*p, std::move(scan.done), options, progress,
                        std::chrono::duration<double>(Clock::now() - t0).count());
}

}  // namespace graspmap::jobs
