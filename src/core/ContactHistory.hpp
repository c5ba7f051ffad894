// Cold form of the tangential contact history: u^t keyed by the pair's ids (smaller id in the high 32 bits).
//
// The hot form is an array aligned with the neighbour list (Simulation::history_). At every rebuild the hot form
// is folded into this map, the map follows its particles through migration (an entry belongs to the rank owning
// the pair's smaller-id particle, the one whose list row holds the pair), and the new list is filled from it.
#pragma once

#include <cstdint>
#include <unordered_map>

#include "core/Vec3.hpp"

namespace rheodem::core {

using ContactHistoryMap = std::unordered_map<std::uint64_t, Vec3>;

inline std::uint64_t pair_key(std::int64_t smaller_id, std::int64_t larger_id) {
  return (static_cast<std::uint64_t>(smaller_id) << 32) | static_cast<std::uint64_t>(larger_id);
}
inline std::int64_t key_first_id(std::uint64_t key) {
  return static_cast<std::int64_t>(key >> 32);
}

}  // namespace rheodem::core
