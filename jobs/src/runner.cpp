// The batch runner: chunks, checkpoints, the map file.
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

#include "graspmap/core/error.h"
#include "graspmap/core/hash.h"
#include "graspmap/core/paths.h"
#include "graspmap/jobs/job.h"

namespace graspmap::jobs {
namespace {

using Clock = std::chrono::steady_clock;

constexpr std::uint32_t kCheckpointMagic = 0x4b434d47;  // "GMCK"
constexpr std::uint32_t kCheckpointVersion = 2;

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
  h.Update(p.gravity_O.data(), sizeof(double) * 3);
  h.UpdateValue(p.ik_tolerance);
  h.UpdateValue(p.ik_iterations);
  h.UpdateValue(p.ik_damping);
  h.UpdateValue(p.fingers);
  h.UpdateValue(chunk_voxels);
  h.Update(Version());
  h.Update(GitCommit());
  return h.HexDigest();
}

// A checkpoint chunk file: header, the chunk's stats and pose columns, and a trailing
// content hash. Written to a temporary name and renamed.
class ChunkFile {
 public:
  static void Write(const std::filesystem::path& path, const std::string& fingerprint, const pipeline::MapChunk& c,
                    int F, int Q) {
    std::string buf;
    auto put = [&](const void* p, std::size_t n) { buf.append(static_cast<const char*>(p), n); };
    auto put_value = [&](const auto& v) { put(&v, sizeof(v)); };
    put_value(kCheckpointMagic);
    put_value(kCheckpointVersion);
    put(fingerprint.data(), 32);
    put_value(c.first_voxel);
    put_value(c.last_voxel);
    for (const auto v : {c.stats.potential, c.stats.collision, c.stats.unreachable, c.stats.one_finger, c.stats.no_fc,
                         c.stats.valid})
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
      put_value(p.finger_mask);
      put(p.region_size.data(), sizeof(std::uint16_t) * static_cast<std::size_t>(F));
      put(p.q_goal.data(), sizeof(float) * static_cast<std::size_t>(Q));
      put(p.contact_p.data(), sizeof(float) * 3 * static_cast<std::size_t>(F));
      put(p.contact_n.data(), sizeof(float) * 3 * static_cast<std::size_t>(F));
    }
    Hasher h;
    h.Update(buf.data(), buf.size());
    const std::string digest = h.HexDigest();
    buf += digest;
    const std::filesystem::path tmp = path.string() + fmt::format(".tmp-{}", ::getpid());
    {
      std::FILE* f = std::fopen(tmp.c_str(), "wb");
      Require(f != nullptr, "{}: cannot write checkpoint: {}", tmp.string(), std::strerror(errno));
      const bool ok = std::fwrite(buf.data(), 1, buf.size(), f) == buf.size() && std::fflush(f) == 0 && ::fsync(fileno(f)) == 0;
      std::fclose(f);
      Require(ok, "{}: writing checkpoint failed (disk full?)", tmp.string());
    }
    std::filesystem::rename(tmp, path);
  }

  // Empty when the file is not a complete checkpoint of this job (truncated, damaged or
  // foreign); such files are recomputed, never trusted.
  static std::optional<pipeline::MapChunk> Read(const std::filesystem::path& path, const std::string& fingerprint, int F,
                                                int Q) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return std::nullopt;
    const std::string buf((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (buf.size() < 32 + 8) return std::nullopt;
    Hasher h;
    h.Update(buf.data(), buf.size() - 32);
    if (h.HexDigest() != std::string_view(buf).substr(buf.size() - 32)) return std::nullopt;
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
    if (!ok || magic != kCheckpointMagic || version != kCheckpointVersion || fp != fingerprint) return std::nullopt;
    pipeline::MapChunk c;
    get_value(c.first_voxel);
    get_value(c.last_voxel);
    for (auto* v : {&c.stats.potential, &c.stats.collision, &c.stats.unreachable, &c.stats.one_finger, &c.stats.no_fc,
                    &c.stats.valid})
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
      get_value(p.finger_mask);
      p.region_size.resize(static_cast<std::size_t>(F));
      p.q_goal.resize(static_cast<std::size_t>(Q));
      p.contact_p.resize(static_cast<std::size_t>(F));
      p.contact_n.resize(static_cast<std::size_t>(F));
      get(p.region_size.data(), sizeof(std::uint16_t) * static_cast<std::size_t>(F));
      get(p.q_goal.data(), sizeof(float) * static_cast<std::size_t>(Q));
      get(p.contact_p.data(), sizeof(float) * 3 * static_cast<std::size_t>(F));
      get(p.contact_n.data(), sizeof(float) * 3 * static_cast<std::size_t>(F));
    }
    if (!ok || at != buf.size() - 32) return std::nullopt;
    c.complete = true;
    return c;
  }
};

std::string UtcNow() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char s[32];
  std::strftime(s, sizeof(s), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return s;
}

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

store::MapData ToMapData(const pipeline::GraspMap& map, const hands::HandModel& hand, const objects::ObjectModel& object,
                         const JobSpec& job, const std::string& hand_sha256, const std::string& object_sha256) {
  store::MapData d;
  auto& a = d.attrs;
  a.hand_name = hand.name();
  a.hand_sha256 = hand_sha256;
  a.object_name = object.name();
  a.object_sha256 = object_sha256;
  for (const auto& f : hand.fingers()) a.finger_names.push_back(f.name);
  for (int dof = 0; dof < hand.num_dofs(); ++dof)
    a.joint_names.push_back(hand.joints()[static_cast<std::size_t>(hand.dof_joints()[static_cast<std::size_t>(dof)])].name);
  const auto& p = job.map.planner;
  a.mu = p.grasp.mu;
  a.alpha = p.icr.alpha;
  a.cone_edges = p.grasp.cone_edges;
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
  a.created_utc = UtcNow();
  a.compute_seconds = map.compute_seconds;
  a.evaluated_poses = map.evaluated;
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
  for (const auto& mp : map.poses) {
    d.voxel.push_back(mp.voxel);
    d.orientation.push_back(mp.orientation);
    d.epsilon.push_back(mp.epsilon);
    d.region_size.insert(d.region_size.end(), mp.region_size.begin(), mp.region_size.end());
    d.q_goal.insert(d.q_goal.end(), mp.q_goal.begin(), mp.q_goal.end());
    for (const auto& c : mp.contact_p) d.contact_p.insert(d.contact_p.end(), c.begin(), c.end());
    for (const auto& c : mp.contact_n) d.contact_n.insert(d.contact_n.end(), c.begin(), c.end());
    d.max_weight.push_back(mp.max_weight);
    d.finger_mask.push_back(mp.finger_mask);
  }
  d.valid_count = map.valid_count;
  d.first_pose = map.first_pose;
  d.nearest_valid = map.nearest_valid;
  const auto& s = map.stats;
  d.stats = {s.potential, s.collision, s.unreachable, s.one_finger, s.no_fc, s.valid};
  return d;
}

RunResult RunJob(const JobSpec& job, const RunOptions& options) {
  const auto t0 = Clock::now();
  RunResult result;
  result.output = options.output.empty() ? job.output : options.output;
  const auto hand = hands::LoadHand(hands::ResolveHandPath(job.hand));
  objects::ObjectParams op = job.object_params;
  op.gravity_O = job.map.planner.gravity_O;
  const auto object = objects::LoadObject(objects::ParseObjectSpec(job.object), op);
  const auto cache = options.cache_dir.empty() ? CacheDir() : options.cache_dir;
  const auto ws = hands::LoadOrBuildWorkspace(hand, job.workspace, cache).workspace;
  const pipeline::MapComputation computation(hand, ws, object, job.map);
  const std::int64_t n_c = computation.grid().num_voxels();
  const int n_o = computation.num_orientations();
  const int chunk_voxels = job.chunk_voxels > 0 ? job.chunk_voxels : std::max(1, 200000 / n_o);
  const std::int64_t chunks = (n_c + chunk_voxels - 1) / chunk_voxels;
  const int F = static_cast<int>(hand.fingers().size()), Q = static_cast<int>(hand.q_open().size());
  const std::string fingerprint = Fingerprint(job, hand, ws, object, computation, chunk_voxels);
  result.checkpoint_dir = result.output.string() + ".checkpoint";
  std::error_code ec;
  const auto out_dir = result.output.has_parent_path() ? result.output.parent_path() : std::filesystem::path(".");
  Require(std::filesystem::is_directory(out_dir, ec), "{}: output directory {} does not exist", result.output.string(),
          out_dir.string());
  // Checkpoints of this job live in a subdirectory named by its fingerprint; another
  // job writing the same output never sees them.
  const std::filesystem::path dir = result.checkpoint_dir / fingerprint.substr(0, 16);
  std::filesystem::create_directories(dir, ec);
  Require(!ec, "{}: cannot create the checkpoint directory: {}", dir.string(), ec.message());

  std::vector<pipeline::MapChunk> done;
  std::vector<std::int64_t> pending;
  for (std::int64_t c = 0; c < chunks; ++c) {
    const auto file = dir / fmt::format("chunk-{:06d}.bin", c);
    if (auto chunk = ChunkFile::Read(file, fingerprint, F, Q);
        chunk && chunk->first_voxel == c * chunk_voxels && chunk->last_voxel == std::min<std::int64_t>(n_c, (c + 1) * chunk_voxels)) {
      done.push_back(std::move(*chunk));
    } else {
      pending.push_back(c);
    }
  }
  result.chunks_total = static_cast<int>(done.size() + pending.size());
  result.chunks_resumed = static_cast<int>(done.size());
  std::int64_t done_poses = 0, valid = 0;
  for (const auto& c : done) {
    done_poses += c.stats.potential;
    valid += c.stats.valid;
  }
  const std::int64_t total_poses = done_poses + [&] {
    std::int64_t t = 0;
    for (const auto c : pending) t += (std::min<std::int64_t>(n_c, (c + 1) * chunk_voxels) - c * chunk_voxels) * n_o;
    return t;
  }();
  auto progress = [&](std::int64_t extra_done, std::int64_t extra_valid) {
    if (!options.progress) return;
    RunProgress p;
    p.done_poses = done_poses + extra_done;
    p.total_poses = total_poses;
    p.valid = valid + extra_valid;
    p.chunks_done = static_cast<int>(done.size());
    p.chunks_total = result.chunks_total;
    p.chunks_resumed = result.chunks_resumed;
    p.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    options.progress(p);
  };
  progress(0, 0);
  for (const auto c : pending) {
    pipeline::MapBuildOptions bo;
    bo.threads = options.threads;
    bo.cancel = options.cancel;
    bo.progress_interval = options.progress_interval;
    bo.progress = [&](const pipeline::MapProgress& mp) { progress(mp.done_poses, mp.valid); };
    pipeline::MapChunk chunk = computation.Compute(c * chunk_voxels, (c + 1) * chunk_voxels, bo);
    if (!chunk.complete) {  // interrupted: the finished chunks stay on disk
      result.status = RunStatus::kCancelled;
      result.chunks_done = static_cast<int>(done.size());
      result.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
      return result;
    }
    ChunkFile::Write(dir / fmt::format("chunk-{:06d}.bin", c), fingerprint, chunk, F, Q);
    done_poses += chunk.stats.potential;
    valid += chunk.stats.valid;
    done.push_back(std::move(chunk));
    progress(0, 0);
  }
  result.chunks_done = static_cast<int>(done.size());
  const pipeline::GraspMap map = computation.Assemble(std::move(done));
  result.stats = map.stats;
  result.compute_seconds = map.compute_seconds;
  result.evaluated = map.evaluated;
  const store::MapData data = ToMapData(map, hand, object, job, HandSha256(hand), ObjectSha256(object, job.object));
  store::WriteOptions wo;
  wo.compression = job.compression;
  result.compression = store::WriteMap(data, result.output, wo);
  // The map is safely under its final name: the checkpoints have served their purpose.
  std::filesystem::remove_all(result.checkpoint_dir, ec);
  result.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return result;
}

}  // namespace graspmap::jobs
