#include "analysis/Regime.hpp"

#include <cmath>
#include <limits>
#include <sstream>

namespace rheodem::analysis {

ModelPressure model_pressure(double phi, double gammadot_hat, double eta_hat) {
  // Table 1: α^c_hard = 0.021, α^f_hard = 0.02, β_hard = −2; α_QS = 0.25, β_QS = 2/3; α^c_soft = 0.099,
  // α^f_soft = 0.55, β_soft = 0.
  const double dphi = std::abs(phi - kPhiC);
  ModelPressure p;
  p.soft_contact = 0.099 * std::sqrt(gammadot_hat);
  p.soft_fluid = 0.55 * eta_hat * gammadot_hat;
  if (phi < kPhiC) {
    p.hard_contact = 0.021 * gammadot_hat * gammadot_hat / (dphi * dphi);
    p.hard_fluid = 0.02 * eta_hat * gammadot_hat / (dphi * dphi);
    p.total = 1.0 / (1.0 / p.hard() + 1.0 / p.soft());
  } else {
    p.quasistatic = 0.25 * std::pow(dphi, 2.0 / 3.0);
    p.total = p.quasistatic + p.soft();
  }
  return p;
}

double model_mu(double i_v, double i_i) {
  const double k = i_v + 0.3 * i_i * i_i;
  return 0.38 + 1.2 * std::sqrt(k) + 0.5 * k;
}

Regime classify_regime(double phi, double gammadot_hat, double eta_hat) {
  const ModelPressure p = model_pressure(phi, gammadot_hat, eta_hat);
  const double st = eta_hat > 0.0 ? gammadot_hat / eta_hat : std::numeric_limits<double>::infinity();
  std::ostringstream rule;
  rule.precision(3);
  Regime r;
  const bool below = phi < kPhiC;
  const double rigid = below ? p.hard() : p.quasistatic;
  // Below φ_c the smaller branch sets P̂ (harmonic combination); above, the larger term dominates the sum.
  const bool soft = below ? p.soft() < rigid : p.soft() > rigid;
  rule << "phi " << phi << (below ? " < " : " >= ") << "phi_c " << kPhiC << "; model P_" << (below ? "hard" : "QS")
       << " = " << rigid << ", P_soft = " << p.soft() << " ("
       << (soft    ? "soft"
           : below ? "hard"
                   : "QS")
       << " branch sets P)";
  if (soft) {
    r.name = eta_hat < 1e-4 ? "intermediate" : "soft viscous";
    rule << "; eta_hat " << eta_hat << (eta_hat < 1e-4 ? " < 1e-4" : " >= 1e-4");
  } else if (below) {
    r.name = st < 1.0 ? "viscous" : "inertial";
    rule << "; St " << st << (st < 1.0 ? " < 1" : " >= 1");
  } else {
    r.name = "quasistatic";
  }
  r.rule = rule.str();
  return r;
}

}  // namespace rheodem::analysis
