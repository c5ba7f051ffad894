// Block averaging against series whose standard error is known.
#include <catch2/catch.hpp>
#include <cmath>

#include "analysis/BlockAverage.hpp"
#include "core/Random.hpp"

using namespace rheodem;

namespace {
double gaussian(core::Random& rng) {  // Box–Muller
  const double u1 = 1.0 - rng.uniform(), u2 = rng.uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::acos(-1.0) * u2);
}
}  // namespace

TEST_CASE("uncorrelated samples: the blocked error is the naive sigma / sqrt(n)", "[analysis]") {
  core::Random rng(1);
  std::vector<double> x(1 << 14);
  for (auto& v : x) v = 3.0 + 0.5 * gaussian(rng);
  const auto r = analysis::block_average(x);
  CHECK(r.mean == Approx(3.0).margin(4 * 0.5 / std::sqrt(x.size())));
  CHECK(r.error == Approx(0.5 / std::sqrt(x.size())).epsilon(0.2));
}

TEST_CASE("correlated AR(1) samples: the blocked error finds the correlation time", "[analysis]") {
  const double rho = 0.95, sigma = 1.0;
  core::Random rng(2);
  std::vector<double> x(1 << 16);
  double y = 0.0;
  for (auto& v : x) v = y = rho * y + std::sqrt(1 - rho * rho) * sigma * gaussian(rng);
  const auto r = analysis::block_average(x);
  const double naive = sigma / std::sqrt(x.size());
  const double exact = naive * std::sqrt((1 + rho) / (1 - rho));  // ≈ 6.2 × naive
  CHECK(r.error == Approx(exact).epsilon(0.25));
  CHECK(r.block >= 32);
}

TEST_CASE("a derived ratio takes its value from the means and its error from the blocks", "[analysis]") {
  core::Random rng(3);
  std::vector<double> a(4096), b(4096);
  for (std::size_t i = 0; i < a.size(); ++i) {
    a[i] = 2.0 + 0.1 * gaussian(rng);
    b[i] = 4.0 + 0.1 * gaussian(rng);
  }
  const auto r = analysis::derived_average({a, b}, 64, [](const std::vector<double>& m) { return m[0] / m[1]; });
  CHECK(r.mean == Approx(0.5).epsilon(0.01));
  // δ(a/b) ≈ sqrt((δa/b)² + (a δb/b²)²) with δ = 0.1/√n
  const double expected = std::sqrt(std::pow(0.1 / 4.0, 2) + std::pow(2.0 * 0.1 / 16.0, 2)) / std::sqrt(4096.0);
  CHECK(r.error == Approx(expected).epsilon(0.35));
}
