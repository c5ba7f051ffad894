// What the engine needs from the communication layer, as an interface so that src/core never sees MPI.
//
// The implementation lives in src/comm (HaloExchange). On one rank it makes the periodic images; on many it also
// talks to neighbouring ranks. Either way the engine calls the same five operations in the same places, so serial is
// the one-rank case of the parallel code.
#pragma once

#include <cstdint>
#include <span>

#include "core/Box.hpp"
#include "core/ContactHistory.hpp"
#include "core/ParticleStore.hpp"

namespace rheodem::core {

class Exchange {
 public:
  virtual ~Exchange() = default;

  virtual int rank() const = 0;
  virtual int size() const = 0;

  /// \pre no ghosts. \post every owned particle lies in this rank's region of the primary cell (fractional
  /// coordinates in [0, 1)), its image counter updated and its velocity shifted by any Lees–Edwards offset crossed;
  /// particles that left the region were sent to their new owners with the history entries of the pairs whose
  /// smaller id they carry. `work` (empty, or one value per owned particle) is the measured cost of each particle
  /// — its share of the pair evaluations of the last list — which a load-balancing decomposition weighs.
  virtual void migrate(ParticleStore& store, const Box& box, ContactHistoryMap& history,
                       std::span<const std::int64_t> work = {}) = 0;

  /// Whether this rank owns the point x (after wrapping into the primary cell).
  virtual bool owns(const Vec3& x, const Box& box) const = 0;

  /// Builds the halo plan and fills the ghost range: every image of every particle within perpendicular distance
  /// `margin` of this rank's region, each tagged with its integer image offset.
  virtual void build_halo(ParticleStore& store, const Box& box, double margin) = 0;

  /// Forward exchange: the ghost `fields` (a subset of the forward row of kParticleFields: x, v, ω, whichever the
  /// scene's laws read) from their sources, x shifted by the image offset at the current tilt and v (for y images)
  /// by the Lees–Edwards velocity ±γ̇ Ly.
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

  virtual double max_all(double value) = 0;
  virtual void max_all(std::span<double> values) = 0;
  virtual void sum_all(std::span<double> values) = 0;
  virtual std::int64_t sum_all(std::int64_t value) = 0;

  /// Ghosts made by the last build_halo, for diagnostics.
  virtual std::size_t ghost_count() const = 0;

  /// Local index of the owned particle that ghost `k` (store index n_owned + k) images, or −1 when its source lives
  /// on another rank.
  virtual std::int64_t ghost_source(std::size_t k) const = 0;

  /// Deterministic summation across ranks. A pair result computed here whose partner is a ghost of a remote
  /// particle must reach that particle's owner. `outgoing[e]` = (ghost index k, id of the row particle) for the
  /// e-th such result. Returns, for every result this rank will receive each step (in receive order), the local
  /// owned index it acts on and the id of its partner. Called at every rebuild, after build_halo. Collective.
  struct IncomingShare {
    std::uint32_t owned_index;
    std::int64_t partner_id;
  };
  virtual std::vector<IncomingShare> plan_pair_results(
      const std::vector<std::pair<std::uint32_t, std::int64_t>>& outgoing) = 0;
  /// Sends the results (force on the row particle, torque arm), in `outgoing` order, and receives the incoming ones
  /// in the order plan_pair_results returned. Collective.
  virtual void exchange_pair_results(const std::vector<Vec3>& out_force, const std::vector<Vec3>& out_arm,
                                     Vec3* in_force, Vec3* in_arm) = 0;
};

}  // namespace rheodem::core
