#include "graspmap/core/mesh_file.h"

#include <map>
#include <tuple>

#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include "graspmap/core/error.h"

namespace graspmap {
namespace {

void Collect(const std::filesystem::path& path, const aiScene& scene, const aiNode& node, const aiMatrix4x4& parent,
             const Eigen::Vector3d& scale, TriangleMesh& out) {
  const aiMatrix4x4 transform = parent * node.mTransformation;
  for (unsigned m = 0; m < node.mNumMeshes; ++m) {
    Require(node.mMeshes[m] < scene.mNumMeshes, "{}: node {} names mesh {} of {}", path.string(), node.mName.C_Str(),
            node.mMeshes[m], scene.mNumMeshes);
    const aiMesh& mesh = *scene.mMeshes[node.mMeshes[m]];
    const int base = static_cast<int>(out.vertices.size());
    for (unsigned v = 0; v < mesh.mNumVertices; ++v) {
      const aiVector3D p = transform * mesh.mVertices[v];
      out.vertices.emplace_back(p.x * scale.x(), p.y * scale.y(), p.z * scale.z());
    }
    for (unsigned f = 0; f < mesh.mNumFaces; ++f) {
      const aiFace& face = mesh.mFaces[f];
      if (face.mNumIndices != 3) continue;  // points and lines carry no surface
      for (unsigned k = 0; k < 3; ++k)
        Require(face.mIndices[k] < mesh.mNumVertices, "{}: face {} of mesh {} uses vertex {}, but the mesh has {}", path.string(), f,
                m, face.mIndices[k], mesh.mNumVertices);
      out.triangles.push_back({base + static_cast<int>(face.mIndices[0]),
                               base + static_cast<int>(face.mIndices[1]),
                               base + static_cast<int>(face.mIndices[2])});
    }
  }
  for (unsigned c = 0; c < node.mNumChildren; ++c) Collect(path, scene, *node.mChildren[c], transform, scale, out);
}

}  // namespace

TriangleMesh LoadMeshFile(const std::filesystem::path& path, const MeshLoadOptions& options) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) Fail("{}: mesh file not found", path.string());
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(options.scale[i]) || options.scale[i] == 0.0) {
      Fail("{}: mesh scale component {} = {} is not a finite non-zero number", path.string(), i,
           options.scale[i]);
    }
  }
  CheckMeshHeader(path);
  Assimp::Importer importer;
  importer.SetPropertyBool(AI_CONFIG_IMPORT_COLLADA_IGNORE_UP_DIRECTION, true);
  // Drop normals and texture coordinates so that vertices are split by position only.
  importer.SetPropertyInteger(AI_CONFIG_PP_RVC_FLAGS, aiComponent_NORMALS | aiComponent_TEXCOORDS |
                                                         aiComponent_COLORS | aiComponent_TANGENTS_AND_BITANGENTS);
  // Two phases: the file is read and validated (out-of-range face indices refused: a PLY
  // face "3 0 1 99999999" crashed the later steps), then every face is checked here,
  // and only then do the steps that follow indices run. Debian's assimp keeps its
  // assertions: a face with no indices aborted the process in Triangulate (fuzz_mesh).
  const aiScene* scene = importer.ReadFile(path.string(), aiProcess_ValidateDataStructure);
  if (scene == nullptr || scene->mRootNode == nullptr) {
    Fail("{}: cannot parse mesh: {}", path.string(), importer.GetErrorString());
  }
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
    const aiMesh* mesh = scene->mMeshes[m];
    if (mesh == nullptr || (mesh->mNumFaces > 0 && mesh->mFaces == nullptr)) Fail("{}: cannot parse mesh: empty mesh {}", path.string(), m);
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      const aiFace& face = mesh->mFaces[f];
      if (face.mNumIndices == 0 || face.mIndices == nullptr) Fail("{}: mesh {} face {} has no vertices", path.string(), m, f);
      for (unsigned k = 0; k < face.mNumIndices; ++k)
        if (face.mIndices[k] >= mesh->mNumVertices)
          Fail("{}: mesh {} face {} refers to vertex {}; the mesh has {}", path.string(), m, f, face.mIndices[k], mesh->mNumVertices);
    }
  }
  scene = importer.ApplyPostProcessing(aiProcess_Triangulate | aiProcess_RemoveComponent | aiProcess_JoinIdenticalVertices);
  if (scene == nullptr || scene->mRootNode == nullptr) {
    Fail("{}: cannot process mesh: {}", path.string(), importer.GetErrorString());
  }
  TriangleMesh mesh;
  Collect(path, *scene, *scene->mRootNode, aiMatrix4x4(), options.scale, mesh);
  for (const auto& v : mesh.vertices) {
    if (!v.allFinite()) Fail("{}: mesh has a non-finite vertex coordinate", path.string());
  }
  WeldExactDuplicates(mesh);
  if (mesh.triangles.empty()) Fail("{}: mesh has no triangles", path.string());
  return mesh;
}

}  // namespace graspmap
