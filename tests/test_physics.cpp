// Small-system rheology that can fail: the shear-rate scaling of each flow regime (Ness & Sun, Section III).
// Each case runs the real executable twice, at two shear rates, on a 400-sphere suspension, and fits the exponent
// b of σ_xy ∝ γ̇^b from the steady-state means.
#include <catch2/catch.hpp>
#include <cmath>

#include "RunSupport.hpp"

using namespace rheodem;

namespace {
struct Point {
  double sigma_xy, stderr_, fluid_fraction;
};

Point run_point(const std::string& name, const std::string& sets) {
  const auto dir = test::work_dir(name);
  const auto r = test::run_rheodem("run '" + test::scene_path("physics-test.toml") + "' " + sets + " --out '" +
                                       (dir / "out").string() + "' --set run.progress_seconds=0",
                                   dir);
  INFO(r.out << r.err);
  REQUIRE(r.exit_code == 0);
  const std::string json = test::slurp(dir / "out" / "summary.json");
  const double s = test::json_number(json, "sigma_xy");
  return {s, test::json_number(json, "sigma_xy"), test::json_number(json, "sigma_xy_fluid") / s};
}

double exponent(const Point& a, const Point& b, double rate_a, double rate_b) {
  return std::log(b.sigma_xy / a.sigma_xy) / std::log(rate_b / rate_a);
}
}  // namespace

TEST_CASE("viscous regime (phi = 0.50, St < 1): sigma_xy is linear in the shear rate", "[physics]") {
  const std::string common =
      "--set packing.phi=0.5 --set fluid.eta_hat=2.15e-3 --set run.strain=1.5 "
      "--set run.discard_strain=0.5";
  const Point slow = run_point("viscous-slow", common + " --set shear.gammadot_hat=1e-4");
  const Point fast = run_point("viscous-fast", common + " --set shear.gammadot_hat=5e-4");
  const double b = exponent(slow, fast, 1e-4, 5e-4);
  INFO("sigma_xy " << slow.sigma_xy << " -> " << fast.sigma_xy << ", exponent " << b << ", fluid share "
                   << slow.fluid_fraction << " / " << fast.fluid_fraction);
  CHECK(slow.sigma_xy > 0.0);
  CHECK(b == Approx(1.0).margin(0.15));
  CHECK(slow.fluid_fraction > 0.3);  // the fluid carries a large share of the stress (Fig. 3a, St < 1)
}

// η̂_f = 1e-6 (St = 500-2000): at St = 50 lubrication still damps the granular temperature enough to break
// Bagnold scaling (measured: σ_xy at γ̂̇ = 5e-4 is 7.1e-7 with η̂_f = 1e-5 against 1.29e-6 with 1e-6).
TEST_CASE("inertial regime (phi = 0.50, St = 500-2000): sigma_xy is quadratic in the shear rate (Bagnold)",
          "[physics]") {
  const std::string common =
      "--set packing.phi=0.5 --set fluid.eta_hat=1e-5 --set run.strain=2.0 "
      "--set run.discard_strain=0.7";
  const Point slow = run_point("inertial-slow", common + " --set shear.gammadot_hat=5e-4");
  const Point fast = run_point("inertial-fast", common + " --set shear.gammadot_hat=2e-3");
  const double b = exponent(slow, fast, 5e-4, 2e-3);
  INFO("sigma_xy " << slow.sigma_xy << " -> " << fast.sigma_xy << ", exponent " << b);
  CHECK(b == Approx(2.0).margin(0.15));
  CHECK(fast.fluid_fraction < 0.2);  // contact dominated
}

TEST_CASE("quasistatic regime (phi = 0.62 > phi_c): sigma_xy is rate independent", "[physics]") {
  const std::string common =
      "--set packing.phi=0.62 --set fluid.eta_hat=2e-5 --set run.strain=1.0 "
      "--set run.discard_strain=0.4";
  const Point slow = run_point("qs-slow", common + " --set shear.gammadot_hat=1e-4");
  const Point fast = run_point("qs-fast", common + " --set shear.gammadot_hat=1e-3");
  const double b = exponent(slow, fast, 1e-4, 1e-3);
  INFO("sigma_xy " << slow.sigma_xy << " -> " << fast.sigma_xy << ", exponent " << b);
  CHECK(std::abs(b) < 0.15);
}
