#include "analysis/MicrostructureStatistics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace rheodem::analysis {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// Column sums of `count` rows of `width` numbers laid end to end, added in row order.
std::vector<double> sum_rows(std::span<const double> rows, std::size_t count, std::size_t width) {
  std::vector<double> total(width, 0.0);
  for (std::size_t q = 0; q < count; ++q)
    for (std::size_t c = 0; c < width; ++c) total[c] += rows[q * width + c];
  return total;
}

/// Where the fit of c(r) ends: half a bin before the first bin beyond `fit_from` whose c(r) is not positive (or r_max).
double fit_range_end(const CorrelationResult& result, double fit_from, double bin_width, double r_max) {
  for (std::size_t b = 0; b < result.r.size(); ++b)
    if (result.r[b] >= fit_from && !(result.c[b] > 0.0)) return result.r[b] - 0.5 * bin_width;
  return r_max;
}

/// ξ refitted leaving one window out at a time, over the fit's range; empty when one of the refits fails.
std::vector<double> leave_one_window_out(const CorrelationResult& result, std::span<const double> rows,
                                         std::size_t windows) {
  const std::size_t r_bins = result.r.size();
  std::vector<double> xi;
  for (std::size_t w = 0; w < windows; ++w) {
    std::vector<double> c(r_bins);
    for (std::size_t b = 0; b < r_bins; ++b) {
      const double p = result.pairs[b] - rows[w * 2 * r_bins + r_bins + b];
      c[b] = p > 0 ? (result.product[b] - rows[w * 2 * r_bins + b]) / p : kNaN;
    }
    try {
      xi.push_back(fit_exponential(result.r, c, result.fit->r_min, result.fit->r_max).xi);
    } catch (const std::exception&) {
      return {};
    }
  }
  return xi;
}

/// With several windows, ξ's error from their spread (jackknife) rather than from the fit's residuals, which ignore
/// that neighbouring bins share pairs and windows share particles: σ_ξ² = (W−1)/W Σ_w (ξ_(w) − ξ̄)².
void jackknife_xi_error(CorrelationResult& result, std::span<const double> rows, std::size_t windows) {
  const std::vector<double> xi = leave_one_window_out(result, rows, windows);
  if (xi.size() != windows) return;
  const double mean = std::accumulate(xi.begin(), xi.end(), 0.0) / static_cast<double>(windows);
  double sum2 = 0.0;
  for (const double x : xi) sum2 += (x - mean) * (x - mean);
  result.fit->xi_error = std::sqrt(static_cast<double>(windows - 1) / static_cast<double>(windows) * sum2);
  result.xi_error_method = "jackknife over " + std::to_string(windows) + " windows";
}

}  // namespace

void fabric_row(const FabricSample& sample, std::span<double> row) {
  std::copy(sample.contact.t.begin(), sample.contact.t.end(), row.begin());
  std::copy(sample.lubrication.t.begin(), sample.lubrication.t.end(), row.begin() + 9);
  row[18] = static_cast<double>(sample.contacts);
  row[19] = static_cast<double>(sample.lubricated);
}

FabricStatistics fabric_statistics(std::span<const double> rows, std::size_t frames) {
  FabricStatistics out;
  out.series.assign(kFabricRowWidth, std::vector<double>(frames));
  for (std::size_t q = 0; q < frames; ++q)
    for (std::size_t c = 0; c < kFabricRowWidth; ++c) out.series[c][q] = rows[q * kFabricRowWidth + c];
  // The fabric of an empty network is undefined: averaged over the frames where the network has pairs, and
  // reported as empty when it has none in any frame (a dry run's lubrication network).
  out.mean.resize(18);
  for (std::size_t net = 0; net < 2; ++net) {
    std::vector<std::size_t> present;
    for (std::size_t q = 0; q < frames; ++q)
      if (out.series[18 + net][q] > 0) present.push_back(q);
    out.empty[net] = present.empty();
    for (std::size_t c = 9 * net; c < 9 * net + 9; ++c) {
      if (present.empty()) {
        out.mean[c].mean = out.mean[c].error = kNaN;
        continue;
      }
      std::vector<double> values;
      for (const std::size_t q : present) values.push_back(out.series[c][q]);
      out.mean[c] = block_average(values);
    }
  }
  return out;
}

std::size_t radial_row_width(std::size_t bins) {
  return 5 * bins;
}

void radial_row(const RadialSums& sums, std::span<double> row) {
  auto at = row.begin();
  for (const auto* v : {&sums.contact_force, &sums.contact_pairs, &sums.lubrication_force, &sums.lubrication_pairs,
                        &sums.velocity_pairs})
    at = std::copy(v->begin(), v->end(), at);
}

RadialProfiles radial_profiles(std::span<const double> rows, std::size_t frames, std::size_t bins) {
  const std::vector<double> radial = sum_rows(rows, frames, radial_row_width(bins));
  RadialProfiles out;
  out.theta.resize(bins), out.contact_force.resize(bins), out.lubrication_force.resize(bins);
  out.relative_velocity.resize(bins);
  const RadialSums layout(bins);
  double velocity_total = 0.0;
  for (std::size_t b = 0; b < bins; ++b) velocity_total += radial[4 * bins + b];
  for (std::size_t b = 0; b < bins; ++b) {
    out.theta[b] = layout.centre(b);
    out.contact_force[b] = radial[bins + b] > 0 ? radial[b] / radial[bins + b] : 0.0;
    out.lubrication_force[b] = radial[3 * bins + b] > 0 ? radial[2 * bins + b] / radial[3 * bins + b] : 0.0;
    out.relative_velocity[b] = velocity_total > 0 ? radial[4 * bins + b] / velocity_total : 0.0;
  }
  for (auto* v : {&out.contact_force, &out.lubrication_force}) {
    const double top = *std::max_element(v->begin(), v->end());
    if (top > 0.0)
      for (double& x : *v) x /= top;
  }
  return out;
}

void add_fluctuating_velocity(std::span<core::Vec3> mean, std::span<const core::Vec3> x, std::span<const core::Vec3> v,
                              const core::Box& flow, double weight) {
  for (std::size_t i = 0; i < mean.size(); ++i) mean[i] += weight * (v[i] - flow.streaming_velocity(x[i].y));
}

void correlation_row(const VelocityCorrelation::Sums& sums, std::span<double> row) {
  std::copy(sums.pairs.begin(), sums.pairs.end(), std::copy(sums.product.begin(), sums.product.end(), row.begin()));
}

CorrelationResult correlation_result(std::span<const double> rows, std::size_t windows,
                                     const VelocityCorrelation& correlation, double r_max) {
  const std::size_t r_bins = correlation.bins();
  const std::vector<double> total = sum_rows(rows, windows, 2 * r_bins);
  CorrelationResult out;
  out.product.assign(total.begin(), total.begin() + static_cast<std::ptrdiff_t>(r_bins));
  out.pairs.assign(total.begin() + static_cast<std::ptrdiff_t>(r_bins), total.end());
  out.r.resize(r_bins), out.c.resize(r_bins);
  for (std::size_t b = 0; b < r_bins; ++b) {
    out.r[b] = correlation.centre(b);
    out.c[b] = out.pairs[b] > 0 ? out.product[b] / out.pairs[b] : kNaN;
  }
  const double fit_from = 1.0;
  try {
    out.fit = fit_exponential(out.r, out.c, fit_from, fit_range_end(out, fit_from, correlation.bin_width(), r_max));
  } catch (const std::exception& e) {
    out.fit_error = e.what();
  }
  out.fit_covariance_xi_error = out.fit ? out.fit->xi_error : 0.0;
  if (out.fit && windows >= 4) jackknife_xi_error(out, rows, windows);
  return out;
}

StressContributions stress_contributions(const std::vector<core::StressSample>& samples, double from_strain,
                                         std::size_t block) {
  StressContributions out;
  for (const auto& s : samples) {
    if (s.strain < from_strain - 1e-12) continue;
    const double total = s.total()(0, 1);
    out.step.push_back(s.step);
    out.strain.push_back(s.strain);
    out.sigma_xy.push_back(total);
    out.contact.push_back(s.contact(0, 1));
    out.fluid.push_back(s.fluid(0, 1));
    out.kinetic.push_back(s.kinetic(0, 1));
    out.contact_fraction.push_back(s.contact(0, 1) / total);
    out.fluid_fraction.push_back(s.fluid(0, 1) / total);
  }
  if (out.sigma_xy.size() >= 2) {
    const auto ratio = [](const std::vector<double>& m) { return m[0] / m[1]; };
    out.contact_share = derived_average({out.contact, out.sigma_xy}, block, ratio);
    out.fluid_share = derived_average({out.fluid, out.sigma_xy}, block, ratio);
  }
  return out;
}

}  // namespace rheodem::analysis
