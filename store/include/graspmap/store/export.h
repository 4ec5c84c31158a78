#pragma once
// What map viewers and exporters need besides the map file itself: per-voxel metrics
// (thesis Fig. 4.4-4.6 colour voxels by them) and a plain HDF5 writer for float arrays
// (the sidecar file of an XDMF export).
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "graspmap/core/mesh.h"
#include "graspmap/store/map_file.h"

namespace graspmap::store {

// Per voxel (n_c values, index order of /voxels): the number of valid poses, and the
// means over them of the rICR size (points over all fingers), epsilon and the liftable
// weight; 0 where the voxel has no valid pose.
struct VoxelMetrics {
  std::vector<float> count, icr, epsilon, weight;
};
VoxelMetrics ComputeVoxelMetrics(const MapData& map);

// The stored object mesh (/object) as a core mesh.
TriangleMesh ObjectMesh(const ObjectGeometry& object);

struct FloatArray {
  std::string name;                  // dataset path, e.g. "/voxels/mean_epsilon"
  std::vector<std::uint64_t> dims;
  std::vector<float> data;
};
// Writes the arrays (groups created as needed) to a temporary file and renames it.
void WriteFloatArrays(const std::filesystem::path& path, const std::vector<FloatArray>& arrays);

}  // namespace graspmap::store
