#pragma once
// Statistics of a map file: the rows of thesis Table 4.1, distributions of the stored
// quality measures, and valid poses per approach direction (to compare hands, 4.2.3).
#include <array>
#include <cstdint>
#include <vector>

#include "graspmap/store/map_file.h"

namespace graspmap::store {

struct Distribution {
  std::int64_t count = 0;
  double min = 0.0, max = 0.0, mean = 0.0, std = 0.0, p10 = 0.0, p50 = 0.0, p90 = 0.0;
  // `bins` equal bins over [min, max] (all in the first bin when min == max).
  std::vector<std::int64_t> histogram;
};
Distribution Describe(std::vector<double> values, int bins = 10);

struct MapSummary {
  // Table 4.1 rows.
  double resolution = 0.0;
  std::int64_t voxels = 0;
  int k_z = 0, k_xy = 0;
  std::int64_t poses_per_voxel = 0, potential = 0, valid = 0, voxels_with_valid = 0;
  int max_valid_per_voxel = 0;
  double mean_valid_per_voxel = 0.0, std_valid_per_voxel = 0.0;  // over voxels with a valid pose
  MapStats stats;
  // Per valid pose.
  Distribution epsilon, region_size, max_weight;  // region_size: points over all fingers
  Distribution safe_weight;                        // count 0 in maps without it (schema < 6)
  Distribution fingers;                            // fingers in the grasp
  // Per approach direction d (orientation / k_xy): valid poses, and the direction.
  std::vector<std::int64_t> valid_per_direction;
  std::vector<std::array<double, 3>> directions;
};
MapSummary Summarize(const MapData& map);

// Direction d of the approach grid of k_z directions (the north pole, (k_z - 2) / 12
// rings of 12 longitudes, the south pole), as the map's orientations use it.
std::array<double, 3> ApproachDirection(int k_z, int d);

}  // namespace graspmap::store
