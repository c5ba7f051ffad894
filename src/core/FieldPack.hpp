// Packers generated from the field table (core/ParticleStore.hpp kParticleFields): they move any set of fields
// between a store and a byte buffer, or within a store, without naming a field.
//
// A packed block of `count` particles holds, for each field of the set in table order, its `count` values one after
// the other as their own bytes (so ids and images stay integers). Both sides of a transfer use the same set, so the
// layout needs no header.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <type_traits>

#include "core/ParticleStore.hpp"

namespace rheodem::core {

/// Bytes one particle takes in a block of `fields`.
constexpr std::size_t bytes_per_particle(FieldSet fields) {
  std::size_t bytes = 0;
  for_each_particle_field([&](const auto& field, std::size_t k) {
    using T = typename std::remove_cvref_t<decltype(field)>::value_type;
    if (fields >> k & 1u) bytes += sizeof(T);
  });
  return bytes;
}

/// Writes the block of particles index(0) … index(count − 1) at `out`; returns its end.
template <class Index>
std::byte* pack_fields(const ParticleStore& store, FieldSet fields, std::size_t count, Index index, std::byte* out) {
  for_each_particle_field([&](const auto& field, std::size_t k) {
    if (!(fields >> k & 1u)) return;
    using T = typename std::remove_cvref_t<decltype(field)>::value_type;
    static_assert(std::is_trivially_copyable_v<T>);
    const T* data = (store.*field.data).data();
    for (std::size_t m = 0; m < count; ++m, out += sizeof(T)) std::memcpy(out, &data[index(m)], sizeof(T));
  });
  return out;
}

/// Reads a block of `count` particles from `in` into store indices first … first + count − 1; returns its end.
inline const std::byte* unpack_fields(ParticleStore& store, FieldSet fields, std::size_t first, std::size_t count,
                                      const std::byte* in) {
  for_each_particle_field([&](const auto& field, std::size_t k) {
    if (!(fields >> k & 1u)) return;
    using T = typename std::remove_cvref_t<decltype(field)>::value_type;
    T* data = (store.*field.data).data() + first;
    if (count > 0) std::memcpy(static_cast<void*>(data), in, count * sizeof(T));
    in += count * sizeof(T);
  });
  return in;
}

/// Adds a block of `count` particles read from `in` into store particles index(0) … index(count − 1) (the reverse
/// exchange: ghost forces into their sources); returns its end.
template <class Index>
const std::byte* add_fields(ParticleStore& store, FieldSet fields, std::size_t count, Index index,
                            const std::byte* in) {
  for_each_particle_field([&](const auto& field, std::size_t k) {
    if (!(fields >> k & 1u)) return;
    using T = typename std::remove_cvref_t<decltype(field)>::value_type;
    if constexpr (requires(T a, T b) { a += b; }) {
      T* data = (store.*field.data).data();
      for (std::size_t m = 0; m < count; ++m, in += sizeof(T)) {
        T value;
        std::memcpy(static_cast<void*>(&value), in, sizeof(T));
        data[index(m)] += value;
      }
    }
  });
  return in;
}

/// store[first + m] = store[source(m)] for m < count (periodic self-images at a halo build or forward).
template <class Index>
void copy_fields(ParticleStore& store, FieldSet fields, std::size_t first, std::size_t count, Index source) {
  for_each_particle_field([&](const auto& field, std::size_t k) {
    if (!(fields >> k & 1u)) return;
    auto& data = store.*field.data;
    for (std::size_t m = 0; m < count; ++m) data[first + m] = data[source(m)];
  });
}

/// store[target(m)] += store[first + m] for m < count (the reverse exchange of periodic self-images).
template <class Index>
void add_local_fields(ParticleStore& store, FieldSet fields, std::size_t first, std::size_t count, Index target) {
  for_each_particle_field([&](const auto& field, std::size_t k) {
    if (!(fields >> k & 1u)) return;
    using T = typename std::remove_cvref_t<decltype(field)>::value_type;
    if constexpr (requires(T a, T b) { a += b; }) {
      auto& data = store.*field.data;
      for (std::size_t m = 0; m < count; ++m) data[target(m)] += data[first + m];
    }
  });
}

}  // namespace rheodem::core
