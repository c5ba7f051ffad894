// Small-system rheology that can fail: the shear-rate scaling of each flow regime (Ness & Sun, Section III).
// Each case runs the real executable at two shear rates and fits the exponent b of σ_xy ∝ γ̇^b from the
// steady-state means. Contact stresses in these small systems are intermittent (±30% between strain windows of
// 0.5 at N = 400), hence 1000 spheres and strains of 2–4 where the rate allows.
#include <catch2/catch.hpp>
#include <cmath>
#include <sstream>

#include "RunSupport.hpp"

using namespace rheodem;

namespace {
struct Point {
  double sigma_xy, fluid_fraction;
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
  return {s, test::json_number(json, "sigma_xy_fluid") / s};
}

double exponent(const Point& a, const Point& b, double rate_a, double rate_b) {
  return std::log(b.sigma_xy / a.sigma_xy) / std::log(rate_b / rate_a);
}
}  // namespace

// The viscous case starts both rates from one state pre-sheared to strain 2 at the faster rate: from a random
// packing the contact network needs a strain of about 1.5 to build up (measured: contact σ_xy/(η γ̇) rises from 0
// to its plateau of ~8 between strains 0.5 and 1.5 at St = 0.23), and the slow rate is the expensive run.
// Between St = 0.047 and 0.23 the constitutive model (docs/model.md §M13) predicts an exponent of 1.10: the Bagnold
// part of P_hard is about St times the viscous part.
TEST_CASE("viscous regime (phi = 0.50, St < 1): sigma_xy is linear in the shear rate", "[physics]") {
  const std::string fluid = "--set particles.count=1000 --set fluid.eta_hat=2.15e-3";
  const auto prep = test::work_dir("viscous-prep");
  const auto r = test::run_rheodem("run '" + test::scene_path("physics-test.toml") + "' " + fluid +
                                       " --set packing.phi=0.5 --set shear.gammadot_hat=5e-4 --set run.strain=2"
                                       " --set run.discard_strain=1 --set run.progress_seconds=0 --out '" +
                                       (prep / "out").string() + "'",
                                   prep);
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const std::string state = (prep / "out" / "final_state.csv").string();
  const std::string text = test::slurp(state);
  const double l = std::stod(text.substr(text.find("lx=") + 3));
  const double strain = std::stod(text.substr(text.find("strain=") + 7));
  std::ostringstream from;
  from.precision(17);
  from << fluid << " --set initial.file='" << state << "' --set box.lengths=[" << l << "," << l << "," << l
       << "] --set box.strain=" << strain << " --set run.strain=2 --set run.discard_strain=0.5";
  const Point slow = run_point("viscous-slow", from.str() + " --set shear.gammadot_hat=1e-4");
  const Point fast = run_point("viscous-fast", from.str() + " --set shear.gammadot_hat=5e-4");
  const double b = exponent(slow, fast, 1e-4, 5e-4);
  INFO("sigma_xy " << slow.sigma_xy << " -> " << fast.sigma_xy << ", exponent " << b << ", fluid share "
                   << slow.fluid_fraction << " / " << fast.fluid_fraction);
  CHECK(slow.sigma_xy > 0.0);
  CHECK(b == Approx(1.0).margin(0.15));
  CHECK(slow.fluid_fraction > 0.25);  // the fluid carries a large share of the stress (Fig. 3a, St < 1)
}

// η̂_f = 1e-6 (St = 500-2000): at St = 50 lubrication still damps the granular temperature enough to break
// Bagnold scaling (measured: σ_xy at γ̂̇ = 5e-4 is 7.1e-7 with η̂_f = 1e-5 against 1.29e-6 with 1e-6).
TEST_CASE("inertial regime (phi = 0.50, St = 500-2000): sigma_xy is quadratic in the shear rate (Bagnold)",
          "[physics]") {
  const std::string common =
      "--set particles.count=1000 --set packing.phi=0.5 --set fluid.eta_hat=1e-6 --set run.strain=4 "
      "--set run.discard_strain=1.5";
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

// At γ̂̇ = 0.3 (the soft end of the study, St = 140) the study measured μ ≈ 2.0 at every φ from 0.48 to 0.64
// (docs/validation.md). The cause, isolated here: the stress ratio is set by the normal lubrication of the pairs
// that overlap, whose gap the law clamps at h_inner d_ij (docs/model.md §M6), and not by friction. Measured at
// N = 1000, φ = 0.54, strain 3: μ = 1.20 at h_inner = 3e-3, 1.79 at 1e-3, 2.34 at 3e-4; 1.83 with μ_p = 0.
TEST_CASE("soft end (gammadot_hat = 0.3): mu is set by the lubrication clamp of overlapping pairs, not by friction",
          "[physics]") {
  const std::string common =
      "--set particles.count=1000 --set packing.phi=0.54 --set fluid.eta_hat=2.15e-3 --set shear.gammadot_hat=0.3 "
      "--set run.strain=3 --set run.discard_strain=1";
  const auto mu_of = [&](const std::string& name, const std::string& sets) {
    const auto dir = test::work_dir(name);
    const auto r = test::run_rheodem("run '" + test::scene_path("physics-test.toml") + "' " + common + " " + sets +
                                         " --out '" + (dir / "out").string() + "' --set run.progress_seconds=0",
                                     dir);
    INFO(r.out << r.err);
    REQUIRE(r.exit_code == 0);
    return test::json_number(test::slurp(dir / "out" / "summary.json"), "mu");
  };
  const double wide_clamp = mu_of("soft-clamp-3e-3", "--set fluid.h_inner=3e-3");
  const double narrow_clamp = mu_of("soft-clamp-3e-4", "--set fluid.h_inner=3e-4");
  const double frictional = mu_of("soft-friction", "--set contact.mu_p=1");
  const double frictionless = mu_of("soft-frictionless", "--set contact.mu_p=0");
  INFO("mu: h_inner 3e-3 " << wide_clamp << ", 3e-4 " << narrow_clamp << "; mu_p 1 " << frictional << ", 0 "
                           << frictionless);
  CHECK(narrow_clamp / wide_clamp > 1.5);
  CHECK(frictionless / frictional == Approx(1.0).margin(0.15));
}

// Set C″ of the study (St = 0.1 in the hard limit: η̂_f = 5e-4, γ̂̇ = 5e-5) jams at φ = 0.58, where the hard
// inertial flow (St = 10) still flows: the viscous φ_c lies about 0.01 below the inertial one (docs/validation.md,
// "The St = 0.1 branch near φ_c"). The cause, isolated here: the lubrication of the touching pairs, whose gap the
// law clamps at h_inner d_ij (docs/model.md §M6). At N = 2000 (docs/validation/checks/viscous-jam-cause.toml, two
// seeds, strain 10) the flow jams after a strain of about 3 (P̂ = 4.2e-3 and 4.7e-3, 4.4 contacts per sphere) and
// with h_inner = 1e-2 it flows throughout (P̂ = 5.3e-5 and 5.9e-5, 2.9 contacts), and jams at φ = 0.59 instead,
// where the inertial φ_c lies. At N = 500 (this case, strain 6,
// 2 discarded) the small box jams and unjams in bursts, but the clamp still decides: P̂ = 4.6e-3, 1.8e-3, 1.5e-3
// against 4.7e-4, 4.0e-4, 4.0e-4 with h_inner = 1e-2, and 4.24, 3.67, 3.49 against 3.02, 3.00, 2.98 contacts per
// sphere, for seeds 1, 2, 3.
TEST_CASE("viscous jamming (St = 0.1, phi = 0.58): the clamped lubrication of touching pairs jams the flow",
          "[physics]") {
  const std::string scene = std::string(RHEODEM_SOURCE_DIR) + "/docs/validation/checks/viscous-jam-cause.toml";
  const auto summary_of = [&](const std::string& name, const std::string& sets) {
    const auto dir = test::work_dir(name);
    const auto r = test::run_rheodem("run '" + scene + "' --set particles.count=500 --set run.strain=6 " + sets +
                                         " --out '" + (dir / "out").string() + "' --set run.progress_seconds=0",
                                     dir);
    INFO(r.out << r.err);
    REQUIRE(r.exit_code == 0);
    return test::slurp(dir / "out" / "summary.json");
  };
  const std::string clamped = summary_of("jam-clamp-1e-3", "");
  const std::string wide = summary_of("jam-clamp-1e-2", "--set fluid.h_inner=1e-2");
  const double p_clamped = test::json_number(clamped, "pressure"), p_wide = test::json_number(wide, "pressure");
  const double z_clamped = test::json_number(clamped, "contacts_per_particle");
  const double z_wide = test::json_number(wide, "contacts_per_particle");
  INFO("P: h_inner 1e-3 " << p_clamped << ", 1e-2 " << p_wide << "; contacts per sphere " << z_clamped << ", "
                          << z_wide);
  CHECK(p_clamped / p_wide > 3.0);
  CHECK(z_clamped - z_wide > 0.5);
}
