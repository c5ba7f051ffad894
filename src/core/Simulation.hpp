// The step loop: velocity Verlet for translation and rotation, in the order of the algorithm.
//
//   step():  kick ½dt (f, τ from the last step) → advance the box tilt → drift dt (measuring non-affine
//            displacement) → rebuild() if needed, else forward exchange → pair forces with half-step velocities
//            → reverse exchange → kick ½dt → stress sample on sampling steps. On several ranks both exchanges are
//            overlapped with the pairs that have no ghost partner.
//
// Velocity-dependent forces (lubrication, tangential history) see the half-step velocities, as in LAMMPS' Verlet.
// With fluid.integration = "implicit" the pair forces are the contacts alone and the lubrication force follows from
// the backward-Euler solve of docs/model.md §M16 (core/ImplicitLubrication.hpp) for the kick from this step's
// half-step velocity to the next (the two half kicks around it apply that force).
// Everything a rebuild does — migrate, spatial sort, halo plan, neighbour list, contact-history remap — sits behind
// rebuild(), called from one place. A rebuild happens when the box flips or when
//     2 max_i |x_i − x_i^ref,affine| + |Δγ| r_list > skin,
// x^ref,affine being the position at the last build carried along by the affine shear (fractional coordinates
// fixed). The first term bounds any pair's non-affine approach, the second its affine approach (|Δγ| |Δy| ≤ |Δγ|
// r_list), so no pair can come within the interaction range unlisted.
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/Box.hpp"
#include "core/Communication.hpp"
#include "core/ImplicitLubrication.hpp"
#include "core/NeighborList.hpp"
#include "core/PairForces.hpp"
#include "core/Params.hpp"
#include "core/ParticleStore.hpp"

namespace rheodem::core {

/// The terms of the energy balance (docs/model.md §M15) at one sampling step, summed over all ranks: the power the
/// Lees–Edwards boundary puts in, the dissipation rates and the energies whose change makes up the difference.
struct EnergySample {
  double power_in = 0.0;  ///< γ̇ V σ_yx, σ the total stress (kinetic part with peculiar velocities)
  double dissipation_lubrication_normal = 0.0, dissipation_lubrication_tangential = 0.0, dissipation_sliding = 0.0;
  double kinetic_translational = 0.0;  ///< Σ ½ m |v − u(y)|²
  double kinetic_rotational = 0.0;     ///< Σ ½ I |ω|²
  double elastic_normal = 0.0, elastic_tangential = 0.0;
  double dissipation() const {
    return dissipation_lubrication_normal + dissipation_lubrication_tangential + dissipation_sliding;
  }
  double energy() const { return kinetic_translational + kinetic_rotational + elastic_normal + elastic_tangential; }

  /// The terms in one fixed order (as the checkpoint and run.h5's observables/energy store them).
  static constexpr std::size_t kTerms = 8;
  std::array<double, kTerms> terms() const {
    return {power_in,
            dissipation_lubrication_normal,
            dissipation_lubrication_tangential,
            dissipation_sliding,
            kinetic_translational,
            kinetic_rotational,
            elastic_normal,
            elastic_tangential};
  }
  static EnergySample from_terms(const double* t) { return {t[0], t[1], t[2], t[3], t[4], t[5], t[6], t[7]}; }
};

/// Stress (Eq. 3) by source at one sampling step, already reduced over ranks and divided by −V, and the energy terms.
struct StressSample {
  std::int64_t step = 0;
  double time = 0.0;
  double strain = 0.0;  ///< accumulated γ̇ t
  Tensor3 contact, fluid, kinetic;
  std::int64_t contacts = 0, lubricated = 0;
  EnergySample energy;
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

/// Requests from outside the engine (a signal, a wall-clock timer) that every rank must act on at the same step:
/// each rank posts its own before a step, and the step's one reduction makes them agree.
struct StepRequests {
  bool stop = false;        ///< finish after this step (SIGTERM)
  bool checkpoint = false;  ///< write a checkpoint after this step
};

/// Everything needed to continue a run bit for bit (this rank's share; Simulation::checkpoint()).
///
/// A step's result depends on more than x, v, ω: on the neighbour list and halo plan (the summation order) and on
/// when the next rebuild comes. Both follow from the positions and box at the last rebuild, so those are kept too:
/// restoring rebuilds the plans from them, then puts the current state in place.
struct SimulationCheckpoint {
  std::int64_t step = 0;
  std::int64_t rebuilds = 0;
  BoxState box;          ///< now
  BoxState rebuild_box;  ///< at the last neighbour-list build
  /// Owned particles, in store order: the fields of kParticleFields a checkpoint keeps (kCheckpoint); the others
  /// follow from them (ParticleStore::derive_masses).
  ParticleStore particles;
  std::vector<Vec3> x_rebuild;  ///< their positions at the last build
  /// Tangential contact history u^t of the pairs whose smaller id is owned here.
  std::vector<std::pair<PairKey, Vec3>> history;
  /// The last force evaluation's largest overlap (checked at the next step) and its pair's ids.
  double max_overlap = 0.0;
  std::int64_t worst_i_id = -1, worst_j_id = -1;
  /// Stress samples so far (the same on every rank).
  std::vector<StressSample> samples;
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
             const Communication& comm);

  /// Continues a run from a checkpoint. `state` holds the particles this rank owns at the last rebuild (in any
  /// order: the same order as when it was written gives the same bits) with the history entries they carry.
  Simulation(const SimulationParams& params, const SimulationCheckpoint& state, const Communication& comm);

  void step();

  /// This rank's share of a checkpoint of the current state (after a step).
  SimulationCheckpoint checkpoint() const;

  /// Posts this rank's requests for the next step; after it, agreed_requests() holds their OR over all ranks.
  void post_requests(const StepRequests& requests) { posted_ = requests; }
  /// Asks the next step to record every interacting pair (it must be a sampling step: pair records come from the
  /// stress tally); pair_records() then holds this rank's pairs of that step until the next request.
  void record_pairs_next_step() { record_pairs_ = true; }
  const std::vector<PairRecord>& pair_records() const { return pair_records_; }
  const StepRequests& agreed_requests() const { return agreed_; }

  std::int64_t step_count() const { return step_; }
  double time() const { return static_cast<double>(step_) * params_.dt; }
  const Box& box() const { return box_; }
  const SimulationParams& params() const { return params_; }
  const ParticleStore& store() const { return store_; }
  const std::vector<StressSample>& samples() const { return samples_; }
  std::int64_t rebuild_count() const { return rebuilds_; }
  std::size_t pair_count() const { return list_.size(); }
  PhaseTimers& timers() { return timers_; }
  /// The largest upper (row-sum) and lower bound λ dt on the lubrication damping met at a rebuild of this
  /// invocation (0 dry; docs/model.md §M8).
  double max_lubrication_damping_dt() const { return max_lubrication_damping_dt_; }
  double max_lubrication_damping_lower_dt() const { return max_lubrication_damping_lower_dt_; }
  /// Whether lubrication is integrated implicitly (docs/model.md §M16), and the solves' counts of this invocation.
  bool implicit_lubrication() const { return params_.lubrication.enabled() && params_.lubrication.implicit; }
  const ImplicitLubricationStats& implicit_lubrication_stats() const { return implicit_.stats(); }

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
  /// What the first half of a step measured: whether the box flipped, and the largest displacement since the last
  /// list build on this rank (NaN-safe: a NaN is the largest) and whose it is.
  struct Drift {
    bool flipped = false;
    double max_displacement = 0.0;
    std::size_t worst = 0;
  };
  /// Half kick with the last forces, box advance, drift (docs/model.md §M8).
  Drift kick_and_drift();
  /// Half kick of the owned particles with the current forces.
  void kick();
  /// The step's one reduction (rebuild criterion, displacement, last overlap, requests) and the stability checks
  /// on it; returns the global rebuild criterion 2 max|Δx| + |Δγ| r_list.
  double agree_on_step(const Drift& drift);
  /// Throws InstabilityError if some particle moved more than the skin (or a non-finite distance) since the last
  /// build; the rank holding it names it.
  void check_displacement(const Drift& drift, double global_max_displacement) const;
  /// A step without rebuild: the forward exchange (overlapped with the interior pairs on many ranks), then forces.
  void forward_and_compute_forces(bool sampling);
  void rebuild();
  /// The part of a rebuild that depends only on the owned particles, their order and the box: halo plan, list,
  /// contact history in list order, gather plan and the skin reference.
  void build_plans();
  void check_box_size() const;
  /// After a rebuild (before the forces, whose slots it uses): bounds the largest lubrication damping rate λ from
  /// above (row sums of the resistance) and below (one sphere's, one pair's mode) and throws InstabilityError when
  /// the lower bound × dt exceeds 2 (docs/model.md §M8); with `defer` (the initial state) the next step throws it.
  void check_lubrication_damping(bool defer);
  /// With `overlap_halo`, the forward exchange is started by the caller (begin_forward) and finished here after
  /// the first share of the pairs without ghost partners; the reverse exchange then travels while the rest of
  /// them are computed (not in the deterministic kernel, whose remote shares go by PairResultRouting::exchange).
  /// `history_update`: whether the evaluation advances the tangential contact history (every step) or not (the
  /// initial state's, before the first step).
  void compute_forces(bool tally, HistoryUpdate history_update, bool overlap_halo = false);
  void build_gather_plan();
  void gather_pair_results(PairResults& results);
  /// Deterministic mode: per-entry results → per owned particle force and torque, remote shares through their
  /// owners (exchange_pair_results), in partner-id order.
  void sum_pair_results(PairResults& results);
  /// The lubrication solve of docs/model.md §M16 for a kick of length h, after the contact forces.
  void solve_lubrication(double h, bool tally);
  void snapshot_good_state();
  void sample();
  /// γ̇ V σ_yx: the power the sheared boundary puts in (docs/model.md §M15).
  double boundary_power(const Tensor3& total_stress) const;
  /// `initial`: the check of the state a fresh run starts from, whose overlaps the time step cannot have made.
  void check_overlap(double global_max_overlap, bool initial = false) const;
  double list_cutoff() const;

  SimulationParams params_;
  Box box_;
  HaloPlan& halo_;
  MigrationPlan& migration_;
  Reductions& reductions_;
  PairResultRouting& pair_routing_;
  ParticleStore store_;
  NeighborList list_;
  std::vector<Vec3> history_;                // hot form, aligned with list_
  ContactHistoryMap history_cold_;           // keyed by (smaller id, larger id)
  std::vector<std::int64_t> particle_work_;  // per owned particle at the last rebuild, for load balancing
  std::vector<Vec3> reference_fractional_;   // owned s at the last build
  std::vector<Vec3> rebuild_x_;              // owned x at the last build (for checkpoints)
  Box rebuild_box_;                          // the box at the last build
  // Deterministic summation (params.deterministic): per-entry pair results and, per owned particle, the entries
  // that act on it in partner-id order (top bit set: the particle is the entry's partner j, so the force flips).
  PairResults pair_results_;
  std::vector<std::uint32_t> gather_offsets_;
  std::vector<std::uint32_t> gather_entries_;
  std::vector<std::uint32_t> remote_entries_;  // list entries whose partner's owner is another rank
  std::vector<Vec3> remote_force_, remote_arm_;
  double reference_strain_ = 0.0;
  double r_max_ = 0.5;
  double h_outer_ = 0.0;  ///< h_out/d_ij of the interaction range: fluid.h_outer with lubrication, 0 dry

  std::int64_t step_ = 0;
  std::int64_t rebuilds_ = 0;
  double max_lubrication_damping_dt_ = 0.0, max_lubrication_damping_lower_dt_ = 0.0;
  std::optional<InstabilityError> deferred_instability_;
  PairTally tally_;
  ImplicitLubrication implicit_;
  bool order_changed_ = false;  // a rebuild since the last force evaluation (migration, sort)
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
  StepRequests posted_, agreed_;
  bool record_pairs_ = false;
  std::vector<PairRecord> pair_records_;
};

}  // namespace rheodem::core
