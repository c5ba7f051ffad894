#include "analysis/ConstitutiveModel.hpp"

#include <array>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "analysis/Regime.hpp"

namespace rheodem::analysis {

namespace {

constexpr std::array<ModelParameter, 16> kParameters{{
    {"phi_c", &ModelParams::phi_c, "jamming volume fraction phi_c"},
    {"alpha_c_hard", &ModelParams::alpha_c_hard, "hard branch, contact prefactor (x gammadot^2)"},
    {"beta_c_hard", &ModelParams::beta_c_hard, "hard branch, contact exponent of |phi - phi_c|"},
    {"alpha_f_hard", &ModelParams::alpha_f_hard, "hard branch, fluid prefactor (x eta_hat gammadot)"},
    {"beta_f_hard", &ModelParams::beta_f_hard, "hard branch, fluid exponent of |phi - phi_c|"},
    {"alpha_qs", &ModelParams::alpha_qs, "quasistatic prefactor"},
    {"beta_qs", &ModelParams::beta_qs, "quasistatic exponent of |phi - phi_c|"},
    {"alpha_c_soft", &ModelParams::alpha_c_soft, "soft branch, contact prefactor (x gammadot^1/2)"},
    {"beta_c_soft", &ModelParams::beta_c_soft, "soft branch, contact exponent of |phi - phi_c|"},
    {"alpha_f_soft", &ModelParams::alpha_f_soft, "soft branch, fluid prefactor (x eta_hat gammadot)"},
    {"beta_f_soft", &ModelParams::beta_f_soft, "soft branch, fluid exponent of |phi - phi_c|"},
    {"mu_1", &ModelParams::mu_1, "mu(K) = mu_1 + mu_a K^1/2 + mu_b K: mu_1"},
    {"mu_a", &ModelParams::mu_a, "mu(K): coefficient of K^1/2"},
    {"mu_b", &ModelParams::mu_b, "mu(K): coefficient of K"},
    {"alpha_k", &ModelParams::alpha_k, "K = I_V + alpha_k I_I^2"},
    {"eta_hat_fc", &ModelParams::eta_hat_fc, "eta_hat below which the soft branch is intermediate, not soft viscous"},
}};

std::string shortest(double value) {  // 0.5, 1e-05, -1: the number as a user would have typed it
  std::ostringstream out;
  out.precision(6);
  out << value;
  return out.str();
}

std::string key_error(const char* name, double value, const char* allowed) {
  return std::string("model parameter ") + name + " = " + shortest(value) + ": " + allowed;
}

}  // namespace

std::span<const ModelParameter> model_parameters() {
  return kParameters;
}

void validate(const ModelParams& params) {
  for (const auto& p : kParameters)
    if (!std::isfinite(params.*p.member))
      throw std::invalid_argument(key_error(p.name, params.*p.member, "not finite"));
  if (!(params.phi_c > 0.0 && params.phi_c < 1.0))
    throw std::invalid_argument(key_error("phi_c", params.phi_c, "must lie in (0, 1)"));
  const std::array<std::pair<const char*, double>, 6> prefactors{{{"alpha_c_hard", params.alpha_c_hard},
                                                                  {"alpha_f_hard", params.alpha_f_hard},
                                                                  {"alpha_qs", params.alpha_qs},
                                                                  {"alpha_c_soft", params.alpha_c_soft},
                                                                  {"alpha_f_soft", params.alpha_f_soft},
                                                                  {"alpha_k", params.alpha_k}}};
  for (const auto& [name, value] : prefactors)
    if (value < 0.0) throw std::invalid_argument(key_error(name, value, "must be >= 0"));
  if (!(params.eta_hat_fc > 0.0))
    throw std::invalid_argument(key_error("eta_hat_fc", params.eta_hat_fc, "must be > 0"));
}

void validate(const StatePoint& point) {
  auto bad = [](const char* what, double v, const char* allowed) {
    throw std::invalid_argument(std::string(what) + " = " + shortest(v) + ": " + allowed);
  };
  if (!(std::isfinite(point.phi) && point.phi > 0.0 && point.phi < 1.0)) bad("phi", point.phi, "must lie in (0, 1)");
  if (!(std::isfinite(point.gammadot_hat) && point.gammadot_hat > 0.0))
    bad("gammadot_hat", point.gammadot_hat, "must be > 0");
  if (!(std::isfinite(point.eta_hat) && point.eta_hat >= 0.0)) bad("eta_hat", point.eta_hat, "must be >= 0");
}

ModelPressure model_pressure(const StatePoint& point, const ModelParams& params) {
  const double dphi = std::abs(point.phi - params.phi_c);
  const double rate = point.gammadot_hat, eta = point.eta_hat;
  ModelPressure p;
  p.below_jamming = point.phi < params.phi_c;
  // CM2, Eq. 6c: the soft branch exists on both sides (β_soft = 0: no φ dependence as γ̂̇ → 1; std::pow(0, 0) = 1
  // keeps it finite at φ = φ_c).
  p.soft_contact = params.alpha_c_soft * std::pow(dphi, params.beta_c_soft) * std::sqrt(rate);
  p.soft_fluid = params.alpha_f_soft * eta * std::pow(dphi, params.beta_f_soft) * rate;
  if (p.below_jamming) {
    // CM2, Eq. 6a: Bagnold contact term ∝ γ̂̇² and viscous fluid term ∝ η̂_f γ̂̇, both diverging at φ_c.
    p.hard_contact = params.alpha_c_hard * std::pow(dphi, params.beta_c_hard) * rate * rate;
    p.hard_fluid = params.alpha_f_hard * eta * std::pow(dphi, params.beta_f_hard) * rate;
    // CM3, Eq. 8 (φ < φ_c): the harmonic blend, the smaller branch sets P̂. CM6: P̂ is homogeneous of degree 1 in
    // the four terms, so (Euler) P̂ = u_hard P̂_hard + u_soft P̂_soft with u_hard = (P̂_soft/(P̂_hard + P̂_soft))² and
    // u_soft = (P̂_hard/(P̂_hard + P̂_soft))² = ∂P̂/∂P̂_branch; each term carries its branch's weight.
    const double sum = p.hard() + p.soft();
    if (sum > 0.0) {
      const double u_hard = (p.soft() / sum) * (p.soft() / sum), u_soft = (p.hard() / sum) * (p.hard() / sum);
      p.total = p.hard() * p.soft() / sum;
      p.fluid = u_hard * p.hard_fluid + u_soft * p.soft_fluid;
    }
  } else {
    // CM2, Eq. 6b and CM3, Eq. 8 (φ ≥ φ_c): the rate-independent quasistatic term plus the soft branch.
    p.quasistatic = params.alpha_qs * std::pow(dphi, params.beta_qs);
    p.total = p.quasistatic + p.soft();
    p.fluid = p.soft_fluid;
  }
  return p;
}

double combined_number(double i_v, double i_i, const ModelParams& params) {
  return i_v + params.alpha_k * i_i * i_i;
}

double stress_ratio(double k, const ModelParams& params) {
  return params.mu_1 + params.mu_a * std::sqrt(k) + params.mu_b * k;
}

ModelPrediction predict(const StatePoint& point, const ModelParams& params) {
  validate(point);
  validate(params);
  constexpr double kInfinity = std::numeric_limits<double>::infinity();
  ModelPrediction m;
  m.point = point;
  m.st = point.eta_hat > 0.0 ? point.gammadot_hat / point.eta_hat : kInfinity;
  m.pressure = model_pressure(point, params);
  const double p = m.pressure.total;
  // CM4: I_V = η̂_f γ̂̇/P̂ and I_I = γ̂̇/√P̂ (docs/model.md §M2); P̂ = 0 only with all prefactors 0.
  m.i_v = p > 0.0 ? point.eta_hat * point.gammadot_hat / p : kInfinity;
  m.i_i = p > 0.0 ? point.gammadot_hat / std::sqrt(p) : kInfinity;
  m.k = combined_number(m.i_v, m.i_i, params);
  m.mu = stress_ratio(m.k, params);
  // CM5: σ̂_xy = μ(K) P̂ and η_s = σ̂_xy/(η̂_f γ̂̇).
  m.sigma_xy = m.mu * p;
  m.eta_s = point.eta_hat > 0.0 ? m.sigma_xy / (point.eta_hat * point.gammadot_hat) : kInfinity;
  m.regime = classify_regime(point, m.pressure, params);
  return m;
}

}  // namespace rheodem::analysis
