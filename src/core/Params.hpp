// Immutable engine parameters, in simulation units (docs/model.md §M1: d_s = 1, ρ = 1, k_n = 1, so γ̇ = γ̂̇,
// η_f = η̂_f and σ = σ̂). The io layer parses a scene into this struct once and passes it down; nothing here is global.
#pragma once

#include <cstddef>

namespace rheodem::core {

/// Contact law, Eq. 2 (docs/model.md §M5): F^n = k_n δ n, F^t = −k_t u^t with |F^t| ≤ μ_p |F^n|.
struct ContactParams {
  double kn = 1.0;
  double kt = 2.0 / 7.0;
  double mu_p = 1.0;
  bool friction() const { return mu_p > 0.0 && kt > 0.0; }
};

/// Lubrication law, Eq. 1 (docs/model.md §M6), active for h < h_outer d_ij (overlapping pairs too), with h clamped
/// to h_inner d_ij below the inner cut-off.
struct LubricationParams {
  double eta = 0.0;              ///< η_f (= η̂_f); 0 turns lubrication off
  bool tangential = true;        ///< include F^{l,t}
  bool surface_velocity = true;  ///< F^{l,t} from the relative surface velocity (true) or the paper's v_i − v_j
  double h_inner = 0.001;        ///< inner cut-off, in units of d_ij
  double h_outer = 0.05;         ///< outer cut-off, in units of d_ij
  /// fluid.integration = "implicit": backward Euler in the lubrication part of each kick, solved iteratively
  /// (core/ImplicitLubrication.hpp, docs/model.md §M16), so that lubrication sets no time-step limit.
  bool implicit = false;
  double implicit_tolerance = 1e-3;  ///< the solve's stopping tolerance (Eq. M16.4)
  bool enabled() const { return eta > 0.0; }
  bool tangential_enabled() const { return enabled() && tangential; }
};

struct SimulationParams {
  ContactParams contact;
  LubricationParams lubrication;
  double shear_rate = 0.0;        ///< γ̇ (= γ̂̇)
  double dt = 0.0;                ///< time step, in t0
  double skin = 0.1;              ///< Verlet-list skin, in d_s
  std::size_t sample_every = 50;  ///< steps between stress samples (pair tally only on these steps)
  std::size_t sort_every = 20;    ///< neighbour-list rebuilds between spatial re-sorts of the owned particles
  /// Sum each particle's pair forces in partner-id order, so trajectories do not depend on memory order or on the
  /// decomposition (costs a per-pair buffer and a gather pass; see Simulation::gather_pair_results).
  bool deterministic = false;
  double max_overlap = 1.0;  ///< largest δ / d_ij accepted before the run is declared unstable
};

}  // namespace rheodem::core
