// The sheared triclinic periodic box (docs/model.md §M7).
//
// Lattice vectors a1 = (Lx, 0, 0), a2 = (xy, Ly, 0), a3 = (0, 0, Lz), with tilt xy = γ Ly. A point with fractional
// coordinates s maps to
//     x = Lx s_x + xy (s_y − 1/2),   y = Ly s_y,   z = Lz s_z,
// i.e. the cell is sheared about its mid-plane y_c = Ly/2. The offset −xy/2 makes a particle that follows the
// streaming flow u(y) = γ̇ (y − y_c) e_x keep constant fractional coordinates while the tilt grows at γ̇ Ly, which is
// why the decomposition and the neighbour-list skin check work in fractional coordinates: they see only the
// non-affine motion.
//
// A periodic image n = (nx, ny, nz) of a point is shifted by H n = (nx Lx + ny xy, ny Ly, nz Lz); its velocity by
// ny γ̇ Ly e_x (Lees–Edwards). Images are kept as integers and turned into shifts with the current tilt, never stored
// as floating-point offsets that would go stale as the strain grows.
//
// When the tilt passes Lx/2 (strain +1/2 in a cubic box) the cell is replaced by the equivalent one with a2 − a1
// (strain −1/2): the lattice, and
// so every physical distance and velocity, is unchanged (the paper's "symmetric position"). Fractional coordinates
// and image integers do change, so a flip forces a neighbour-list rebuild.
#pragma once

#include "core/Vec3.hpp"

namespace rheodem::core {

/// Everything that defines a Box, for checkpoints: restoring it gives the same bits, where rebuilding it from the
/// strain (tilt = strain Ly) would not.
struct BoxState {
  Vec3 lengths{1.0, 1.0, 1.0};
  double tilt = 0.0;
  double shear_rate = 0.0;
  double total_strain = 0.0;
  long flip_count = 0;
};

class Box {
 public:
  Box() = default;
  /// Box of edges `lengths` at strain `strain` (|strain Ly| ≤ Lx/2), sheared at rate `shear_rate` (γ̇, in 1/t0).
  Box(const Vec3& lengths, double shear_rate, double strain = 0.0);

  static Box from_state(const BoxState& state) {
    Box b;
    b.lengths_ = state.lengths;
    b.tilt_ = state.tilt;
    b.shear_rate_ = state.shear_rate;
    b.total_strain_ = state.total_strain;
    b.flip_count_ = state.flip_count;
    return b;
  }
  BoxState state() const { return {lengths_, tilt_, shear_rate_, total_strain_, flip_count_}; }

  const Vec3& lengths() const { return lengths_; }
  double tilt() const { return tilt_; }
  double strain() const { return tilt_ / lengths_.y; }
  double shear_rate() const { return shear_rate_; }
  double volume() const { return lengths_.x * lengths_.y * lengths_.z; }
  /// Accumulated strain γ̇ t since the box was made, not reduced by flips.
  double total_strain() const { return total_strain_; }
  long flip_count() const { return flip_count_; }

  /// Mid-plane of the shear flow, y_c.
  double y_center() const { return 0.5 * lengths_.y; }
  /// Streaming velocity u(y) = γ̇ (y − y_c) e_x.
  Vec3 streaming_velocity(double y) const { return {shear_rate_ * (y - y_center()), 0.0, 0.0}; }
  /// u(y_i) − u(y_j) = γ̇ r_y e_x for two centres r_y = y_i − y_j apart (§M7): the difference of
  /// streaming_velocity formed from the separation alone, exactly (a pair record holds no absolute positions).
  Vec3 streaming_velocity_difference(double r_y) const { return {shear_rate_ * r_y, 0.0, 0.0}; }

  Vec3 to_fractional(const Vec3& x) const {
    const double sy = x.y / lengths_.y;
    return {(x.x - tilt_ * (sy - 0.5)) / lengths_.x, sy, x.z / lengths_.z};
  }
  Vec3 from_fractional(const Vec3& s) const {
    return {lengths_.x * s.x + tilt_ * (s.y - 0.5), lengths_.y * s.y, lengths_.z * s.z};
  }
  /// Cartesian shift of periodic image n.
  Vec3 image_shift(const Int3& n) const { return {n.x * lengths_.x + n.y * tilt_, n.y * lengths_.y, n.z * lengths_.z}; }
  /// Velocity shift of periodic image n (Lees–Edwards): ny γ̇ Ly e_x.
  Vec3 image_velocity_shift(const Int3& n) const { return {n.y * shear_rate_ * lengths_.y, 0.0, 0.0}; }

  /// Maps x into the primary cell (fractional coordinates in [0, 1)); returns the image it came from, so that
  /// x_before = x_after + image_shift(returned) and v_before = v_after + image_velocity_shift(returned).
  Int3 wrap(Vec3& x) const;
  /// Same, but also shifts the velocity by the Lees–Edwards offset of the image crossed.
  Int3 wrap(Vec3& x, Vec3& v) const;

  /// Wraps x into the orthogonal cell [0, Lx) × [0, Ly) × [0, Lz), also a fundamental domain of the sheared lattice
  /// (the form used for CSV output, which holds no tilt).
  Int3 wrap_orthogonal(Vec3& x, Vec3& v) const;

  /// Perpendicular distance between opposite faces of the cell, per axis: Lx / sqrt(1 + γ²), Ly, Lz.
  Vec3 face_spacing() const;

  /// Advances the tilt by γ̇ Ly dt; flips by ∓Lx when the tilt leaves [−Lx/2, Lx/2].
  /// Returns true when a flip happened.
  bool advance(double dt);
  /// The box after advance(dt) but without the flip: the same lattice, tilt possibly beyond ±Lx/2.
  Box advanced(double dt) const {
    Box b = *this;
    b.tilt_ += shear_rate_ * lengths_.y * dt;
    return b;
  }

 private:
  Vec3 lengths_{1.0, 1.0, 1.0};
  double tilt_ = 0.0;
  double shear_rate_ = 0.0;
  double total_strain_ = 0.0;
  long flip_count_ = 0;
};

}  // namespace rheodem::core
