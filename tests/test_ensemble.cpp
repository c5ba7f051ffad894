// Ensemble averages over realisations (analysis/Ensemble.hpp) against hand computations.
#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "analysis/Ensemble.hpp"

using namespace rheodem;

namespace {
analysis::EnsembleAverage average(const std::vector<analysis::MeanError>& runs) {
  return analysis::ensemble_average(runs);
}
}  // namespace

TEST_CASE("ensemble: the spread between realisations dominates", "[ensemble]") {
  // m_r = 1.0, 1.2, 1.4 with s_r = 0.1, 0.1, 0.2. By hand: m = 1.2; s_within = sqrt(0.01 + 0.01 + 0.04) / 3 =
  // 0.0816497; S^2 = (0.04 + 0 + 0.04) / 2 = 0.04, s_between = sqrt(0.04 / 3) = 0.1154701; error = 0.1154701.
  const auto e = average({{1.0, 0.1}, {1.2, 0.1}, {1.4, 0.2}});
  CHECK(e.realisations == 3);
  CHECK(e.mean == Approx(1.2).epsilon(1e-15));
  CHECK(e.error_within == Approx(0.08164965809277261).epsilon(1e-14));
  CHECK(e.error_between == Approx(0.11547005383792516).epsilon(1e-14));
  CHECK(e.error == e.error_between);
}

TEST_CASE("ensemble: realisations that agree by chance keep the within-run error", "[ensemble]") {
  // m_r = 1.0, 1.01, s_r = 0.5 each: s_within = sqrt(0.5) / 2 = 0.3535534; s_between = sqrt(2 * 0.005^2 / 2) = 0.005.
  const auto e = average({{1.0, 0.5}, {1.01, 0.5}});
  CHECK(e.mean == Approx(1.005).epsilon(1e-15));
  CHECK(e.error_between == Approx(0.005).epsilon(1e-12));
  CHECK(e.error_within == Approx(0.3535533905932738).epsilon(1e-14));
  CHECK(e.error == e.error_within);
}

TEST_CASE("ensemble: one realisation gives its own error, none gives NaN", "[ensemble]") {
  const auto one = average({{2.5, 0.3}});
  CHECK(one.mean == 2.5);
  CHECK(one.error == 0.3);
  CHECK(std::isnan(one.error_between));
  const auto none = average({});
  CHECK(none.realisations == 0);
  CHECK(std::isnan(none.mean));
  CHECK(std::isnan(none.error));
}
