// Uses the installed graspmap package and its installed data.
#include <cstdio>
#include <cstdlib>

#include "graspmap/hands/hand_model.h"
#include "graspmap/objects/object_model.h"

int main() {
  setenv("GRASPMAP_DATA_DIR", DATA_DIR, 1);
  const auto hand = graspmap::hands::LoadHand(graspmap::hands::ResolveHandPath("dlr_hit2_like"));
  const auto obj = graspmap::objects::LoadObject(graspmap::objects::ParseObjectSpec("cylinder"));
  std::printf("%s %d dof, cylinder volume %.6f\n", hand.name().c_str(), hand.num_dofs(), obj.mass().volume);
  return 0;
}
