// The step loop: velocity Verlet for translation and rotation, in the order of the algorithm.
//
//   step():  kick ½dt (f, τ from the last step) → advance the box tilt → drift dt (measuring non-affine
//            displacement) → rebuild() if needed, else forward exchange → pair forces with half-step velocities
//            → reverse exchange → kick ½dt → stress sample on sampling steps. On several ranks both exchanges are
//            overlapped with the pairs that have no ghost partner.
//
// Velocity-dependent forces (lubrication, tangential history) see the half-step velocities, as in LAMMPS' Verlet.
// Everything a rebuild does — migrate, spatial sort, halo plan, neighbour list, contact-history remap — sits behind
// rebuild(), called from one place. A rebuild happens when the box flips or when
//     2 max_i |x_i − x_i^ref,affine| + |Δγ| r_list > skin,
// x^ref,affine being the position at the last build carried along by the affine shear (fractional coordinates
// fixed). The first term bounds any pair's non-affine approach, the second its affine approach (|Δγ| |Δy| ≤ |Δγ|
// r_list), so no pair can come within the interaction range unlisted.
#pragma once

#include <chrono>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/Box.hpp"
#include "core/Exchange.hpp"
#include "core/NeighborList.hpp"
#include "core/PairForces.hpp"
#include "core/Params.hpp"
#include "core/ParticleStore.hpp"

namespace rheodem::core {

/// Stress (Eq. 3) by source at one sampling step, already reduced over ranks and divided by −V.
struct StressSample {
  std::int64_t step = 0;
  double time = 0.0;
  double strain = 0.0;  ///< accumulated γ̇ t
  Tensor3 contact, fluid, kinetic;
  std::int64_t contacts = 0, lubricated = 0;
  Tensor3 total() const {
    Tensor3 s = contact;
    s += fluid;
    s += kinetic;
    return s;
  }
};

/// Thrown when the run leaves the regime the integrator can handle (NaN, excessive overlap, a particle outrunning
/// the neighbour list). The message names the step, particles and likely cause.
/// Every rank throws it together (the checks are reduced over ranks); `reporter` is true on the rank that saw the
/// worst value and holds the particle ids, so exactly one rank prints the message.
class InstabilityError : public std::runtime_error {
 public:
  InstabilityError(const std::string& what, bool reporter) : std::runtime_error(what), reporter_(reporter) {}
  bool reporter() const { return reporter_; }

 private:
  bool reporter_;
};

/// Wall-clock time per phase of the step.
struct PhaseTimers {
  double neighbor = 0, force = 0, integrate = 0, comm = 0, output = 0;
  double total() const { return neighbor + force + integrate + comm + output; }
};

class Simulation {
 public:
  /// \pre params.dt > 0; particles hold this rank's share of the initial state.
  Simulation(const SimulationParams& params, const Box& box, const std::vector<ParticleState>& particles,
             Exchange& exchange);

  void step();

  std::int64_t step_count() const { return step_; }
  double time() const { return static_cast<double>(step_) * params_.dt; }
  const Box& box() const { return box_; }
  const SimulationParams& params() const { return params_; }
  const ParticleStore& store() const { return store_; }
  const std::vector<StressSample>& samples() const { return samples_; }
  std::int64_t rebuild_count() const { return rebuilds_; }
  std::size_t pair_count() const { return list_.size(); }
  PhaseTimers& timers() { return timers_; }

  /// Owned particles' current state.
  std::vector<ParticleState> owned_state() const;
  /// Owned state at the end of the last step that rebuilt the neighbour list (or the initial state), after it
  /// passed the stability checks, and the box at that step.
  const std::vector<ParticleState>& last_good_state() const { return last_good_; }
  const Box& last_good_box() const { return last_good_box_; }
  std::int64_t last_good_step() const { return last_good_step_; }
  /// Total momentum of the owned particles (reduce over ranks for the global value).
  Vec3 owned_momentum() const;

 private:
  void rebuild();
  /// With `overlap_halo`, the forward exchange is started by the caller (begin_forward) and finished here after
  /// the first share of the pairs without ghost partners; the reverse exchange then travels while the rest of
  /// them are computed (not in the deterministic kernel, whose remote shares go by exchange_pair_results).
  void compute_forces(bool tally, const SimulationParams& params, bool overlap_halo = false);
  void build_gather_plan();
  void gather_pair_results();
  void snapshot_good_state();
  void sample();
  void check_overlap(double global_max_overlap) const;
  double list_cutoff() const;

  SimulationParams params_;
  Box box_;
  Exchange& exchange_;
  ParticleStore store_;
  NeighborList list_;
  std::vector<Vec3> history_;                // hot form, aligned with list_
  ContactHistoryMap history_cold_;           // keyed by (smaller id, larger id)
  std::vector<std::int64_t> particle_work_;  // per owned particle at the last rebuild, for load balancing
  std::vector<Vec3> reference_fractional_;   // owned s at the last build
  // Deterministic summation (params.deterministic): per-entry pair results and, per owned particle, the entries
  // that act on it in partner-id order (top bit set: the particle is the entry's partner j, so the force flips).
  PairResults pair_results_;
  std::vector<std::uint32_t> gather_offsets_;
  std::vector<std::uint32_t> gather_entries_;
  std::vector<std::uint32_t> remote_entries_;  // list entries whose partner's owner is another rank
  std::vector<Vec3> remote_force_, remote_arm_;
  double reference_strain_ = 0.0;
  double r_max_ = 0.5;
  double gap_factor_ = 0.0;

  std::int64_t step_ = 0;
  std::int64_t rebuilds_ = 0;
  PairTally tally_;
  PairForceStats force_stats_;  // from the last force evaluation, checked (over all ranks) at the next step
  std::vector<StressSample> samples_;
  std::vector<ParticleState> last_good_;
  Box last_good_box_;
  struct Snapshot {
    std::vector<ParticleState> particles;
    Box box;
    std::int64_t step = 0;
  } pending_;
  bool pending_good_ = false;
  std::int64_t last_good_step_ = 0;
  PhaseTimers timers_;
};

}  // namespace rheodem::core
