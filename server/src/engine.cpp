// The query engine: thesis 4.3.1 (point of interest, approach line, rating lambda) and
// 4.3.3 (nearest valid voxel, precomputed in the map file).
#include "graspmap/server/engine.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <span>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "graspmap/core/error.h"
#include "graspmap/core/process.h"
#include "graspmap/core/inscribed_cylinder.h"
#include "graspmap/core/segment_box.h"
#include "graspmap/store/export.h"

namespace graspmap::server {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr double kSameDirection = 1e-9;     // gravity directions treated as equal (1 - cos)
constexpr double kCylinderSpacing = 0.003;  // m, samples on the stored mesh for other gravity
constexpr std::size_t kCylinderCache = 8;
constexpr std::size_t kWeightCache = 8;  // gravity directions whose per-row weights are kept
// A served map's box is at most this big (m) and this far from the object's origin: a
// hand's reach around an object is a few metres at most.
constexpr double kMaxMapExtent = 100.0;
// Surface samples for other gravity directions (24 B each): 4e6 are 96 MB; a YCB object at
// 3 mm has a few thousand.
constexpr double kMaxSurfaceSamples = 4e6;

Eigen::Vector3d Vec(const std::array<double, 3>& a) { return {a[0], a[1], a[2]}; }

// /hand as core's HandTree (the store has checked every index and unit).
HandTree TreeOf(const store::HandGeometry& h, int num_dofs, const std::string& where) {
  HandTree tree;
  tree.num_dofs = num_dofs;
  tree.palm = h.palm_link;
  for (std::size_t l = 0; l < h.num_links(); ++l) {
    HandTreeLink link;
    link.name = h.link_names[l];
    link.parent = h.link_parent[l];
    const double* o = &h.joint_origin[7 * l];
    link.X_PJ.linear() = Eigen::Quaterniond(o[3], o[4], o[5], o[6]).normalized().toRotationMatrix();
    link.X_PJ.translation() = Eigen::Vector3d(o[0], o[1], o[2]);
    link.axis_J = Eigen::Vector3d(h.joint_axis[3 * l], h.joint_axis[3 * l + 1], h.joint_axis[3 * l + 2]).normalized();
    link.kind = static_cast<TreeJointKind>(h.joint_kind[l]);
    link.dof = h.joint_dof[l];
    link.coeff = h.joint_coeff[l];
    link.offset = h.joint_offset[l];
    tree.links.push_back(std::move(link));
  }
  Validate(tree, where);
  return tree;
}

double Angle(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double na = a.norm(), nb = b.norm();
  if (na < 1e-15 || nb < 1e-15) return 0.0;
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

// Rotation angle of a unit quaternion, in [0, pi].
double RotationAngle(const Eigen::Quaterniond& q) { return 2.0 * std::atan2(q.vec().norm(), std::abs(q.w())); }

// The twist of q about the unit axis (swing-twist decomposition), as an angle in [0, pi].
// Undefined for a half-turn swing (w and the axial part both zero): 0.
double TwistAngle(const Eigen::Quaterniond& q, const Eigen::Vector3d& axis) {
  const double axial = q.vec().dot(axis);
  if (std::abs(axial) < 1e-15 && std::abs(q.w()) < 1e-15) return 0.0;
  return 2.0 * std::atan2(std::abs(axial), std::abs(q.w()));
}

void RequireFinite(double v, const char* field) { RequireRequest(std::isfinite(v), "{} = {}; need a finite number", field, v); }

void RequireFinite(const Eigen::Vector3d& v, const char* field) {
  RequireRequest(v.allFinite(), "{} = ({}, {}, {}); need finite numbers", field, v.x(), v.y(), v.z());
}

void RequireUnit(const Eigen::Quaterniond& q, const char* field) {
  RequireRequest(q.coeffs().allFinite(), "{} = ({}, {}, {}, {}); need finite numbers", field, q.w(), q.x(), q.y(), q.z());
  RequireRequest(std::abs(q.norm() - 1.0) <= kQuatTolerance, "{} has norm {}; need a unit quaternion (within {})", field, q.norm(),
          kQuatTolerance);
}

// Where the ray p + t v (t >= 0) enters the box; empty when it misses. p is outside.
std::optional<Eigen::Vector3d> EnterBox(const Eigen::AlignedBox3d& box, const Eigen::Vector3d& p, const Eigen::Vector3d& v) {
  double t0 = 0.0, t1 = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (std::abs(v[a]) < 1e-300) {
      if (p[a] < box.min()[a] || p[a] > box.max()[a]) return std::nullopt;
      continue;
    }
    double ta = (box.min()[a] - p[a]) / v[a], tb = (box.max()[a] - p[a]) / v[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return std::nullopt;
  }
  return p + t0 * v;
}

// Whether the segment a + t (b - a), t in [0, 1], meets the box [-g, g] (slab test);
// inv_ab is 1 / (b - a) per axis (inf where b - a is 0).
bool SegmentMeetsBox(const Eigen::Vector3d& a, const Eigen::Vector3d& inv_ab, const Eigen::Vector3d& g) {
  double t0 = 0.0, t1 = 1.0;
  for (int i = 0; i < 3; ++i) {
    if (std::isinf(inv_ab[i])) {
      if (std::abs(a[i]) > g[i]) return false;
      continue;
    }
    double lo = (-g[i] - a[i]) * inv_ab[i], hi = (g[i] - a[i]) * inv_ab[i];
    if (lo > hi) std::swap(lo, hi);
    t0 = std::max(t0, lo);
    t1 = std::min(t1, hi);
    if (t0 > t1) return false;
  }
  return true;
}

// Whether the sphere of radius r swept from a to b (box frame) meets the box [-h, h]:
// quick answers first (the midpoint's sphere of reach r + half_ab, the segment against
// the box grown by r, the ends), the exact distance only when they do not decide.
// half_ab is |b - a| / 2, inv_ab as for SegmentMeetsBox.
bool SweptSphereMeetsBox(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double half_ab, const Eigen::Vector3d& inv_ab,
                         const Eigen::Vector3d& h, double r) {
  auto dist2 = [&](const Eigen::Vector3d& p) { return (p.cwiseAbs() - h).cwiseMax(0.0).squaredNorm(); };
  if (half_ab == 0.0) return dist2(a) <= r * r;
  const double reach = r + half_ab;
  if (dist2(0.5 * (a + b)) > reach * reach) return false;
  if (!SegmentMeetsBox(a, inv_ab, h.array() + r)) return false;
  if (dist2(a) <= r * r || dist2(b) <= r * r) return true;
  return SegmentBoxSquaredDistance(a, b, h) <= r * r;
}

Eigen::Vector3d Inverse(const Eigen::Vector3d& d) {
  return d.unaryExpr([](double x) { return x == 0.0 ? std::numeric_limits<double>::infinity() : 1.0 / x; });
}

// Which obstacles of the scene the sphere of radius r swept from a to b (object frame)
// meets, among those listed (all when `only` is null); the first hit ends the search
// unless `hit` collects them.
bool SweptSphereHits(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double r, const LocalScene& scene,
                     const std::vector<int>* only_planes, const std::vector<int>* only_boxes, std::vector<int>* planes_hit,
                     std::vector<int>* boxes_hit) {
  bool any = false;
  auto plane = [&](int i) {
    const auto& p = scene.planes[static_cast<std::size_t>(i)];
    if (std::min(p.n_W.dot(a), p.n_W.dot(b)) - p.offset > r) return false;
    if (planes_hit) planes_hit->push_back(i);
    return any = true;
  };
  auto box = [&](int i) {
    const auto k = static_cast<std::size_t>(i);
    // The box's circumscribed sphere against the segment, in O: most spheres are far.
    const Eigen::Vector3d c = scene.box_bounds[k].head<3>();
    const Eigen::Vector3d ab = b - a;
    const double len2 = ab.squaredNorm();
    const double t = len2 > 0.0 ? std::clamp((c - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    const double reach = r + scene.box_bounds[k].w();
    if ((a + t * ab - c).squaredNorm() > reach * reach) return false;
    const Eigen::Vector3d a_B = scene.X_BO[k] * a, b_B = scene.X_BO[k] * b;
    if (!SweptSphereMeetsBox(a_B, b_B, 0.5 * std::sqrt(len2), Inverse(b_B - a_B), scene.half_extents[k], r)) return false;
    if (boxes_hit) boxes_hit->push_back(i);
    return any = true;
  };
  const bool collect = planes_hit || boxes_hit;
  if (only_planes) {
    for (const int i : *only_planes)
      if (plane(i) && !collect) return true;
  } else {
    for (int i = 0; i < static_cast<int>(scene.planes.size()); ++i)
      if (plane(i) && !collect) return true;
  }
  if (only_boxes) {
    for (const int i : *only_boxes)
      if (box(i) && !collect) return true;
  } else {
    for (int i = 0; i < static_cast<int>(scene.X_BO.size()); ++i)
      if (box(i) && !collect) return true;
  }
  return any;
}

// A sphere holding the spheres (centre, radius) of the range: about their centres' box
// centre, a little enlarged so that rounding never leaves one outside.
Eigen::Vector4d BoundingSphere(std::span<const Eigen::Vector4d> spheres) {
  Eigen::AlignedBox3d box;
  for (const auto& sp : spheres) box.extend(Eigen::Vector3d(sp.head<3>()));
  const Eigen::Vector3d c = box.center();
  double r = 0.0;
  for (const auto& sp : spheres) r = std::max(r, (Eigen::Vector3d(sp.head<3>()) - c).norm() + sp.w());
  return {c.x(), c.y(), c.z(), r * (1.0 + 1e-12) + 1e-12};
}

// The cover's second level: median splits along the longest side of the centres' box
// until a range holds at most kClusterSpheres (a link near an obstacle then tests its
// clusters' bounds, and only the spheres of the clusters that meet it).
constexpr std::uint32_t kClusterSpheres = 16;
template <class Cluster>
void ClusterSpheres(std::vector<Eigen::Vector4d>& s, std::uint32_t begin, std::uint32_t end, std::vector<Cluster>& out) {
  if (end == begin) return;
  if (end - begin <= kClusterSpheres) {
    out.push_back({BoundingSphere(std::span(s).subspan(begin, end - begin)), begin, end});
    return;
  }
  Eigen::AlignedBox3d box;
  for (std::uint32_t i = begin; i < end; ++i) box.extend(Eigen::Vector3d(s[i].head<3>()));
  Eigen::Index axis = 0;
  box.sizes().maxCoeff(&axis);
  const std::uint32_t mid = begin + (end - begin) / 2;
  std::nth_element(s.begin() + begin, s.begin() + mid, s.begin() + end,
                   [axis](const Eigen::Vector4d& a, const Eigen::Vector4d& b) { return a[axis] < b[axis]; });
  ClusterSpheres(s, begin, mid, out);
  ClusterSpheres(s, mid, end, out);
}

// Whether the sphere (c_L, r) of a link, swept as the link's obstacles say (WeightScratch),
// meets the listed obstacles (all when the lists are null); the hit ones are collected
// when `planes_hit` and `boxes_hit` are given, else the first hit ends the search.
bool LinkSphereHits(const Eigen::Vector3d& c_L, double r, const WeightScratch& sc, const std::vector<int>* only_planes,
                    const std::vector<int>* only_boxes, std::vector<int>* planes_hit, std::vector<int>* boxes_hit) {
  bool any = false;
  auto plane = [&](int i) {
    const auto& p = sc.link_planes[static_cast<std::size_t>(i)];
    if (p.n_L.dot(c_L) + p.k > r) return false;
    if (planes_hit) planes_hit->push_back(i);
    return any = true;
  };
  auto box = [&](int i) {
    const auto& b = sc.link_boxes[static_cast<std::size_t>(i)];
    const Eigen::Vector3d end = b.X_BL * c_L;
    if (!SweptSphereMeetsBox(end + b.sweep_B, end, b.half_sweep, b.inv_sweep_B, b.half_extents, r)) return false;
    if (boxes_hit) boxes_hit->push_back(i);
    return any = true;
  };
  const bool collect = planes_hit != nullptr;
  const int np = only_planes ? static_cast<int>(only_planes->size()) : static_cast<int>(sc.link_planes.size());
  for (int j = 0; j < np; ++j)
    if (plane(only_planes ? (*only_planes)[static_cast<std::size_t>(j)] : j) && !collect) return true;
  const int nb = only_boxes ? static_cast<int>(only_boxes->size()) : static_cast<int>(sc.link_boxes.size());
  for (int j = 0; j < nb; ++j)
    if (box(only_boxes ? (*only_boxes)[static_cast<std::size_t>(j)] : j) && !collect) return true;
  return any;
}

// Eq. 4.8: the point of interest. "Within the object" is the projection onto the gravity
// line through the CM falling between the cylinder's faces; then p_o is on the cylinder's
// side, offset by r_c from the projection towards the hand.
Eigen::Vector3d PointOfInterest(const GravityCylinder& c, const Eigen::Vector3d& com, const Eigen::Vector3d& p_msr) {
  const double h = (p_msr - com).dot(c.up_O);
  if (h > c.h_t) return com + c.h_t * c.up_O;
  if (h < -c.h_b) return com - c.h_b * c.up_O;
  const Eigen::Vector3d p_pr = com + h * c.up_O;
  const Eigen::Vector3d out = p_msr - p_pr;
  const double n = out.norm();
  return n > 1e-12 ? Eigen::Vector3d(p_pr + c.r_c * out / n) : p_pr;
}

// Eq. 4.9: the major axis a for a hand at p_r.
Eigen::Vector3d MajorAxis(const GravityCylinder& c, const Eigen::Vector3d& com, const Eigen::Vector3d& p_r) {
  const double h = (p_r - com).dot(c.up_O);
  const Eigen::Vector3d p_pr = com + h * c.up_O;
  return (h <= c.h_t && h >= -c.h_b) ? Eigen::Vector3d(p_pr - p_r) : Eigen::Vector3d(com - p_pr);
}

// The request in the object frame.
struct Local {
  Eigen::Vector3d p_msr, v, up;
  Eigen::Quaterniond R_init;
};

Local ToObjectFrame(const RateRequest& r) {
  const Eigen::Isometry3d X_OW = r.X_WO.inverse();
  Local l;
  l.p_msr = X_OW * r.X_WE.translation();
  l.v = X_OW.linear() * r.v_user_W;
  // (Scaled first: a gravity of 1e300 is the same direction as one of 1.)
  l.up = -(X_OW.linear() * r.gravity_W.stableNormalized()).normalized();
  l.R_init = Eigen::Quaterniond(X_OW.linear()) * r.R_init_W.normalized();
  return l;
}

// Rates scratch.candidates (rows) in place: raw criteria, then the normalisations of eq.
// 4.14 over the candidate set, then lambda (eq. 4.13).
// f3 uses the weight of `kind` along the request's gravity (ServedMap::WeightAlong):
// safe_weight by default, so that a fixture is guided to grasps the map promises as
// liftable (issue 39); kMax is the thesis's f3.
// DeadlineError once `deadline` has passed; `done` of `total` name the progress.
void CheckDeadline(std::chrono::steady_clock::time_point deadline, std::size_t done, std::size_t total, const char* what) {
  if (deadline != std::chrono::steady_clock::time_point::max() && std::chrono::steady_clock::now() > deadline)
    throw DeadlineError(fmt::format("the deadline passed after {} of {} candidates {}", done, total, what));
}
constexpr std::size_t kDeadlineStride = 64;  // candidates between deadline checks (a clock read is ~20 ns)

void Rate(const ServedMap& map, const Local& l, const GravityCylinder& c, const RatingWeights& w, WeightKind kind,
          std::vector<RatedPose>& candidates, WeightScratch& scratch, std::chrono::steady_clock::time_point deadline) {
  const auto& d = map.data();
  const auto F = static_cast<std::size_t>(d.num_fingers);
  double max_q = 0.0, max_z = 0.0, max_m = 0.0;
  std::size_t done = 0;
  for (auto& rp : candidates) {
    if (done++ % kDeadlineStride == 0) CheckDeadline(deadline, done - 1, candidates.size(), "rated");
    rp.weight = map.WeightAlong(rp.row, -l.up, kind, scratch);
    max_q = std::max(max_q, static_cast<double>(d.epsilon[rp.row]));
    max_m = std::max(max_m, rp.weight);
    double z = 0.0;
    for (std::size_t f = 0; f < F; ++f) z += d.region_size[rp.row * F + f];
    max_z = std::max(max_z, z);
  }
  const Eigen::Quaterniond R_init_inv = l.R_init.conjugate();
  const Eigen::Vector3d& a_P = map.approach_axis_P();
  auto normalised = [](double max, double value) { return max > 0.0 ? kTwoPi * (max - value) / max : 0.0; };
  for (auto& rp : candidates) {
    const std::uint32_t row = rp.row;
    const Eigen::Quaterniond& R_OP = map.R_OP(d.orientation[row]);
    const Eigen::Vector3d p_r = map.VoxelCenter(d.voxel[row]);
    double z = 0.0;
    for (std::size_t f = 0; f < F; ++f) z += d.region_size[row * F + f];
    RatingTerms& t = rp.terms;
    t.f1 = normalised(max_q, d.epsilon[row]);
    t.f2 = normalised(max_z, z);
    t.f3 = normalised(max_m, rp.weight);
    t.theta_align = Angle(MajorAxis(c, map.com_O(), p_r), R_OP * a_P);
    const Eigen::Quaterniond R12 = R_init_inv * R_OP;  // eq. 4.10
    t.theta_tot = RotationAngle(R12);                   // eq. 4.11, 4.12: the angle beta
    t.theta_roll = TwistAngle(R12, a_P);                // roll about the hand axis
    rp.lambda = std::exp(-(t.f1 + t.f2 + t.f3 + w.w4 * std::abs(t.theta_align) + w.w5 * std::abs(t.theta_tot) +
                           w.w6 * std::abs(t.theta_roll)));
  }
}

// Best first; equal ratings by row, so that results are deterministic.
bool Better(const RatedPose& a, const RatedPose& b) { return a.lambda > b.lambda || (a.lambda == b.lambda && a.row < b.row); }

void AddVoxelPoses(const store::MapData& d, std::int64_t v, std::vector<RatedPose>& out) {
  for (std::uint32_t row = d.first_pose[static_cast<std::size_t>(v)]; row < d.first_pose[static_cast<std::size_t>(v) + 1];
       ++row) {
    RatedPose rp;
    rp.row = row;
    out.push_back(rp);
  }
}

std::vector<RatedPose> Ranked(std::vector<RatedPose>& candidates, int limit) {
  const std::size_t k = std::min(candidates.size(), static_cast<std::size_t>(std::max(0, limit)));
  std::partial_sort(candidates.begin(), candidates.begin() + static_cast<std::ptrdiff_t>(k), candidates.end(), Better);
  std::vector<RatedPose> out(candidates.begin(), candidates.begin() + static_cast<std::ptrdiff_t>(k));
  for (std::size_t i = 0; i < out.size(); ++i) out[i].rank = static_cast<int>(i) + 1;
  return out;
}

}  // namespace

const char* ToString(RateReason r) {
  switch (r) {
    case RateReason::kTargetFound: return "target_found";
    case RateReason::kOutsideMovingAway: return "outside_moving_away";
    case RateReason::kOutsideNotMoving: return "outside_not_moving";
    case RateReason::kNoValidPoses: return "no_valid_poses";
    case RateReason::kBelowMinWeight: return "below_min_weight";
  }
  return "?";
}

// The stored object against the grid (issue 43, findings 5 and 6): a map whose digest is
// valid may still be crafted. Its display mesh, CM and inscribed cylinder must lie in the
// map's box (the grid is the object's box grown by the hand's reach), and the mesh's
// surface samples for other gravity directions must stay few: an inscribed cylinder of
// 5e7 m made each rating sample an approach line of 1e9 voxels, a mesh scaled x1000 asked
// for 4.9 GB of samples, a p_min of 1e300 offered poses 1e300 m away.
void ServedMap::CheckObjectGeometry(const store::ObjectGeometry& og, const TriangleMesh& mesh) const {
  const std::string& f = file_.string();
  Require(box_O_.min().allFinite() && box_O_.max().allFinite() && box_O_.sizes().maxCoeff() <= kMaxMapExtent,
          "{}: /grid spans ({}, {}, {}) to ({}, {}, {}); need a box within {} m", f, box_O_.min().x(), box_O_.min().y(),
          box_O_.min().z(), box_O_.max().x(), box_O_.max().y(), box_O_.max().z(), kMaxMapExtent);
  Require(box_O_.min().cwiseAbs().maxCoeff() <= kMaxMapExtent, "{}: /grid p_min = ({}, {}, {}); need within +-{} m of the object",
          f, box_O_.min().x(), box_O_.min().y(), box_O_.min().z(), kMaxMapExtent);
  const Eigen::AlignedBox3d near = Eigen::AlignedBox3d(box_O_.min() - Eigen::Vector3d::Constant(data_.resolution),
                                                       box_O_.max() + Eigen::Vector3d::Constant(data_.resolution));
  Require(near.contains(com_O_), "{}: com_O = ({}, {}, {}) lies outside the map's box ({}, {}, {}) to ({}, {}, {})", f, com_O_.x(),
          com_O_.y(), com_O_.z(), box_O_.min().x(), box_O_.min().y(), box_O_.min().z(), box_O_.max().x(), box_O_.max().y(),
          box_O_.max().z());
  for (std::size_t i = 0; i + 2 < og.vertices.size(); i += 3) {
    const Eigen::Vector3d v(og.vertices[i], og.vertices[i + 1], og.vertices[i + 2]);
    Require(v.allFinite() && near.contains(v), "{}: /object/vertices row {} = ({}, {}, {}) lies outside the map's box", f, i / 3,
            v.x(), v.y(), v.z());
  }
  // The cylinder lies in the object, so in the box (the display mesh may be decimated).
  const GravityCylinder& c = og.cylinder;
  const double reach = box_O_.sizes().norm();
  Require(c.up_O.allFinite() && std::abs(c.up_O.norm() - 1.0) < 1e-3, "{}: /object cylinder up_O = ({}, {}, {}); need a unit vector",
          f, c.up_O.x(), c.up_O.y(), c.up_O.z());
  for (const auto& [v, name] : {std::pair{c.r_c, "r_c"}, std::pair{c.h_t, "h_t"}, std::pair{c.h_b, "h_b"}})
    Require(std::isfinite(v) && v >= 0.0 && v <= reach, "{}: /object cylinder {} = {} m; need 0..{} m (the map box's diagonal)", f, name,
            v, reach);
  // Surface samples at kCylinderSpacing: about area / spacing^2 of them.
  double area = 0.0;
  for (const auto& t : mesh.triangles)
    area += 0.5 * (mesh.vertices[static_cast<std::size_t>(t[1])] - mesh.vertices[static_cast<std::size_t>(t[0])])
                      .cross(mesh.vertices[static_cast<std::size_t>(t[2])] - mesh.vertices[static_cast<std::size_t>(t[0])])
                      .norm();
  const double samples = 2.0 * area / (kCylinderSpacing * kCylinderSpacing) + static_cast<double>(mesh.vertices.size());
  Require(samples <= kMaxSurfaceSamples, "{}: /object's display mesh has {:.3g} m^2 of surface, {:.3g} samples at {} m; need at most {:.3g}",
          f, area, samples, kCylinderSpacing, kMaxSurfaceSamples);
}

ServedMap::ServedMap(std::string id, std::filesystem::path file, store::MapData data)
    : id_(std::move(id)), file_(std::move(file)), data_(std::move(data)), grid_(data_.grid()) {
  Require(data_.object.has_value() && data_.attrs.approach_axis_P.has_value(),
          "{}: the map has no /object group or approach_axis_P (written by an older graspmap); rebuild it with "
          "graspmap build to serve it", file_.string());
  Require(data_.resolution > 0.0, "{}: /grid resolution = {}; need > 0", file_.string(), data_.resolution);
  summary_ = store::Summarize(data_);
  const Eigen::Vector3d lo = Vec(data_.p_min);
  const Eigen::Vector3d size(data_.n[0] * data_.resolution, data_.n[1] * data_.resolution, data_.n[2] * data_.resolution);
  box_O_ = Eigen::AlignedBox3d(lo, lo + size);
  com_O_ = Vec(data_.attrs.com_O);
  approach_axis_P_ = Vec(*data_.attrs.approach_axis_P).normalized();
  // The zones of 4.3.2 about the map's centre (the CM): the inscribed and the
  // circumscribed sphere of BB_map.
  d1_ = 0.5 * size.minCoeff();
  d2_ = 0.5 * size.norm() - d1_;
  R_OP_.reserve(data_.num_orientations());
  for (std::size_t o = 0; o < data_.num_orientations(); ++o) {
    const float* q = &data_.orientations[4 * o];
    R_OP_.push_back(Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized());
  }
  const auto& og = *data_.object;
  const TriangleMesh mesh = store::ObjectMesh(og);
  CheckObjectGeometry(og, mesh);
  stored_cylinder_ = og.cylinder;
  stored_cylinder_.up_O.normalize();
  // Another gravity direction than the map's (the object placed otherwise) takes the
  // cylinder from the stored display mesh, sampled at 3 mm: approximate where the mesh
  // was decimated; eq. 4.8 only uses it to tell top, side and bottom approaches apart.
  surface_O_ = SurfaceSamples(mesh, kCylinderSpacing);
  cylinders_.store(std::make_shared<const CylinderCache>());
  weights_.store(std::make_shared<const WeightCache>());
  if (data_.hand) {
    const auto& h = *data_.hand;
    tree_ = TreeOf(h, data_.num_joints, file_.string() + " /hand");
    const auto Q = static_cast<std::size_t>(data_.num_joints);
    for (std::size_t f = 0; f < static_cast<std::size_t>(data_.num_fingers); ++f) {
      std::vector<int> dofs;
      for (std::size_t q = 0; q < Q; ++q)
        if (h.finger_dofs[f * Q + q]) dofs.push_back(static_cast<int>(q));
      Require(dofs.size() <= static_cast<std::size_t>(pipeline::kMaxContactJoints), "{}: /hand finger {} has {} joints; need <= {}",
              file_.string(), f, dofs.size(), pipeline::kMaxContactJoints);
      finger_dofs_.push_back(std::move(dofs));
    }
    grasp_.mu = data_.attrs.mu;
    grasp_.cone_edges = data_.attrs.cone_edges;
    grasp_.contact_model = pipeline::ParseContactModel(h.contact_model);
    grasp_.torsion_coefficient = h.torsion_coefficient;
    grasp_.torque_reference_O = com_O_;
    grasp_.torque_scale = h.torque_scale;
    pipeline::Validate(grasp_, file_.string() + " grasp parameters");
    ray_.rings = h.ray_rings;
    ray_.max_iterations = h.ray_max_iterations;
    ray_.tolerance = h.ray_tolerance;
    ray_.max_normal_force = h.ray_max_normal_force;
    pipeline::Validate(ray_, file_.string() + " /hand ray parameters");
    // The cover per link in clusters, each cluster's and link's bounding sphere, the open
    // hand's link poses.
    link_spheres_.assign(tree_->links.size(), {});
    link_clusters_.assign(tree_->links.size(), {});
    for (std::size_t i = 0; i < h.sphere_radius.size(); ++i)
      link_spheres_[static_cast<std::size_t>(h.sphere_link[i])].emplace_back(h.sphere_center[3 * i], h.sphere_center[3 * i + 1],
                                                                             h.sphere_center[3 * i + 2], h.sphere_radius[i]);
    for (std::size_t l = 0; l < link_spheres_.size(); ++l) {
      auto& spheres = link_spheres_[l];
      link_bounds_.push_back(spheres.empty() ? Eigen::Vector4d(0.0, 0.0, 0.0, -1.0) : BoundingSphere(spheres));
      ClusterSpheres(spheres, 0, static_cast<std::uint32_t>(spheres.size()), link_clusters_[l]);
    }
    Eigen::VectorXd q_open(data_.num_joints);
    for (int k = 0; k < data_.num_joints; ++k) q_open[k] = h.q_open[static_cast<std::size_t>(k)];
    X_PL_open_.resize(tree_->links.size());
    ForwardKinematics(*tree_, q_open, X_PL_open_);
    std::vector<Eigen::Vector4d> buffer;
    open_bound_P_ = HandBound(X_PL_open_, buffer);
  }
}

Eigen::Vector4d ServedMap::HandBound(const std::vector<Eigen::Isometry3d>& X_PL, std::vector<Eigen::Vector4d>& buffer) const {
  buffer.clear();
  for (std::size_t l = 0; l < link_bounds_.size(); ++l) {
    const Eigen::Vector4d& b = link_bounds_[l];
    if (b.w() < 0.0) continue;
    const Eigen::Vector3d c_P = X_PL[l] * Eigen::Vector3d(b.head<3>());
    buffer.emplace_back(c_P.x(), c_P.y(), c_P.z(), b.w());
  }
  return buffer.empty() ? Eigen::Vector4d(0.0, 0.0, 0.0, 0.0) : BoundingSphere(buffer);
}

bool ServedMap::CollidesWithScene(std::uint32_t row, const LocalScene& scene, WeightScratch& sc) const {
  if (!tree_)
    throw MapPreconditionError(fmt::format("{}: the map has no /hand group (written before schema 5), so its hand cannot be "
                                           "placed in a scene; rebuild it with graspmap build", file_.string()));
  if (scene.planes.empty() && scene.X_BO.empty()) return false;
  Eigen::Isometry3d X_OP = Eigen::Isometry3d::Identity();
  X_OP.linear() = R_OP_[data_.orientation[row]].toRotationMatrix();
  X_OP.translation() = VoxelCenter(data_.voxel[row]);
  auto hits = [&](const std::vector<Eigen::Isometry3d>& X_PL, const Eigen::Vector4d& hand_P, const Eigen::Vector3d& sweep) {
    // The whole hand's bounding sphere first: the obstacles it meets are the only ones
    // its links are tested against.
    const Eigen::Vector3d h = X_OP * Eigen::Vector3d(hand_P.head<3>());
    sc.hand_planes.clear();
    sc.hand_boxes.clear();
    if (!SweptSphereHits(h + sweep, h, hand_P.w(), scene, nullptr, nullptr, &sc.hand_planes, &sc.hand_boxes)) return false;
    const double half_sweep = 0.5 * sweep.norm();
    for (std::size_t l = 0; l < link_spheres_.size(); ++l) {
      const Eigen::Vector4d& bound = link_bounds_[l];
      if (bound.w() < 0.0) continue;
      const Eigen::Isometry3d X_OL = X_OP * X_PL[l];
      const Eigen::Vector3d b = X_OL * Eigen::Vector3d(bound.head<3>());
      // The link's bounding sphere first; what it meets, in the link's frame, against the
      // clusters' bounds; what those meet against their spheres.
      sc.planes_hit.clear();
      sc.boxes_hit.clear();
      if (!SweptSphereHits(b + sweep, b, bound.w(), scene, &sc.hand_planes, &sc.hand_boxes, &sc.planes_hit, &sc.boxes_hit))
        continue;
      sc.link_planes.clear();
      for (const int i : sc.planes_hit) {
        const auto& p = scene.planes[static_cast<std::size_t>(i)];
        // min over the sweep of n . x - offset, x = X_OL c_L + t sweep, t in [0, 1].
        sc.link_planes.push_back({X_OL.linear().transpose() * p.n_W,
                                  p.n_W.dot(X_OL.translation()) + std::min(0.0, p.n_W.dot(sweep)) - p.offset});
      }
      sc.link_boxes.clear();
      for (const int i : sc.boxes_hit) {
        const auto k = static_cast<std::size_t>(i);
        const Eigen::Vector3d sweep_B = scene.X_BO[k].linear() * sweep;
        sc.link_boxes.push_back({scene.X_BO[k] * X_OL, sweep_B, Inverse(-sweep_B), scene.half_extents[k], half_sweep});
      }
      for (const auto& cluster : link_clusters_[l]) {
        sc.cluster_planes.clear();
        sc.cluster_boxes.clear();
        if (!LinkSphereHits(cluster.bound.head<3>(), cluster.bound.w(), sc, nullptr, nullptr, &sc.cluster_planes,
                            &sc.cluster_boxes))
          continue;
        for (std::uint32_t i = cluster.begin; i < cluster.end; ++i) {
          const Eigen::Vector4d& sp = link_spheres_[l][i];
          if (LinkSphereHits(sp.head<3>(), sp.w(), sc, &sc.cluster_planes, &sc.cluster_boxes, nullptr, nullptr)) return true;
        }
      }
    }
    return false;
  };
  // Open, along the approach: from approach_distance back along the approach axis.
  const Eigen::Vector3d sweep = -scene.approach_distance * (X_OP.linear() * approach_axis_P_);
  if (hits(X_PL_open_, open_bound_P_, sweep)) return true;
  // Closed at q_goal, the palm where coupled jaws leave it (palm_offset).
  X_OP.translation() += PalmOffset(row);
  const auto Q = static_cast<std::size_t>(data_.num_joints);
  sc.q.resize(static_cast<Eigen::Index>(Q));
  for (std::size_t k = 0; k < Q; ++k) sc.q[static_cast<Eigen::Index>(k)] = data_.q_goal[row * Q + k];
  sc.X_PL.resize(tree_->links.size());
  ForwardKinematics(*tree_, sc.q, sc.X_PL);
  return hits(sc.X_PL, HandBound(sc.X_PL, sc.link_bounds_P), Eigen::Vector3d::Zero());
}

const char* ToString(WeightKind kind) { return kind == WeightKind::kSafe ? "safe_weight" : "max_weight"; }

double ServedMap::ComputeWeight(std::uint32_t row, const Eigen::Vector3d& gravity_O, WeightKind kind, WeightScratch& sc) const {
  Require(tree_.has_value(), "{}: the map has no /hand group (written before schema 5); rebuild it with graspmap build for "
          "weights along another gravity", file_.string());
  Require(row < data_.num_poses(), "{}: pose row {} of {}", file_.string(), row, data_.num_poses());
  const auto& h = *data_.hand;
  const auto Q = static_cast<std::size_t>(data_.num_joints), F = static_cast<std::size_t>(data_.num_fingers);
  sc.q.resize(static_cast<Eigen::Index>(Q));
  for (std::size_t k = 0; k < Q; ++k) sc.q[static_cast<Eigen::Index>(k)] = data_.q_goal[row * Q + k];
  sc.X_PL.resize(tree_->links.size());
  ForwardKinematics(*tree_, sc.q, sc.X_PL);
  const Eigen::Matrix3d R_OP = R_OP_[data_.orientation[row]].toRotationMatrix();
  const Eigen::Vector3d p_OP = VoxelCenter(data_.voxel[row]) + PalmOffset(row);
  sc.J_P.resize(3, static_cast<Eigen::Index>(Q));
  sc.contacts.clear();
  sc.contact_dofs.clear();
  // Eq. 3.29 for every stored contact: the point fixed to its link (the fingertip link in
  // maps before schema 7; a closing finger's contacts may be on any of its links), its
  // Jacobian in O; joints that carry several contacts share their limits, as in the map.
  auto add = [&](std::size_t f, const float* p, const float* n, std::int16_t link) {
    const Eigen::Vector3d p_O(p[0], p[1], p[2]);
    pipeline::FingerContact fc;
    fc.contact = pipeline::MakeContact(p_O, Eigen::Vector3d(n[0], n[1], n[2]).normalized());
    PointJacobian(*tree_, sc.X_PL, link >= 0 ? link : h.tip_link[f], R_OP.transpose() * (p_O - p_OP), sc.J_P);
    const auto& dofs = finger_dofs_[f];
    fc.J_O.resize(3, static_cast<Eigen::Index>(dofs.size()));
    fc.tau_max.resize(static_cast<Eigen::Index>(dofs.size()));
    for (std::size_t k = 0; k < dofs.size(); ++k) {
      fc.J_O.col(static_cast<Eigen::Index>(k)) = R_OP * sc.J_P.col(dofs[k]);
      fc.tau_max[static_cast<Eigen::Index>(k)] = h.dof_effort[static_cast<std::size_t>(dofs[k])];
    }
    sc.contacts.push_back(fc);
    sc.contact_dofs.emplace_back(dofs);
  };
  for (std::size_t f = 0; f < F; ++f) {
    if (!(data_.finger_mask[row] >> f & 1u)) continue;
    add(f, &data_.contact_p[(row * F + f) * 3], &data_.contact_n[(row * F + f) * 3], data_.contact_link[row * F + f]);
    for (int k = 0; k < store::kPatchContacts; ++k) {
      const std::size_t at = (row * F + f) * store::kPatchContacts + static_cast<std::size_t>(k);
      if (data_.patch_link[at] >= 0) add(f, &data_.patch_p[at * 3], &data_.patch_n[at * 3], data_.patch_link[at]);
    }
  }
  pipeline::ShareTorqueLimits(sc.contacts, sc.contact_dofs);
  // The safe weight is the map's (store/SCHEMA.md): Alg. 6 at mu / friction_safety.
  pipeline::GraspParams grasp = grasp_;
  if (Served(kind) == WeightKind::kSafe && data_.attrs.friction_safety > 1.0) grasp.mu /= data_.attrs.friction_safety;
  pipeline::ShootRayTorqueLimited(sc.contacts, grasp, pipeline::GravityDirection(gravity_O), ray_, sc.ray, sc.result);
  return sc.result.status == pipeline::RayStatus::kNotForceClosure ? 0.0 : sc.result.t;
}

double ServedMap::WeightAlong(std::uint32_t row, const Eigen::Vector3d& gravity_O, WeightKind kind, WeightScratch& sc) const {
  kind = Served(kind);
  if (!tree_ || 1.0 + gravity_O.dot(stored_cylinder_.up_O) < kSameDirection)
    return kind == WeightKind::kSafe ? data_.safe_weight[row] : data_.max_weight[row];
  std::shared_ptr<const WeightCache> seen = weights_.load();
  std::shared_ptr<WeightTable> table;
  for (const auto& t : *seen)
    if (t->kind == kind && 1.0 - gravity_O.dot(t->gravity_O) < kSameDirection) table = t;
  if (!table) {
    table = std::make_shared<WeightTable>();
    table->gravity_O = gravity_O;
    table->kind = kind;
    table->weight = std::make_unique<std::atomic<float>[]>(data_.num_poses());
    for (std::size_t i = 0; i < data_.num_poses(); ++i) table->weight[i].store(std::numeric_limits<float>::quiet_NaN());
    auto next = std::make_shared<WeightCache>(seen->begin() + (seen->size() >= kWeightCache ? 1 : 0), seen->end());
    next->push_back(table);
    weights_.compare_exchange_strong(seen, std::shared_ptr<const WeightCache>(std::move(next)));
  }
  // Stored as f32 like max_weight; two requests may compute a row at once, to the same value.
  float w = table->weight[row].load(std::memory_order_relaxed);
  if (std::isnan(w)) {
    w = static_cast<float>(ComputeWeight(row, gravity_O, kind, sc));
    table->weight[row].store(w, std::memory_order_relaxed);
  }
  return w;
}

Eigen::Vector3d ServedMap::VoxelCenter(std::int64_t v) const { return grid_.Center(v); }

std::int64_t ServedMap::VoxelAt(const Eigen::Vector3d& p_O) const { return grid_.Find(p_O); }

GravityCylinder ServedMap::Cylinder(const Eigen::Vector3d& up_O) const {
  if (1.0 - up_O.dot(stored_cylinder_.up_O) < kSameDirection) return stored_cylinder_;
  std::shared_ptr<const CylinderCache> seen = cylinders_.load();
  for (const auto& c : *seen)
    if (1.0 - up_O.dot(c.up_O) < kSameDirection) return c;
  const GravityCylinder g = InscribedCylinder(surface_O_, com_O_, up_O);
  // Publish it unless another request changed the cache meanwhile (then that one's
  // snapshot stands and this cylinder is simply recomputed when asked again).
  auto next = std::make_shared<CylinderCache>(seen->begin() + (seen->size() >= kCylinderCache ? 1 : 0), seen->end());
  next->push_back(g);
  cylinders_.compare_exchange_strong(seen, std::shared_ptr<const CylinderCache>(std::move(next)));
  return g;
}

std::size_t ServedMap::memory_bytes() const {
  std::size_t object = data_.object ? (data_.object->vertices.size() + data_.object->triangles.size()) * 4 : 0;
  return data_.data_bytes() + object + R_OP_.size() * sizeof(Eigen::Quaterniond) + surface_O_.size() * sizeof(Eigen::Vector3d) +
         sizeof(*this);
}

// Positions and speeds beyond these are no robot's (issue 22 item 11: positions of
// 1.7e308 m gave NaN fields, the products overflowing): refused, naming the field.
constexpr double kMaxCoordinate = 1e6;  // m, m/s; weights likewise

void RequireBounded(const Eigen::Vector3d& v, const char* field) {
  RequireFinite(v, field);
  RequireRequest(v.cwiseAbs().maxCoeff() <= kMaxCoordinate, "{} = ({}, {}, {}); need coordinates within +-{}", field, v.x(), v.y(),
          v.z(), kMaxCoordinate);
}

void Validate(const RateRequest& r) {
  RequireBounded(Eigen::Vector3d(r.X_WO.translation()), "X_WO.p");
  RequireBounded(Eigen::Vector3d(r.X_WE.translation()), "X_WE.p");
  RequireRequest(r.X_WO.linear().allFinite(), "X_WO.q: need finite numbers");
  RequireRequest(r.X_WE.linear().allFinite(), "X_WE.q: need finite numbers");
  RequireFinite(r.gravity_W, "gravity_W");
  RequireRequest(r.gravity_W.stableNorm() > 1e-9, "gravity_W = ({}, {}, {}); need a non-zero vector", r.gravity_W.x(), r.gravity_W.y(),
          r.gravity_W.z());
  RequireBounded(r.v_user_W, "v_user_W");
  RequireUnit(r.R_init_W, "R_init_W");
  for (const auto& [v, name] : {std::pair{r.weights.w4, "w4"}, std::pair{r.weights.w5, "w5"}, std::pair{r.weights.w6, "w6"}}) {
    RequireFinite(v, name);
    RequireRequest(v >= 0.0 && v <= kMaxCoordinate, "{} = {}; need 0..{}", name, v, kMaxCoordinate);
  }
  RequireRequest(r.max_candidates >= 0, "max_candidates = {}; need >= 0", r.max_candidates);
  if (r.scene) Validate(*r.scene);
  RequireFinite(r.min_weight, "min_weight_N");
  RequireRequest(r.min_weight >= 0.0 && r.min_weight <= kMaxCoordinate, "min_weight_N = {}; need 0..{}", r.min_weight, kMaxCoordinate);
  if (r.approach_cone_W) {
    const auto& [axis, angle] = *r.approach_cone_W;
    RequireBounded(axis, "approach_cone.axis_W");
    RequireRequest(axis.norm() > 1e-9, "approach_cone.axis_W = ({}, {}, {}); need a non-zero vector", axis.x(), axis.y(), axis.z());
    RequireFinite(angle, "approach_cone.max_angle_deg");
    RequireRequest(angle >= 0.0 && angle <= std::numbers::pi, "approach_cone.max_angle_deg = {}; need 0..180", angle * 180.0 / std::numbers::pi);
  }
}

LocalScene ToObjectFrame(const Scene& scene, const Eigen::Isometry3d& X_WO) {
  LocalScene l;
  ToObjectFrame(scene, X_WO, l);
  return l;
}

void ToObjectFrame(const Scene& scene, const Eigen::Isometry3d& X_WO, LocalScene& l) {
  l.planes.clear();
  l.X_BO.clear();
  l.half_extents.clear();
  l.box_bounds.clear();
  for (const auto& p : scene.planes) {
    // n . x_W <= offset with x_W = X_WO x_O: (R^T n) . x_O <= offset - n . p_WO.
    SupportPlane q;
    q.n_W = X_WO.linear().transpose() * p.n_W;
    q.offset = p.offset - p.n_W.dot(X_WO.translation());
    l.planes.push_back(q);
  }
  for (const auto& b : scene.boxes) {
    l.X_BO.push_back(b.X_WB.inverse() * X_WO);
    l.half_extents.push_back(b.half_extents);
    const Eigen::Vector3d c_O = X_WO.inverse() * Eigen::Vector3d(b.X_WB.translation());
    l.box_bounds.emplace_back(c_O.x(), c_O.y(), c_O.z(), b.half_extents.norm());
  }
  l.approach_distance = scene.approach_distance;
}

void Validate(const Scene& scene) {
  RequireRequest(scene.planes.size() <= kMaxSceneObstacles && scene.boxes.size() <= kMaxSceneObstacles,
          "scene: {} planes and {} boxes; need at most {} of each", scene.planes.size(), scene.boxes.size(), kMaxSceneObstacles);
  // Field names are spelled out only when a check fails (dozens of obstacles per request).
  auto bounded = [](const Eigen::Vector3d& v) { return v.allFinite() && v.cwiseAbs().maxCoeff() <= kMaxCoordinate; };
  for (std::size_t i = 0; i < scene.planes.size(); ++i) {
    const auto& p = scene.planes[i];
    if (bounded(p.n_W) && std::abs(p.n_W.norm() - 1.0) <= 1e-6 && std::isfinite(p.offset) &&
        std::abs(p.offset) <= kMaxCoordinate)
      continue;
    const std::string field = fmt::format("scene.planes[{}]", i);
    RequireBounded(p.n_W, (field + ".n_W").c_str());
    RequireRequest(std::abs(p.n_W.norm() - 1.0) <= 1e-6, "{}.n_W = ({}, {}, {}) has norm {}; need a unit normal", field, p.n_W.x(),
            p.n_W.y(), p.n_W.z(), p.n_W.norm());
    RequireFinite(p.offset, (field + ".offset").c_str());
    RequireRequest(std::abs(p.offset) <= kMaxCoordinate, "{}.offset = {}; need within +-{}", field, p.offset, kMaxCoordinate);
  }
  for (std::size_t i = 0; i < scene.boxes.size(); ++i) {
    const auto& b = scene.boxes[i];
    if (bounded(b.X_WB.translation()) && b.X_WB.linear().allFinite() && bounded(b.half_extents) &&
        (b.half_extents.array() >= 0.0).all())
      continue;
    const std::string field = fmt::format("scene.boxes[{}]", i);
    RequireBounded(Eigen::Vector3d(b.X_WB.translation()), (field + ".X_WB.p").c_str());
    RequireRequest(b.X_WB.linear().allFinite(), "{}.X_WB.q: need finite numbers", field);
    RequireBounded(b.half_extents, (field + ".half_extents").c_str());
    RequireRequest((b.half_extents.array() >= 0.0).all(), "{}.half_extents = ({}, {}, {}); need >= 0", field, b.half_extents.x(),
            b.half_extents.y(), b.half_extents.z());
  }
  RequireFinite(scene.approach_distance, "scene.approach_distance");
  RequireRequest(scene.approach_distance >= 0.0 && scene.approach_distance <= 2.0, "scene.approach_distance = {}; need 0..2 m",
          scene.approach_distance);
}

std::int64_t FindRow(const store::MapData& d, std::uint32_t voxel, std::uint32_t orientation) {
  if (voxel >= d.num_voxels()) return -1;
  for (std::uint32_t row = d.first_pose[voxel]; row < d.first_pose[static_cast<std::size_t>(voxel) + 1]; ++row)
    if (d.orientation[row] == orientation) return row;
  return -1;
}

Eigen::Isometry3d PoseOfRow(const ServedMap& map, const Eigen::Isometry3d& X_WO, std::uint32_t row) {
  Eigen::Isometry3d X_OT = Eigen::Isometry3d::Identity();
  X_OT.linear() = map.R_OP(map.data().orientation[row]).toRotationMatrix();
  X_OT.translation() = map.VoxelCenter(map.data().voxel[row]);
  return X_WO * X_OT;
}

GraspView ViewGrasp(const ServedMap& map, std::uint32_t row) {
  const auto& d = map.data();
  const auto F = static_cast<std::size_t>(d.num_fingers), Q = static_cast<std::size_t>(d.num_joints);
  GraspView g;
  g.row = row;
  g.voxel = d.voxel[row];
  g.orientation = d.orientation[row];
  g.epsilon = d.epsilon[row];
  g.max_weight = d.max_weight[row];
  if (d.has_safe_weight()) g.safe_weight = d.safe_weight[row];
  for (std::size_t f = 0; f < F; ++f) {
    const std::size_t k = row * F + f;
    g.region_size_sum += d.region_size[k];
    if (!(d.finger_mask[row] >> f & 1u)) continue;
    const float* p = &d.contact_p[k * 3];
    const float* n = &d.contact_n[k * 3];
    g.contacts.push_back({f, Eigen::Vector3d(p[0], p[1], p[2]), Eigen::Vector3d(n[0], n[1], n[2]), d.region_size[k]});
  }
  g.q_goal = std::span<const float>(d.q_goal).subspan(row * Q, Q);
  return g;
}

RateResult RateTargetPose(const ServedMap& map, const RateRequest& request, RateScratch& scratch) {
  Validate(request);
  RateResult result;
  result.weight_kind = map.Served(request.weight_kind);
  const auto& d = map.data();
  const Local l = ToObjectFrame(request);
  const GravityCylinder c = map.Cylinder(l.up);
  const Eigen::Vector3d p_o = PointOfInterest(c, map.com_O(), l.p_msr);
  result.p_o_W = request.X_WO * p_o;
  if (d.num_poses() == 0) {
    result.reason = RateReason::kNoValidPoses;
    return result;
  }
  // p_out: the hand inside BB_map, or where v_user enters it.
  Eigen::Vector3d p_out = l.p_msr;
  if (!map.box_O().contains(l.p_msr)) {
    if (l.v.norm() < 1e-12) {
      result.reason = RateReason::kOutsideNotMoving;
      return result;
    }
    const auto hit = EnterBox(map.box_O(), l.p_msr, l.v);
    if (!hit) {
      result.reason = RateReason::kOutsideMovingAway;
      return result;
    }
    p_out = *hit;
  }
  result.p_out_W = request.X_WO * p_out;
  // The line p_out -> p_o sampled at the map's resolution; each sample's voxel, or its
  // nearest valid voxel (4.3.3). Samples on the box's far faces are pulled inside.
  scratch.voxels.clear();
  const double length = (p_o - p_out).norm();
  // At most the box's diagonal in voxels: p_out and p_o lie in or at the box (the stored
  // cylinder is checked against it), so the clamp only bounds a rating's work.
  const double most = std::ceil(map.box_O().sizes().norm() / d.resolution) + 1.0;
  const int samples = static_cast<int>(std::min(std::ceil(length / d.resolution), most));
  const Eigen::Vector3d inset = Eigen::Vector3d::Constant(1e-9 * d.resolution);
  for (int k = 0; k <= samples; ++k) {
    const Eigen::Vector3d p = samples > 0 ? Eigen::Vector3d(p_out + (p_o - p_out) * (static_cast<double>(k) / samples)) : p_out;
    std::int64_t v = map.VoxelAt(p.cwiseMax(map.box_O().min() + inset).cwiseMin(map.box_O().max() - inset));
    if (v < 0) continue;
    if (d.valid_count[static_cast<std::size_t>(v)] == 0) v = d.nearest_valid[static_cast<std::size_t>(v)];
    if (v >= 0 && std::find(scratch.voxels.begin(), scratch.voxels.end(), v) == scratch.voxels.end()) scratch.voxels.push_back(v);
  }
  scratch.candidates.clear();
  for (const auto v : scratch.voxels) AddVoxelPoses(d, v, scratch.candidates);
  result.candidate_count = scratch.candidates.size();
  if (scratch.candidates.empty()) {
    result.reason = RateReason::kNoValidPoses;
    return result;
  }
  Rate(map, l, c, request.weights, result.weight_kind, scratch.candidates, scratch.weight, request.deadline);
  if (request.min_weight > 0.0) {
    const std::size_t before = scratch.candidates.size();
    std::erase_if(scratch.candidates, [&](const RatedPose& rp) { return rp.weight < request.min_weight; });
    result.below_min_weight = before - scratch.candidates.size();
    if (scratch.candidates.empty()) {
      result.reason = RateReason::kBelowMinWeight;
      return result;
    }
  }
  if (request.scene) {
    // Best first; the first max(1, max_candidates) whose hand stays clear of the scene
    // are the answer, and those before them that meet it are counted.
    ToObjectFrame(*request.scene, request.X_WO, scratch.scene);
    const LocalScene& scene = scratch.scene;
    std::sort(scratch.candidates.begin(), scratch.candidates.end(), Better);
    const std::size_t want = static_cast<std::size_t>(std::max(1, request.max_candidates));
    std::vector<RatedPose>& clear = scratch.clear;
    clear.clear();
    bool current_seen = false;
    std::size_t tested = 0;
    for (const auto& rp : scratch.candidates) {
      if (tested++ % kDeadlineStride == 0) CheckDeadline(request.deadline, tested - 1, scratch.candidates.size(), "tested against the scene");
      const bool is_current = request.current && d.voxel[rp.row] == request.current->first &&
                              d.orientation[rp.row] == request.current->second;
      if (clear.size() >= want && (!request.current || current_seen)) break;
      if (map.CollidesWithScene(rp.row, scene, scratch.weight)) {
        if (clear.size() < want) ++result.scene_skipped;
        if (is_current) current_seen = true;
        continue;
      }
      if (is_current) {
        RatedPose cur = rp;
        cur.rank = static_cast<int>(clear.size()) + 1;
        result.current = cur;
        current_seen = true;
      }
      clear.push_back(rp);
    }
    if (clear.empty()) {
      result.reason = RateReason::kNoValidPoses;
      return result;
    }
    if (clear.size() > want) clear.resize(want);
    for (std::size_t i = 0; i < clear.size(); ++i) clear[i].rank = static_cast<int>(i) + 1;
    result.target = clear.front();
    if (request.max_candidates > 0) result.ranked.assign(clear.begin(), clear.end());
    result.reason = RateReason::kTargetFound;
    result.X_WT = PoseOfRow(map, request.X_WO, result.target.row);
    return result;
  }
  if (request.current) {
    // The rank of the client's current target among this step's candidates.
    const auto [cv, co] = *request.current;
    for (const auto& rp : scratch.candidates)
      if (d.voxel[rp.row] == cv && d.orientation[rp.row] == co) {
        RatedPose cur = rp;
        cur.rank = 1;
        for (const auto& other : scratch.candidates) cur.rank += Better(other, rp);
        result.current = cur;
        break;
      }
  }
  result.ranked = Ranked(scratch.candidates, std::max(1, request.max_candidates));
  result.target = result.ranked.front();
  if (request.max_candidates == 0) result.ranked.clear();
  result.reason = RateReason::kTargetFound;
  result.X_WT = PoseOfRow(map, request.X_WO, result.target.row);
  return result;
}

NearResult GraspsNear(const ServedMap& map, const RateRequest& request, RateScratch& scratch) {
  Validate(request);
  NearResult result;
  const auto& d = map.data();
  const Local l = ToObjectFrame(request);
  const Eigen::Vector3d inset = Eigen::Vector3d::Constant(1e-9 * d.resolution);
  std::int64_t v = map.VoxelAt(l.p_msr.cwiseMax(map.box_O().min() + inset).cwiseMin(map.box_O().max() - inset));
  if (v >= 0 && d.valid_count[static_cast<std::size_t>(v)] == 0) v = d.nearest_valid[static_cast<std::size_t>(v)];
  if (v < 0) return result;
  result.voxel = v;
  result.distance = (l.p_msr - map.VoxelCenter(v)).norm();
  scratch.candidates.clear();
  AddVoxelPoses(d, v, scratch.candidates);
  result.weight_kind = map.Served(request.weight_kind);
  Rate(map, l, map.Cylinder(l.up), request.weights, result.weight_kind, scratch.candidates, scratch.weight, request.deadline);
  // The user's filters: weight, approach direction, fingers.
  if (request.min_weight > 0.0 || request.approach_cone_W || request.required_fingers != 0) {
    const Eigen::Matrix3d R_OW = request.X_WO.linear().transpose();
    const Eigen::Vector3d axis_O = request.approach_cone_W ? Eigen::Vector3d(R_OW * request.approach_cone_W->first) : Eigen::Vector3d::Zero();
    const double cos_max = request.approach_cone_W ? std::cos(request.approach_cone_W->second) : -2.0;
    std::erase_if(scratch.candidates, [&](const RatedPose& rp) {
      if (rp.weight < request.min_weight) return true;
      if ((d.finger_mask[rp.row] & request.required_fingers) != request.required_fingers) return true;
      return request.approach_cone_W && (map.R_OP(d.orientation[rp.row]) * map.approach_axis_P()).dot(axis_O) < cos_max;
    });
  }
  const int limit = request.max_candidates > 0 ? request.max_candidates : static_cast<int>(scratch.candidates.size());
  if (request.scene) {
    ToObjectFrame(*request.scene, request.X_WO, scratch.scene);
    const LocalScene& scene = scratch.scene;
    std::sort(scratch.candidates.begin(), scratch.candidates.end(), Better);
    std::size_t tested = 0;
    for (const auto& rp : scratch.candidates) {
      if (static_cast<int>(result.ranked.size()) >= limit) break;
      if (tested++ % kDeadlineStride == 0) CheckDeadline(request.deadline, tested - 1, scratch.candidates.size(), "tested against the scene");
      if (map.CollidesWithScene(rp.row, scene, scratch.weight)) {
        ++result.scene_skipped;
        continue;
      }
      result.ranked.push_back(rp);
      result.ranked.back().rank = static_cast<int>(result.ranked.size());
    }
    return result;
  }
  result.ranked = Ranked(scratch.candidates, limit);
  return result;
}

MapRegistry::MapRegistry(std::vector<Entry> entries, Checker checker)
    : entries_(std::move(entries)), checker_(std::move(checker)) {
  Reload();
}

std::shared_ptr<const MapRegistry::Set> MapRegistry::maps() const {
  std::lock_guard lock(mutex_);
  return maps_;
}

std::shared_ptr<const ServedMap> MapRegistry::Find(const std::string& id) const {
  const auto set = maps();
  for (const auto& m : *set)
    if (m->id() == id) return m;
  return nullptr;
}

namespace {

// The checker's verdict on one file, in a child process (issue 22 item 3).
void CheckInChild(const MapRegistry::Checker& checker, const std::filesystem::path& file) {
  std::vector<std::string> argv = checker.command;
  argv.push_back(file.string());
  const ProcessResult r = RunProcess(argv, checker.timeout_seconds);
  if (r.ok()) return;
  std::string said = r.output;
  while (!said.empty() && (said.back() == '\n' || said.back() == ' ')) said.pop_back();
  if (said.size() > 2000) said = said.substr(0, 2000) + "...";
  Fail("{}: refused: its check (`{} {}`) ended with {}{}{}", file.string(), fmt::join(checker.command, " "), file.string(),
       DescribeEnd(r, checker.timeout_seconds), said.empty() ? "" : ": ", said);
}

}  // namespace

void MapRegistry::Reload() {
  std::unique_lock lock(reload_mutex_);
  const std::uint64_t ticket = ++tickets_;
  reload_done_.wait(lock, [&] { return !reload_running_; });
  if (answered_ >= ticket) {  // a run that started after this call answered it
    if (last_error_) std::rethrow_exception(last_error_);
    return;
  }
  reload_running_ = true;
  const std::uint64_t covers = tickets_;
  lock.unlock();
  std::exception_ptr error;
  try {
    ReloadNow();
  } catch (...) {
    error = std::current_exception();
  }
  lock.lock();
  reload_running_ = false;
  answered_ = covers;
  last_error_ = error;
  ++runs_;
  reload_done_.notify_all();
  if (error) std::rethrow_exception(error);
}

std::uint64_t MapRegistry::reloads_run() const {
  std::lock_guard lock(reload_mutex_);
  return runs_;
}

void MapRegistry::ReloadNow() {
  auto set = std::make_shared<Set>();
  for (const auto& e : entries_) {
    if (!checker_.command.empty()) CheckInChild(checker_, e.file);
    store::MapData data;
    try {
      data = store::ReadMap(e.file);
    } catch (const Error&) {
      throw;
    } catch (const std::exception& x) {  // std::bad_alloc, or anything else: never past here
      Fail("{}: reading it failed: {}", e.file.string(), x.what());
    }
    const std::string id = e.id.empty() ? data.attrs.hand_name + "/" + data.attrs.object_name : e.id;
    for (const auto& m : *set)
      Require(m->id() != id, "map id \"{}\" is given twice ({} and {}); name them with --map ID=FILE", id, m->file().string(),
              e.file.string());
    set->push_back(std::make_shared<const ServedMap>(id, e.file, std::move(data)));
  }
  std::lock_guard lock(mutex_);
  maps_ = std::move(set);
}

}  // namespace graspmap::server
