#pragma once
#include <memory>

#include "graspmap/hands/hand_model.h"

namespace graspmap::hands {
// FCL geometry for one URDF collision element (primitives, or an OBBRSS BVH for meshes).
std::shared_ptr<fcl::CollisionGeometry<double>> MakeFclGeometry(const CollisionShape& shape);
}  // namespace graspmap::hands
