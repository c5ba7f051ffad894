// The halo plan the engine executes: ghosts of the particles near this rank's region, refreshed from their sources
// every step (forward) and returning their forces (reverse). An interface, so that src/core never sees MPI; the
// communication layer implements it (comm/HaloExchange.hpp). On one rank every ghost is a periodic self-image: the
// same calls, in the same places.
//
// Vocabulary (as in core/ParticleStore.hpp): a ghost is exported by the rank owning its source and imported by the
// rank that stores it, tagged with its integer image n; its position is its source's plus H n at the current tilt.
#pragma once

#include <cstddef>
#include <cstdint>

#include "core/Box.hpp"
#include "core/ParticleStore.hpp"

namespace rheodem::core {

class HaloPlan {
 public:
  virtual ~HaloPlan() = default;

  /// Builds the plan and fills the ghost range: every image of every particle within perpendicular distance
  /// `margin` of this rank's region, each tagged with its integer image offset. Collective.
  virtual void build(ParticleStore& store, const Box& box, double margin) = 0;

  /// Forward exchange: the ghost `fields` (a subset of the forward row of kParticleFields: x, v, ω, whichever the
  /// caller needs) from their sources, x shifted by the image offset at the current tilt and v (for y images) by
  /// the Lees–Edwards velocity ±γ̇ Ly. Collective.
  virtual void forward(ParticleStore& store, const Box& box, FieldSet fields) = 0;

  /// forward() in two halves, so that pairs without ghost partners can be computed while the ghosts travel:
  /// begin posts the messages (and fills periodic self-images), end waits and fills the remote ghosts;
  /// progress lets messages in flight advance.
  virtual void begin_forward(ParticleStore& store, const Box& box, FieldSet fields) = 0;
  virtual void end_forward(ParticleStore& store, const Box& box) = 0;
  virtual void progress() = 0;

  /// Reverse exchange: adds ghost forces and torques into their sources (Newton's third law across images/ranks).
  virtual void reverse(ParticleStore& store) = 0;

  /// reverse() in two halves, so that pairs without ghost partners can be computed while the ghost forces travel:
  /// begin packs the (final) ghost forces and posts the messages, end waits and adds them, and the periodic
  /// self-image shares, into their sources. Owned forces may keep accumulating in between.
  virtual void begin_reverse(ParticleStore& store) = 0;
  virtual void end_reverse(ParticleStore& store) = 0;

  /// Ghosts made by the last build, for diagnostics.
  virtual std::size_t ghost_count() const = 0;

  /// Local index of the owned particle that ghost `k` (store index n_owned + k) images, or −1 when its source lives
  /// on another rank.
  virtual std::int64_t ghost_source(std::size_t k) const = 0;
};

}  // namespace rheodem::core
