#pragma once
// Counts per planner status over a map's potential poses (Alg. 9): the one definition the
// pipeline computes, the store writes to /stats and the jobs add up over chunks and shards.
#include <cstdint>

namespace graspmap {

struct MapStats {
  // Culled poses count as unreachable. goal_collision: the planner found no goal whose links
  // are clear (pipeline finger_collision.h); 0 in maps of schema 1, which predate it.
  std::int64_t potential = 0, collision = 0, unreachable = 0, one_finger = 0, no_fc = 0, valid = 0, goal_collision = 0;
  bool operator==(const MapStats&) const = default;
  MapStats& operator+=(const MapStats& o) {
    potential += o.potential;
    collision += o.collision;
    unreachable += o.unreachable;
    one_finger += o.one_finger;
    no_fc += o.no_fc;
    valid += o.valid;
    goal_collision += o.goal_collision;
    return *this;
  }
};

}  // namespace graspmap
