// Cold form of the tangential contact history: u^t keyed by the pair's two ids, smaller id first.
//
// The hot form is an array aligned with the neighbour list (Simulation::history_). At every rebuild the hot form
// is folded into this map, the map follows its particles through migration (an entry belongs to the rank owning
// the pair's smaller-id particle, the one whose list row holds the pair), and the new list is filled from it.
//
// The key holds both ids whole, so two pairs never share a key whatever their ids (an earlier key packed each id
// into 32 bits, and ids of 2^32 or more, or negative ones, collided silently). The input readers still keep ids in
// [0, 2^32) (io/ParticleCsv.hpp, io/LammpsData.hpp); the key does not rely on it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <unordered_map>

#include "core/Vec3.hpp"

namespace rheodem::core {

/// The ids of a pair, smaller first (the order of the half neighbour list, NeighborList.hpp).
struct PairKey {
  std::int64_t first = 0;   ///< the smaller id: the particle whose list row holds the pair
  std::int64_t second = 0;  ///< the larger id
  friend bool operator==(const PairKey&, const PairKey&) = default;
};

/// Mixes both ids into every bit of the hash (a multiply-xorshift finaliser), so that the buckets of the pairs of
/// one particle, or of neighbouring ids, spread evenly.
struct PairKeyHash {
  std::size_t operator()(const PairKey& key) const noexcept {
    std::uint64_t h = static_cast<std::uint64_t>(key.first) * 0x9e3779b97f4a7c15ull;
    h ^= static_cast<std::uint64_t>(key.second) + 0x632be59bd9b4e019ull + (h << 6) + (h >> 2);
    h ^= h >> 33;
    h *= 0xff51afd7ed558ccdull;
    h ^= h >> 33;
    return static_cast<std::size_t>(h);
  }
};

using ContactHistoryMap = std::unordered_map<PairKey, Vec3, PairKeyHash>;

inline PairKey pair_key(std::int64_t smaller_id, std::int64_t larger_id) {
  return {smaller_id, larger_id};
}

}  // namespace rheodem::core
