#pragma once
// The distance from a segment to an axis-aligned box centred at the origin, exactly: the
// server's scene test (a sphere swept along the approach against an obstacle box).
#include <Eigen/Core>

namespace graspmap {

// Least squared distance between the segment a..b and the box [-h, h] (h >= 0), both in
// the box's frame; 0 when they meet.
double SegmentBoxSquaredDistance(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& h);

}  // namespace graspmap
