// Not a Google Benchmark: an independent check of stored goal configurations (issue 19).
// For sampled valid poses of a map, the hand is put at its palm pose and q_goal, every
// link's collision geometry is sampled on its surface (about 1 mm apart), and each sample
// inside the object mesh (exact inside test) gets its depth, the distance to the nearest
// mesh triangle by brute force. It shares only the hand loader, FK and the object's
// inside test with the pipeline, none of the FCL tests the planner uses.
//
//   measure_goal_penetration MAP.h5 [--samples N] [--seed S]
//
// Prints the share of poses with a link (other than the tip links) deeper than 1 and
// 3 mm, the share whose tip link is deeper than 1 mm outside the ball r + 0.5 mm around
// its fingertip sphere centre, and the fingertip spheres' depths.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "graspmap/core/error.h"
#include "graspmap/core/mesh.h"
#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/kinematics.h"
#include "graspmap/objects/object_model.h"
#include "graspmap/store/map_file.h"

using namespace graspmap;

namespace {

double DistanceToMesh(const TriangleMesh& m, const Eigen::Vector3d& p) {
  double best = std::numeric_limits<double>::infinity();
  for (const auto& t : m.triangles) {
    const Eigen::Vector3d& a = m.vertices[static_cast<std::size_t>(t[0])];
    const Eigen::Vector3d& b = m.vertices[static_cast<std::size_t>(t[1])];
    const Eigen::Vector3d& c = m.vertices[static_cast<std::size_t>(t[2])];
    best = std::min(best, (ClosestPointOnTriangle(p, a, b, c) - p).squaredNorm());
  }
  return std::sqrt(best);
}

// Surface samples of a collision shape in its geometry frame, about `h` apart.
std::vector<Eigen::Vector3d> SampleShape(const hands::CollisionShape& s, double h) {
  std::vector<Eigen::Vector3d> out;
  using Kind = hands::CollisionShape::Kind;
  if (s.kind == Kind::kSphere) {
    const double r = s.size.x();
    const int n = std::max(20, static_cast<int>(4 * std::numbers::pi * r * r / (h * h)));
    for (int i = 0; i < n; ++i) {  // Fibonacci sphere
      const double z = 1.0 - 2.0 * (i + 0.5) / n, rho = std::sqrt(1 - z * z), phi = i * std::numbers::pi * (3.0 - std::sqrt(5.0));
      out.emplace_back(r * rho * std::cos(phi), r * rho * std::sin(phi), r * z);
    }
  } else if (s.kind == Kind::kCylinder) {
    const double r = s.size.x(), L = s.size.y();
    const int na = std::max(12, static_cast<int>(2 * std::numbers::pi * r / h)), nz = std::max(2, static_cast<int>(L / h) + 1);
    for (int k = 0; k < nz; ++k)
      for (int i = 0; i < na; ++i) {
        const double a = 2 * std::numbers::pi * i / na;
        out.emplace_back(r * std::cos(a), r * std::sin(a), -L / 2 + L * k / (nz - 1));
      }
    for (double rr = h; rr < r; rr += h)
      for (int i = 0; i < na; ++i) {
        const double a = 2 * std::numbers::pi * i / na;
        out.emplace_back(rr * std::cos(a), rr * std::sin(a), -L / 2);
        out.emplace_back(rr * std::cos(a), rr * std::sin(a), L / 2);
      }
  } else if (s.kind == Kind::kBox) {
    const Eigen::Vector3d e = s.size;
    for (int ax = 0; ax < 3; ++ax) {
      const int u = (ax + 1) % 3, v = (ax + 2) % 3;
      const int nu = std::max(2, static_cast<int>(e[u] / h) + 1), nv = std::max(2, static_cast<int>(e[v] / h) + 1);
      for (int i = 0; i < nu; ++i)
        for (int j = 0; j < nv; ++j)
          for (const double side : {-0.5, 0.5}) {
            Eigen::Vector3d p;
            p[ax] = side * e[ax];
            p[u] = -0.5 * e[u] + e[u] * i / (nu - 1);
            p[v] = -0.5 * e[v] + e[v] * j / (nv - 1);
            out.push_back(p);
          }
    }
  } else if (s.mesh) {
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> U(0.0, 1.0);
    for (const auto& v : s.mesh->vertices) out.push_back(v);
    for (const auto& t : s.mesh->triangles) {
      const Eigen::Vector3d& a = s.mesh->vertices[static_cast<std::size_t>(t[0])];
      const Eigen::Vector3d& b = s.mesh->vertices[static_cast<std::size_t>(t[1])];
      const Eigen::Vector3d& c = s.mesh->vertices[static_cast<std::size_t>(t[2])];
      const double area = 0.5 * (b - a).cross(c - a).norm();
      const int n = static_cast<int>(area / (h * h)) + 1;
      for (int k = 0; k < n; ++k) {
        double x = U(rng), y = U(rng);
        if (x + y > 1) x = 1 - x, y = 1 - y;
        out.push_back(a + x * (b - a) + y * (c - a));
      }
    }
  }
  return out;
}

double Share(int k, int n) { return n ? 100.0 * k / n : 0.0; }

}  // namespace

int main(int argc, char** argv) try {
  if (argc < 2) {
    std::fprintf(stderr, "usage: measure_goal_penetration MAP.h5 [--samples N] [--seed S]\n");
    return 2;
  }
  int samples = 300;
  std::uint64_t seed = 1;
  for (int i = 2; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--samples") samples = std::stoi(argv[i + 1]);
    else if (a == "--seed") seed = std::stoull(argv[i + 1]);
  }
  const store::MapData map = store::ReadMap(argv[1]);
  const hands::HandModel hand = hands::LoadHand(hands::ResolveHandPath(map.attrs.hand_name));
  const objects::ObjectModel object =
      objects::LoadObject(objects::ParseObjectSpec(map.attrs.object_source.empty() ? map.attrs.object_name : map.attrs.object_source));
  const auto P = map.num_poses();
  Require(P > 0, "{}: no valid poses", argv[1]);
  Require(static_cast<int>(map.attrs.joint_names.size()) == hand.num_dofs(), "map joints != hand dofs");
  constexpr double kSpacing = 1e-3, kTipAllowance = 5e-4;
  // Samples per shape, in the link frame.
  struct LinkSamples {
    int link;
    std::vector<Eigen::Vector3d> p_L;
  };
  std::vector<LinkSamples> link_samples;
  for (std::size_t l = 0; l < hand.links().size(); ++l)
    for (const auto& s : hand.links()[l].collisions) {
      LinkSamples ls{static_cast<int>(l), {}};
      for (const auto& p : SampleShape(s, kSpacing)) ls.p_L.push_back(s.X_LG * p);
      link_samples.push_back(std::move(ls));
    }
  std::vector<int> tip_finger(hand.links().size(), -1);
  // Closing fingers model no fingertip sphere: all their links count as links (no ball exempt).
  for (std::size_t f = 0; f < hand.fingers().size(); ++f)
    if (hand.fingers()[f].method == hands::GraspMethod::kIcr)
      tip_finger[static_cast<std::size_t>(hand.fingers()[f].tip_link)] = static_cast<int>(f);
  const Eigen::AlignedBox3d box = object.bbox_O();
  std::mt19937_64 rng(seed);
  const int n = std::min<int>(samples, static_cast<int>(P));
  std::vector<std::size_t> rows(P);
  for (std::size_t i = 0; i < P; ++i) rows[i] = i;
  std::shuffle(rows.begin(), rows.end(), rng);
  int link1 = 0, link3 = 0, tip1 = 0, any1 = 0;
  std::vector<double> sphere_depths;
  hands::HandData data;
  const int Q = hand.num_dofs();
  for (int k = 0; k < n; ++k) {
    const std::size_t row = rows[static_cast<std::size_t>(k)];
    const auto v = static_cast<std::int64_t>(map.voxel[row]);
    const std::int64_t n12 = static_cast<std::int64_t>(map.n[1]) * map.n[2];
    const Eigen::Vector3d cell(static_cast<double>(v / n12), static_cast<double>((v % n12) / map.n[2]), static_cast<double>(v % map.n[2]));
    const float* qo = &map.orientations[4 * static_cast<std::size_t>(map.orientation[row])];
    Eigen::Isometry3d X_OP = Eigen::Isometry3d::Identity();
    X_OP.linear() = Eigen::Quaterniond(qo[0], qo[1], qo[2], qo[3]).normalized().toRotationMatrix();
    X_OP.translation() = Eigen::Vector3d(map.p_min[0], map.p_min[1], map.p_min[2]) + (cell.array() + 0.5).matrix() * map.resolution;
    // Coupled jaws centre the object: the grasp (q_goal) is at the palm moved by palm_offset.
    X_OP.translation() += Eigen::Vector3d(map.palm_offset[3 * row], map.palm_offset[3 * row + 1], map.palm_offset[3 * row + 2]);
    Eigen::VectorXd q(Q);
    for (int j = 0; j < Q; ++j) q[j] = map.q_goal[row * static_cast<std::size_t>(Q) + static_cast<std::size_t>(j)];
    hands::ForwardKinematics(hand, q, data);
    double link_depth = 0.0, tip_depth = 0.0;
    for (const auto& ls : link_samples) {
      const Eigen::Isometry3d X_OL = X_OP * data.X_PL[static_cast<std::size_t>(ls.link)];
      const int f = tip_finger[static_cast<std::size_t>(ls.link)];
      Eigen::Vector3d c_O = Eigen::Vector3d::Zero();
      double R = 0.0;
      if (f >= 0) {
        c_O = X_OL * hand.fingers()[static_cast<std::size_t>(f)].p_LC;
        R = hand.fingers()[static_cast<std::size_t>(f)].radius + kTipAllowance;
      }
      for (const auto& p_L : ls.p_L) {
        const Eigen::Vector3d p_O = X_OL * p_L;
        if (box.exteriorDistance(p_O) > 0.0 || !object.IsInside(p_O)) continue;
        if (f >= 0 && (p_O - c_O).norm() <= R) continue;  // the modelled contact
        const double d = DistanceToMesh(object.mesh(), p_O);
        (f >= 0 ? tip_depth : link_depth) = std::max(f >= 0 ? tip_depth : link_depth, d);
      }
    }
    link1 += link_depth > 1e-3;
    link3 += link_depth > 3e-3;
    tip1 += tip_depth > 1e-3;
    any1 += std::max(link_depth, tip_depth) > 1e-3;
    for (std::size_t f = 0; f < hand.fingers().size(); ++f) {
      if (!(map.finger_mask[row] >> f & 1u)) continue;
      const auto& finger = hand.fingers()[f];
      const Eigen::Vector3d c_O = X_OP * (data.X_PL[static_cast<std::size_t>(finger.tip_link)] * finger.p_LC);
      const double d = DistanceToMesh(object.mesh(), c_O);
      sphere_depths.push_back(object.IsInside(c_O) ? finger.radius + d : finger.radius - d);
    }
  }
  std::sort(sphere_depths.begin(), sphere_depths.end());
  auto pct = [&](double q) { return sphere_depths.empty() ? 0.0 : sphere_depths[static_cast<std::size_t>(q * (sphere_depths.size() - 1))]; };
  std::printf("%s: %s on %s, %d of %zu valid poses, samples %.1f mm apart\n", argv[1], map.attrs.hand_name.c_str(),
              map.attrs.object_name.c_str(), n, P, kSpacing * 1e3);
  std::printf("  (closing fingers' links all count as non-tip links: they model no fingertip sphere)\n");
  std::printf("  non-tip link > 1 mm inside: %d (%.2f %%), > 3 mm: %d (%.2f %%)\n", link1, Share(link1, n), link3, Share(link3, n));
  std::printf("  tip link > 1 mm inside outside its contact ball (r + 0.5 mm): %d (%.2f %%)\n", tip1, Share(tip1, n));
  std::printf("  any link > 1 mm: %d (%.2f %%)\n", any1, Share(any1, n));
  std::printf("  fingertip sphere depth (mm, + = inside): median %.3f, p99 %.3f, max %.3f\n", 1e3 * pct(0.5), 1e3 * pct(0.99),
              1e3 * pct(1.0));
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "measure_goal_penetration: %s\n", e.what());
  return 1;
}
