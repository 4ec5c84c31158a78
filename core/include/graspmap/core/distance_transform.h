#pragma once
// The squared Euclidean distance transform of sampled functions (Felzenszwalb and
// Huttenlocher, "Distance transforms of sampled functions", Theory of Computing 8, 2012):
// out(i) = min_j (i - j)^2 + f(j), the lower envelope of parabolas, in O(n). Applied along
// each axis of a grid in turn it gives the exact squared distance (in grid steps) to the
// nearest seed (f = 0 at seeds, +inf elsewhere).
#include <cstdint>
#include <span>
#include <vector>

namespace graspmap {

// Buffers of one pass, reused across lines.
struct DistanceTransformScratch {
  std::vector<int> v;
  std::vector<double> z;
};

// f and out have the same size and may not overlap; +inf entries of f are never sites.
void SquaredDistanceTransform1d(std::span<const double> f, std::span<double> out, DistanceTransformScratch& scratch);
// The same sampled elsewhere: out[j] = min_q (q0 + j step - q)^2 + f(q) for any out.size()
// (a coarser grid's centres, q0 may be negative); exact for integer squared distances
// below 2^53.
void SquaredDistanceTransform1d(std::span<const double> f, int q0, int step, std::span<double> out,
                                DistanceTransformScratch& scratch);
// The same, carrying sites: sites_out[i] = sites_in[j] of the j that minimises out(i) (the
// nearest seed's id, for a nearest-seed map); where no value is finite, sites_out =
// sites_in. Ties go to the parabola that stays on the envelope (the later one).
void SquaredDistanceTransform1d(std::span<const double> f, std::span<const std::int32_t> sites_in, std::span<double> out,
                                std::span<std::int32_t> sites_out, DistanceTransformScratch& scratch);

// In place over a 3-D grid of n[0] x n[1] x n[2] values, index (i n[1] + j) n[2] + k.
void SquaredDistanceTransform3d(std::span<double> grid, const int n[3], DistanceTransformScratch& scratch);

}  // namespace graspmap
