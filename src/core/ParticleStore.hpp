// Structure-of-arrays particle store with owned-then-ghost ranges.
//
// Vocabulary (used the same way in comm and analysis):
//   owned  — particles this rank integrates, indices [0, n_owned);
//   ghost  — read-only copies of particles owned elsewhere or of periodic images of owned ones, [n_owned, size());
//            each ghost knows its source and its integer image n, and its position is its source's plus H n.
//   image  — for an owned particle, how many times it has been wrapped across each face (its unwrapped position is
//            x + H·image at the current box); for a ghost, the offset from its source.
// One contiguous array per field; ghosts hold x, v, ω, radius, id and accumulate f and τ that the reverse exchange
// returns to their owners.
#pragma once

#include <cstdint>
#include <numbers>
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

  /// Applies `f` to every per-particle array, so resize, permute and (later) pack stay in one place.
  template <class F>
  void for_each_field(F&& f) {
    f(x), f(v), f(omega), f(force), f(torque), f(radius), f(inv_mass), f(inv_inertia), f(id), f(image);
  }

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

  /// Appends an owned particle with its derived fields as they were on another rank (migration).
  void add_owned_raw(const Vec3& x_, const Vec3& v_, const Vec3& w_, double radius_, double inv_mass_,
                     double inv_inertia_, std::int64_t id_, const Int3& image_) {
    clear_ghosts();
    x.push_back(x_);
    v.push_back(v_);
    omega.push_back(w_);
    force.push_back({});
    torque.push_back({});
    radius.push_back(radius_);
    inv_mass.push_back(inv_mass_);
    inv_inertia.push_back(inv_inertia_);
    id.push_back(id_);
    image.push_back(image_);
    ++n_owned_;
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

}  // namespace rheodem::core
