// How the per-particle fields of core::kParticleFields are stored in checkpoint.h5 and run.h5, so that both files
// read and write any row of the table without naming it: per element type its numbers per particle and their HDF5
// types, and the copies between a field's values and a file's row-major numbers (multiplied by the field's
// stored_scale on the way out, divided by it on the way in: the radius is kept as the diameter, exactly).
#pragma once

#include <hdf5.h>

#include <cstddef>
#include <cstdint>
#include <type_traits>
#include <vector>

#include "core/ParticleStore.hpp"

namespace rheodem::io {

template <class T>
struct StoredElement;

/// A scalar element is its own one number.
template <class T>
struct ScalarElement {
  using Number = T;
  static constexpr std::size_t kWidth = 1;
  static void put(T v, Number* out) { out[0] = v; }
  static T get(const Number* in) { return in[0]; }
};

/// A vector element (x, y, z) is three numbers of type N.
template <class V, class N>
struct VectorElement {
  using Number = N;
  static constexpr std::size_t kWidth = 3;
  static void put(const V& v, Number* out) { out[0] = v.x, out[1] = v.y, out[2] = v.z; }
  static V get(const Number* in) { return {in[0], in[1], in[2]}; }
};

template <>
struct StoredElement<double> : ScalarElement<double> {
  static hid_t file_type() { return H5T_IEEE_F64LE; }
  static hid_t memory_type() { return H5T_NATIVE_DOUBLE; }
};

template <>
struct StoredElement<std::int64_t> : ScalarElement<std::int64_t> {
  static hid_t file_type() { return H5T_STD_I64LE; }
  static hid_t memory_type() { return H5T_NATIVE_INT64; }
};

template <>
struct StoredElement<core::Vec3> : VectorElement<core::Vec3, double> {
  static hid_t file_type() { return H5T_IEEE_F64LE; }
  static hid_t memory_type() { return H5T_NATIVE_DOUBLE; }
};

template <>
struct StoredElement<core::Int3> : VectorElement<core::Int3, std::int32_t> {
  static hid_t file_type() { return H5T_STD_I32LE; }
  static hid_t memory_type() { return H5T_NATIVE_INT32; }
};

/// The storage of a row of kParticleFields.
template <class Field>
using StoredOf = StoredElement<typename std::remove_cvref_t<Field>::value_type>;

/// The shape of the dataset of `rows` particles of element type T: {rows} or {rows, width}.
template <class T>
std::vector<hsize_t> stored_shape(hsize_t rows) {
  if (StoredElement<T>::kWidth == 1) return {rows};
  return {rows, StoredElement<T>::kWidth};
}

/// values[0, count) as the file's numbers, times `scale`.
template <class T>
std::vector<typename StoredElement<T>::Number> to_stored(const std::vector<T>& values, std::size_t count,
                                                         double scale) {
  using S = StoredElement<T>;
  std::vector<typename S::Number> out(count * S::kWidth);
  for (std::size_t i = 0; i < count; ++i) S::put(values[i], &out[i * S::kWidth]);
  if constexpr (std::is_floating_point_v<typename S::Number>)
    if (scale != 1.0)
      for (auto& x : out) x *= scale;
  return out;
}

/// values[first, first + count) from the file's numbers `in`, divided by `scale`.
template <class T>
void from_stored(std::vector<T>& values, std::size_t first, std::size_t count,
                 std::vector<typename StoredElement<T>::Number> in, double scale) {
  using S = StoredElement<T>;
  if constexpr (std::is_floating_point_v<typename S::Number>)
    if (scale != 1.0)
      for (auto& x : in) x /= scale;
  for (std::size_t i = 0; i < count; ++i) values[first + i] = S::get(&in[i * S::kWidth]);
}

/// Numbers per particle of the fields `transfer` carries.
constexpr std::size_t stored_width(unsigned transfer) {
  std::size_t width = 0;
  core::for_each_particle_field([&](const auto& field, std::size_t) {
    if (field.transfers & transfer) width += StoredOf<decltype(field)>::kWidth;
  });
  return width;
}

/// Where the numbers of the field `bit` start in a record of the fields `transfer` carries.
constexpr std::size_t stored_offset(unsigned transfer, core::FieldSet bit) {
  std::size_t offset = 0;
  bool found = false;
  core::for_each_particle_field([&](const auto& field, std::size_t k) {
    if (bit == core::FieldSet{1} << k) found = true;
    if (!found && (field.transfers & transfer)) offset += StoredOf<decltype(field)>::kWidth;
  });
  return offset;
}

/// Particle i's numbers of the fields `transfer` carries, in table order, scaled, as doubles (exact for the integers
/// a file holds: images, and ids below 2^53): the record the run file sends to the writer of each row.
inline void stored_record(const core::ParticleStore& store, unsigned transfer, std::size_t i, double* out) {
  core::for_each_particle_field([&](const auto& field, std::size_t) {
    if (!(field.transfers & transfer)) return;
    using S = StoredOf<decltype(field)>;
    typename S::Number numbers[S::kWidth];
    S::put((store.*field.data)[i], numbers);
    for (std::size_t a = 0; a < S::kWidth; ++a)
      *out++ = field.stored_scale != 1.0 ? field.stored_scale * static_cast<double>(numbers[a])
                                         : static_cast<double>(numbers[a]);
  });
}

// Every field a file keeps has a name there.
static_assert([] {
  bool named = true;
  core::for_each_particle_field([&](const auto& field, std::size_t) {
    if (field.transfers & (core::kCheckpoint | core::kFrames | core::kRunFileConstant))
      named = named && field.stored_name != nullptr;
  });
  return named;
}());

}  // namespace rheodem::io
