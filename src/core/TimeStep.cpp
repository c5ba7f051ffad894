#include "core/TimeStep.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "core/ParticleStore.hpp"

namespace rheodem::core {

TimeStepLimits automatic_time_step(const ContactParams& contact, const LubricationParams& lubrication, double d_min,
                                   double shear_rate) {
  TimeStepLimits limits;
  const double m_min = sphere_mass(d_min);
  // With friction the tangential-rotational mode of a contact has ω² = 7 k_t/m against 2 k_n/m for the normal one
  // (equal spheres): the stiffer of the two sets the step.
  const double k_eff = contact.friction() ? std::max(contact.kn, 3.5 * contact.kt) : contact.kn;
  limits.contact = kContactStepFraction * std::sqrt(m_min / k_eff);
  limits.lubrication = std::numeric_limits<double>::infinity();
  if (lubrication.enabled() && !lubrication.implicit) {  // implicit lubrication (§M16) sets no limit
    const double m_red = 0.5 * m_min;
    const double d_ij = 0.5 * d_min;
    const double damping = 1.5 * std::numbers::pi * lubrication.eta * d_ij * d_ij / (lubrication.h_inner * d_ij);
    limits.lubrication = kLubricationStepFraction * 2.0 * m_red / damping;
  }
  limits.shear = shear_rate > 0.0 ? kShearStepFraction / shear_rate : std::numeric_limits<double>::infinity();
  limits.chosen = limits.contact;
  limits.limited_by = "contact";
  if (limits.lubrication < limits.chosen) {
    limits.chosen = limits.lubrication;
    limits.limited_by = "lubrication";
  }
  if (limits.shear < limits.chosen) {
    limits.chosen = limits.shear;
    limits.limited_by = "shear";
  }
  return limits;
}

}  // namespace rheodem::core
