// The generic pair driver: loops over the half neighbour list, evaluates the contact and lubrication laws
// (PairLaws.hpp) in that fixed order, applies Newton's third law (ghost partners too; the reverse exchange returns
// their share), and, on sampling steps only, tallies the pair stresses Σ r_ij ⊗ F_ij by source (Eq. 3).
//
// "Skip what a scene does not need": the loop is compiled once per combination of
//   lubrication on/off × tangential lubrication on/off × friction on/off × stress tally on/off,
// and the scene picks one at run time, so a dry granular scene pays nothing for the lubrication terms, a frictionless
// one nothing for the tangential history, and a non-sampling step nothing for the tally.
//
// Fields read: x, v, ω, radius (owned and ghost). Fields written: force, torque (owned and ghost), the tangential
// history (aligned with the list).
#pragma once

#include <cstdint>
#include <vector>

#include "core/NeighborList.hpp"
#include "core/Params.hpp"
#include "core/ParticleStore.hpp"

namespace rheodem::core {

/// One interacting pair (in contact, or within the lubrication range) at a pair-record step: what the
/// microstructure analysis needs that positions cannot give back. Forces act on particle i (−F on j).
struct PairRecord {
  std::int64_t id_i = 0, id_j = 0;  ///< id_i < id_j
  Vec3 normal;                      ///< n_ij = (x_i − x_j) / |x_i − x_j|, j at its nearest image
  double gap = 0.0;                 ///< h = |x_i − x_j| − (a_i + a_j), in d_s (< 0: overlap)
  Vec3 contact_force;               ///< F^C on i (normal + tangential, Eq. 2)
  Vec3 lubrication_force;           ///< F^L on i (Eq. 1)
  Vec3 relative_velocity;        ///< v_i − v_j of the centres (laboratory frame, Lees–Edwards image shift included)
  Vec3 tangential_displacement;  ///< u^t after this step (zero out of contact)
};

/// The pair terms of the energy balance (docs/model.md §M15) at one sampling step: dissipation rates (each ≥ 0) and
/// the elastic energy stored in the contacts.
struct PairEnergy {
  double lubrication_normal = 0.0;      ///< Σ −F^{l,n}·(v_i − v_j)
  double lubrication_tangential = 0.0;  ///< Σ −F^{l,t}·v_t (v_t the velocity the force acts on, §M6)
  double sliding = 0.0;                 ///< Σ μ_p |F^n| × slip / dt over sliding contacts
  double elastic_normal = 0.0;          ///< Σ ½ k_n δ²
  double elastic_tangential = 0.0;      ///< Σ ½ k_t |u^t|²
  PairEnergy& operator+=(const PairEnergy& o) {
    lubrication_normal += o.lubrication_normal;
    lubrication_tangential += o.lubrication_tangential;
    sliding += o.sliding;
    elastic_normal += o.elastic_normal;
    elastic_tangential += o.elastic_tangential;
    return *this;
  }
};

/// Σ_pairs r_ij ⊗ F_ij by source, not yet divided by −V, network sizes and the energy terms.
struct PairTally {
  Tensor3 contact;
  Tensor3 fluid;
  PairEnergy energy;
  std::int64_t contacts = 0;    ///< pairs with h < 0
  std::int64_t lubricated = 0;  ///< pairs with 0 ≤ h < h_out d_ij
  /// When set (on pair-record steps), every interacting pair is appended here.
  std::vector<PairRecord>* records = nullptr;
};

/// Watchdog values from the last force evaluation.
struct PairForceStats {
  double max_overlap_fraction = 0.0;  ///< max δ / d_ij over contacts
  std::uint32_t worst_i = 0, worst_j = 0;
};

struct KernelVariant {
  bool lubrication = false;
  bool tangential_lubrication = false;
  bool friction = false;
  bool tally = false;
  bool deterministic = false;  ///< write per-pair results instead of accumulating forces
};

inline KernelVariant kernel_variant(const SimulationParams& p, bool tally) {
  // With implicit lubrication the kernel evaluates the contacts alone; core/ImplicitLubrication adds the lubrication.
  const bool lubrication = p.lubrication.enabled() && !p.lubrication.implicit;
  return {lubrication, lubrication && p.lubrication.tangential_enabled(), p.contact.friction(), tally, p.deterministic};
}

/// Per-list-entry results of the deterministic variant: the force on the row particle i, and the torque arm
/// (−n) × F^t, so that τ_i = r_i arm and τ_j = r_j arm. Summed per particle in partner-id order afterwards.
struct PairResults {
  std::vector<Vec3> force;
  std::vector<Vec3> arm;
};

/// Whether an evaluation advances the tangential contact history u^t by the step's tangential surface displacement
/// dt (I − nn)·v_s (docs/model.md §M5, step 2). Every step does (Advance). The evaluation of the initial state,
/// before the first step, does not (Hold): no time has passed, and the first step's forces make the increment.
/// Hold adds zero (the increment is taken with dt = 0); the turn into the contact plane and the Coulomb cap still
/// apply, which leave a zero history — a fresh run's — zero.
enum class HistoryUpdate { Advance, Hold };

/// Adds pair forces and torques into store.force / store.torque (which the caller zeroes), or, with
/// variant.deterministic, writes them per list entry into `results` and leaves the store alone.
/// `history` holds u^t per list entry; entries of pairs not in contact are set to zero (the history is erased when
/// the contact opens). `tally` may be null when variant.tally is false, `results` when not deterministic.
/// Which entries of each row: all, those with owned partners (computable before the ghosts arrive), or those with
/// ghost partners.
enum class PairRange { All, Interior, Boundary };

/// Called every few hundred rows, so that communication in flight can make progress while pairs are computed.
using ProgressHook = void (*)(void* context);

/// Which part of the list one call sweeps. Interior sweeps may be cut into row ranges [row_begin, row_end) so that
/// one part hides the forward exchange and the other the reverse exchange; a Boundary sweep visits every row with
/// ghost partners.
struct PairSweep {
  PairRange range = PairRange::All;
  std::size_t row_begin = 0;
  std::size_t row_end = static_cast<std::size_t>(-1);
  ProgressHook progress = nullptr;
  void* progress_context = nullptr;
};

void compute_pair_forces(const KernelVariant& variant, ParticleStore& store, const NeighborList& list,
                         std::vector<Vec3>& history, const SimulationParams& params, PairTally* tally,
                         PairForceStats& stats, PairResults* results = nullptr, const PairSweep& sweep = {},
                         HistoryUpdate history_update = HistoryUpdate::Advance);

}  // namespace rheodem::core
