#include "analysis/SteadyDetection.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "analysis/BlockAverage.hpp"
#include "analysis/Rheology.hpp"

namespace rheodem::analysis {

Truncation mser5(std::span<const double> series) {
  const std::size_t m = series.size() / kMserBatch;
  Truncation out;
  if (m < 4) return out;
  std::vector<double> z(m);
  for (std::size_t j = 0; j < m; ++j) {
    double sum = 0.0;
    for (std::size_t k = 0; k < kMserBatch; ++k) sum += series[j * kMserBatch + k];
    z[j] = sum / static_cast<double>(kMserBatch);
  }
  // Suffix sums give every MSER(d) in one backward pass: Σ (Z − Z̄)² = Σ Z² − (Σ Z)² / n. The last quarter of the
  // batches is never a candidate: the spread of a few values is small by chance often enough that MSER would pick
  // them (the end effect of Hoad, Robinson & Davies, J. Oper. Res. Soc. 61, 1389 (2010)); a minimum between the
  // half and three quarters still says "not settled".
  const std::size_t min_kept = std::max<std::size_t>(3, m / 4);
  double sum = 0.0, sum_sq = 0.0, best = std::numeric_limits<double>::infinity();
  std::size_t best_d = 0;
  for (std::size_t d = m; d-- > 0;) {
    sum += z[d];
    sum_sq += z[d] * z[d];
    const double n = static_cast<double>(m - d);
    if (m - d < min_kept) continue;
    const double spread = std::max(0.0, sum_sq - sum * sum / n);
    const double mser = spread / (n * n);
    if (mser <= best) {  // ties go to the smaller truncation: keep as much data as the criterion allows
      best = mser;
      best_d = d;
    }
  }
  out.first_sample = best_d * kMserBatch;
  out.settled = best_d <= m / 2;
  return out;
}

bool block_error_converged(std::span<const double> series) {
  return !series.empty() && block_error_converged(block_errors(series));
}

bool block_error_converged(const BlockErrors& errors) {
  // Block lengths 1, 2, 4, ... leaving at least kMinBlocks blocks; K the largest. Below the correlation time the
  // error grows as √b (a factor 2 over two doublings); on the plateau it stays, within the scatter of the largest
  // blocks' estimate, ≈ 1/√(2 (kMinBlocks − 1)) ≈ 0.18 of it. Levelled off: e_K ≤ (1 + 2 × 0.18) e_{K−2}.
  // (The ladder's block 1 is there even with fewer than kMinBlocks samples; three rungs need 4 kMinBlocks.)
  const std::vector<double>& e = errors.ladder;
  if (e.size() < 3) return false;
  const double scatter = 1.0 / std::sqrt(2.0 * static_cast<double>(kMinBlocks - 1));
  return e.back() <= (1.0 + 2.0 * scatter) * e[e.size() - 3];
}

SteadyVerdict test_steady(const std::vector<core::StressSample>& samples, const SteadyTest& test) {
  SteadyVerdict v;
  std::vector<double> sigma_xy, pressure;
  sigma_xy.reserve(samples.size());
  pressure.reserve(samples.size());
  for (const auto& s : samples) {
    const core::Tensor3 total = s.total();
    sigma_xy.push_back(total(0, 1));
    pressure.push_back(pressure_of(total));
  }
  const Truncation ts = mser5(sigma_xy), tp = mser5(pressure);
  v.settled = ts.settled && tp.settled;
  v.first_sample = std::max(ts.first_sample, tp.first_sample);
  if (!samples.empty()) v.transient_end_strain = samples[std::min(v.first_sample, samples.size() - 1)].strain;
  v.steady_samples = samples.size() - std::min(v.first_sample, samples.size());
  if (v.steady_samples >= 2) {
    const auto steady_s = std::span<const double>(sigma_xy).subspan(v.first_sample);
    const auto steady_p = std::span<const double>(pressure).subspan(v.first_sample);
    const BlockErrors ladder_s = block_errors(steady_s), ladder_p = block_errors(steady_p);
    const MeanError es = ladder_s.average(), ep = ladder_p.average();
    auto relative = [](const MeanError& e) {
      return e.mean != 0.0 ? std::abs(e.error / e.mean) : std::numeric_limits<double>::infinity();
    };
    v.error_sigma_xy = relative(es);
    v.error_pressure = relative(ep);
    v.independent_blocks = v.steady_samples / std::max(es.block, ep.block);
    v.errors_converged = block_error_converged(ladder_s) && block_error_converged(ladder_p);
  } else {
    v.error_sigma_xy = v.error_pressure = std::numeric_limits<double>::infinity();
  }
  v.accurate = v.error_sigma_xy <= test.target_error && v.error_pressure <= test.target_error;
  const double strain = samples.empty() ? 0.0 : samples.back().strain;
  auto percent = [](double x) { return std::isfinite(x) ? std::to_string(100.0 * x).substr(0, 5) + "%" : "-"; };
  if (!v.settled)
    v.reason = "no end of the start-up transient found (MSER-5): the stresses still drift";
  else if (v.steady_samples < test.min_steady_samples)
    v.reason = "only " + std::to_string(v.steady_samples) + " steady samples (at least " +
               std::to_string(test.min_steady_samples) + " are needed for a block-averaged error)";
  else if (!v.errors_converged)
    v.reason =
        "the block-averaged errors still grow with the block length: the stresses are correlated over more "
        "than a sixteenth of the steady part, so its errors are not yet known";
  else if (!v.accurate)
    v.reason = "relative errors sigma_xy " + percent(v.error_sigma_xy) + ", pressure " + percent(v.error_pressure) +
               " above the target " + percent(test.target_error);
  else if (strain < test.min_strain)
    v.reason = "strain " + std::to_string(strain) + " below run.min_strain";
  v.may_stop = v.reason.empty();
  return v;
}

}  // namespace rheodem::analysis
