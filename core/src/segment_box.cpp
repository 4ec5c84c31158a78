#include "graspmap/core/segment_box.h"

#include <algorithm>
#include <array>
#include <utility>

namespace graspmap {

// Along x(t) = a + t (b - a), the squared distance to the box is a sum over axes of
// max(0, |x_i(t)| - h_i)^2: convex and quadratic between the (at most 6) parameters where
// some x_i(t) crosses +-h_i. On each such piece every axis is above, below or within its
// slab, and the piece's quadratic has a closed-form minimiser, clamped to the piece; the
// least piece minimum is the exact answer (no iterative search, no tolerance).
double SegmentBoxSquaredDistance(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& h) {
  const Eigen::Vector3d d = b - a;
  std::array<double, 8> t{};
  int n = 0;
  t[n++] = 0.0;
  for (int i = 0; i < 3; ++i) {
    if (d[i] == 0.0) continue;
    for (const double face : {-h[i], h[i]}) {
      const double s = (face - a[i]) / d[i];
      if (s > 0.0 && s < 1.0) t[n++] = s;
    }
  }
  t[n++] = 1.0;
  for (int k = 1; k < n; ++k)  // insertion sort of at most 8
    for (int j = k; j > 0 && t[j - 1] > t[j]; --j) std::swap(t[j - 1], t[j]);
  auto dist2 = [&](double s) {
    const Eigen::Vector3d x = a + s * d;
    return (x.cwiseAbs() - h).cwiseMax(0.0).squaredNorm();
  };
  double best = std::min(dist2(0.0), dist2(1.0));
  for (int k = 0; k + 1 < n; ++k) {
    const double lo = t[k], hi = t[k + 1];
    if (hi <= lo) continue;
    // The axes outside their slab on this piece, from its midpoint, and the quadratic's
    // minimiser: sum_i d_i (a_i + t d_i - face_i) = 0. Axes with d_i = 0 add a constant;
    // with none moving (den = 0) any point of the piece will do.
    const Eigen::Vector3d mid = a + 0.5 * (lo + hi) * d;
    double num = 0.0, den = 0.0;
    for (int i = 0; i < 3; ++i) {
      if (mid[i] <= h[i] && mid[i] >= -h[i]) continue;
      const double face = mid[i] > h[i] ? h[i] : -h[i];
      num -= d[i] * (a[i] - face);
      den += d[i] * d[i];
    }
    best = std::min(best, dist2(den > 0.0 ? std::clamp(num / den, lo, hi) : lo));
  }
  return best;
}

}  // namespace graspmap
