#include "graspmap/pipeline/closing.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>

#include "graspmap/core/error.h"
#include "graspmap/hands/link_field.h"
#include "convex_hull.h"
#include "swept_times.h"

namespace graspmap::pipeline {

void Validate(const ClosingParams& p, std::string_view where) {
  auto positive = [&](double v, const char* name, double lo, double hi) {
    Require(std::isfinite(v) && v >= lo && v <= hi, "{} = {} in {}; need {}..{} m", name, v, where, lo, hi);
  };
  positive(p.stop_distance, "stop_distance", 1e-6, 0.005);
  positive(p.patch_distance, "patch_distance", 0.0, 0.01);
  positive(p.patch_separation, "patch_separation", 0.0, 0.1);
  positive(p.sample_spacing, "sample_spacing", 2e-4, 0.01);
  positive(p.field_resolution, "field_resolution", 2e-4, 0.01);
  positive(p.swept_resolution, "swept_resolution", 5e-4, 0.02);
  Require(std::isfinite(p.field_margin) && p.field_margin >= p.field_resolution && p.field_margin <= 0.1,
          "field_margin = {} in {}; need field_resolution..0.1 m", p.field_margin, where);
  Require(std::isfinite(p.patch_angle_deg) && p.patch_angle_deg >= 0.0 && p.patch_angle_deg <= 90.0,
          "patch_angle_deg = {} in {}; need 0..90", p.patch_angle_deg, where);
  Require(p.max_contacts >= 1 && p.max_contacts <= kMaxClosingContacts, "max_contacts = {} in {}; need 1..{}", p.max_contacts,
          where, kMaxClosingContacts);
  Require(p.max_steps >= 1 && p.max_steps <= 100000, "max_steps = {} in {}; need 1..100000", p.max_steps, where);
}

std::string_view ClosingStatusName(ClosingStatus status) {
  switch (status) {
    case ClosingStatus::kContact: return "contact";
    case ClosingStatus::kNoContact: return "no_contact";
    case ClosingStatus::kNoConvergence: return "no_convergence";
  }
  return "?";
}

// ---------------------------------------------------------------------------------------
// The object: surface samples in a sphere tree.

struct ClosingObject::Impl {
  struct Node {
    Eigen::Vector3d center = Eigen::Vector3d::Zero();
    double radius = 0.0;
    int first = 0, count = 0;  // leaf: samples [first, first + count)
    int left = -1, right = -1;  // inner node: children
  };
  std::vector<Eigen::Vector3d> samples;  // in tree order
  // Per sample, its triangle's inward unit normal where it lies inside one triangle, zero
  // where it lies on an edge or a vertex (several faces, no one normal).
  std::vector<Eigen::Vector3d> face_normals;
  Eigen::AlignedBox3d box;               // of the samples
  std::vector<Node> nodes;
  int root = -1;
  double spacing = 0.0;
  std::string object_hash;
  const void* mesh_data = nullptr;  // the object's mesh vertices, to tell moved copies apart
};

namespace {

constexpr int kLeafSamples = 16;

struct Sample {
  Eigen::Vector3d p, n;
};

// The subtree over samples [first, last) (reordered in place); returns its node index.
int BuildNode(ClosingObject::Impl& im, std::vector<Sample>& samples, int first, int last) {
  ClosingObject::Impl::Node n;
  Eigen::AlignedBox3d b;
  for (int s = first; s < last; ++s) b.extend(samples[static_cast<std::size_t>(s)].p);
  n.center = b.center();
  for (int s = first; s < last; ++s) n.radius = std::max(n.radius, (samples[static_cast<std::size_t>(s)].p - n.center).norm());
  if (last - first <= kLeafSamples) {
    n.first = first;
    n.count = last - first;
  } else {
    int axis = 0;
    b.sizes().maxCoeff(&axis);
    const int mid = first + (last - first) / 2;
    auto begin = samples.begin();
    std::nth_element(begin + first, begin + mid, begin + last, [axis](const Sample& x, const Sample& y) {
      return x.p[axis] < y.p[axis] ||
             (x.p[axis] == y.p[axis] && std::lexicographical_compare(x.p.data(), x.p.data() + 3, y.p.data(), y.p.data() + 3));
    });
    n.left = BuildNode(im, samples, first, mid);
    n.right = BuildNode(im, samples, mid, last);
  }
  im.nodes.push_back(n);
  return static_cast<int>(im.nodes.size()) - 1;
}

}  // namespace

ClosingObject::ClosingObject(const objects::ObjectModel& object, const ClosingParams& params)
    : impl_(std::make_unique<Impl>()) {
  Validate(params, "closing parameters");
  Impl& im = *impl_;
  im.spacing = params.sample_spacing;
  im.object_hash = object.content_hash();
  im.mesh_data = object.mesh().vertices.data();
  const TriangleMesh& mesh = object.mesh();
  Require(!mesh.empty(), "object {}: no triangles to sample for closing fingers", object.name());
  // A lattice on every triangle: its sub-triangles' edges are at most `spacing` long, so
  // every surface point is within spacing / sqrt(3) of a sample (acute sub-triangles).
  constexpr int kMaxSubdivision = 256;
  std::vector<Sample> pts;
  for (const auto& t : mesh.triangles) {
    const Eigen::Vector3d& a = mesh.vertices[static_cast<std::size_t>(t[0])];
    const Eigen::Vector3d& b = mesh.vertices[static_cast<std::size_t>(t[1])];
    const Eigen::Vector3d& c = mesh.vertices[static_cast<std::size_t>(t[2])];
    const Eigen::Vector3d outward = (b - a).cross(c - a);
    const Eigen::Vector3d inward = outward.norm() > 0.0 ? Eigen::Vector3d(-outward.normalized()) : Eigen::Vector3d::Zero();
    const double longest = std::max({(b - a).norm(), (c - b).norm(), (a - c).norm()});
    const int m = std::clamp(static_cast<int>(std::ceil(longest / params.sample_spacing)), 1, kMaxSubdivision);
    for (int i = 0; i <= m; ++i)
      for (int j = 0; i + j <= m; ++j) {
        const double wb = static_cast<double>(i) / m, wc = static_cast<double>(j) / m, wa = static_cast<double>(m - i - j) / m;
        const bool interior = i > 0 && j > 0 && i + j < m;
        pts.push_back({wa * a + wb * b + wc * c, interior ? inward : Eigen::Vector3d::Zero()});
      }
  }
  // Exact duplicates (shared vertices) once.
  std::sort(pts.begin(), pts.end(), [](const Sample& x, const Sample& y) {
    return std::lexicographical_compare(x.p.data(), x.p.data() + 3, y.p.data(), y.p.data() + 3);
  });
  pts.erase(std::unique(pts.begin(), pts.end(), [](const Sample& x, const Sample& y) { return x.p == y.p; }), pts.end());
  // A top-down tree: each node splits its samples at the median of its box's longest
  // side, down to leaves of at most kLeafSamples; every node's ball is centred on its
  // samples' box and holds them exactly, so balls stay tight at every level.
  Eigen::AlignedBox3d box;
  for (const auto& s : pts) box.extend(s.p);
  im.box = box;
  im.root = BuildNode(im, pts, 0, static_cast<int>(pts.size()));
  im.samples.reserve(pts.size());
  im.face_normals.reserve(pts.size());
  for (const auto& s : pts) {
    im.samples.push_back(s.p);
    im.face_normals.push_back(s.n);
  }
}

ClosingObject::~ClosingObject() = default;
ClosingObject::ClosingObject(ClosingObject&&) noexcept = default;
std::size_t ClosingObject::num_samples() const { return impl_->samples.size(); }
double ClosingObject::spacing() const { return impl_->spacing; }
bool ClosingObject::BuiltFrom(const objects::ObjectModel& object, double spacing) const {
  return impl_->spacing == spacing && impl_->object_hash == object.content_hash() &&
         impl_->mesh_data == object.mesh().vertices.data();
}

// ---------------------------------------------------------------------------------------
// The hand: per closing finger, its moving links' distance fields and motion bounds.

struct ClosingHand::Impl {
  ClosingParams params;
  std::string hash;
  struct Slot {
    int link = -1, step = -1;
    hands::LinkDistanceField field;
  };
  struct FingerModel {
    bool closing = false;
    std::vector<Slot> slots;
    // axis_reach[j][s]: the most any point of slot s's link can be from the axis (or
    // origin) of chain step j <= its step, over every configuration.
    std::vector<std::vector<double>> axis_reach;
    double reach = 0.0;  // from the palm origin
    // Per preshape, the first phase's swept-time field (swept_times.h).
    std::vector<SweptTimes> swept;
  };
  std::vector<FingerModel> fingers;
  std::vector<CoupledJaws> jaws;
};

namespace {

// The link with each collision mesh replaced by its convex hull: MuJoCo collides meshes
// by their hulls (physics.h), so closing onto the hulls makes the contacts the simulation
// meets; a hull holds its mesh, so the mesh never sinks in either.
hands::Link HullLink(const hands::HandModel& hand, int l) {
  hands::Link link = hand.links()[static_cast<std::size_t>(l)];
  for (auto& shape : link.collisions) {
    if (shape.kind != hands::CollisionShape::Kind::kMesh || !shape.mesh || shape.mesh->empty()) continue;
    const auto hull = ConvexHull3(shape.mesh->vertices);
    Require(hull.has_value(), "hand {}: link {}: Qhull found no convex hull of its collision mesh {} ({} vertices, flat or "
            "degenerate)", hand.name(), link.name, shape.mesh_path.string(), shape.mesh->vertices.size());
    auto mesh = std::make_shared<TriangleMesh>();
    mesh->vertices = hull->vertices;
    mesh->triangles = hull->triangles;
    shape.mesh = std::move(mesh);
  }
  return link;
}

// The most a joint's value can be, in magnitude, over its own limits.
double Travel(const hands::ChainStep& step) {
  return step.type == hands::JointType::kPrismatic ? std::max(std::abs(step.lower), std::abs(step.upper)) : 0.0;
}

}  // namespace

namespace {

// One phase of a closing motion: the active joints from q to their closing limits, q(s) =
// q0 + s dq for s in [0, s_end] (s_end < 1 when a coupled joint meets its own limit
// first), and per moving link the fastest any of its points moves per unit s.
struct Phase {
  hands::FingerQ q0, dq;
  double s_end = 1.0;
  std::array<double, 64> B{};
  bool moves = false;
};

void MakePhase(const hands::HandModel& hand, const hands::Finger& finger, const ClosingHand::Impl::FingerModel& fm,
               const hands::FingerQ& q, const std::array<bool, hands::kMaxFingerDofs>& active, Phase& ph) {
  const int nd = static_cast<int>(finger.dofs.size());
  ph.q0 = q;
  ph.dq = hands::FingerQ::Zero(nd);
  ph.moves = false;
  for (int k = 0; k < nd; ++k) {
    if (!active[static_cast<std::size_t>(k)]) continue;
    const auto& joint =
        hand.joints()[static_cast<std::size_t>(hand.dof_joints()[static_cast<std::size_t>(finger.dofs[static_cast<std::size_t>(k)])])];
    ph.dq[k] = (finger.closing[static_cast<std::size_t>(k)] > 0 ? joint.upper : joint.lower) - ph.q0[k];
    ph.moves = ph.moves || std::abs(ph.dq[k]) > 1e-12;
  }
  ph.s_end = 1.0;
  for (const auto& step : finger.chain) {
    if (step.local_dof < 0 || !active[static_cast<std::size_t>(step.local_dof)] || (step.coeff == 1.0 && step.offset == 0.0))
      continue;
    const double v0 = step.coeff * ph.q0[step.local_dof] + step.offset, dv = step.coeff * ph.dq[step.local_dof];
    if (dv > 0.0 && v0 + dv > step.upper) ph.s_end = std::min(ph.s_end, std::max(0.0, (step.upper - v0) / dv));
    if (dv < 0.0 && v0 + dv < step.lower) ph.s_end = std::min(ph.s_end, std::max(0.0, (step.lower - v0) / dv));
  }
  Require(fm.slots.size() <= ph.B.size(), "closing: finger {} of hand {} has {} moving links; at most {}", finger.name,
          hand.name(), fm.slots.size(), ph.B.size());
  for (std::size_t s = 0; s < fm.slots.size(); ++s) {
    ph.B[s] = 0.0;
    for (int j = 0; j <= fm.slots[s].step; ++j) {
      const auto& step = finger.chain[static_cast<std::size_t>(j)];
      if (step.local_dof < 0 || !active[static_cast<std::size_t>(step.local_dof)]) continue;
      const double rate = std::abs(step.coeff * ph.dq[step.local_dof]);
      ph.B[s] += step.type == hands::JointType::kPrismatic ? rate : rate * fm.axis_reach[static_cast<std::size_t>(j)][s];
    }
  }
}

// Balls holding a link's geometry box: the box cut into up to 4 pieces along its longest
// side (so that a long link is not one loose ball), each piece's circumscribed ball.
std::vector<std::pair<Eigen::Vector3d, double>> LinkBalls(const hands::LinkDistanceField& field) {
  const Eigen::AlignedBox3d& box = field.geometry_box();
  const Eigen::Vector3d size = box.sizes();
  int axis = 0;
  for (int a = 1; a < 3; ++a)
    if (size[a] > size[axis]) axis = a;
  double second = 0.0;
  for (int a = 0; a < 3; ++a)
    if (a != axis) second = std::max(second, size[a]);
  const int pieces = std::clamp(static_cast<int>(std::round(size[axis] / std::max(second, 1e-9))), 1, 4);
  std::vector<std::pair<Eigen::Vector3d, double>> balls;
  Eigen::Vector3d piece = size;
  piece[axis] /= pieces;
  for (int i = 0; i < pieces; ++i) {
    Eigen::Vector3d c = box.min() + 0.5 * piece;
    c[axis] += i * piece[axis];
    balls.emplace_back(c, 0.5 * piece.norm());
  }
  return balls;
}

}  // namespace

ClosingHand::ClosingHand(const hands::HandModel& hand, const ClosingParams& params) : impl_(std::make_unique<Impl>()) {
  Validate(params, "closing parameters");
  Impl& im = *impl_;
  im.params = params;
  im.hash = hand.content_hash();
  im.fingers.resize(hand.fingers().size());
  for (std::size_t f = 0; f < hand.fingers().size(); ++f) {
    const auto& finger = hand.fingers()[f];
    auto& fm = im.fingers[f];
    if (finger.method != hands::GraspMethod::kClose) continue;
    fm.closing = true;
    // The links from the first closing joint on: those before it never move while the
    // finger closes (the open hand's collision test covers them).
    bool moving = false;
    for (std::size_t i = 0; i < finger.chain.size(); ++i) {
      const int k = finger.chain[i].local_dof;
      moving = moving || (k >= 0 && finger.closing[static_cast<std::size_t>(k)] != 0);
      if (!moving) continue;
      const int link = hand.joints()[static_cast<std::size_t>(finger.chain[i].joint)].child_link;
      hands::LinkDistanceField field =
          hands::BuildLinkDistanceField(HullLink(hand, link), params.field_resolution, params.field_margin);
      if (field.empty()) continue;
      fm.slots.push_back({link, static_cast<int>(i), std::move(field)});
    }
    fm.axis_reach.assign(finger.chain.size(), std::vector<double>(fm.slots.size(), 0.0));
    for (std::size_t s = 0; s < fm.slots.size(); ++s) {
      const auto& slot = fm.slots[s];
      // Walking back from the link: the chain's translations and prismatic travels
      // between joint j and the link, plus the link's own extent about its origin.
      double r = slot.field.radius_about_origin();
      for (int j = slot.step; j >= 0; --j) {
        fm.axis_reach[static_cast<std::size_t>(j)][s] = r;
        const auto& step = finger.chain[static_cast<std::size_t>(j)];
        r += step.X_PJ.translation().norm() + Travel(step);
      }
      fm.reach = std::max(fm.reach, r);
    }
    // The first phase from each preshape: balls holding the moving links at samples of s
    // no more than kSweptStep of motion apart (each ball holds them for half a step on
    // either side), and over those the swept-time field.
    constexpr double kSweptStep = 0.004;  // m
    constexpr int kMaxSweptSamples = 512;
    std::array<bool, hands::kMaxFingerDofs> active{};
    for (std::size_t k = 0; k < finger.dofs.size(); ++k) active[k] = finger.closing[k] != 0;
    std::vector<Eigen::Isometry3d> X_PL(finger.chain.size());
    for (const auto& preshape : hand.preshapes()) {
      Phase ph;
      MakePhase(hand, finger, fm, hands::FingerJointValues(finger, preshape.q), active, ph);
      double b_max = 0.0;
      for (std::size_t sl = 0; sl < fm.slots.size(); ++sl) b_max = std::max(b_max, ph.B[sl]);
      const int samples = std::clamp(static_cast<int>(std::ceil(b_max * ph.s_end / kSweptStep)) + 1, 2, kMaxSweptSamples);
      const double step = ph.s_end / (samples - 1);
      std::vector<std::pair<Eigen::Vector3d, double>> balls;
      Eigen::AlignedBox3d region;
      for (int k = 0; k < samples; ++k) {
        const hands::FingerQ q = ph.q0 + (step * k) * ph.dq;
        hands::FingerChainPoses(finger, q, X_PL);
        for (std::size_t sl = 0; sl < fm.slots.size(); ++sl)
          for (const auto& [c_L, r] : LinkBalls(fm.slots[sl].field)) {
            const Eigen::Vector3d c = X_PL[static_cast<std::size_t>(fm.slots[sl].step)] * c_L;
            const double radius = r + 0.5 * step * ph.B[sl];
            balls.emplace_back(c, radius);
            const double grow = radius + params.stop_distance + params.swept_resolution;
            region.extend(c - Eigen::Vector3d::Constant(grow));
            region.extend(c + Eigen::Vector3d::Constant(grow));
          }
      }
      std::vector<SweptTimes::MovingLink> links;
      for (std::size_t sl = 0; sl < fm.slots.size(); ++sl)
        if (ph.B[sl] > 0.0) links.push_back({&fm.slots[sl].field, fm.slots[sl].step, ph.B[sl]});
      if (params.swept_times)
        fm.swept.emplace_back(finger, links, ph.q0, ph.dq, ph.moves ? ph.s_end : 0.0, params.stop_distance,
                              params.swept_resolution, region, balls);
      else
        fm.swept.emplace_back();
    }
  }
  // Coupled jaws: one closing joint each, the same prismatic joint, whose motions at the
  // open configuration point against each other.
  auto only_closing = [&](const hands::Finger& f) {
    int k = -1;
    for (std::size_t i = 0; i < f.closing.size(); ++i)
      if (f.closing[i] != 0) {
        if (k >= 0) return -1;
        k = static_cast<int>(i);
      }
    return k;
  };
  for (std::size_t a = 0; a < hand.fingers().size(); ++a)
    for (std::size_t b = a + 1; b < hand.fingers().size(); ++b) {
      const auto& fa = hand.fingers()[a];
      const auto& fb = hand.fingers()[b];
      if (fa.method != hands::GraspMethod::kClose || fb.method != hands::GraspMethod::kClose) continue;
      const int ka = only_closing(fa), kb = only_closing(fb);
      if (ka < 0 || kb < 0 || fa.dofs[static_cast<std::size_t>(ka)] != fb.dofs[static_cast<std::size_t>(kb)]) continue;
      const auto& joint =
          hand.joints()[static_cast<std::size_t>(hand.dof_joints()[static_cast<std::size_t>(fa.dofs[static_cast<std::size_t>(ka)])])];
      if (joint.type != hands::JointType::kPrismatic) continue;
      const auto va = hands::ChainPointJacobian(fa, hands::FingerJointValues(fa, hand.q_open()),
                                                static_cast<int>(fa.chain.size()) - 1, Eigen::Vector3d::Zero())
                          .col(ka);
      const auto vb = hands::ChainPointJacobian(fb, hands::FingerJointValues(fb, hand.q_open()),
                                                static_cast<int>(fb.chain.size()) - 1, Eigen::Vector3d::Zero())
                          .col(kb);
      constexpr double kAntiparallel = -0.99;
      if (va.norm() > 0.0 && vb.norm() > 0.0 && va.normalized().dot(vb.normalized()) < kAntiparallel)
        im.jaws.push_back({static_cast<int>(a), static_cast<int>(b), ka, kb});
    }
}

ClosingHand::~ClosingHand() = default;
ClosingHand::ClosingHand(ClosingHand&&) noexcept = default;
const ClosingParams& ClosingHand::params() const { return impl_->params; }
const std::string& ClosingHand::hand_hash() const { return impl_->hash; }
bool ClosingHand::BuiltFrom(const hands::HandModel& hand, const ClosingParams& params) const {
  const ClosingParams& p = impl_->params;
  return impl_->hash == hand.content_hash() && impl_->fingers.size() == hand.fingers().size() &&
         p.field_resolution == params.field_resolution && p.field_margin == params.field_margin &&
         p.stop_distance == params.stop_distance && p.patch_distance == params.patch_distance &&
         p.patch_angle_deg == params.patch_angle_deg && p.patch_separation == params.patch_separation &&
         p.max_contacts == params.max_contacts && p.max_steps == params.max_steps && p.swept_times == params.swept_times &&
         p.swept_resolution == params.swept_resolution;
}

const std::vector<CoupledJaws>& CoupledJawPairs(const ClosingHand& closing_hand) { return closing_hand.impl().jaws; }

double ClosingReach(const ClosingHand& closing_hand, int f) {
  const auto& fingers = closing_hand.impl().fingers;
  Require(f >= 0 && static_cast<std::size_t>(f) < fingers.size(), "closing: finger {} out of range", f);
  return fingers[static_cast<std::size_t>(f)].reach;
}

// ---------------------------------------------------------------------------------------
// Closing.

namespace {

using Node = ClosingObject::Impl::Node;


// How much shorter than the largest safe one a step may be, for a cheaper bound.
constexpr double kStepShare = 0.25;

// A lower bound of the smallest link-field distance over the samples, and the sample
// that attains `best` (arg; -1 when none is below the cap `best`): best-first branch and
// bound over the sphere tree, a node's bound being the field at its centre less its
// radius. It stops once the nearest unexplored bound is within `relative` of the best
// distance found and above `floor`: the answer is then that bound (every unexplored
// sample is at least that far), close enough to the minimum for a step, and exact
// wherever the answer is below `floor`.
double MinDistance(const ClosingObject::Impl& obj, const hands::LinkDistanceField& field, const Eigen::Isometry3d& X_LO,
                   double best, double relative, double floor, int& arg, std::vector<std::pair<int, double>>& heap) {
  auto bound = [&](const Node& n) { return field.Distance(X_LO * n.center) - n.radius; };
  auto later = [](const std::pair<int, double>& a, const std::pair<int, double>& b) { return a.second > b.second; };
  heap.clear();
  heap.emplace_back(obj.root, bound(obj.nodes[static_cast<std::size_t>(obj.root)]));
  while (!heap.empty()) {
    std::pop_heap(heap.begin(), heap.end(), later);
    const auto [index, lb] = heap.back();
    heap.pop_back();
    if (lb >= best) return best;
    if (lb > floor && lb >= (1.0 - relative) * best) return lb;
    const Node& n = obj.nodes[static_cast<std::size_t>(index)];
    if (n.left < 0) {
      for (int s = n.first; s < n.first + n.count; ++s) {
        const double d = field.Distance(X_LO * obj.samples[static_cast<std::size_t>(s)]);
        if (d < best) {
          best = d;
          arg = s;
        }
      }
      continue;
    }
    for (const int child : {n.left, n.right}) {
      const double b = bound(obj.nodes[static_cast<std::size_t>(child)]);
      if (b >= best) continue;
      heap.emplace_back(child, b);
      std::push_heap(heap.begin(), heap.end(), later);
    }
  }
  return best;
}

// Every sample within `threshold` of the link, with its gap and the field's gradient.
template <class Visit>
void SamplesWithin(const ClosingObject::Impl& obj, const hands::LinkDistanceField& field, const Eigen::Isometry3d& X_LO,
                   double threshold, std::vector<std::pair<int, double>>& stack, Visit&& visit) {
  stack.clear();
  stack.emplace_back(obj.root, 0.0);
  Eigen::Vector3d g;
  while (!stack.empty()) {
    const Node& n = obj.nodes[static_cast<std::size_t>(stack.back().first)];
    stack.pop_back();
    if (field.Distance(X_LO * n.center) - n.radius > threshold) continue;
    if (n.left < 0) {
      for (int s = n.first; s < n.first + n.count; ++s) {
        const double d = field.Distance(X_LO * obj.samples[static_cast<std::size_t>(s)], g);
        if (d <= threshold) visit(s, d, g);
      }
      continue;
    }
    stack.emplace_back(n.right, 0.0);
    stack.emplace_back(n.left, 0.0);
  }
}

// A contact's normal: the object's face normal where the sample lies inside one face and
// the face agrees with the direction from the link (within 30 degrees: a face, not an
// edge the link meets); else that direction, the link's own surface normal there.
Eigen::Vector3d ContactNormal(const ClosingObject::Impl& obj, int sample, const Eigen::Vector3d& from_link_O) {
  constexpr double kFaceAgrees = 0.8660254037844386;  // cos 30 degrees
  const Eigen::Vector3d& face = obj.face_normals[static_cast<std::size_t>(sample)];
  return face.dot(from_link_O) >= kFaceAgrees ? face : from_link_O;
}

// Conservative advancement over one heap of lower bounds on s. Per moving link, a node
// of the object's sphere tree or a sample is due again (gap - target) / B after its last
// test; a node within its radius of the link splits into its children or samples. In the
// first phase the swept-time field (closing.h, SweptTimes) also bounds them: a node by
// the least value of the blocks its ball meets (one entry for every link), a sample by
// its cell's value. No sample can come within `target` of a link before its bound, so a
// step from s tests only the entries whose bounds fall within it, and the step is the
// least bound those tests give. A retested bound never decreases, so the step and the
// stop do not depend on the heap's order among equal bounds.
struct PhaseHit {
  int slot = -1, sample = -1;
  double gap = std::numeric_limits<double>::infinity();
};

// Returns false when max_steps ran out; else s is where the phase stopped (s_end, or at a
// contact: hit). poses(s, X_LO) gives each slot's link pose X_LO (object in link frame).
template <class Poses>
bool HeapAdvance(const ClosingHand::Impl::FingerModel& fm, const ClosingObject::Impl& obj, const SweptTimes* st,
                     const Eigen::Isometry3d& X_PO, const std::array<double, 64>& B, double s_end, double stop,
                     double target, int max_steps, ClosingScratch& sc, int& steps, double& s, PhaseHit& hit,
                     Poses&& poses) {
  using Item = ClosingScratch::Bound;
  constexpr int kNode = -1;  // a node by the swept-time field; else 2 * slot + (1 for a node, 0 for a sample)
  const std::size_t ns = fm.slots.size();
  auto later = [](const Item& a, const Item& b) { return a.s > b.s; };
  auto& heap = sc.heap;
  auto& pending = sc.pending;
  heap.clear();
  const auto push = [&](double t, int kind, int index) {
    if (t > s_end) return;
    heap.push_back({t, kind, index});
    std::push_heap(heap.begin(), heap.end(), later);
  };
  const auto push_node = [&](int index) {
    const Node& n = obj.nodes[static_cast<std::size_t>(index)];
    const std::uint16_t b = st->Ball(X_PO * n.center, n.radius);
    if (b != SweptTimes::kNever) push(st->ToS(b), kNode, index);
  };
  if (st != nullptr) {
    push_node(obj.root);
  } else {
    for (std::size_t sl = 0; sl < ns; ++sl)
      if (B[sl] > 0.0) push(0.0, static_cast<int>(2 * sl + 1), obj.root);
  }
  if (heap.empty()) {
    s = s_end;  // no sample is ever reached
    return true;
  }
  s = std::min(s_end, heap.front().s);
  std::array<Eigen::Isometry3d, 64> X_LO;
  for (;;) {
    if (steps >= max_steps) return false;
    ++steps;
    poses(s, X_LO);
    double step = s_end - s;
    pending.clear();
    const auto later_than = [&](std::size_t sl, double gap) {
      const double t = s + (gap - target) / B[sl];
      step = std::min(step, t - s);
      return t;
    };
    const auto test_sample = [&](std::size_t sl, int sample) {
      const double gap = fm.slots[sl].field.Distance(X_LO[sl] * obj.samples[static_cast<std::size_t>(sample)]);
      if (gap <= stop && gap < hit.gap) hit = {static_cast<int>(sl), sample, gap};
      const double t = later_than(sl, gap);
      if (t <= s_end) pending.push_back({t, static_cast<int>(2 * sl), sample});
    };
    // A node of the tree for one link (a leaf, or without a swept-time field any node):
    // deferred by its gap, else split into its children or its samples, tested now.
    const auto test_leaf = [&](std::size_t sl, int index) {
      const auto visit = [&](const auto& self, int at) -> void {
        const Node& n = obj.nodes[static_cast<std::size_t>(at)];
        const double gap = fm.slots[sl].field.Distance(X_LO[sl] * n.center) - n.radius;
        if (gap > std::max(stop, n.radius)) {
          const double t = later_than(sl, gap);
          if (t <= s_end) pending.push_back({t, static_cast<int>(2 * sl + 1), at});
          return;
        }
        if (n.left >= 0) {
          self(self, n.left);
          self(self, n.right);
          return;
        }
        for (int k = n.first; k < n.first + n.count; ++k) {
          if (st == nullptr) {
            test_sample(sl, k);
            continue;
          }
          const std::uint16_t v = st->Cell(X_PO * obj.samples[static_cast<std::size_t>(k)]);
          if (v == SweptTimes::kNever) continue;
          if (st->ToS(v) > s + step) {
            push(st->ToS(v), static_cast<int>(2 * sl), k);  // not due in this step
          } else {
            test_sample(sl, k);
          }
        }
      };
      visit(visit, index);
    };
    while (!heap.empty() && heap.front().s <= s + step) {
      std::pop_heap(heap.begin(), heap.end(), later);
      const Item item = heap.back();
      heap.pop_back();
      if (item.kind == kNode) {
        const Node& n = obj.nodes[static_cast<std::size_t>(item.index)];
        if (n.left >= 0) {
          push_node(n.left);
          push_node(n.right);
        } else {
          for (std::size_t sl = 0; sl < ns; ++sl)
            if (B[sl] > 0.0) test_leaf(sl, item.index);
        }
      } else if (item.kind & 1) {
        test_leaf(static_cast<std::size_t>(item.kind >> 1), item.index);
      } else {
        test_sample(static_cast<std::size_t>(item.kind >> 1), item.index);
      }
    }
    if (hit.slot >= 0 || s >= s_end) return true;
    s = std::min(s_end, s + std::max(step, 0.0));
    for (const Item& item : pending) push(item.s, item.kind, item.index);
  }
}

// The finger's contacts where it stopped (ClosingParams, patch_*): each touching link (the
// links that stopped a phase, and any other within stop_distance) touches with a patch,
// the samples within patch_distance of it where the link's surface faces within
// patch_angle of its nearest one. A patch wider than patch_separation is given by its
// extreme points (farthest-point order from the point farthest from its centroid: a flat
// pad's corners), a narrower one by its nearest sample; every touching link keeps at
// least one contact within max_contacts.
void Patches(const ClosingHand::Impl::FingerModel& fm, const ClosingObject::Impl& obj, const Eigen::Isometry3d& X_OP,
             double stop, const ClosingParams& params, ClosingScratch& sc, FingerClosing& out) {
  const std::size_t ns = fm.slots.size();
  sc.candidates.clear();
  std::array<int, 64> nearest{};
  nearest.fill(-1);
  const double patch = std::max(params.patch_distance, stop);
  for (std::size_t sl = 0; sl < ns; ++sl) {
    const Eigen::Isometry3d X_OL = X_OP * sc.X_PL[static_cast<std::size_t>(fm.slots[sl].step)];
    SamplesWithin(obj, fm.slots[sl].field, X_OL.inverse(), patch, sc.stack, [&](int sample, double d, const Eigen::Vector3d& g) {
      ClosingScratch::Candidate c;
      c.link_slot = static_cast<int>(sl);
      c.sample = sample;
      c.gap = d;
      c.n_O = (X_OL.linear() * g).normalized();
      if (nearest[sl] < 0 || d < sc.candidates[static_cast<std::size_t>(nearest[sl])].gap)
        nearest[sl] = static_cast<int>(sc.candidates.size());
      sc.candidates.push_back(c);
    });
  }
  // The touching links: those that stopped a phase first, then any other within stop.
  std::array<int, 64> links{};
  int nl = 0;
  for (int i = 0; i < out.num_contacts; ++i)
    for (std::size_t sl = 0; sl < ns; ++sl)
      if (fm.slots[sl].link == out.contacts[static_cast<std::size_t>(i)].link && nearest[sl] >= 0 &&
          std::find(links.begin(), links.begin() + nl, static_cast<int>(sl)) == links.begin() + nl)
        links[static_cast<std::size_t>(nl++)] = static_cast<int>(sl);
  for (std::size_t sl = 0; sl < ns; ++sl)
    if (nearest[sl] >= 0 && sc.candidates[static_cast<std::size_t>(nearest[sl])].gap <= stop &&
        std::find(links.begin(), links.begin() + nl, static_cast<int>(sl)) == links.begin() + nl)
      links[static_cast<std::size_t>(nl++)] = static_cast<int>(sl);
  if (nl == 0) return;  // (cannot happen: a link stopped the finger within stop)
  const int cap = params.max_contacts;
  nl = std::min(nl, cap);
  const double cos_angle = std::cos(params.patch_angle_deg * std::numbers::pi / 180.0);
  out.num_contacts = 0;
  auto add = [&](const ClosingScratch::Candidate& c) {
    ClosingContact& k = out.contacts[static_cast<std::size_t>(out.num_contacts++)];
    k.link = fm.slots[static_cast<std::size_t>(c.link_slot)].link;
    k.step = fm.slots[static_cast<std::size_t>(c.link_slot)].step;
    k.p_O = obj.samples[static_cast<std::size_t>(c.sample)];
    k.n_O = ContactNormal(obj, c.sample, c.n_O);
    k.gap = c.gap;
  };
  for (int li = 0; li < nl; ++li) {
    const int sl = links[static_cast<std::size_t>(li)];
    const auto& first = sc.candidates[static_cast<std::size_t>(nearest[static_cast<std::size_t>(sl)])];
    // This link's share of the contacts: one each for the links after it, the rest here.
    const int quota = cap - out.num_contacts - (nl - 1 - li);
    auto in_patch = [&](const ClosingScratch::Candidate& c) { return c.link_slot == sl && c.n_O.dot(first.n_O) >= cos_angle; };
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    int count = 0;
    for (const auto& c : sc.candidates)
      if (in_patch(c)) centroid += obj.samples[static_cast<std::size_t>(c.sample)], ++count;
    centroid /= std::max(count, 1);
    const int begin = out.num_contacts;
    auto min_distance = [&](const Eigen::Vector3d& p) {
      double m = std::numeric_limits<double>::infinity();
      for (int i = begin; i < out.num_contacts; ++i) m = std::min(m, (out.contacts[static_cast<std::size_t>(i)].p_O - p).norm());
      return m;
    };
    while (out.num_contacts - begin < quota) {
      const ClosingScratch::Candidate* best = nullptr;
      double best_d = out.num_contacts == begin ? -1.0 : params.patch_separation;
      for (const auto& c : sc.candidates) {
        if (!in_patch(c)) continue;
        const Eigen::Vector3d& p = obj.samples[static_cast<std::size_t>(c.sample)];
        const double d = out.num_contacts == begin ? (p - centroid).norm() : min_distance(p);
        if (d > best_d) best_d = d, best = &c;
      }
      if (best == nullptr) break;
      add(*best);
    }
    // A patch no wider than patch_separation is one contact: its nearest sample.
    if (out.num_contacts - begin == 1) {
      out.num_contacts = begin;
      add(first);
    }
  }
}

}  // namespace

void CloseFinger(const ClosingHand& closing_hand, const ClosingObject& closing_object, const hands::HandModel& hand,
                 const Eigen::Isometry3d& X_OP, int f, int preshape, ClosingScratch& sc, FingerClosing& out) {
  const auto& im = closing_hand.impl();
  const auto& obj = closing_object.impl();
  const ClosingParams& params = im.params;
  Require(f >= 0 && static_cast<std::size_t>(f) < im.fingers.size() && im.fingers[static_cast<std::size_t>(f)].closing,
          "closing: finger {} of hand {} does not close until contact", f, hand.name());
  Require(preshape >= 0 && static_cast<std::size_t>(preshape) < hand.preshapes().size(), "closing: preshape {} out of range 0..{}",
          preshape, hand.preshapes().size() - 1);
  const auto& fm = im.fingers[static_cast<std::size_t>(f)];
  const hands::Finger& finger = hand.fingers()[static_cast<std::size_t>(f)];
  const int nd = static_cast<int>(finger.dofs.size());
  out.status = ClosingStatus::kNoContact;
  out.num_contacts = 0;
  out.steps = 0;
  out.q = hands::FingerJointValues(finger, hand.preshapes()[static_cast<std::size_t>(preshape)].q);
  hands::FingerQ& q = out.q;
  std::array<bool, hands::kMaxFingerDofs> active{};
  for (int k = 0; k < nd; ++k) active[static_cast<std::size_t>(k)] = finger.closing[static_cast<std::size_t>(k)] != 0;
  sc.X_PL.resize(finger.chain.size());
  const double stop = params.stop_distance, target = 0.5 * params.stop_distance;
  const std::size_t ns = fm.slots.size();
  auto link_pose = [&](std::size_t s) {
    return (X_OP * sc.X_PL[static_cast<std::size_t>(fm.slots[s].step)]).inverse();
  };
  Phase ph;
  for (bool first = true;; first = false) {
    MakePhase(hand, finger, fm, q, active, ph);
    if (!ph.moves) break;
    const hands::FingerQ& q0 = ph.q0;
    const hands::FingerQ& dq = ph.dq;
    const double s_end = ph.s_end;
    const auto& B = ph.B;
    double s = 0.0;
    int hit = -1, hit_sample = -1;
    double hit_gap = std::numeric_limits<double>::infinity();
    // Conservative advancement from s to s_stop: every step shorter than the least
    // (gap - target) / B over the moving links, where nearest(link, cap, arg) is the link's
    // distance to the samples that can matter (arg: the nearest), or cap when none is nearer.
    auto advance = [&](double s_stop, auto&& nearest) {
      for (;;) {
        if (out.steps >= params.max_steps) {
          out.status = ClosingStatus::kNoConvergence;
          return;
        }
        ++out.steps;
        for (int k = 0; k < nd; ++k)
          if (active[static_cast<std::size_t>(k)]) q[k] = q0[k] + s * dq[k];
        hands::FingerChainPoses(finger, q, sc.X_PL);
        double step = s_stop - s;
        for (std::size_t sl = 0; sl < ns; ++sl) {
          if (B[sl] <= 0.0) continue;
          int arg = -1;
          const double cap = B[sl] * (s_stop - s) + stop;
          const double d = nearest(sl, cap, arg);
          if (arg >= 0 && d <= stop) {
            if (d < hit_gap) hit = static_cast<int>(sl), hit_sample = arg, hit_gap = d;
          } else if (d < cap) {
            step = std::min(step, (d - target) / B[sl]);
          }
        }
        if (hit >= 0 || s >= s_stop) return;
        s = std::min(s_stop, s + std::max(step, 0.0));
      }
    };
    if (params.swept_times) {
      // By one heap of lower bounds (HeapAdvance); the first phase also by its swept-time
      // field: no sample is tested before its cell's value, nor retested before its
      // bound. No sample with a value: the finger closes to its limits untouched.
      const auto& swept = fm.swept[static_cast<std::size_t>(preshape)];
      const SweptTimes* st = first && !swept.empty() ? &swept : nullptr;
      PhaseHit h;
      const bool done = HeapAdvance(fm, obj, st, X_OP.inverse(), B, s_end, stop,
                                        target, params.max_steps, sc, out.steps, s, h,
                                        [&](double at, std::array<Eigen::Isometry3d, 64>& X_LO) {
                                          for (int k = 0; k < nd; ++k)
                                            if (active[static_cast<std::size_t>(k)]) q[k] = q0[k] + at * dq[k];
                                          hands::FingerChainPoses(finger, q, sc.X_PL);
                                          for (std::size_t sl = 0; sl < ns; ++sl)
                                            if (B[sl] > 0.0) X_LO[sl] = link_pose(sl);
                                        });
      if (!done) out.status = ClosingStatus::kNoConvergence;
      hit = h.slot, hit_sample = h.sample, hit_gap = h.gap;
      if (hit < 0)
        for (int k = 0; k < nd; ++k)
          if (active[static_cast<std::size_t>(k)]) q[k] = q0[k] + s * dq[k];
    } else {
      advance(s_end, [&](std::size_t sl, double cap, int& arg) {
        return MinDistance(obj, fm.slots[sl].field, link_pose(sl), cap, kStepShare, stop, arg, sc.stack);
      });
    }
    if (out.status == ClosingStatus::kNoConvergence || hit < 0) break;
    // A contact: the joints that move this link stop; the closing joints beyond it go on.
    const auto& slot = fm.slots[static_cast<std::size_t>(hit)];
    if (out.num_contacts < kMaxClosingContacts) {
      ClosingContact& c = out.contacts[static_cast<std::size_t>(out.num_contacts++)];
      c.link = slot.link;
      c.step = slot.step;
      c.p_O = obj.samples[static_cast<std::size_t>(hit_sample)];
      c.gap = hit_gap;
      const Eigen::Isometry3d X_OL = X_OP * sc.X_PL[static_cast<std::size_t>(slot.step)];
      Eigen::Vector3d g;
      slot.field.Distance(X_OL.inverse() * c.p_O, g);
      c.n_O = ContactNormal(obj, hit_sample, (X_OL.linear() * g).normalized());
    }
    for (int j = 0; j <= slot.step; ++j) {
      const int k = finger.chain[static_cast<std::size_t>(j)].local_dof;
      if (k >= 0) active[static_cast<std::size_t>(k)] = false;
    }
  }
  if (out.num_contacts == 0) {
    if (out.status != ClosingStatus::kNoConvergence) out.status = ClosingStatus::kNoContact;
    return;
  }
  out.status = ClosingStatus::kContact;
  hands::FingerChainPoses(finger, q, sc.X_PL);
  Patches(fm, obj, X_OP, stop, params, sc, out);
}

}  // namespace graspmap::pipeline
