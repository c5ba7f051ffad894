// Automatic time step: the smallest of three limits, for the lightest pair (two spheres of the smallest diameter).
//
//   contact:      dt_c = f_c sqrt(m_min / k_n)                       (the stiffest, lightest contact)
//   lubrication:  dt_l = f_l 2 m_red / c,  c = 3π η d_ij² / (2 h_in)  (explicit damping at the inner cut-off)
//                 (none with fluid.integration = "implicit", docs/model.md §M16: the solve is L-stable)
//   shear:        dt_s = f_s / γ̇                                      (strain per step)
//
// The fractions come from bench/bench_accuracy.py (1000 spheres, table in bench/README.md):
//   - f_c = 0.1: a dense flow (φ = 0.62, contact-dominated) keeps σ_xy and P within their statistical errors up
//     to 4x this step and goes unstable at 8x (dt ≈ 0.58 t0, near the velocity-Verlet bound ω dt < 2 for a sphere
//     held by several contacts); a collisional flow (φ = 0.5, St ≈ 2000) is still stable at 8x, with P off by 3σ.
//   - f_l = 0.2: in the viscous regime (φ = 0.5, η̂ = 2.15e-3) 2x this step reproduces σ_xy to 1e-3; 4x gives a
//     wrong, negative pressure without blowing up (over-corrected damping), 8x blows up. The single-pair rate
//     understates a sphere damped by several clamped neighbours: the row-sum bound of docs/model.md M8.1 reaches
//     λ dt = 2.9-4.3 at this step (φ = 0.50-0.62) and 5.8 at 2x, where the energy balance still closes to 3e-4,
//     while the 4x run's residual is -86 (docs/accuracy.md). The bound overestimates the true rate 2-3 fold and is
//     kept as a check at rebuilds (Simulation::check_lubrication_damping), not as the rule; the residual (§M15)
//     catches the over-corrected runs.
//   - f_s = 0.01: in the soft, intermediate regime (φ = 0.5, η̂ = 5e-5, γ̂̇ = 0.2) the contact step 0.072 biases P
//     by −2% (3 standard errors) and 0.036 by −0.8%; 0.01/γ̇ = 0.05 there. A pair one diameter apart in the
//     gradient direction then moves 0.01 d relative to each other per step.
#pragma once

#include <string>

#include "core/Params.hpp"

namespace rheodem::core {

struct TimeStepLimits {
  double contact = 0.0;
  double lubrication = 0.0;  ///< infinity without lubrication
  double shear = 0.0;        ///< infinity without shear
  double chosen = 0.0;
  std::string limited_by;  ///< "contact" or "lubrication"
};

inline constexpr double kContactStepFraction = 0.1;
inline constexpr double kLubricationStepFraction = 0.2;
inline constexpr double kShearStepFraction = 0.01;

/// Limits for a scene whose smallest diameter is d_min (the lightest pair is two of those).
TimeStepLimits automatic_time_step(const ContactParams& contact, const LubricationParams& lubrication, double d_min,
                                   double shear_rate);

}  // namespace rheodem::core
