#include "graspmap/store/export.h"

#include <hdf5.h>
#include <unistd.h>

#include <fmt/format.h>

#include "graspmap/core/atomic_file.h"
#include "graspmap/core/error.h"
#include "hdf5_id.h"

namespace graspmap::store {

VoxelMetrics ComputeVoxelMetrics(const MapData& m) {
  const auto nc = static_cast<std::size_t>(m.num_voxels());
  const auto F = static_cast<std::size_t>(m.num_fingers);
  VoxelMetrics out;
  out.count.assign(nc, 0.0f);
  out.icr.assign(nc, 0.0f);
  out.epsilon.assign(nc, 0.0f);
  out.weight.assign(nc, 0.0f);
  for (std::size_t i = 0; i < m.num_poses(); ++i) {
    const std::size_t v = m.voxel[i];
    double z = 0.0;
    for (std::size_t f = 0; f < F; ++f) z += m.region_size[i * F + f];
    out.count[v] += 1.0f;
    out.icr[v] += static_cast<float>(z);
    out.epsilon[v] += m.epsilon[i];
    out.weight[v] += m.max_weight[i];
  }
  for (std::size_t v = 0; v < nc; ++v)
    if (out.count[v] > 0.0f) {
      out.icr[v] /= out.count[v];
      out.epsilon[v] /= out.count[v];
      out.weight[v] /= out.count[v];
    }
  return out;
}

TriangleMesh ObjectMesh(const ObjectGeometry& o) {
  TriangleMesh mesh;
  for (std::size_t i = 0; i + 2 < o.vertices.size(); i += 3) mesh.vertices.emplace_back(o.vertices[i], o.vertices[i + 1], o.vertices[i + 2]);
  for (std::size_t i = 0; i + 2 < o.triangles.size(); i += 3)
    mesh.triangles.push_back({static_cast<int>(o.triangles[i]), static_cast<int>(o.triangles[i + 1]), static_cast<int>(o.triangles[i + 2])});
  return mesh;
}

void WriteFloatArrays(const std::filesystem::path& path, const std::vector<FloatArray>& arrays) {
  for (const auto& a : arrays) {
    std::uint64_t count = 1;
    for (const auto d : a.dims) count *= d;
    Require(count == a.data.size(), "{}: array {} has {} values for its shape", path.string(), a.name, a.data.size());
  }
  TempFile tmp(path);  // removed on any error below
  tmp.CheckStillOurs();
  Id file(H5Fcreate(tmp.path().c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
  Require(file.valid(), "{}: cannot create the HDF5 file", tmp.path().string());
  Id lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  Require(lcpl.valid() && H5Pset_create_intermediate_group(lcpl.get(), 1) >= 0, "{}: HDF5 link properties failed",
          tmp.path().string());
  for (const auto& a : arrays) {
    const std::vector<hsize_t> dims(a.dims.begin(), a.dims.end());
    const Id space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose);
    const Id ds(space.valid() ? H5Dcreate2(file.get(), a.name.c_str(), H5T_IEEE_F32LE, space.get(), lcpl.get(), H5P_DEFAULT, H5P_DEFAULT)
                              : H5I_INVALID_HID,
                H5Dclose);
    Require(ds.valid() && (a.data.empty() || H5Dwrite(ds.get(), H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, a.data.data()) >= 0),
            "{}: writing array {} failed (disk full?)", path.string(), a.name);
  }
  lcpl.reset();
  Require(H5Fclose(file.release()) >= 0, "{}: closing the HDF5 file failed (disk full?)", path.string());
  tmp.Commit();
}

}  // namespace graspmap::store
