// The steady-state test (analysis/SteadyDetection.hpp) on synthetic series with a known answer: a start-up ramp of
// known length under AR(1) noise, a stationary series, a series that never settles, and the stopping verdict.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <vector>

#include "analysis/BlockAverage.hpp"
#include "analysis/SteadyDetection.hpp"

using rheodem::analysis::mser5;
using rheodem::analysis::SteadyTest;
using rheodem::analysis::test_steady;
using rheodem::core::StressSample;

namespace {

/// AR(1) noise of unit stationary variance and lag-one correlation `rho` (correlation time ~ (1+rho)/(1-rho)).
std::vector<double> ar1(std::size_t n, double rho, unsigned seed) {
  std::mt19937_64 random(seed);
  std::normal_distribution<double> normal;
  std::vector<double> x(n);
  double value = normal(random);
  for (auto& v : x) {
    v = value;
    value = rho * value + std::sqrt(1.0 - rho * rho) * normal(random);
  }
  return x;
}

/// Level `mean` with noise `noise` after a linear start-up ramp from mean + `jump` over the first `ramp` samples.
std::vector<double> ramp_then_steady(std::size_t n, std::size_t ramp, double mean, double jump, double noise,
                                     unsigned seed) {
  std::vector<double> x = ar1(n, 0.8, seed);
  for (std::size_t i = 0; i < n; ++i) {
    const double transient = i < ramp ? jump * (1.0 - static_cast<double>(i) / static_cast<double>(ramp)) : 0.0;
    x[i] = mean + transient + noise * x[i];
  }
  return x;
}

/// Stress samples whose total σ_xy is `sigma_xy[k]` and pressure `pressure[k]`, one every 0.01 strain.
std::vector<StressSample> samples_of(const std::vector<double>& sigma_xy, const std::vector<double>& pressure) {
  std::vector<StressSample> out(sigma_xy.size());
  for (std::size_t k = 0; k < out.size(); ++k) {
    out[k].step = static_cast<std::int64_t>(10 * (k + 1));
    out[k].strain = 0.01 * static_cast<double>(k + 1);
    out[k].contact(0, 1) = out[k].contact(1, 0) = sigma_xy[k];
    for (int a = 0; a < 3; ++a) out[k].contact(a, a) = -pressure[k];
  }
  return out;
}

}  // namespace

TEST_CASE("MSER-5 finds the end of a start-up ramp under AR(1) noise", "[steady]") {
  // 1000 samples, a ramp from 5 noise widths above the level down to it over the first 200. MSER cuts where what is
  // left of the ramp sinks into the noise: never in the ramp's first half (2.5 widths and more kept), never far past
  // its end (steady data thrown away), and the mean of what it keeps is the level within its error bar.
  int unbiased = 0;
  for (unsigned seed = 1; seed <= 20; ++seed) {
    const auto x = ramp_then_steady(1000, 200, 10.0, 5.0, 1.0, seed);
    const auto t = mser5(x);
    REQUIRE(t.settled);
    CHECK(t.first_sample >= 100);
    CHECK(t.first_sample <= 320);
    const auto kept = rheodem::analysis::block_average(std::span<const double>(x).subspan(t.first_sample));
    if (std::abs(kept.mean - 10.0) < 3.0 * kept.error) ++unbiased;
  }
  CHECK(unbiased >= 19);
}

TEST_CASE("MSER-5 keeps nearly all of a series that is stationary from the start", "[steady]") {
  for (unsigned seed = 1; seed <= 20; ++seed) {
    const auto t = mser5(ar1(1000, 0.8, seed));
    CHECK(t.settled);
    CHECK(t.first_sample <= 250);
  }
}

TEST_CASE("a series that drifts throughout is reported as not settled", "[steady]") {
  for (unsigned seed = 1; seed <= 10; ++seed) {
    std::vector<double> x = ar1(1000, 0.8, seed);
    for (std::size_t i = 0; i < x.size(); ++i) x[i] = 10.0 + 0.01 * static_cast<double>(i) + 0.5 * x[i];
    CHECK_FALSE(mser5(x).settled);
    const auto verdict = test_steady(samples_of(x, x), SteadyTest{});
    CHECK_FALSE(verdict.may_stop);
    CHECK_THAT(verdict.reason, Catch::Contains("transient"));
  }
}

TEST_CASE("the stopping verdict: the target error, the steady samples and the minimum strain", "[steady]") {
  // Mean 10, noise 1 with correlation time ~9 samples: over ~800 steady samples the relative error is ~0.3%.
  const auto s = ramp_then_steady(1000, 200, 10.0, 5.0, 1.0, 7);
  const auto p = ramp_then_steady(1000, 200, 20.0, 8.0, 1.0, 8);
  const auto samples = samples_of(s, p);
  SteadyTest test;
  test.target_error = 0.01;
  auto v = test_steady(samples, test);
  CHECK(v.settled);
  CHECK(v.accurate);
  CHECK(v.may_stop);
  CHECK(v.reason.empty());
  CHECK(v.error_sigma_xy < 0.01);
  CHECK(v.error_sigma_xy > 0.0005);
  CHECK(v.independent_blocks >= 16);
  CHECK(v.transient_end_strain == Approx(samples[v.first_sample].strain));
  // The error of a blocked mean falls as 1/sqrt(n): the same series is not accurate to 0.1%.
  test.target_error = 0.001;
  v = test_steady(samples, test);
  CHECK_FALSE(v.accurate);
  CHECK_FALSE(v.may_stop);
  CHECK_THAT(v.reason, Catch::Contains("above the target"));
  // Accurate, but the run has not reached run.min_strain (the samples end at strain 10).
  test.target_error = 0.01;
  test.min_strain = 20.0;
  v = test_steady(samples, test);
  CHECK(v.accurate);
  CHECK_FALSE(v.may_stop);
  CHECK_THAT(v.reason, Catch::Contains("min_strain"));
  // Too short a steady part for a blocked error.
  test.min_strain = 0.0;
  const std::vector<StressSample> few(samples.begin(), samples.begin() + 40);
  v = test_steady(few, test);
  CHECK_FALSE(v.may_stop);
}

TEST_CASE("block errors count only once they have levelled off with the block length", "[steady]") {
  using rheodem::analysis::block_error_converged;
  // Correlation time ~3 samples against blocks up to 1000/16: on the plateau. Correlation time ~400 samples
  // against blocks of at most 31: the error still grows as the square root of the block, an underestimate.
  int short_converged = 0, long_converged = 0;
  for (unsigned seed = 1; seed <= 20; ++seed) {
    short_converged += block_error_converged(ar1(1000, 0.5, seed));
    long_converged += block_error_converged(ar1(500, 0.995, seed));
  }
  CHECK(short_converged >= 18);
  CHECK(long_converged == 0);
  CHECK_FALSE(block_error_converged(ar1(40, 0.5, 1)));  // too few samples for three block lengths
}
