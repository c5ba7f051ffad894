// Ensemble averages over independent realisations (seeds) of one state point.
//
// Realisation r gives a steady-state mean m_r with a within-run standard error s_r (block averaging,
// analysis/BlockAverage.hpp). Its scatter about the true value has two parts: sampling noise within the run
// (variance σ_r², estimated by s_r²) and the realisation-to-realisation part (variance τ², different packings),
// Var(m_r) = σ_r² + τ². For R realisations of equal length:
//
//   m        = (1/R) Σ m_r                                   (equal weights: inverse-variance weights would favour
//                                                             the runs whose s_r came out small by chance)
//   s_within = sqrt(Σ s_r²) / R                              (the error of m if the packings did not matter)
//   S²       = Σ (m_r − m)² / (R − 1)                        (sample variance of the realisation means)
//   s_between= sqrt(S² / R)                                  (standard error of the mean of the m_r)
//   error    = sqrt( max(s_within², s_between²) )            (R ≥ 2);   error = s_1   (R = 1)
//
// Why the maximum: with τ̂² = max(0, S² − mean(s_r²)), the random-effects (one-way ANOVA) estimate of
// Var(m) = (1/R)(mean(s_r²) + τ̂²) is exactly max(s_within², s_between²). s_between alone already holds the
// within-run noise, so adding the two in quadrature would count it twice; but with few realisations (R = 2 gives S²
// one degree of freedom) s_between can come out near zero by chance, and the within-run errors then keep the error
// honest from below. With R = 1 the realisation spread is unmeasured and the error is the run's own.
#pragma once

#include <cstddef>
#include <limits>
#include <span>

#include "analysis/BlockAverage.hpp"

namespace rheodem::analysis {

struct EnsembleAverage {
  double mean = std::numeric_limits<double>::quiet_NaN();
  double error = std::numeric_limits<double>::quiet_NaN();  ///< sqrt(max(s_within², s_between²)); s_1 when R = 1
  double error_within = std::numeric_limits<double>::quiet_NaN();
  double error_between = std::numeric_limits<double>::quiet_NaN();  ///< NaN when R < 2
  std::size_t realisations = 0;
};

/// The ensemble average of realisations given as (mean, within-run standard error); NaN fields when empty.
EnsembleAverage ensemble_average(std::span<const MeanError> realisations);

}  // namespace rheodem::analysis
