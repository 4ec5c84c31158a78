#pragma once
// Signed distance to a link's collision geometry (all its shapes), sampled on a grid in
// the link frame, for closing fingers (pipeline/closing.h). Exact at the grid points near
// the surface (distances to the primitives, or to the mesh triangles, signed by a closed
// mesh's inside test; an open mesh is signed by its nearest triangle's side), and lower
// bounds further out (the distance transform to the band, less half a cell diagonal).
// Between grid points the value is interpolated trilinearly, which is exact on planar
// parts of the surface. Outside the grid, Distance is a lower bound from the grid's box.
#include <span>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "graspmap/hands/hand_model.h"

namespace graspmap::hands {

class LinkDistanceField {
 public:
  bool empty() const { return values_.empty(); }
  // Signed distance (m, negative inside) at p_L.
  double Distance(const Eigen::Vector3d& p_L) const;
  // The same with its gradient (the interpolant's; unit up to interpolation inside the band).
  double Distance(const Eigen::Vector3d& p_L, Eigen::Vector3d& gradient_L) const;
  // The geometry's bounding box and the largest |x| over it (link frame).
  const Eigen::AlignedBox3d& geometry_box() const { return geometry_box_; }
  double radius_about_origin() const { return radius_about_origin_; }
  const Eigen::Vector3d& sphere_center_L() const { return sphere_center_; }
  double sphere_radius() const { return sphere_radius_; }
  double resolution() const { return h_; }
  double margin() const { return margin_; }
  std::size_t bytes() const { return values_.size() * sizeof(float); }

 private:
  friend LinkDistanceField BuildLinkDistanceField(const Link& link, double resolution, double margin);
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();  // grid point (0, 0, 0)
  Eigen::Vector3i n_ = Eigen::Vector3i::Zero();
  double h_ = 0.0, inv_h_ = 0.0, margin_ = 0.0;
  Eigen::AlignedBox3d box_;  // the grid points' box
  Eigen::AlignedBox3d geometry_box_;
  double radius_about_origin_ = 0.0;
  Eigen::Vector3d sphere_center_ = Eigen::Vector3d::Zero();
  double sphere_radius_ = 0.0;
  std::vector<float> values_;  // index (i n1 + j) n2 + k
};

// Throws Error naming the link when the grid would exceed 50 million points. A link
// without collision geometry gives an empty field.
LinkDistanceField BuildLinkDistanceField(const Link& link, double resolution, double margin);

}  // namespace graspmap::hands
