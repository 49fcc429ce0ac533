#pragma once
// Seeded, physically plausible piles: objects are dropped one at a time at a random place and
// orientation and lowered until they rest on the floor or on objects already there, never
// interpenetrating. The same seed and config give the same pile on any machine.
#include "drivers/config.h"
#include "drivers/sim/world.h"

namespace cell::sim {

class SceneGenerator {
 public:
  explicit SceneGenerator(const SimConfig& cfg) : cfg_(cfg) {}
  /// Fill `world` with cfg.objects objects (fewer if the bin is full; returns how many).
  int generate(World& world, uint64_t seed) const;
  /// Lower `obj` (index `self`, already in world.objects()) from its current height until it
  /// rests; returns false when it cannot be placed without collision.
  static bool drop(World& world, int self);

 private:
  SimConfig cfg_;
};

}  // namespace cell::sim
