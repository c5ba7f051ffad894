// Lubrication treated implicitly (fluid.integration = "implicit"; docs/model.md §M16).
//
// Given the positions, the lubrication forces of Eq. 1 are linear in the velocities, F_L = −R(x) U + b (U = (v, ω)
// of all spheres, b from the Lees–Edwards velocity shift of the images; R symmetric positive semi-definite, each
// lubricated pair adding c_n n nᵀ on its relative normal velocity and c_t (I − nn) on its relative tangential
// (surface) velocity). The explicit velocity Verlet kick multiplies a damping mode of rate λ by 1 − λ dt per step and
// diverges for λ dt > 2 (§M8), which ties dt to 1/η_f. Here the lubrication part of each kick is backward Euler
// (linearly implicit, L-stable): with U⁻ the velocities the other forces F_C have already kicked,
//
//     (M + h R) U* = M U⁻ + h (F_C + b),                                                             (M16.1)
//
// solved by a Jacobi-preconditioned Chebyshev semi-iteration (Golub & Varga 1961; Saad, "Iterative Methods for
// Sparse Linear Systems", 2nd ed., Alg. 12.1; Gutknecht & Röllin 2002) on the spectrum bound [λ_min, 1] of the
// preconditioned operator P⁻¹(M + hR) (Eq. M16.3, from per-sphere sums and one max-reduction). Each iteration is a
// forward exchange of v (and ω) and one lubrication-only pair sweep over the pairs within the outer cut-off, with
// their coefficients computed once per solve; all reductions are maxima, and every per-sphere sum goes through the
// engine's deterministic gather in deterministic mode, so the iterates — and the number of iterations — are the same
// bits on any number of ranks. The force applied is the pairwise lubrication force at the last iterate (antisymmetric
// per pair: momentum is conserved to round-off whatever the convergence). No time-step limit comes from lubrication.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "core/Box.hpp"
#include "core/HaloPlan.hpp"
#include "core/NeighborList.hpp"
#include "core/PairForces.hpp"
#include "core/Params.hpp"
#include "core/ParticleStore.hpp"
#include "core/Reductions.hpp"

namespace rheodem::core {

/// Counts over the solves of one invocation (summary.json time_step).
struct ImplicitLubricationStats {
  std::int64_t solves = 0;
  std::int64_t sweeps = 0;       ///< lubrication pair sweeps, one forward exchange each
  std::int64_t max_sweeps = 0;   ///< in one solve
  std::int64_t unconverged = 0;  ///< solves that stopped at the iteration cap before the tolerance
  double max_condition = 1.0;    ///< the largest bound 1/λ_min on the condition number of P⁻¹(M + hR)
  double mean_sweeps() const { return solves > 0 ? static_cast<double>(sweeps) / static_cast<double>(solves) : 0.0; }
};

class ImplicitLubrication {
 public:
  /// Deterministic mode: per-list-entry results (force on the row particle, torque arm) → per owned sphere
  /// store.force[p] = Σ ±force, store.torque[p] = r_p Σ arm, summed in partner-id order with the remote shares
  /// (Simulation::sum_pair_results). Empty: accumulate into the store and use the reverse exchange.
  using Gather = std::function<void(PairResults&)>;

  /// Solves M16.1 for one kick of length h and replaces the other forces by the total.
  /// On entry: x current (owned and ghost); v, ω (owned and ghost) the velocities U⁻; store.force/torque (owned)
  /// hold F_C, τ_C. On return: store.force/torque (owned) hold F_C + F_L(U*), τ_C + τ_L(U*); owned v, ω unchanged
  /// (ghost v, ω and ghost forces are scratch). With `tally`, adds the fluid stress Σ r ⊗ F_L, the lubricated-pair
  /// count and the dissipation of the update (Eq. M16.5), and merges F_L into the pair records.
  void solve(ParticleStore& store, const NeighborList& list, const Box& box, const SimulationParams& params,
             HaloPlan& halo, Reductions& reductions, const Gather& gather, double h, PairTally* tally);

  /// Keeps F^n, τ^n (owned store.force/torque before they are overwritten) for the start of the next solve,
  /// x₀ = U⁻ + hM⁻¹F^n (M16.1a); `valid` false where the owned set or its order changed since (a rebuild) or at the
  /// initial evaluation, whose solves then start from U⁻.
  void keep_last_kick(const ParticleStore& store, bool valid);

  const ImplicitLubricationStats& stats() const { return stats_; }

 private:
  struct Pair {
    std::uint32_t k, i, j;  ///< list entry, row particle, partner
    Vec3 n;                 ///< unit vector from j to i
    double gap;             ///< h (unclamped)
    double cn, ct;          ///< normal and tangential coefficients of Eq. 1 at the clamped gap
  };
  struct Iteration {
    std::int64_t sweeps;
    bool converged;
  };

  // The stages of a solve, in order.
  /// U⁻ (owned and ghost) and F_C, τ_C (owned).
  void keep_start(const ParticleStore& store);
  /// x₀ = U⁻ + hM⁻¹F^n (the last kick repeated) in the owned v, ω and their ghosts, where keep_last_kick held it.
  void predict(ParticleStore& store, const Box& box, const SimulationParams& params, HaloPlan& halo, double h);
  /// The lubricated pairs of the list and their coefficients at the current positions.
  void find_pairs(const ParticleStore& store, const NeighborList& list, const LubricationParams& lubrication,
                  bool deterministic);
  /// The Jacobi preconditioner P (Eq. M16.2); returns the bound κ = 1/λ_min over all ranks (M16.3).
  double precondition(ParticleStore& store, const LubricationParams& lubrication, HaloPlan& halo,
                      Reductions& reductions, const Gather& gather, double h);
  /// The Chebyshev semi-iteration up to the stop test (M16.4); the iterate in the owned v, ω, F_L(iterate) in
  /// store.force/torque.
  Iteration iterate(ParticleStore& store, const Box& box, const SimulationParams& params, HaloPlan& halo,
                    Reductions& reductions, const Gather& gather, double h, double kappa, bool keep);
  /// The applied forces F_C + F_L, the tally, and U⁻ back in the owned v, ω.
  void finish(ParticleStore& store, const Box& box, const SimulationParams& params, HaloPlan& halo, double h,
              PairTally* tally);

  // The parts of the iteration.
  void size_iteration(const ParticleStore& store);
  /// The residual r into rv_, rw_; whether the stop test (M16.4) holds on every rank.
  bool residual_small(const ParticleStore& store, Reductions& reductions, double h, double tol);
  void first_direction(double theta);
  void update_direction(double a, double b);
  void advance_iterate(ParticleStore& store);

  /// F_L at the store's current velocities into store.force/torque of the owned spheres (ghost shares summed).
  void sweep(ParticleStore& store, const SimulationParams& params, HaloPlan& halo, const Gather& gather, bool keep);
  template <bool Tangential, bool Torques, bool Deterministic, bool Keep>
  void sweep_pairs(ParticleStore& store);
  /// The per-pair results (deterministic: gathered in partner-id order) or the ghost shares (reverse exchange) added
  /// into the owned spheres' force and torque.
  void sum_over_owners(ParticleStore& store, HaloPlan& halo, const Gather& gather);
  void tally_update(ParticleStore& store, const Box& box, const SimulationParams& params, HaloPlan& halo, double h,
                    PairTally& tally);

  std::vector<Pair> pairs_;
  std::vector<Vec3> pair_fn_, pair_ft_;  // per pair of pairs_: the last sweep's normal and tangential force on i
  PairResults results_;                  // deterministic mode, aligned with the list
  std::vector<Vec3> v0_, w0_;            // U⁻, owned and ghost
  std::vector<Vec3> fc_, tc_;            // F_C, τ_C (owned)
  std::vector<Vec3> f_last_, t_last_;    // F^n, τ^n of the last kick (owned), valid if last_kick_valid_
  bool last_kick_valid_ = false;
  std::vector<double> pv_inv_, pw_inv_;  // the preconditioner, Eq. M16.2
  std::vector<Vec3> dv_, dw_;            // Chebyshev direction
  std::vector<Vec3> rv_, rw_;            // residual
  std::vector<double> mass_, inertia_;   // owned m, I
  ImplicitLubricationStats stats_;
};

}  // namespace rheodem::core
