#pragma once
// SplitMix64 (G. Steele, D. Lea, C. Flood, "Fast splittable pseudorandom number
// generators", OOPSLA 2014): the one home of its finaliser and generator step, used for
// per-item seeds (PoseSeed), hashing index tuples and the simulated operator's noise.
#include <cstdint>

namespace graspmap {

inline constexpr std::uint64_t kSplitMixGamma = 0x9E3779B97F4A7C15ull;  // 2^64 / golden ratio

// The finaliser: a bijective mix of all 64 bits.
constexpr std::uint64_t Mix64(std::uint64_t z) {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// The generator: advances state by the gamma and returns the mix of it.
constexpr std::uint64_t SplitMix64(std::uint64_t& state) { return Mix64(state += kSplitMixGamma); }

}  // namespace graspmap
