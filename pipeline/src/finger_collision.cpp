#include "graspmap/pipeline/finger_collision.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <fcl/fcl.h>

#include "graspmap/core/error.h"

namespace graspmap::pipeline {

void Validate(const FingerColliderParams& p, std::string_view where) {
  Require(std::isfinite(p.tolerance) && p.tolerance >= 0.0 && p.tolerance <= 0.01,
          "contact_tolerance = {} in {}; need 0..0.01 m", p.tolerance, where);
  Require(std::isfinite(p.closing_step) && p.closing_step >= 1e-3 && p.closing_step <= 0.5,
          "closing_step = {} rad in {}; need 0.001..0.5", p.closing_step, where);
  Require(std::isfinite(p.trim_size) && p.trim_size >= 1e-5 && p.trim_size <= 0.01, "trim_size = {} in {}; need 1e-5..0.01 m",
          p.trim_size, where);
}

std::string_view FingerCollisionName(FingerCollision r) {
  switch (r) {
    case FingerCollision::kClear: return "clear";
    case FingerCollision::kLinkInObject: return "link in object";
    case FingerCollision::kTipInObject: return "fingertip in object";
    case FingerCollision::kTouchesFinger: return "touches another finger";
  }
  return "?";
}

namespace {

// Bounding sphere (AABB centre and half diagonal) of a geometry, in its own frame.
void BoundingSphere(fcl::CollisionGeometry<double>& g, Eigen::Vector3d& center, double& radius) {
  g.computeLocalAABB();
  center = 0.5 * (g.aabb_local.min_ + g.aabb_local.max_);
  radius = 0.5 * (g.aabb_local.max_ - g.aabb_local.min_).norm();
}

bool Collide(fcl::CollisionObjectd& a, fcl::CollisionObjectd& b) {
  fcl::CollisionRequestd request;
  fcl::CollisionResultd result;
  return fcl::collide(&a, &b, request, result) > 0;
}

void Place(fcl::CollisionObjectd& o, const Eigen::Isometry3d& X) {
  o.setTransform(fcl::Transform3d(X.matrix()));
  o.computeAABB();
}

}  // namespace

TriangleMesh CircumscribedMesh(const hands::CollisionShape& shape, double max_gap) {
  TriangleMesh m;
  using Kind = hands::CollisionShape::Kind;
  if (shape.kind == Kind::kBox) {
    m = BoxMesh(shape.size);
  } else if (shape.kind == Kind::kCylinder) {
    // An N-gon prism whose edges are tangent to the circle: it contains the cylinder, and
    // its corners stand out by r (1 / cos(pi / N) - 1) <= max_gap.
    const double r = shape.size.x(), half = 0.5 * shape.size.y();
    int n = 8;
    while (r * (1.0 / std::cos(std::numbers::pi / n) - 1.0) > max_gap && n < 4096) n *= 2;
    const double R = r / std::cos(std::numbers::pi / n);
    for (int i = 0; i < n; ++i) {
      const double a = 2.0 * std::numbers::pi * i / n;
      m.vertices.emplace_back(R * std::cos(a), R * std::sin(a), -half);
      m.vertices.emplace_back(R * std::cos(a), R * std::sin(a), half);
    }
    const int bottom = static_cast<int>(m.vertices.size());
    m.vertices.emplace_back(0.0, 0.0, -half);
    m.vertices.emplace_back(0.0, 0.0, half);
    for (int i = 0; i < n; ++i) {
      const int j = (i + 1) % n;
      m.triangles.push_back({2 * i, 2 * j, 2 * i + 1});
      m.triangles.push_back({2 * j, 2 * j + 1, 2 * i + 1});
      m.triangles.push_back({bottom, 2 * j, 2 * i});
      m.triangles.push_back({bottom + 1, 2 * i + 1, 2 * j + 1});
    }
  } else if (shape.kind == Kind::kSphere) {
    // An icosphere scaled so that every face plane is at least r from the centre: it
    // contains the sphere. Subdivided until its corners stand out by at most max_gap.
    const double r = shape.size.x();
    auto min_plane = [](const TriangleMesh& ico) {
      double d = 1.0;
      for (const auto& tr : ico.triangles) {
        const Eigen::Vector3d& a = ico.vertices[static_cast<std::size_t>(tr[0])];
        const Eigen::Vector3d n = (ico.vertices[static_cast<std::size_t>(tr[1])] - a).cross(ico.vertices[static_cast<std::size_t>(tr[2])] - a).normalized();
        d = std::min(d, std::abs(n.dot(a)));
      }
      return d;
    };
    int levels = 0;
    m = UnitIcosphere(levels);
    double d = min_plane(m);
    while (r * (1.0 / d - 1.0) > max_gap && levels < 7) {
      m = UnitIcosphere(++levels);
      d = min_plane(m);
    }
    for (auto& v : m.vertices) v *= r / d;
  } else {
    m = *shape.mesh;
  }
  return m;
}

TriangleMesh CutOutBall(const TriangleMesh& mesh, const Eigen::Vector3d& c, double R, double size) {
  TriangleMesh out;
  using Tri = std::array<Eigen::Vector3d, 3>;
  std::vector<Tri> stack;
  const double R2 = R * R;
  for (const auto& t : mesh.triangles) {
    stack.push_back({mesh.vertices[static_cast<std::size_t>(t[0])], mesh.vertices[static_cast<std::size_t>(t[1])],
                     mesh.vertices[static_cast<std::size_t>(t[2])]});
    while (!stack.empty()) {
      const Tri tri = stack.back();
      stack.pop_back();
      if ((tri[0] - c).squaredNorm() <= R2 && (tri[1] - c).squaredNorm() <= R2 && (tri[2] - c).squaredNorm() <= R2)
        continue;  // wholly inside the (convex) ball
      const Eigen::Vector3d m = (tri[0] + tri[1] + tri[2]) / 3.0;
      const double rad = std::sqrt(std::max({(tri[0] - m).squaredNorm(), (tri[1] - m).squaredNorm(), (tri[2] - m).squaredNorm()}));
      int longest = 0;
      double l2 = 0.0;
      for (int e = 0; e < 3; ++e) {
        const double d2 = (tri[static_cast<std::size_t>((e + 1) % 3)] - tri[static_cast<std::size_t>(e)]).squaredNorm();
        if (d2 > l2) l2 = d2, longest = e;
      }
      if ((m - c).norm() - rad > R || l2 <= size * size) {  // wholly outside, or small enough
        const int base = static_cast<int>(out.vertices.size());
        for (const auto& v : tri) out.vertices.push_back(v);
        out.triangles.push_back({base, base + 1, base + 2});
        continue;
      }
      const auto a = static_cast<std::size_t>(longest), b = static_cast<std::size_t>((longest + 1) % 3),
                 o = static_cast<std::size_t>((longest + 2) % 3);
      const Eigen::Vector3d mid = 0.5 * (tri[a] + tri[b]);
      stack.push_back({tri[a], mid, tri[o]});
      stack.push_back({mid, tri[b], tri[o]});
    }
  }
  return out;
}

FingerCollider::FingerCollider(const hands::HandModel& hand, const FingerColliderParams& params)
    : params_(params), hand_hash_(hand.content_hash()) {
  Validate(params, "finger collider");
  const std::size_t nf = hand.fingers().size();
  fingers_.resize(nf);
  auto add = [&](int link, std::shared_ptr<fcl::CollisionGeometry<double>> g, const Eigen::Isometry3d& X_LG) {
    Shape s;
    s.link = link;
    s.geometry = std::move(g);
    s.X_LG = X_LG;
    Eigen::Vector3d c_G;
    BoundingSphere(*s.geometry, c_G, s.radius);
    s.center_L = X_LG * c_G;
    shapes_.push_back(std::move(s));
    return static_cast<int>(shapes_.size()) - 1;
  };
  for (std::size_t f = 0; f < nf; ++f) {
    const auto& finger = hand.fingers()[f];
    FingerShapes& fs = fingers_[f];
    bool moving = false;
    for (const auto& step : finger.chain) {
      moving = moving || step.local_dof >= 0;
      if (moving) fs.links.push_back(hand.joints()[static_cast<std::size_t>(step.joint)].child_link);
    }
    fs.kinematics = hands::KinematicSubset(hand, fs.links);
    fs.shrunk_radius = finger.radius - params.tolerance;
    const double R = finger.radius + params.tolerance;
    for (const int l : fs.links) {
      const auto& shapes = hand.links()[static_cast<std::size_t>(l)].collisions;
      for (const auto& shape : shapes) {
        if (!shape.fcl_geometry) continue;
        const int whole = add(l, shape.fcl_geometry, shape.X_LG);
        fs.whole.push_back(whole);
        if (l != finger.tip_link) {
          fs.body.push_back(whole);
          continue;
        }
        // The tip link: the allowed ball (in the tip link frame) is cut out of the shape.
        const Shape& s = shapes_[static_cast<std::size_t>(whole)];
        const double d = (s.center_L - finger.p_LC).norm();
        if (d + s.radius <= R) continue;  // wholly inside the ball
        if (d - s.radius > R) {           // wholly outside: the shape as it is
          fs.tip.push_back(whole);
          continue;
        }
        const Eigen::Vector3d c_G = shape.X_LG.inverse() * finger.p_LC;
        TriangleMesh cut = CutOutBall(CircumscribedMesh(shape, 0.25 * params.trim_size), c_G, R, params.trim_size);
        if (cut.triangles.empty()) continue;
        trimmed_triangles_ += cut.triangles.size();
        fs.tip.push_back(add(l, objects::MakeBvh(cut), shape.X_LG));
      }
    }
  }
  // Finger-finger exemptions: shape pairs of different fingers that intersect at q_open,
  // and every shape of a link two fingers share.
  const std::size_t ns = shapes_.size();
  exempt_.assign(ns * ns, 0);
  hands::HandData data;
  hands::ForwardKinematics(hand, hand.q_open(), data);
  std::vector<std::unique_ptr<fcl::CollisionObjectd>> objects;
  for (const auto& s : shapes_) {
    objects.push_back(std::make_unique<fcl::CollisionObjectd>(s.geometry, fcl::Transform3d::Identity()));
    Place(*objects.back(), data.X_PL[static_cast<std::size_t>(s.link)] * s.X_LG);
  }
  for (std::size_t f = 0; f < nf; ++f)
    for (std::size_t g = f + 1; g < nf; ++g)
      for (const int a : fingers_[f].whole)
        for (const int b : fingers_[g].whole) {
          const int la = shapes_[static_cast<std::size_t>(a)].link, lb = shapes_[static_cast<std::size_t>(b)].link;
          const bool shared = std::find(fingers_[g].links.begin(), fingers_[g].links.end(), la) != fingers_[g].links.end() ||
                              std::find(fingers_[f].links.begin(), fingers_[f].links.end(), lb) != fingers_[f].links.end();
          if (shared || Collide(*objects[static_cast<std::size_t>(a)], *objects[static_cast<std::size_t>(b)])) {
            exempt_[static_cast<std::size_t>(a) * ns + static_cast<std::size_t>(b)] = 1;
            exempt_[static_cast<std::size_t>(b) * ns + static_cast<std::size_t>(a)] = 1;
          }
        }
}

FingerColliderScratch::FingerColliderScratch() = default;
FingerColliderScratch::~FingerColliderScratch() = default;
FingerColliderScratch::FingerColliderScratch(FingerColliderScratch&&) noexcept = default;
FingerColliderScratch& FingerColliderScratch::operator=(FingerColliderScratch&&) noexcept = default;

namespace {

void Prepare(const FingerCollider& collider, const hands::HandModel& hand, const objects::ObjectModel* object,
             FingerColliderScratch& sc) {
  if (sc.collider != &collider) {
    sc.shapes.clear();
    for (const auto& s : collider.shapes())
      sc.shapes.push_back(std::make_unique<fcl::CollisionObjectd>(s.geometry, fcl::Transform3d::Identity()));
    sc.spheres.clear();
    for (int f = 0; f < collider.num_fingers(); ++f) {
      const double r = collider.finger(f).shrunk_radius;
      sc.spheres.push_back(r > 0.0 ? std::make_unique<fcl::CollisionObjectd>(std::make_shared<fcl::Sphered>(r),
                                                                               fcl::Transform3d::Identity())
                                   : nullptr);
    }
    sc.collider = &collider;
  }
  if (object && (sc.object_geometry != object->collision_geometry().get() || sc.against.size() != sc.shapes.size())) {
    const auto& geometry = object->collision_geometry();
    const auto& obb = object->obb_collision_geometry();
    sc.object = geometry ? std::make_unique<fcl::CollisionObjectd>(geometry, fcl::Transform3d::Identity()) : nullptr;
    sc.object_obb = obb ? std::make_unique<fcl::CollisionObjectd>(obb, fcl::Transform3d::Identity()) : nullptr;
    sc.against.clear();
    for (const auto& s : collider.shapes())
      sc.against.push_back(object->collision_geometry_for(*s.geometry) == geometry ? sc.object.get() : sc.object_obb.get());
    sc.object_geometry = geometry.get();
  }
  if (sc.q.size() != hand.num_dofs()) sc.q = hand.q_open();
}

void SetFinger(const hands::HandModel& hand, int f, const hands::FingerQ& q_f, Eigen::VectorXd& q) {
  const auto& dofs = hand.fingers()[static_cast<std::size_t>(f)].dofs;
  for (std::size_t k = 0; k < dofs.size(); ++k) q[dofs[k]] = q_f[static_cast<int>(k)];
}

// Finger f's links against the object, with sc.data already at the configuration.
FingerCollision TestAgainstObject(const FingerCollider& collider, const hands::HandModel& hand,
                                  const objects::ObjectModel& object, const Eigen::Isometry3d& X_OP, int f,
                                  FingerColliderScratch& sc) {
  if (!sc.object) return FingerCollision::kClear;
  const Eigen::AlignedBox3d& box = object.bbox_O();
  auto hits = [&](int i) {
    const auto& s = collider.shapes()[static_cast<std::size_t>(i)];
    const Eigen::Isometry3d X_OL = X_OP * sc.data.X_PL[static_cast<std::size_t>(s.link)];
    if (box.exteriorDistance(X_OL * s.center_L) > s.radius) return false;
    fcl::CollisionObjectd& o = *sc.shapes[static_cast<std::size_t>(i)];
    Place(o, X_OL * s.X_LG);
    return Collide(o, *sc.against[static_cast<std::size_t>(i)]);
  };
  const auto& fs = collider.finger(f);
  sc.hit_link = -1;
  for (const int i : fs.body)
    if (hits(i)) {
      sc.hit_link = collider.shapes()[static_cast<std::size_t>(i)].link;
      return FingerCollision::kLinkInObject;
    }
  const auto& finger = hand.fingers()[static_cast<std::size_t>(f)];
  if (auto& sphere = sc.spheres[static_cast<std::size_t>(f)]) {
    const Eigen::Vector3d c_O = X_OP * (sc.data.X_PL[static_cast<std::size_t>(finger.tip_link)] * finger.p_LC);
    if (box.exteriorDistance(c_O) <= fs.shrunk_radius) {
      Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
      X.translation() = c_O;
      Place(*sphere, X);
      if (Collide(*sphere, *sc.object_obb)) {
        sc.hit_link = finger.tip_link;
        return FingerCollision::kTipInObject;
      }
    }
  }
  for (const int i : fs.tip)
    if (hits(i)) {
      sc.hit_link = finger.tip_link;
      return FingerCollision::kTipInObject;
    }
  return FingerCollision::kClear;
}

}  // namespace

FingerCollision CheckFingerAt(const FingerCollider& collider, const hands::HandModel& hand,
                              const objects::ObjectModel& object, const Eigen::Isometry3d& X_OP, int f,
                              const hands::FingerQ& q_f, FingerColliderScratch& sc) {
  Prepare(collider, hand, &object, sc);
  sc.q = hand.q_open();
  SetFinger(hand, f, q_f, sc.q);
  // Only finger f's links are tested: their kinematic subset is enough.
  hands::ForwardKinematics(hand, sc.q, collider.finger(f).kinematics, sc.data);
  return TestAgainstObject(collider, hand, object, X_OP, f, sc);
}

FingerCollision CheckClosingMotion(const FingerCollider& collider, const hands::HandModel& hand,
                                   const objects::ObjectModel& object, const Eigen::Isometry3d& X_OP, int f,
                                   const hands::FingerQ& q_f, FingerColliderScratch& sc) {
  const auto& finger = hand.fingers()[static_cast<std::size_t>(f)];
  const hands::FingerQ q0 = hands::FingerJointValues(finger, hand.q_open());
  const double largest = (q_f - q0).cwiseAbs().maxCoeff();
  const int steps = std::max(1, static_cast<int>(std::ceil(largest / collider.params().closing_step)));
  // The goal first (where most failures are), then the way there from the goal backwards.
  for (int k = steps; k >= 1; --k) {
    const hands::FingerQ q = q0 + (q_f - q0) * (static_cast<double>(k) / steps);
    const FingerCollision r = CheckFingerAt(collider, hand, object, X_OP, f, k == steps ? q_f : q, sc);
    if (r != FingerCollision::kClear) return r;
  }
  return FingerCollision::kClear;
}

double LinkPenetration(const hands::HandModel& hand, const objects::ObjectModel& object, const Eigen::Isometry3d& X_OP, int f,
                       const hands::FingerQ& q_f, int link) {
  if (link < 0 || static_cast<std::size_t>(link) >= hand.links().size() || !object.collision_geometry()) return 0.0;
  Eigen::VectorXd q = hand.q_open();
  SetFinger(hand, f, q_f, q);
  hands::HandData data;
  hands::ForwardKinematics(hand, q, data);
  const Eigen::Isometry3d X_OL = X_OP * data.X_PL[static_cast<std::size_t>(link)];
  fcl::CollisionObjectd obj(object.collision_geometry(), fcl::Transform3d::Identity());
  auto point = std::make_shared<fcl::Sphered>(1e-9);
  double deepest = 0.0;
  for (const auto& shape : hand.links()[static_cast<std::size_t>(link)].collisions) {
    constexpr double kMeshGap = 1e-4;  // m: a primitive's circumscribed mesh
    const TriangleMesh mesh = shape.kind == hands::CollisionShape::Kind::kMesh && shape.mesh ? *shape.mesh : CircumscribedMesh(shape, kMeshGap);
    for (const auto& v : mesh.vertices) {
      const Eigen::Vector3d p_O = X_OL * (shape.X_LG * v);
      if (!object.IsInside(p_O)) continue;
      fcl::Transform3d X = fcl::Transform3d::Identity();
      X.translation() = p_O;
      fcl::CollisionObjectd pt(point, X);
      fcl::DistanceRequestd request;
      fcl::DistanceResultd result;
      fcl::distance(&pt, &obj, request, result);
      deepest = std::max(deepest, std::abs(result.min_distance));
    }
  }
  return deepest;
}

bool FingersTouch(const FingerCollider& collider, const hands::HandModel& hand, int f, const hands::FingerQ& q_f, int g,
                  const hands::FingerQ& q_g, FingerColliderScratch& sc) {
  Prepare(collider, hand, nullptr, sc);
  sc.q = hand.q_open();
  SetFinger(hand, f, q_f, sc.q);
  SetFinger(hand, g, q_g, sc.q);
  hands::ForwardKinematics(hand, sc.q, sc.data);
  const auto& shapes = collider.shapes();
  for (const int a : collider.finger(f).whole) {
    const auto& sa = shapes[static_cast<std::size_t>(a)];
    const Eigen::Isometry3d X_PA = sc.data.X_PL[static_cast<std::size_t>(sa.link)];
    const Eigen::Vector3d ca = X_PA * sa.center_L;
    bool placed = false;
    for (const int b : collider.finger(g).whole) {
      if (collider.Exempt(a, b)) continue;
      const auto& sb = shapes[static_cast<std::size_t>(b)];
      const Eigen::Isometry3d X_PB = sc.data.X_PL[static_cast<std::size_t>(sb.link)];
      if ((X_PB * sb.center_L - ca).norm() > sa.radius + sb.radius) continue;
      if (!placed) {
        Place(*sc.shapes[static_cast<std::size_t>(a)], X_PA * sa.X_LG);
        placed = true;
      }
      Place(*sc.shapes[static_cast<std::size_t>(b)], X_PB * sb.X_LG);
      if (Collide(*sc.shapes[static_cast<std::size_t>(a)], *sc.shapes[static_cast<std::size_t>(b)])) return true;
    }
  }
  return false;
}

}  // namespace graspmap::pipeline
