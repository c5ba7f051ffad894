// Steady-state rheology from the stress time series (docs/model.md §M9, §M10 and §M2).
//
// In simulation units σ̂ = σ, γ̂̇ = γ̇ and η̂_f = η_f, so
//   η_s = σ_xy / (η_f γ̇),  μ = σ_xy / P,  I_V = η_f γ̇ / P,  I_I = γ̇ d / sqrt(P / ρ)  (d = ρ = 1),
// with P = −tr(σ)/3. Ratios are formed from the means (not averaged per sample) and their errors come from the
// spread over blocks (analysis/BlockAverage.hpp).
#pragma once

#include <optional>
#include <span>
#include <string>
#include <vector>

#include "analysis/BlockAverage.hpp"
#include "core/Simulation.hpp"

namespace rheodem::analysis {

/// The energy balance of the averaged samples (docs/model.md §M15): mean power in, mean dissipation by term, the
/// rate of change of the stored energy over the window and the relative residual
///     ε = (⟨P_in⟩ − ⟨D⟩ − ΔE/Δt) / |⟨P_in⟩|,
/// NaN when there is no power in (no shear) or fewer than 2 samples span a time.
struct EnergyBalance {
  double power_in = 0.0;
  double dissipation = 0.0;  ///< the sum of the three below
  double dissipation_lubrication_normal = 0.0, dissipation_lubrication_tangential = 0.0, dissipation_sliding = 0.0;
  double energy_rate = 0.0;  ///< (E_last − E_first) / (t_last − t_first)
  double residual = 0.0;
  /// The same imbalance over the largest of |⟨P_in⟩|, ⟨D⟩ and |ΔE/Δt|: bounded by 2, near ε in a steady state, and
  /// small in a healthy transient where stored energy decays with little power in (ε is not). The stop test uses it.
  double imbalance = 0.0;
};

/// A residual of more than this (in magnitude) warns: the run conserves energy worse than every healthy run measured
/// (docs/accuracy.md, "Energy balance").
inline constexpr double kEnergyResidualWarn = 0.1;
/// An imbalance (EnergyBalance::imbalance) of more than this stops the run as unstable (exit 3).
inline constexpr double kEnergyResidualStop = 0.5;

struct SteadyState {
  std::size_t samples = 0;   ///< samples averaged
  double from_strain = 0.0;  ///< first averaged sample's accumulated strain
  std::int64_t from_step = 0;
  std::size_t block = 1;  ///< block length used for the errors, in samples
  MeanError sigma_xy, pressure;
  MeanError sigma_xy_contact, sigma_xy_fluid, sigma_xy_kinetic;
  MeanError pressure_contact, pressure_fluid, pressure_kinetic;
  MeanError n1, n2;  ///< normal stress differences σ_xx − σ_yy, σ_yy − σ_zz
  MeanError contacts_per_particle, lubricated_per_particle;
  std::optional<MeanError> eta_s;         ///< absent without fluid
  std::optional<MeanError> mu, i_v, i_i;  ///< absent without shear (or, for I_V, without fluid)
  EnergyBalance energy;
  // A ratio the samples leave undefined (I_I at a mean pressure <= 0) is absent too; one whose block means are
  // undefined in some blocks has error +inf (Rheology.cpp), never NaN.
};

/// Averages the samples with strain ≥ discard_strain and step > discard_steps. Throws std::runtime_error when fewer
/// than 2 samples remain (the message says to run longer or sample more often).
SteadyState steady_state(const std::vector<core::StressSample>& samples, double gammadot, double eta,
                         std::size_t n_particles, double discard_strain, std::int64_t discard_steps);

/// The energy balance over the samples [first, last] (inclusive), docs/model.md §M15.
EnergyBalance energy_balance(std::span<const core::StressSample> window);

/// Pressure of a stress tensor, P = −tr(σ)/3.
inline double pressure_of(const core::Tensor3& s) {
  return -s.trace() / 3.0;
}

}  // namespace rheodem::analysis
