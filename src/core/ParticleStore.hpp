// Structure-of-arrays particle store with owned-then-ghost ranges.
//
// Vocabulary (used the same way in comm and analysis):
//   owned  — particles this rank integrates, indices [0, n_owned);
//   ghost  — read-only copies of particles owned elsewhere or of periodic images of owned ones, [n_owned, size());
//            each ghost knows its source and its integer image n, and its position is its source's plus H n.
//   image  — for an owned particle, how many times it has been wrapped across each face (its unwrapped position is
//            x + H·image at the current box); for a ghost, the offset from its source.
// One contiguous array per field, declared once in the field table kParticleFields below, which also says which
// transfer carries each field (halo build, forward, reverse, migration; checkpoint, gather and frames for the io
// layer). The comm layer's packers are generated from it (core/FieldPack.hpp), so a new per-particle field is one
// member here and one row there. Ghosts hold x, v, ω, radius, id and accumulate f and τ that the reverse exchange
// returns to their owners.
#pragma once

#include <cstdint>
#include <numbers>
#include <string_view>
#include <tuple>
#include <utility>
#include <vector>

#include "core/Vec3.hpp"

namespace rheodem::core {

/// Mass and moment of inertia of a sphere of diameter d at density ρ = 1 (docs/model.md §M1).
inline double sphere_mass(double diameter) {
  return std::numbers::pi * diameter * diameter * diameter / 6.0;
}
inline double sphere_inertia(double diameter) {
  return sphere_mass(diameter) * diameter * diameter / 10.0;
}

/// One particle's complete state, the unit of CSV input/output and of explicit scenes.
struct ParticleState {
  std::int64_t id = 0;
  double diameter = 1.0;
  Vec3 position, velocity, omega;
};

struct ParticleStore {
  std::vector<Vec3> x, v, omega, force, torque;
  std::vector<double> radius, inv_mass, inv_inertia;
  std::vector<std::int64_t> id;
  std::vector<Int3> image;

  std::size_t n_owned() const { return n_owned_; }
  std::size_t size() const { return x.size(); }
  std::size_t n_ghost() const { return size() - n_owned_; }

  /// Applies `f` to every per-particle array (the rows of kParticleFields), so resize and permute stay generic.
  template <class F>
  void for_each_field(F&& f);

  /// Drops all ghosts.
  void clear_ghosts() { resize_all(n_owned_); }
  /// Keeps the owned range and makes room for `n_ghost` ghosts after it.
  void resize_ghosts(std::size_t n_ghost) { resize_all(n_owned_ + n_ghost); }

  void add_owned(const ParticleState& p) {
    clear_ghosts();
    x.push_back(p.position);
    v.push_back(p.velocity);
    omega.push_back(p.omega);
    force.push_back({});
    torque.push_back({});
    radius.push_back(0.5 * p.diameter);
    inv_mass.push_back(1.0 / sphere_mass(p.diameter));
    inv_inertia.push_back(1.0 / sphere_inertia(p.diameter));
    id.push_back(p.id);
    image.push_back({});
    ++n_owned_;
  }

  /// The owned particles alone, every field (a checkpoint's share).
  ParticleStore owned_copy() const;

  /// inv_mass and inv_inertia of the owned particles from their radius (§M1): the fields a file does not keep,
  /// since they follow from it.
  void derive_masses() {
    for (std::size_t i = 0; i < n_owned_; ++i) {
      inv_mass[i] = 1.0 / sphere_mass(2.0 * radius[i]);
      inv_inertia[i] = 1.0 / sphere_inertia(2.0 * radius[i]);
    }
  }

  /// Appends `count` owned particles with every field zero, to be filled by the caller (migration).
  void append_owned(std::size_t count) {
    clear_ghosts();
    n_owned_ += count;
    resize_all(n_owned_);
  }

  /// Keeps the owned particles at indices `keep` (in that order) and drops the rest and all ghosts.
  void keep_owned(const std::vector<std::size_t>& keep) {
    permute_owned(keep);
    n_owned_ = keep.size();
    resize_all(n_owned_);
  }

  ParticleState state(std::size_t i) const { return {id[i], 2.0 * radius[i], x[i], v[i], omega[i]}; }

  /// Reorders the owned range: new index k holds old index order[k]. Ghosts are dropped.
  void permute_owned(const std::vector<std::size_t>& order) {
    clear_ghosts();
    for_each_field([&](auto& field) {
      auto copy = field;
      for (std::size_t k = 0; k < order.size(); ++k) field[k] = copy[order[k]];
    });
  }

 private:
  void resize_all(std::size_t n) {
    for_each_field([n](auto& field) { field.resize(n); });
  }
  std::size_t n_owned_ = 0;
};

/// The transfers that move per-particle fields between stores, ranks and files (a bit set).
enum ParticleTransfer : unsigned {
  kHaloBuild = 1u << 0,        ///< to a new ghost at a rebuild (its image offset comes from the halo plan instead)
  kForward = 1u << 1,          ///< source → ghost every step, the subset the scene's laws read (forward_fields)
  kReverse = 1u << 2,          ///< ghost → source every step, added
  kMigrate = 1u << 3,          ///< an owned particle moving to another rank
  kCheckpoint = 1u << 4,       ///< kept in a checkpoint as particles/<stored name> (io/Checkpoint.cpp)
  kGather = 1u << 5,           ///< in a gathered ParticleState (final and last good state; radius as the diameter)
  kFrames = 1u << 6,           ///< a time series of the run file's frames, particles/all/<stored name> (io/RunFile.cpp)
  kRunFileConstant = 1u << 7,  ///< written once, at the run file's creation, as particles/all/<stored name>
};

/// One per-particle field: its name, its array in the store, the transfers that carry it and, for a field a file
/// keeps, its dataset's name there (docs/output.md) and the factor the file holds it with. The element type (Vec3,
/// double, std::int64_t, Int3) travels as its own bytes: ids and images as integers.
template <class T>
struct ParticleField {
  const char* name;
  std::vector<T> ParticleStore::*data;
  unsigned transfers;
  const char* stored_name = nullptr;  ///< in checkpoint.h5 and run.h5 (kCheckpoint, kFrames, kRunFileConstant)
  double stored_scale = 1.0;          ///< the file holds stored_scale × the value (the radius as the diameter)
  using value_type = T;
};

/// The one declaration of the per-particle fields. Order is the wire order of every packed block (and the order of
/// the fields in a file's records).
inline constexpr auto kParticleFields = std::tuple{
    ParticleField<Vec3>{"x", &ParticleStore::x, kHaloBuild | kForward | kMigrate | kCheckpoint | kGather | kFrames,
                        "position"},
    ParticleField<Vec3>{"v", &ParticleStore::v, kHaloBuild | kForward | kMigrate | kCheckpoint | kGather | kFrames,
                        "velocity"},
    ParticleField<Vec3>{"omega", &ParticleStore::omega,
                        kHaloBuild | kForward | kMigrate | kCheckpoint | kGather | kFrames, "angular_velocity"},
    ParticleField<Vec3>{"force", &ParticleStore::force, kReverse | kCheckpoint | kFrames, "force"},
    ParticleField<Vec3>{"torque", &ParticleStore::torque, kReverse | kCheckpoint, "torque"},
    ParticleField<double>{"radius", &ParticleStore::radius,
                          kHaloBuild | kMigrate | kCheckpoint | kGather | kRunFileConstant, "diameter", 2.0},
    ParticleField<double>{"inv_mass", &ParticleStore::inv_mass, kHaloBuild | kMigrate},
    ParticleField<double>{"inv_inertia", &ParticleStore::inv_inertia, kHaloBuild | kMigrate},
    ParticleField<std::int64_t>{"id", &ParticleStore::id,
                                kHaloBuild | kMigrate | kCheckpoint | kGather | kRunFileConstant, "id"},
    ParticleField<Int3>{"image", &ParticleStore::image, kMigrate | kCheckpoint | kFrames, "image"},
};
inline constexpr std::size_t kParticleFieldCount = std::tuple_size_v<decltype(kParticleFields)>;

/// A set of fields, bit k for the k-th row of kParticleFields.
using FieldSet = std::uint32_t;

/// Calls f(field, k) for every row k of kParticleFields, in table order.
template <class F>
constexpr void for_each_particle_field(F&& f) {
  [&]<std::size_t... K>(std::index_sequence<K...>) {
    (f(std::get<K>(kParticleFields), K), ...);
  }
  (std::make_index_sequence<kParticleFieldCount>{});
}

/// The fields a transfer carries.
constexpr FieldSet fields_of(unsigned transfer) {
  FieldSet set = 0;
  for_each_particle_field([&](const auto& field, std::size_t k) {
    if (field.transfers & transfer) set |= FieldSet{1} << k;
  });
  return set;
}

/// The bit of the field named `name` (a compile-time error, or 0 at run time, for an unknown name).
constexpr FieldSet field_bit(std::string_view name) {
  FieldSet bit = 0;
  for_each_particle_field([&](const auto& field, std::size_t k) {
    if (std::string_view(field.name) == name) bit = FieldSet{1} << k;
  });
  return bit;
}

template <class F>
void ParticleStore::for_each_field(F&& f) {
  for_each_particle_field([&](const auto& field, std::size_t) { f(this->*field.data); });
}

inline ParticleStore ParticleStore::owned_copy() const {
  ParticleStore copy;
  for_each_particle_field([&](const auto& field, std::size_t) {
    const auto& values = this->*field.data;
    (copy.*field.data).assign(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(n_owned_));
  });
  copy.n_owned_ = n_owned_;
  return copy;
}

}  // namespace rheodem::core
