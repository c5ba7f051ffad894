// The constitutive model of Ness & Sun, Section V (Eqs. 6–9, Table 1): the pressure of each flow branch, their
// blending, the stress ratio μ(K) and the quantities that follow from them. docs/model.md §M13, "The constitutive
// model", states every equation with the section numbers (CM1–CM7) that the comments below cite.
//
// Everything is in the paper's k_n scaling (docs/model.md §M1, §M2): P̂ = P d/k_n, γ̂̇ = γ̇ sqrt(ρ d³/k_n),
// η̂_f = η_f/sqrt(k_n ρ d). Pure functions of a state point and a parameter set, no state, no MPI.
#pragma once

#include <span>
#include <string>

namespace rheodem::analysis {

/// The model's parameters (CM1). Defaults are Table 1, φ_c = 0.585 and the stress-ratio law of Eq. 9 with α = 0.3.
struct ModelParams {
  double phi_c = 0.585;         ///< jamming volume fraction
  double alpha_c_hard = 0.021;  ///< hard branch, contact (inertial, Bagnold) prefactor
  double beta_c_hard = -2.0;    ///< hard branch, contact exponent of |φ−φ_c|
  double alpha_f_hard = 0.02;   ///< hard branch, fluid (viscous) prefactor
  double beta_f_hard = -2.0;    ///< hard branch, fluid exponent of |φ−φ_c|
  double alpha_qs = 0.25;       ///< quasistatic prefactor
  double beta_qs = 2.0 / 3.0;   ///< quasistatic exponent of |φ−φ_c|
  double alpha_c_soft = 0.099;  ///< soft branch, contact prefactor (γ̂̇^½)
  double beta_c_soft = 0.0;     ///< soft branch, contact exponent of |φ−φ_c|
  double alpha_f_soft = 0.55;   ///< soft branch, fluid prefactor (η̂_f γ̂̇)
  double beta_f_soft = 0.0;     ///< soft branch, fluid exponent of |φ−φ_c|
  double mu_1 = 0.38;           ///< μ(K) = μ1 + a K^½ + b K (Eq. 9)
  double mu_a = 1.2;
  double mu_b = 0.5;
  double alpha_k = 0.3;      ///< K = I_V + α I_I²
  double eta_hat_fc = 1e-4;  ///< η̂_fc: intermediate (η̂_f < η̂_fc) against soft viscous (CM7)
};

/// One named parameter: the name used by `rheodem model --NAME` (with '-' for '_'), parameter files and CSV.
struct ModelParameter {
  const char* name;
  double ModelParams::*member;
  const char* meaning;
};
/// Every parameter of ModelParams, in the order of Table 1 and then μ(K).
std::span<const ModelParameter> model_parameters();

/// Throws std::invalid_argument naming the parameter when a value is outside its meaning (φ_c in (0, 1),
/// prefactors ≥ 0, exponents and μ(K) coefficients finite, α ≥ 0, η̂_fc > 0).
void validate(const ModelParams& params);

/// A state point: volume fraction, shear rate and fluid viscosity in the k_n scaling.
struct StatePoint {
  double phi = 0.0;
  double gammadot_hat = 0.0;
  double eta_hat = 0.0;
};

/// Throws std::invalid_argument unless 0 < φ < 1, γ̂̇ > 0 and η̂_f ≥ 0 (η̂_f = 0 is the dry limit), all finite.
void validate(const StatePoint& point);

/// The model's pressure terms (CM2) and the blended total (CM3), in k_n/d. Terms of the branch the side of φ_c
/// does not use are zero: the hard branch only below φ_c, the quasistatic term only at and above it.
struct ModelPressure {
  double hard_contact = 0.0;  ///< α^c_hard |φ−φ_c|^β^c_hard γ̂̇²        (Eq. 6a, contact)
  double hard_fluid = 0.0;    ///< α^f_hard η̂_f |φ−φ_c|^β^f_hard γ̂̇     (Eq. 6a, fluid)
  double quasistatic = 0.0;   ///< α_QS |φ−φ_c|^β_QS                     (Eq. 6b)
  double soft_contact = 0.0;  ///< α^c_soft |φ−φ_c|^β^c_soft γ̂̇^½       (Eq. 6c, contact)
  double soft_fluid = 0.0;    ///< α^f_soft η̂_f |φ−φ_c|^β^f_soft γ̂̇     (Eq. 6c, fluid)
  double total = 0.0;  ///< P̂ blended (Eq. 8): P̂_QS + P̂_soft at φ ≥ φ_c, (P̂_hard⁻¹ + P̂_soft⁻¹)⁻¹ below
  double fluid = 0.0;          ///< the fluid part of P̂ (CM6, rheodem's split of the blend; not in the paper)
  bool below_jamming = false;  ///< φ < φ_c
  double hard() const { return hard_contact + hard_fluid; }
  double soft() const { return soft_contact + soft_fluid; }
  double contact() const { return total - fluid; }
};

/// The pressure terms and P̂ at a state point (CM2, CM3, CM6). The point is not validated here.
ModelPressure model_pressure(const StatePoint& point, const ModelParams& params);

/// K = I_V + α I_I² (CM4; Trulsson et al.'s combination with Ness & Sun's α).
double combined_number(double i_v, double i_i, const ModelParams& params);

/// μ(K) = μ1 + a K^½ + b K (Eq. 9, CM4).
double stress_ratio(double k, const ModelParams& params);

/// The flow regime (CM7) and the comparison that decided it, with its numbers.
struct Regime {
  std::string name;  ///< "viscous", "inertial", "quasistatic", "intermediate" or "soft viscous"
  std::string rule;
};

/// Everything the model says about one state point.
struct ModelPrediction {
  StatePoint point;
  double st = 0.0;  ///< St = γ̂̇/η̂_f (infinite when dry)
  ModelPressure pressure;
  double i_v = 0.0, i_i = 0.0, k = 0.0;  ///< I_V = η̂_f γ̂̇/P̂, I_I = γ̂̇/√P̂, K (CM4)
  double mu = 0.0;                       ///< μ(K)
  double sigma_xy = 0.0;                 ///< σ̂_xy = μ(K) P̂ (CM5)
  double eta_s = 0.0;                    ///< η_s = σ̂_xy/(η̂_f γ̂̇) (CM5; infinite when dry)
  Regime regime;
};

/// The model at one point (validated: throws std::invalid_argument for a point or parameters out of range).
ModelPrediction predict(const StatePoint& point, const ModelParams& params = {});

}  // namespace rheodem::analysis
