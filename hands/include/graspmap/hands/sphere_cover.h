#pragma once
// Conservative sphere covers of link collision geometry (issue 21): a set of spheres per
// shape whose union contains it, none reaching more than `overshoot` beyond it. A map
// stores them in /hand, so that the server can keep a hand out of a scene's obstacles
// without FCL or meshes: a sphere set that misses an obstacle proves the shape misses it.
//
// Construction: a grid of spacing h = overshoot / (2 sqrt(3)) over the shape. Each grid point
// s gets a reach v(s) = overshoot + depth(s) (depth: signed distance into the shape, a lower
// bound of it inside meshes), so that the sphere B(s, v(s)) stays within `overshoot` of
// the shape. Every grid point whose cell ball B(s, h sqrt(3) / 2) may meet the shape must
// lie in some chosen sphere with that ball inside it; since the cell balls cover space,
// the chosen spheres then cover the shape. Greedy: candidates by reach, largest first, a
// candidate chosen when its own cell ball is not yet inside a chosen sphere (it always
// fits its own: v(s) >= h sqrt(3) / 2 for every grid point that needs covering).
// Closed meshes are covered as solids (inside by ray parity along three axes, majority);
// a mesh with an open edge as a surface (what FCL collides it as).
#include <vector>

#include <Eigen/Core>

#include "graspmap/hands/hand_model.h"

namespace graspmap::hands {

struct CoverSphere {
  Eigen::Vector3d c_L = Eigen::Vector3d::Zero();  // centre, link frame
  double radius = 0.0;
};

struct SphereCoverParams {
  double overshoot = 0.003;  // m, the most any sphere reaches beyond its shape
  int max_spheres_per_shape = 20000;
};

void Validate(const SphereCoverParams& params, std::string_view where);

struct ShapeCover {
  std::vector<CoverSphere> spheres;
  bool solid = true;  // false: an open mesh, covered as a surface
};

// Throws Error naming the shape when the cover would exceed max_spheres_per_shape.
ShapeCover CoverShape(const CollisionShape& shape, const SphereCoverParams& params);

// Every collision shape of every link, per link (indexed like HandModel::links()).
std::vector<std::vector<CoverSphere>> CoverHand(const HandModel& hand, const SphereCoverParams& params);

}  // namespace graspmap::hands
