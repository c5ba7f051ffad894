// The constitutive model (PHYSICS.md, "Constitutive model"; the paper's Section V, Table 1) and the flow regime it
// puts a state in.
#pragma once

#include <string>

namespace rheodem::analysis {

inline constexpr double kPhiC = 0.585;

/// The model's pressure terms at (φ, γ̂̇, η̂_f), in k_n / d.
struct ModelPressure {
  double hard_contact = 0.0, hard_fluid = 0.0;  ///< α^c_hard |φ−φ_c|^-2 γ̂̇², α^f_hard η̂_f |φ−φ_c|^-2 γ̂̇ (φ < φ_c)
  double quasistatic = 0.0;                     ///< α_QS |φ−φ_c|^(2/3) (φ ≥ φ_c)
  double soft_contact = 0.0, soft_fluid = 0.0;  ///< α^c_soft γ̂̇^(1/2), α^f_soft η̂_f γ̂̇
  double total = 0.0;                           ///< P̂ as the model combines them
  double hard() const { return hard_contact + hard_fluid; }
  double soft() const { return soft_contact + soft_fluid; }
};
ModelPressure model_pressure(double phi, double gammadot_hat, double eta_hat);

/// μ(K) = 0.38 + 1.2 K^(1/2) + 0.5 K with K = I_V + 0.3 I_I².
double model_mu(double i_v, double i_i);

struct Regime {
  std::string name;  ///< "viscous", "inertial", "quasistatic", "intermediate" or "soft viscous"
  std::string rule;  ///< the comparison that decided it, with the numbers
};

/// The regime of PHYSICS.md decided by which term of the model's pressure dominates: below φ_c the hard branch
/// (P̂_hard) against the soft one (P̂_soft, the smaller of the two sets P̂), above φ_c the quasistatic term against
/// the soft one (the larger sets P̂); on the hard side St < 1 is viscous and St > 1 inertial; on the soft side
/// η̂_f < 1e-4 is intermediate (σ̂ ∝ γ̂̇^(1/2)) and η̂_f ≥ 1e-4 soft viscous (σ̂ ∝ γ̂̇).
Regime classify_regime(double phi, double gammadot_hat, double eta_hat);

}  // namespace rheodem::analysis
