#include "collision_geometry.h"

#include <fcl/fcl.h>

namespace graspmap::hands {

std::shared_ptr<fcl::CollisionGeometry<double>> MakeFclGeometry(const CollisionShape& shape) {
  switch (shape.kind) {
    case CollisionShape::Kind::kBox:
      return std::make_shared<fcl::Boxd>(shape.size.x(), shape.size.y(), shape.size.z());
    case CollisionShape::Kind::kCylinder:
      return std::make_shared<fcl::Cylinderd>(shape.size.x(), shape.size.y());
    case CollisionShape::Kind::kSphere:
      return std::make_shared<fcl::Sphered>(shape.size.x());
    case CollisionShape::Kind::kMesh: {
      auto bvh = std::make_shared<fcl::BVHModel<fcl::OBBRSSd>>();
      std::vector<fcl::Triangle> triangles;
      triangles.reserve(shape.mesh->triangles.size());
      for (const auto& t : shape.mesh->triangles) triangles.emplace_back(t[0], t[1], t[2]);
      bvh->beginModel();
      bvh->addSubModel(shape.mesh->vertices, triangles);
      bvh->endModel();
      bvh->computeLocalAABB();
      return bvh;
    }
  }
  return nullptr;
}

}  // namespace graspmap::hands
