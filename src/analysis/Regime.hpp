// The flow regime the constitutive model puts a state point in (docs/model.md §M13, CM7).
#pragma once

#include "analysis/ConstitutiveModel.hpp"

namespace rheodem::analysis {

/// The regime decided by the model's dominant pressure term (docs/model.md CM7):
///  1. the branch: below φ_c the hard branch against the soft one (the smaller sets P̂ in the harmonic blend, so the
///     soft branch wins when P̂_soft < P̂_hard); at and above φ_c the quasistatic term against the soft branch (the
///     larger dominates the sum, so the soft branch wins when P̂_soft > P̂_QS);
///  2. on the hard branch, viscous when its fluid term exceeds its contact term (St < St* = α^f_hard |φ−φ_c|^β^f /
///     (α^c_hard |φ−φ_c|^β^c), 0.95 with Table 1: the paper's St ≈ 1), inertial otherwise;
///  3. on the soft branch, intermediate when η̂_f < η̂_fc (1e-4, the paper's Fig. 3c inset) and soft viscous
///     otherwise: the soft pressure terms themselves cannot separate the two at the paper's viscosities (the fluid
///     term overtakes the contact term only where η̂_f γ̂̇^½ > α^c_soft/α^f_soft = 0.18);
///  4. the quasistatic term: quasistatic.
Regime classify_regime(const StatePoint& point, const ModelPressure& pressure, const ModelParams& params);

/// The same at (φ, γ̂̇, η̂_f), computing the pressure terms first.
Regime classify_regime(double phi, double gammadot_hat, double eta_hat, const ModelParams& params = {});

}  // namespace rheodem::analysis
