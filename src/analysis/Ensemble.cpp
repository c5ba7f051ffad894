#include "analysis/Ensemble.hpp"

#include <algorithm>
#include <cmath>

namespace rheodem::analysis {

EnsembleAverage ensemble_average(std::span<const MeanError> realisations) {
  EnsembleAverage e;
  const std::size_t r = realisations.size();
  e.realisations = r;
  if (r == 0) return e;
  double sum = 0.0, within2 = 0.0;
  for (const auto& m : realisations) {
    sum += m.mean;
    within2 += m.error * m.error;
  }
  const double n = static_cast<double>(r);
  e.mean = sum / n;
  e.error_within = std::sqrt(within2) / n;
  if (r == 1) {
    e.error = e.error_within;
    return e;
  }
  double spread2 = 0.0;
  for (const auto& m : realisations) spread2 += (m.mean - e.mean) * (m.mean - e.mean);
  e.error_between = std::sqrt(spread2 / (n * (n - 1.0)));
  e.error = std::max(e.error_within, e.error_between);
  return e;
}

}  // namespace rheodem::analysis
