#include "graspmap/core/distance_transform.h"
#include "graspmap/pipeline/map.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <limits>
#include <mutex>
#include <numbers>
#include <thread>

#include <fcl/fcl.h>
#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/enumerable_thread_specific.h>
#include <oneapi/tbb/parallel_for.h>
#include <oneapi/tbb/task_arena.h>

#include "graspmap/core/error.h"
#include "graspmap/core/splitmix.h"
#include "graspmap/hands/kinematics.h"

namespace graspmap::pipeline {

MapGrid MakeMapGrid(const Eigen::AlignedBox3d& bbox_O, const Eigen::Vector3d& com_O, double l_hand, double r) {
  Require(std::isfinite(r) && r > 0.0, "resolution = {}; need > 0", r);
  Require(std::isfinite(l_hand) && l_hand >= 0.0, "l_hand = {}; need >= 0", l_hand);
  MapGrid g;
  g.resolution = r;
  const Eigen::Vector3d l_map = bbox_O.max() - bbox_O.min() + Eigen::Vector3d::Constant(2.0 * l_hand);  // eq. 4.2
  for (int a = 0; a < 3; ++a) {
    // Eq. 4.3; the small slack keeps an exact multiple of r (up to rounding) at its value.
    const double cells = std::ceil(l_map(a) / r - 1e-9);
    Require(cells < 1e6, "map grid: {} voxels along axis {} at resolution {}; too many", cells, a, r);
    int n = static_cast<int>(cells) + 1;
    if (n % 2 == 0) ++n;  // odd: the CM is the middle voxel's centre
    g.n(a) = n;
  }
  // Eq. 4.4 (p_min,m = -(n - 1) / 2 r is the centre of voxel 0 relative to the CM); we
  // keep the lower corner.
  g.p_min = com_O - 0.5 * g.n.cast<double>() * r;
  return g;
}

std::vector<Eigen::Matrix3d> MapOrientations(const Eigen::Vector3d& approach_axis_P, int k_z, int k_xy) {
  Require(k_z >= 14 && (k_z - 2) % 12 == 0, "k_z = {}; need 12 * rings + 2 (14, 26, ..., 62, ..., 122)", k_z);
  Require(k_xy >= 1 && k_xy <= 360, "k_xy = {}; need 1..360", k_xy);
  Require(k_z * k_xy <= 65535, "k_z * k_xy = {}; need <= 65535 (orientation index is 16 bits)", k_z * k_xy);
  const int rings = (k_z - 2) / 12;
  // Frames (e_theta, e_phi, e_r) of the sphere directions, poles first and last.
  std::vector<Eigen::Matrix3d> frames;
  auto add = [&](double theta, double phi) {
    const double st = std::sin(theta), ct = std::cos(theta), sp = std::sin(phi), cp = std::cos(phi);
    Eigen::Matrix3d F;
    F.col(0) = Eigen::Vector3d(ct * cp, ct * sp, -st);  // e_theta
    F.col(1) = Eigen::Vector3d(-sp, cp, 0.0);           // e_phi
    F.col(2) = Eigen::Vector3d(st * cp, st * sp, ct);   // e_r
    frames.push_back(F);
  };
  add(0.0, 0.0);
  for (int i = 1; i <= rings; ++i)
    for (int j = 0; j < 12; ++j) add(std::numbers::pi * i / (rings + 1), 2.0 * std::numbers::pi * j / 12.0);
  add(std::numbers::pi, 0.0);
  // R_AP takes the hand's approach axis to z (and is the identity when it is z).
  const Eigen::Matrix3d R_AP = Eigen::Quaterniond::FromTwoVectors(approach_axis_P.normalized(), Eigen::Vector3d::UnitZ())
                                   .toRotationMatrix();
  std::vector<Eigen::Matrix3d> out;
  out.reserve(static_cast<std::size_t>(k_z * k_xy));
  for (const auto& F : frames)
    for (int k = 0; k < k_xy; ++k)
      out.push_back(F * Eigen::AngleAxisd(2.0 * std::numbers::pi * k / k_xy, Eigen::Vector3d::UnitZ()).toRotationMatrix() * R_AP);
  return out;
}

double HandLength(const hands::HandModel& hand, const hands::HandWorkspace& ws) {
  double l = 0.0;
  for (std::size_t f = 0; f < ws.fingers.size(); ++f) {
    const auto& fw = ws.fingers[f];
    double c = 0.0;
    fw.ForEachCell([&](int, const Eigen::Vector3i& v) {
      c = std::max(c, (((v + fw.min_index()).cast<double>().array() + 0.5).matrix() * fw.resolution()).norm());
    });
    // CellCenter is the voxel's centre: a tip centre in it is within half a diagonal.
    if (fw.num_reachable() > 0) l = std::max(l, c + 0.5 * std::sqrt(3.0) * fw.resolution() + hand.fingers()[f].radius);
  }
  return l;
}

void Validate(const MapParams& p, std::string_view where) {
  Require(std::isfinite(p.resolution) && p.resolution >= 1e-4 && p.resolution <= 1.0,
          "resolution = {} in {}; need 0.0001..1 m", p.resolution, where);
  Require(p.k_z >= 14 && (p.k_z - 2) % 12 == 0, "k_z = {} in {}; need 12 * rings + 2 (14, 26, ..., 62, ..., 122)", p.k_z,
          where);
  Require(p.k_xy >= 1 && p.k_xy <= 360, "k_xy = {} in {}; need 1..360", p.k_xy, where);
  Require(p.k_z * p.k_xy <= 65535, "k_z * k_xy = {} in {}; need <= 65535", p.k_z * p.k_xy, where);
  Require(std::isfinite(p.l_hand) && p.l_hand >= 0.0, "l_hand = {} in {}; need >= 0 (0: from the hand)", p.l_hand, where);
  Validate(p.planner, where);
}

std::uint64_t PoseSeed(std::uint64_t seed, std::uint64_t pose_index) {
  return Mix64(seed * kSplitMixGamma + pose_index + 0x632BE59BD9B4E019ull);
}

namespace {

using Clock = std::chrono::steady_clock;

double BoxDistance(const Eigen::AlignedBox3d& box, const Eigen::Vector3d& p) {
  return (p - p.cwiseMax(box.min()).cwiseMin(box.max())).norm();
}

// The hand's collision geometry at its open configuration, with a bounding sphere per
// shape in the palm frame: a shape whose sphere misses the object's box is not tested.
// Otherwise the same FCL test as HandCollides.
struct OpenHandCollider {
  struct Shape {
    std::shared_ptr<fcl::CollisionGeometry<double>> geometry;
    Eigen::Isometry3d X_PG;
    Eigen::Vector3d center_P;
    double radius;
  };
  std::vector<Shape> shapes;
  double extent = 0.0;  // max |center_P| + radius

  OpenHandCollider(const hands::HandModel& hand, const Eigen::VectorXd& q_open) {
    hands::HandData data;
    hands::ForwardKinematics(hand, q_open, data);
    for (std::size_t l = 0; l < hand.links().size(); ++l)
      for (const auto& s : hand.links()[l].collisions) {
        if (!s.fcl_geometry) continue;
        s.fcl_geometry->computeLocalAABB();
        const auto& box = s.fcl_geometry->aabb_local;
        const Eigen::Isometry3d X_PG = data.X_PL[l] * s.X_LG;
        const Eigen::Vector3d c_G = 0.5 * (box.min_ + box.max_);
        const double radius = 0.5 * (box.max_ - box.min_).norm();
        shapes.push_back({s.fcl_geometry, X_PG, X_PG * c_G, radius});
        extent = std::max(extent, (X_PG * c_G).norm() + radius);
      }
  }

  // FCL collision objects of one thread: constructing one recomputes its geometry's local
  // AABB (every vertex of a mesh), so they are made once and only moved per pose.
  struct Scratch {
    std::unique_ptr<fcl::CollisionObjectd> object, object_obb;  // as collision_geometry_for gives
    std::vector<std::unique_ptr<fcl::CollisionObjectd>> links;
    std::vector<fcl::CollisionObjectd*> against;  // per shape, object or object_obb
  };

  bool Collides(const objects::ObjectModel& object, const Eigen::Isometry3d& X_OP, Scratch& sc) const {
    const auto geometry = object.collision_geometry();
    if (!geometry) return false;
    const Eigen::AlignedBox3d& box = object.bbox_O();
    if (!sc.object) {
      sc.object = std::make_unique<fcl::CollisionObjectd>(geometry, fcl::Transform3d::Identity());
      sc.object_obb = std::make_unique<fcl::CollisionObjectd>(object.obb_collision_geometry(),
                                                              fcl::Transform3d::Identity());
      for (const auto& s : shapes) {
        sc.links.push_back(std::make_unique<fcl::CollisionObjectd>(s.geometry, fcl::Transform3d::Identity()));
        sc.against.push_back(object.collision_geometry_for(*s.geometry) == geometry ? sc.object.get() : sc.object_obb.get());
      }
    }
    fcl::CollisionRequestd request;
    for (std::size_t i = 0; i < shapes.size(); ++i) {
      const auto& s = shapes[i];
      if (BoxDistance(box, X_OP * s.center_P) > s.radius) continue;
      const Eigen::Isometry3d X_OG = X_OP * s.X_PG;
      fcl::CollisionObjectd& link = *sc.links[i];
      link.setTransform(fcl::Transform3d(X_OG.matrix()));
      link.computeAABB();
      fcl::CollisionResultd result;
      if (fcl::collide(&link, sc.against[i], request, result) > 0) return true;
    }
    return false;
  }
};

struct VoxelOutput {
  std::vector<MapPose> poses;
  MapStats stats;
  std::int64_t evaluated = 0;  // poses not culled
};

struct ThreadScratch {
  std::vector<OpenHandCollider::Scratch> colliders;  // per preshape
  PlannerScratch planner;
  PlanResult result;
};

}  // namespace

struct MapComputation::Impl {
  const hands::HandModel& hand;
  const hands::HandWorkspace& ws;
  const objects::ObjectModel& object;
  MapParams params;
  double l_hand = 0.0;
  MapGrid grid;
  std::vector<Eigen::Matrix3d> R_OP;
  ReachabilityIndex index;
  std::vector<OpenHandCollider> colliders;  // per preshape
  double cull_radius = 0.0;
  std::vector<Eigen::AlignedBox3d> orientation_box;  // relative to p_v, O axes
  std::vector<PlannerParams> planners;  // per preshape
  // One finger collider for all chunks and threads: its cut-out tip meshes are built once;
  // so are the closing fingers' models (hands with closing fingers only).
  std::shared_ptr<const FingerCollider> finger_collider;
  std::shared_ptr<const ClosingHand> closing_hand;
  std::shared_ptr<const ClosingObject> closing_object;

  Impl(const hands::HandModel& h, const hands::HandWorkspace& w, const objects::ObjectModel& o, const MapParams& p)
      : hand(h), ws(w), object(o), params(p) {
    Validate(params);
    for (const auto& preshape : hand.preshapes()) colliders.emplace_back(hand, preshape.q);
    const int nf = static_cast<int>(hand.fingers().size());
    Require(nf <= 16, "hand {} has {} fingers; the map's finger mask holds 16", hand.name(), nf);
    Require(ws.fingers.size() == hand.fingers().size(), "workspace has {} fingers but hand {} has {}", ws.fingers.size(),
            hand.name(), nf);
    l_hand = params.l_hand > 0.0 ? params.l_hand : HandLength(hand, ws);
    grid = MakeMapGrid(object.bbox_O(), object.mass().com_O, l_hand, params.resolution);
    Require(grid.num_voxels() <= std::numeric_limits<std::int32_t>::max(), "map grid of {} voxels; need < 2^31",
            grid.num_voxels());
    R_OP = MapOrientations(hand.approach_axis_P(), params.k_z, params.k_xy);
    index = BuildReachabilityIndex(hand, ws, object, kReachCellSize, params.planner.grasp.mu);
    // Culling radii and per-orientation boxes: the workspace grid boxes grown by the tip
    // radius (reachable points are within r of a tip centre) and the open hand's shapes.
    double reach = 0.0;
    std::vector<Eigen::AlignedBox3d> boxes_P;
    for (std::size_t f = 0; f < ws.fingers.size(); ++f) {
      const auto& fw = ws.fingers[f];
      if (fw.num_reachable() == 0) continue;
      const double r = hand.fingers()[f].radius;
      Eigen::AlignedBox3d b(fw.min_index().cast<double>() * fw.resolution(),
                            (fw.min_index() + fw.dims()).cast<double>() * fw.resolution());
      b.min().array() -= r;
      b.max().array() += r;
      boxes_P.push_back(b);
      for (int corner = 0; corner < 8; ++corner)
        reach = std::max(reach, b.corner(static_cast<Eigen::AlignedBox3d::CornerType>(corner)).norm());
    }
    double extent = 0.0;
    for (const auto& collider : colliders) {
      for (const auto& s : collider.shapes)
        boxes_P.emplace_back(s.center_P - Eigen::Vector3d::Constant(s.radius), s.center_P + Eigen::Vector3d::Constant(s.radius));
      extent = std::max(extent, collider.extent);
    }
    if (hand.has_closing_fingers()) {
      closing_hand = std::make_shared<const ClosingHand>(hand, params.planner.closing);
      closing_object = std::make_shared<const ClosingObject>(object, params.planner.closing);
      // A closing finger's links stay within its reach of the palm origin (closing.h).
      for (std::size_t f = 0; f < hand.fingers().size(); ++f) {
        const double r = ClosingReach(*closing_hand, static_cast<int>(f));
        if (r <= 0.0) continue;
        boxes_P.emplace_back(Eigen::Vector3d::Constant(-r), Eigen::Vector3d::Constant(r));
        reach = std::max(reach, r);
      }
    }
    cull_radius = std::max(reach, extent);
    orientation_box.resize(R_OP.size());
    for (std::size_t o = 0; o < R_OP.size(); ++o)
      for (const auto& b : boxes_P)
        for (int corner = 0; corner < 8; ++corner)
          orientation_box[o].extend(R_OP[o] * b.corner(static_cast<Eigen::AlignedBox3d::CornerType>(corner)));
    PlannerParams planner = params.planner;
    planner.check_collision = false;  // done by the open-hand collider
    planner.suggest = false;
    planner.optimal = false;
    planner.init = InitialGrasp::kRandom;  // Alg. 10
    for (std::size_t preshape = 0; preshape < hand.preshapes().size(); ++preshape) {
      planner.preshape = static_cast<int>(preshape);
      planners.push_back(planner);
    }
    if (planner.check_goal_collision) finger_collider = std::make_shared<const FingerCollider>(hand, planner.goal_collision);
  }

  // Alg. 9 for the poses of voxel v: every orientation, and every preshape of it.
  void Voxel(std::int64_t v, ThreadScratch& sc, VoxelOutput& vo) const {
    const int n_o = static_cast<int>(R_OP.size());
    const int n_s = static_cast<int>(planners.size());
    vo.stats.potential = static_cast<std::int64_t>(n_o) * n_s;
    const Eigen::Vector3d p_v = grid.Center(v);
    const Eigen::AlignedBox3d& obj_box = object.bbox_O();
    if (params.cull && BoxDistance(obj_box, p_v) > cull_radius) {
      vo.stats.unreachable = vo.stats.potential;
      return;
    }
    for (int o = 0; o < n_o; ++o) {
      if (params.cull) {
        Eigen::AlignedBox3d b = orientation_box[static_cast<std::size_t>(o)];
        b.translate(p_v);
        if (!b.intersects(obj_box)) {
          vo.stats.unreachable += n_s;
          continue;
        }
      }
      Eigen::Isometry3d X_OP = Eigen::Isometry3d::Identity();
      X_OP.linear() = R_OP[static_cast<std::size_t>(o)];
      X_OP.translation() = p_v;
      for (int ps = 0; ps < n_s; ++ps) {
        ++vo.evaluated;
        if (colliders[static_cast<std::size_t>(ps)].Collides(object, X_OP, sc.colliders[static_cast<std::size_t>(ps)])) {
          ++vo.stats.collision;  // Alg. 9 line 3
          continue;
        }
        const std::uint64_t seed = PoseSeedOf(params.seed, static_cast<std::uint64_t>(v), static_cast<std::uint64_t>(o),
                                              static_cast<std::uint64_t>(ps), static_cast<std::uint64_t>(n_o),
                                              static_cast<std::uint64_t>(n_s));
        PlanPose(hand, ws, object, index, X_OP, planners[static_cast<std::size_t>(ps)], seed, sc.planner, sc.result);
        const PlanResult& res = sc.result;
        switch (res.status) {
          case PlanStatus::kCollision: ++vo.stats.collision; continue;
          case PlanStatus::kNoReachablePoints: ++vo.stats.unreachable; continue;
          case PlanStatus::kOneFinger: ++vo.stats.one_finger; continue;
          case PlanStatus::kNoInitialFc: ++vo.stats.no_fc; continue;
          case PlanStatus::kGoalCollision: ++vo.stats.goal_collision; continue;
          case PlanStatus::kOk: break;
        }
        ++vo.stats.valid;
        vo.poses.push_back(ToMapPose(v, o, ps, res));
      }
    }
  }

  MapPose ToMapPose(std::int64_t v, int o, int ps, const PlanResult& res) const {
    const int nf = static_cast<int>(hand.fingers().size());
    const Eigen::VectorXd& q_open = hand.preshapes()[static_cast<std::size_t>(ps)].q;
    constexpr float kNan = std::numeric_limits<float>::quiet_NaN();
    auto f3 = [](const Eigen::Vector3d& x) {
      return std::array<float, 3>{static_cast<float>(x.x()), static_cast<float>(x.y()), static_cast<float>(x.z())};
    };
    MapPose mp;
    mp.voxel = static_cast<std::uint32_t>(v);
    mp.orientation = static_cast<std::uint16_t>(o);
    mp.preshape = static_cast<std::uint8_t>(ps);
    mp.palm_offset = f3(res.palm_shift_O);
    mp.epsilon = static_cast<float>(res.icr.epsilon);
    mp.max_weight = static_cast<float>(res.weight_torque_limited);
    mp.safe_weight = static_cast<float>(res.weight_safe);
    mp.region_size.assign(static_cast<std::size_t>(nf), 0);
    mp.contact_p.assign(static_cast<std::size_t>(nf), {kNan, kNan, kNan});
    mp.contact_n.assign(static_cast<std::size_t>(nf), {kNan, kNan, kNan});
    mp.contact_link.assign(static_cast<std::size_t>(nf), -1);
    mp.patch_p.assign(static_cast<std::size_t>(nf * kMapPatchContacts), {kNan, kNan, kNan});
    mp.patch_n.assign(static_cast<std::size_t>(nf * kMapPatchContacts), {kNan, kNan, kNan});
    mp.patch_link.assign(static_cast<std::size_t>(nf * kMapPatchContacts), -1);
    mp.q_goal.resize(static_cast<std::size_t>(q_open.size()));
    for (int j = 0; j < q_open.size(); ++j) mp.q_goal[static_cast<std::size_t>(j)] = static_cast<float>(q_open[j]);
    for (std::size_t i = 0; i < res.fingers.size(); ++i) {
      const int f = res.fingers[i];
      const auto fu = static_cast<std::size_t>(f);
      mp.finger_mask = static_cast<std::uint16_t>(mp.finger_mask | (1u << f));
      mp.region_size[fu] = static_cast<std::uint16_t>(std::min<std::size_t>(res.icr.regions[i].size(), 65535));
      const auto& g = res.goal[i];
      mp.contact_p[fu] = f3(g.p_O);
      mp.contact_n[fu] = f3(g.n_O);
      mp.contact_link[fu] = static_cast<std::int16_t>(g.method == hands::GraspMethod::kIcr ? hand.fingers()[fu].tip_link : g.link);
      for (int k = 1; k < g.num_contacts && k <= kMapPatchContacts; ++k) {
        const std::size_t slot = fu * kMapPatchContacts + static_cast<std::size_t>(k - 1);
        mp.patch_p[slot] = f3(g.contacts[static_cast<std::size_t>(k)].p_O);
        mp.patch_n[slot] = f3(g.contacts[static_cast<std::size_t>(k)].n_O);
        mp.patch_link[slot] = static_cast<std::int16_t>(g.contacts[static_cast<std::size_t>(k)].link);
      }
      const auto& dofs = hand.fingers()[fu].dofs;
      for (std::size_t k = 0; k < dofs.size(); ++k)
        mp.q_goal[static_cast<std::size_t>(dofs[k])] = static_cast<float>(g.q[static_cast<int>(k)]);
    }
    return mp;
  }
};

MapComputation::MapComputation(const hands::HandModel& hand, const hands::HandWorkspace& ws,
                               const objects::ObjectModel& object, const MapParams& params)
    : impl_(std::make_unique<Impl>(hand, ws, object, params)) {}
MapComputation::~MapComputation() = default;
const MapGrid& MapComputation::grid() const { return impl_->grid; }
const std::vector<Eigen::Matrix3d>& MapComputation::orientations() const { return impl_->R_OP; }
double MapComputation::l_hand() const { return impl_->l_hand; }
const MapParams& MapComputation::params() const { return impl_->params; }

MapChunk MapComputation::Compute(std::int64_t first_voxel, std::int64_t last_voxel, const MapBuildOptions& options) const {
  const auto t_start = Clock::now();
  const Impl& im = *impl_;
  const std::int64_t n_c = im.grid.num_voxels();
  const std::int64_t first = std::clamp<std::int64_t>(first_voxel, 0, n_c);
  const std::int64_t last = std::clamp<std::int64_t>(last_voxel, first, n_c);
  const int n_o = static_cast<int>(im.R_OP.size() * im.planners.size());
  std::vector<VoxelOutput> out(static_cast<std::size_t>(last - first));
  oneapi::tbb::enumerable_thread_specific<ThreadScratch> scratch([&] {
    ThreadScratch s;
    s.colliders.resize(im.colliders.size());
    s.planner.finger_collider = im.finger_collider;
    s.planner.closing_hand = im.closing_hand;
    s.planner.closing_object = im.closing_object;
    return s;
  });
  std::atomic<std::int64_t> done{0}, valid{0};
  std::atomic<bool> cancelled{false};

  auto work = [&](std::int64_t v) {
    if (options.cancel && options.cancel->load(std::memory_order_relaxed)) {
      cancelled = true;
      return;
    }
    VoxelOutput& vo = out[static_cast<std::size_t>(v - first)];
    im.Voxel(v, scratch.local(), vo);
    done.fetch_add(n_o, std::memory_order_relaxed);
    valid.fetch_add(vo.stats.valid, std::memory_order_relaxed);
  };

  const std::int64_t total = (last - first) * n_o;
  std::mutex m;
  std::condition_variable cv;
  bool finished = false;
  std::exception_ptr failure;
  std::thread runner([&] {
    try {
      oneapi::tbb::task_arena arena(options.threads > 0 ? options.threads : oneapi::tbb::task_arena::automatic);
      arena.execute([&] {
        oneapi::tbb::parallel_for(oneapi::tbb::blocked_range<std::int64_t>(first, last, 1),
                                  [&](const oneapi::tbb::blocked_range<std::int64_t>& r) {
                                    for (std::int64_t v = r.begin(); v != r.end(); ++v) work(v);
                                  });
      });
    } catch (...) {
      failure = std::current_exception();
    }
    {
      std::lock_guard lock(m);
      finished = true;
    }
    cv.notify_all();
  });
  auto report = [&] {
    if (!options.progress) return;
    MapProgress p;
    p.done_poses = done.load();
    p.total_poses = total;
    p.valid = valid.load();
    p.seconds = std::chrono::duration<double>(Clock::now() - t_start).count();
    options.progress(p);
  };
  {
    std::unique_lock lock(m);
    while (!finished) {
      cv.wait_for(lock, std::chrono::duration<double>(std::max(0.05, options.progress_interval)));
      if (!finished) {
        lock.unlock();
        report();
        lock.lock();
      }
    }
  }
  runner.join();
  if (failure) std::rethrow_exception(failure);
  report();

  MapChunk chunk;
  chunk.first_voxel = first;
  chunk.last_voxel = last;
  chunk.complete = !cancelled;
  for (auto& vo : out) {
    chunk.stats += vo.stats;
    chunk.evaluated += vo.evaluated;
    for (auto& p : vo.poses) chunk.poses.push_back(std::move(p));
  }
  chunk.seconds = std::chrono::duration<double>(Clock::now() - t_start).count();
  return chunk;
}

GraspMap MapComputation::Assemble(std::vector<MapChunk> chunks) const {
  const Impl& im = *impl_;
  GraspMap map;
  map.grid = im.grid;
  map.k_z = im.params.k_z;
  map.k_xy = im.params.k_xy;
  map.l_hand = im.l_hand;
  for (const auto& R : im.R_OP) map.orientations.push_back(Eigen::Quaterniond(R).cast<float>());
  map.num_fingers = static_cast<int>(im.hand.fingers().size());
  map.num_preshapes = static_cast<int>(im.planners.size());
  map.num_joints = static_cast<int>(im.hand.q_open().size());
  std::sort(chunks.begin(), chunks.end(), [](const MapChunk& a, const MapChunk& b) { return a.first_voxel < b.first_voxel; });
  std::int64_t next = 0;
  for (auto& c : chunks) {
    Require(c.complete, "map chunk of voxels {}..{} is incomplete", c.first_voxel, c.last_voxel);
    Require(c.first_voxel == next, "map chunks leave voxels {}..{} uncovered or covered twice", next, c.first_voxel);
    next = c.last_voxel;
    map.stats += c.stats;
    map.evaluated += c.evaluated;
    map.compute_seconds += c.seconds;
    for (auto& p : c.poses) map.poses.push_back(std::move(p));
  }
  Require(next == im.grid.num_voxels(), "map chunks end at voxel {}; the grid has {}", next, im.grid.num_voxels());
  IndexGraspMap(map);
  return map;
}

GraspMap BuildGraspMap(const hands::HandModel& hand, const hands::HandWorkspace& ws, const objects::ObjectModel& object,
                       const MapParams& params, const MapBuildOptions& options) {
  const MapComputation computation(hand, ws, object, params);
  MapChunk chunk = computation.Compute(0, computation.grid().num_voxels(), options);
  Require(chunk.complete, "map computation cancelled");
  std::vector<MapChunk> chunks;
  chunks.push_back(std::move(chunk));
  return computation.Assemble(std::move(chunks));
}

void IndexGraspMap(GraspMap& map) {
  const std::int64_t n_c = map.grid.num_voxels();
  std::vector<std::uint32_t> voxels(map.poses.size());
  for (std::size_t i = 0; i < map.poses.size(); ++i) {
    const auto v = map.poses[i].voxel;
    Require(v < n_c, "pose {} has voxel {}; the grid has {}", i, v, n_c);
    if (i > 0) {
      const auto& a = map.poses[i - 1];
      const auto& b = map.poses[i];
      Require(a.voxel < v || (a.voxel == v && (a.orientation < b.orientation ||
                                                (a.orientation == b.orientation && a.preshape < b.preshape))),
              "poses not sorted by (voxel, orientation, preshape) at pose {}", i);
    }
    voxels[i] = v;
  }
  IndexPosesByVoxel(voxels, n_c, map.valid_count, map.first_pose);
  map.nearest_valid = NearestValidVoxels(map.grid.n, map.valid_count);
}

std::vector<std::int32_t> NearestValidVoxels(const Eigen::Vector3i& n, const std::vector<std::uint16_t>& valid) {
  const std::int64_t total = static_cast<std::int64_t>(n.x()) * n.y() * n.z();
  Require(static_cast<std::int64_t>(valid.size()) == total, "nearest valid voxels: {} flags for {} voxels", valid.size(), total);
  constexpr double kInf = std::numeric_limits<double>::infinity();
  // d: squared distance (voxel units) to the nearest site found so far; site: its index.
  std::vector<double> d(static_cast<std::size_t>(total), kInf);
  std::vector<std::int32_t> site(static_cast<std::size_t>(total), -1);
  for (std::int64_t v = 0; v < total; ++v)
    if (valid[static_cast<std::size_t>(v)]) {
      d[static_cast<std::size_t>(v)] = 0.0;
      site[static_cast<std::size_t>(v)] = static_cast<std::int32_t>(v);
    }
  const std::array<std::int64_t, 3> stride = {static_cast<std::int64_t>(n.y()) * n.z(), n.z(), 1};
  const auto max_len = static_cast<std::size_t>(n.maxCoeff());
  std::vector<double> f(max_len), out_d(max_len);
  std::vector<std::int32_t> fs(max_len), out_s(max_len);
  DistanceTransformScratch scratch;
  // One pass per axis (z, y, x) of core's squared distance transform, carrying the site
  // of the minimising voxel.
  for (int axis = 2; axis >= 0; --axis) {
    const auto len = static_cast<std::size_t>(n(axis));
    const std::int64_t s = stride[static_cast<std::size_t>(axis)];
    for (std::int64_t base = 0; base < total; ++base) {
      // Line starts: index with coordinate 0 along `axis`.
      const Eigen::Vector3i c((int)(base / stride[0]), (int)((base % stride[0]) / n.z()), (int)(base % n.z()));
      if (c(axis) != 0) continue;
      for (std::size_t q = 0; q < len; ++q) {
        const auto idx = static_cast<std::size_t>(base + static_cast<std::int64_t>(q) * s);
        f[q] = d[idx];
        fs[q] = site[idx];
      }
      SquaredDistanceTransform1d(std::span<const double>(f.data(), len), std::span<const std::int32_t>(fs.data(), len),
                                 std::span<double>(out_d.data(), len), std::span<std::int32_t>(out_s.data(), len), scratch);
      for (std::size_t q = 0; q < len; ++q) {
        const auto idx = static_cast<std::size_t>(base + static_cast<std::int64_t>(q) * s);
        d[idx] = out_d[q];
        site[idx] = out_s[q];
      }
    }
  }
  return site;
}

}  // namespace graspmap::pipeline
