// graspmap merge: the shards of one sharded build (`build --shard I/N`) into one map.
#include <algorithm>
#include <cstring>
#include <map>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "graspmap/core/error.h"
#include "graspmap/jobs/job.h"
#include "runner_internal.h"

namespace graspmap::jobs {
namespace {

// What must agree between shards of one job, as (name, value) for messages. The job
// fingerprint covers all of it and more; these name the difference when there is one.
std::vector<std::pair<std::string, std::string>> Identity(const store::MapData& m) {
  const auto& a = m.attrs;
  return {{"hand", a.hand_name},
          {"hand_sha256", a.hand_sha256},
          {"object", a.object_name},
          {"object_sha256", a.object_sha256},
          {"mu", fmt::format("{}", a.mu)},
          {"cone_edges", fmt::format("{}", a.cone_edges)},
          {"friction_safety", fmt::format("{}", a.friction_safety)},
          {"alpha", fmt::format("{}", a.alpha)},
          {"inclusion", a.inclusion},
          {"resolution", fmt::format("{}", a.resolution)},
          {"k_z", fmt::format("{}", a.k_z)},
          {"k_xy", fmt::format("{}", a.k_xy)},
          {"max_tries", fmt::format("{}", a.max_tries)},
          {"seed", fmt::format("{}", a.seed)},
          {"l_hand", fmt::format("{}", a.l_hand)},
          {"gravity_O", fmt::format("{}", a.gravity_O)},
          {"object_mass", fmt::format("{}", a.object_mass)},
          {"grid n", fmt::format("{}", m.n)},
          {"grid p_min", fmt::format("{}", m.p_min)},
          {"software_version", a.software_version},
          {"git_commit", a.git_commit},
          {"chunk_voxels", fmt::format("{}", m.shard->chunk_voxels)},
          {"job_fingerprint", m.shard->job_fingerprint}};
}

}  // namespace

MergeResult MergeShards(const std::vector<std::filesystem::path>& files, const std::filesystem::path& output,
                        store::Compression compression) {
  Require(!files.empty(), "graspmap merge: no shard files given");
  std::vector<store::MapData> shards;
  shards.reserve(files.size());
  store::ReadOptions ro;
  ro.allow_shard = true;
  for (const auto& f : files) {
    Require(f != output, "graspmap merge: the output {} is also a shard to read", output.string());
    shards.push_back(store::ReadMap(f, ro));
    Require(shards.back().shard.has_value(), "{}: a whole map, not a shard (no /shard group); merge joins the files of "
            "`graspmap build --shard I/N`", f.string());
  }
  const std::string first = files[0].string();
  const int N = shards[0].shard->count;
  const auto id0 = Identity(shards[0]);
  std::map<int, std::size_t> by_index;
  for (std::size_t i = 0; i < shards.size(); ++i) {
    const auto& sh = *shards[i].shard;
    const std::string name = files[i].string();
    Require(sh.count == N, "{} is shard {} of {}, but {} is shard {} of {}: not one sharded build", name, sh.index,
            sh.count, first, shards[0].shard->index, N);
    const auto id = Identity(shards[i]);
    for (std::size_t k = 0; k < id.size(); ++k)
      Require(id[k].second == id0[k].second, "{}: {} = {}, but {} has {} = {}: the shards are of different jobs", name,
              id[k].first, id[k].second, first, id0[k].first, id0[k].second);
    const auto& o = shards[i].object;
    const auto& o0 = shards[0].object;
    const bool same_object = o.has_value() == o0.has_value() &&
                             (!o || (o->vertices == o0->vertices && o->triangles == o0->triangles && o->cylinder == o0->cylinder));
    Require(shards[i].orientations == shards[0].orientations && shards[i].attrs.finger_names == shards[0].attrs.finger_names &&
                shards[i].attrs.joint_names == shards[0].attrs.joint_names && same_object &&
                shards[i].attrs.approach_axis_P == shards[0].attrs.approach_axis_P,
            "{}: orientations, fingers, joints or the object mesh differ from {}: the shards are of different jobs", name,
            first);
    const auto [it, inserted] = by_index.emplace(sh.index, i);
    Require(inserted, "{} and {} are both shard {} of {}", files[it->second].string(), name, sh.index, N);
  }
  std::vector<int> missing;
  for (int i = 0; i < N; ++i)
    if (!by_index.count(i)) missing.push_back(i);
  Require(missing.empty(), "graspmap merge: shard{} {} of {} missing (given: {} file{})", missing.size() > 1 ? "s" : "",
          fmt::join(missing, ", "), N, files.size(), files.size() > 1 ? "s" : "");

  // Chunks in voxel order; each chunk's rows are contiguous in its shard (sorted by voxel).
  struct Piece {
    std::int64_t first, last;
    std::size_t shard;
  };
  std::vector<Piece> pieces;
  for (std::size_t i = 0; i < shards.size(); ++i)
    for (const auto& c : shards[i].shard->chunks) pieces.push_back({c.first_voxel, c.last_voxel, i});
  std::sort(pieces.begin(), pieces.end(), [](const Piece& a, const Piece& b) { return a.first < b.first; });
  const store::MapData& s0 = shards[0];
  const std::int64_t nc = s0.num_voxels();
  std::int64_t next = 0;
  for (const auto& pc : pieces) {
    Require(pc.first == next, "graspmap merge: voxels {}..{} are covered by no shard or by two (at {})", next, pc.first,
            files[pc.shard].string());
    next = pc.last;
  }
  Require(next == nc, "graspmap merge: the shards end at voxel {}; the grid has {}", next, nc);

  store::MapData m;
  m.schema_version = s0.schema_version;
  m.attrs = s0.attrs;
  m.attrs.compute_seconds = 0.0;
  m.attrs.evaluated_poses = 0;
  m.attrs.created_utc = detail::UtcNow();
  m.n = s0.n;
  m.p_min = s0.p_min;
  m.resolution = s0.resolution;
  m.orientations = s0.orientations;
  m.object = s0.object;
  m.hand = s0.hand;
  m.num_fingers = s0.num_fingers;
  m.num_joints = s0.num_joints;
  const auto F = static_cast<std::size_t>(m.num_fingers), Q = static_cast<std::size_t>(m.num_joints);
  for (const auto& s : shards) {
    m.attrs.compute_seconds += s.attrs.compute_seconds;
    m.attrs.evaluated_poses += s.attrs.evaluated_poses;
    m.stats += s.stats;
  }
  auto append = [](auto& dst, const auto& src, std::size_t a, std::size_t b, std::size_t per) {
    dst.insert(dst.end(), src.begin() + static_cast<std::ptrdiff_t>(a * per), src.begin() + static_cast<std::ptrdiff_t>(b * per));
  };
  for (const auto& pc : pieces) {
    const store::MapData& s = shards[pc.shard];
    const std::size_t a = s.first_pose[static_cast<std::size_t>(pc.first)], b = s.first_pose[static_cast<std::size_t>(pc.last)];
    append(m.voxel, s.voxel, a, b, 1);
    append(m.orientation, s.orientation, a, b, 1);
    append(m.epsilon, s.epsilon, a, b, 1);
    append(m.region_size, s.region_size, a, b, F);
    append(m.q_goal, s.q_goal, a, b, Q);
    append(m.contact_p, s.contact_p, a, b, 3 * F);
    append(m.contact_n, s.contact_n, a, b, 3 * F);
    append(m.max_weight, s.max_weight, a, b, 1);
    append(m.safe_weight, s.safe_weight, a, b, 1);
    append(m.finger_mask, s.finger_mask, a, b, 1);
    append(m.preshape, s.preshape, a, b, 1);
    append(m.contact_link, s.contact_link, a, b, F);
    append(m.patch_p, s.patch_p, a, b, 3 * store::kPatchContacts * F);
    append(m.patch_n, s.patch_n, a, b, 3 * store::kPatchContacts * F);
    append(m.patch_link, s.patch_link, a, b, store::kPatchContacts * F);
    append(m.palm_offset, s.palm_offset, a, b, 3);
  }
  // The voxel index as the pipeline builds it (IndexGraspMap): the same two functions.
  IndexPosesByVoxel(m.voxel, nc, m.valid_count, m.first_pose);
  m.nearest_valid = pipeline::NearestValidVoxels(Eigen::Vector3i(m.n[0], m.n[1], m.n[2]), m.valid_count);
  store::WriteOptions wo;
  wo.compression = compression;
  MergeResult r;
  r.compression = store::WriteMap(m, output, wo);
  r.output = output;
  r.stats = m.stats;
  r.shards = N;
  return r;
}

}  // namespace graspmap::jobs
