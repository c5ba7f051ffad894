// Automatic time step: the smaller of the contact and the lubrication-damping stability limits.
//
//   contact:      dt_c = f_c sqrt(m_min / k_n)                 (the stiffest, lightest contact)
//   lubrication:  dt_l = f_l 2 m_red / c,  c = 3π η d_ij² / (2 h_in)   (explicit damping at the inner cut-off)
// for the lightest pair. The fractions are chosen from measured stability limits (bench/stability.sh and
// docs/time-step.md): f_c = 0.05 and f_l = 0.2 leave a margin of about 3-5x below the largest stable dt.
#pragma once

#include <string>

#include "core/Params.hpp"

namespace rheodem::core {

struct TimeStepLimits {
  double contact = 0.0;
  double lubrication = 0.0;  ///< infinity without lubrication
  double chosen = 0.0;
  std::string limited_by;  ///< "contact" or "lubrication"
};

inline constexpr double kContactStepFraction = 0.05;
inline constexpr double kLubricationStepFraction = 0.2;

/// Limits for a scene whose smallest diameter is d_min (the lightest pair is two of those).
TimeStepLimits automatic_time_step(const ContactParams& contact, const LubricationParams& fluid, double d_min);

}  // namespace rheodem::core
