#include "analysis/BlockAverage.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace rheodem::analysis {

namespace {
double mean_of(std::span<const double> x) {
  double s = 0.0;
  for (double v : x) s += v;
  return x.empty() ? 0.0 : s / static_cast<double>(x.size());
}

std::vector<double> block_means(std::span<const double> series, std::size_t block) {
  const std::size_t nb = series.size() / block;
  std::vector<double> out(nb);
  for (std::size_t b = 0; b < nb; ++b) out[b] = mean_of(series.subspan(b * block, block));
  return out;
}

double standard_error(const std::vector<double>& values) {
  const std::size_t n = values.size();
  if (n < 2) return 0.0;
  const double m = mean_of(values);
  double ss = 0.0;
  for (double v : values) ss += (v - m) * (v - m);
  return std::sqrt(ss / static_cast<double>(n - 1) / static_cast<double>(n));
}
}  // namespace

double block_standard_error(std::span<const double> series, std::size_t block) {
  if (block == 0) throw std::invalid_argument("block length must be >= 1");
  return standard_error(block_means(series, block));
}

BlockErrors block_errors(std::span<const double> series) {
  if (series.empty()) throw std::invalid_argument("block_average of an empty series");
  BlockErrors r;
  r.samples = series.size();
  r.mean = mean_of(series);
  r.ladder.push_back(block_standard_error(series, 1));
  for (std::size_t block = 2; series.size() / block >= kMinBlocks; block *= 2)
    r.ladder.push_back(block_standard_error(series, block));
  return r;
}

MeanError BlockErrors::average() const {
  MeanError r;
  r.samples = samples;
  r.mean = mean;
  r.error = ladder.front();
  r.block = 1;
  for (std::size_t k = 1, block = 2; k < ladder.size(); ++k, block *= 2) {
    if (ladder[k] > r.error) {
      r.error = ladder[k];
      r.block = block;
    }
  }
  return r;
}

MeanError block_average(std::span<const double> series) {
  return block_errors(series).average();
}

MeanError derived_average(const std::vector<std::span<const double>>& series, std::size_t block,
                          const std::function<double(const std::vector<double>&)>& f) {
  if (series.empty() || series[0].empty()) throw std::invalid_argument("derived_average of no data");
  const std::size_t n = series[0].size();
  std::vector<double> means;
  for (const auto& s : series) means.push_back(mean_of(s));
  MeanError r;
  r.samples = n;
  r.block = std::max<std::size_t>(block, 1);
  r.mean = f(means);
  const std::size_t nb = n / r.block;
  std::vector<double> values;
  std::vector<double> args(series.size());
  for (std::size_t b = 0; b < nb; ++b) {
    for (std::size_t k = 0; k < series.size(); ++k) args[k] = mean_of(series[k].subspan(b * r.block, r.block));
    values.push_back(f(args));
  }
  r.error = standard_error(values);
  return r;
}

}  // namespace rheodem::analysis
