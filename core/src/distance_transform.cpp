#include "graspmap/core/distance_transform.h"

#include <cmath>
#include <limits>

#include "graspmap/core/error.h"

namespace graspmap {

namespace {

// The lower envelope of the parabolas (x - q)^2 + f(q), then output j from the parabola
// lowest at x = q0 + j step; with sites, each output also takes the site of the input
// that minimises it.
void Transform1d(std::span<const double> f, int q0, int step, std::span<double> out, DistanceTransformScratch& sc,
                 std::span<const std::int32_t> sites_in, std::span<std::int32_t> sites_out) {
  const int n = static_cast<int>(f.size());
  Require(sites_in.size() == sites_out.size() && (sites_in.empty() || sites_in.size() == f.size()),
          "distance transform: {} sites in, {} out, for {} values", sites_in.size(), sites_out.size(), f.size());
  constexpr double kInf = std::numeric_limits<double>::infinity();
  sc.v.resize(static_cast<std::size_t>(n));
  sc.z.resize(static_cast<std::size_t>(n) + 1);
  int k = -1;  // rightmost parabola of the envelope
  for (int q = 0; q < n; ++q) {
    if (!std::isfinite(f[static_cast<std::size_t>(q)])) continue;
    double s = -kInf;
    while (k >= 0) {
      const int p = sc.v[static_cast<std::size_t>(k)];
      // Where the parabolas of q and p intersect.
      s = ((f[static_cast<std::size_t>(q)] + q * q) - (f[static_cast<std::size_t>(p)] + p * p)) / (2.0 * (q - p));
      if (s > sc.z[static_cast<std::size_t>(k)]) break;
      --k;
    }
    ++k;
    sc.v[static_cast<std::size_t>(k)] = q;
    sc.z[static_cast<std::size_t>(k)] = k == 0 ? -kInf : s;
    sc.z[static_cast<std::size_t>(k) + 1] = kInf;
  }
  if (k < 0) {
    for (auto& x : out) x = kInf;
    for (std::size_t i = 0; i < sites_out.size(); ++i) sites_out[i] = sites_in[i];  // no site reaches this line
    return;
  }
  int j = 0;
  for (std::size_t i = 0; i < out.size(); ++i) {
    const double x = q0 + static_cast<double>(i) * step;
    while (sc.z[static_cast<std::size_t>(j) + 1] < x) ++j;
    const int p = sc.v[static_cast<std::size_t>(j)];
    out[i] = (x - p) * (x - p) + f[static_cast<std::size_t>(p)];
    if (!sites_out.empty()) sites_out[i] = sites_in[static_cast<std::size_t>(p)];
  }
}

}  // namespace

void SquaredDistanceTransform1d(std::span<const double> f, std::span<double> out, DistanceTransformScratch& sc) {
  Require(out.size() == f.size(), "distance transform: {} inputs, {} outputs", f.size(), out.size());
  Transform1d(f, 0, 1, out, sc, {}, {});
}

void SquaredDistanceTransform1d(std::span<const double> f, int q0, int step, std::span<double> out, DistanceTransformScratch& sc) {
  Require(step >= 1, "distance transform: output step {}; need >= 1", step);
  Transform1d(f, q0, step, out, sc, {}, {});
}

void SquaredDistanceTransform1d(std::span<const double> f, std::span<const std::int32_t> sites_in, std::span<double> out,
                                std::span<std::int32_t> sites_out, DistanceTransformScratch& sc) {
  Require(out.size() == f.size(), "distance transform: {} inputs, {} outputs", f.size(), out.size());
  Transform1d(f, 0, 1, out, sc, sites_in, sites_out);
}

void SquaredDistanceTransform3d(std::span<double> grid, const int n[3], DistanceTransformScratch& sc) {
  Require(n[0] >= 1 && n[1] >= 1 && n[2] >= 1 &&
              grid.size() == static_cast<std::size_t>(n[0]) * static_cast<std::size_t>(n[1]) * static_cast<std::size_t>(n[2]),
          "distance transform: a grid of {} values for {} x {} x {}", grid.size(), n[0], n[1], n[2]);
  const std::size_t stride[3] = {static_cast<std::size_t>(n[1]) * static_cast<std::size_t>(n[2]), static_cast<std::size_t>(n[2]), 1};
  std::vector<double> line, out;
  for (int axis = 0; axis < 3; ++axis) {
    const int a = (axis + 1) % 3, b = (axis + 2) % 3;
    line.resize(static_cast<std::size_t>(n[axis]));
    out.resize(line.size());
    for (int i = 0; i < n[a]; ++i)
      for (int j = 0; j < n[b]; ++j) {
        const std::size_t base = static_cast<std::size_t>(i) * stride[a] + static_cast<std::size_t>(j) * stride[b];
        for (int q = 0; q < n[axis]; ++q) line[static_cast<std::size_t>(q)] = grid[base + static_cast<std::size_t>(q) * stride[axis]];
        SquaredDistanceTransform1d(line, out, sc);
        for (int q = 0; q < n[axis]; ++q) grid[base + static_cast<std::size_t>(q) * stride[axis]] = out[static_cast<std::size_t>(q)];
      }
  }
}

}  // namespace graspmap
