#include "analysis/Regime.hpp"

#include <sstream>

namespace rheodem::analysis {

Regime classify_regime(const StatePoint& point, const ModelPressure& p, const ModelParams& params) {
  std::ostringstream rule;
  rule.precision(3);
  const bool below = p.below_jamming;
  const double rigid = below ? p.hard() : p.quasistatic;
  // CM7 step 1: below φ_c the smaller branch sets P̂ (harmonic blend); above, the larger term dominates the sum.
  const bool soft = below ? p.soft() < rigid : p.soft() > rigid;
  rule << "phi " << point.phi << (below ? " < " : " >= ") << "phi_c " << params.phi_c << "; model P_"
       << (below ? "hard" : "QS") << " = " << rigid << ", P_soft = " << p.soft() << " ("
       << (soft    ? "soft"
           : below ? "hard"
                   : "QS")
       << " branch sets P)";
  Regime r;
  if (soft) {  // CM7 step 3
    const bool intermediate = point.eta_hat < params.eta_hat_fc;
    r.name = intermediate ? "intermediate" : "soft viscous";
    rule << "; eta_hat " << point.eta_hat << (intermediate ? " < " : " >= ") << "eta_hat_fc " << params.eta_hat_fc;
  } else if (below) {  // CM7 step 2
    const bool viscous = p.hard_fluid > p.hard_contact;
    r.name = viscous ? "viscous" : "inertial";
    rule << "; P_hard fluid " << p.hard_fluid << (viscous ? " > " : " <= ") << "contact " << p.hard_contact;
    if (point.eta_hat > 0.0) rule << " (St " << point.gammadot_hat / point.eta_hat << ")";
  } else {
    r.name = "quasistatic";
  }
  r.rule = rule.str();
  return r;
}

Regime classify_regime(double phi, double gammadot_hat, double eta_hat, const ModelParams& params) {
  const StatePoint point{phi, gammadot_hat, eta_hat};
  return classify_regime(point, model_pressure(point, params), params);
}

}  // namespace rheodem::analysis
