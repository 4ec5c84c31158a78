#pragma once
// Comparisons that treat values equal up to rounding as ties, which then go to the lower
// index. Moving the object and the hand by one rigid transform changes the rounding of
// every coordinate (about 1e-16 relative), and symmetric objects have many exact ties
// (a two-point region's centroid is equidistant from both points), so without this the
// plan would depend on the frame the object is expressed in.
#include <algorithm>
#include <cmath>
#include <cstdint>

namespace graspmap::pipeline {

// Relative: 1e-9 is far above rounding and far below any difference that matters (ray
// shooting itself stops at 1e-6).
constexpr double kTieTolerance = 1e-9;

inline bool ClearlyGreater(double a, double b) {
  return a > b + kTieTolerance * std::max(std::abs(a), std::abs(b));
}

// A squared distance (m^2) rounded to 1e-15 m^2, a sort key for "nearest first, then
// lowest index" that a rigid move does not reorder (its rounding error is ~1e-18 m^2).
inline std::int64_t DistanceKey(double squared_distance) { return std::llround(squared_distance * 1e15); }

}  // namespace graspmap::pipeline
