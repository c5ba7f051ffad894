#include "core/TimeStep.hpp"

#include <cmath>
#include <limits>
#include <numbers>

#include "core/ParticleStore.hpp"

namespace rheodem::core {

TimeStepLimits automatic_time_step(const ContactParams& contact, const LubricationParams& fluid, double d_min) {
  TimeStepLimits limits;
  const double m_min = sphere_mass(d_min);
  limits.contact = kContactStepFraction * std::sqrt(m_min / contact.kn);
  limits.lubrication = std::numeric_limits<double>::infinity();
  if (fluid.enabled()) {
    const double m_red = 0.5 * m_min;
    const double d_ij = 0.5 * d_min;
    const double damping = 1.5 * std::numbers::pi * fluid.eta * d_ij * d_ij / (fluid.h_inner * d_ij);
    limits.lubrication = kLubricationStepFraction * 2.0 * m_red / damping;
  }
  const bool lub_limits = limits.lubrication < limits.contact;
  limits.chosen = lub_limits ? limits.lubrication : limits.contact;
  limits.limited_by = lub_limits ? "lubrication" : "contact";
  return limits;
}

}  // namespace rheodem::core
