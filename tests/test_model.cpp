// The constitutive model (docs/model.md CM1-CM7) against values computed by hand at one state point of each regime,
// the limits of the blending (Eq. 8), the regime thresholds, validation, and the parameter files.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include "analysis/ConstitutiveModel.hpp"
#include "analysis/Regime.hpp"
#include "io/ModelParamsFile.hpp"
#include "io/Scene.hpp"

using namespace rheodem;
using analysis::ModelParams;
using analysis::predict;

namespace {
constexpr double kRel = 1e-4;  // hand values below are given to 5-6 significant figures

std::string write_temp(const std::string& name, const std::string& text) {
  const auto path = std::filesystem::temp_directory_path() / ("rheodem_test_model_" + name);
  std::ofstream(path) << text;
  return path.string();
}
}  // namespace

TEST_CASE("model, viscous: the default scene phi = 0.50, gammadot = 5e-4, eta = 2.15e-3", "[model]") {
  // |φ−φ_c| = 0.085, |φ−φ_c|² = 0.007225, St = 5e-4/2.15e-3 = 0.23256.
  // P_hard contact = 0.021 · (5e-4)² / 0.007225 = 5.25e-9 / 0.007225 = 7.26644e-7
  // P_hard fluid   = 0.02 · 2.15e-3 · 5e-4 / 0.007225 = 2.15e-8 / 0.007225 = 2.97578e-6     -> P_hard = 3.70242e-6
  // P_soft = 0.099 · √5e-4 + 0.55 · 2.15e-3 · 5e-4 = 2.21371e-3 + 5.9125e-7 = 2.21430e-3
  // P = (1/3.70242e-6 + 1/2.21430e-3)⁻¹ = 3.69624e-6
  // I_V = 2.15e-3 · 5e-4 / 3.69624e-6 = 1.075e-6 / 3.69624e-6 = 0.290836
  // I_I = 5e-4 / √3.69624e-6 = 5e-4 / 1.92256e-3 = 0.260070, I_I² = 0.0676363
  // K = 0.290836 + 0.3 · 0.0676363 = 0.311127;  μ = 0.38 + 1.2 · 0.557787 + 0.5 · 0.311127 = 1.20491
  // σ = 1.20491 · 3.69624e-6 = 4.45363e-6;  η_s = 4.45363e-6 / 1.075e-6 = 4.14291
  const auto m = predict({0.50, 5e-4, 2.15e-3});
  CHECK(m.st == Approx(0.232558).epsilon(kRel));
  CHECK(m.pressure.hard_contact == Approx(7.26644e-7).epsilon(kRel));
  CHECK(m.pressure.hard_fluid == Approx(2.97578e-6).epsilon(kRel));
  CHECK(m.pressure.soft() == Approx(2.21430e-3).epsilon(kRel));
  CHECK(m.pressure.quasistatic == 0.0);
  CHECK(m.pressure.total == Approx(3.69624e-6).epsilon(kRel));
  CHECK(m.i_v == Approx(0.290836).epsilon(kRel));
  CHECK(m.i_i == Approx(0.260070).epsilon(kRel));
  CHECK(m.k == Approx(0.311127).epsilon(kRel));
  CHECK(m.mu == Approx(1.20491).epsilon(kRel));
  CHECK(m.sigma_xy == Approx(4.45363e-6).epsilon(kRel));
  CHECK(m.eta_s == Approx(4.14291).epsilon(kRel));
  CHECK(m.regime.name == "viscous");
  // CM6: u_hard = (P_soft/(P_hard + P_soft))² = (2.21430e-3/2.21800e-3)² = 0.996664, u_soft = (3.70242e-6/
  // 2.21800e-3)² = 2.78643e-6; P_fluid = 0.996664 · 2.97578e-6 + 2.78643e-6 · 5.9125e-7 = 2.96585e-6
  CHECK(m.pressure.fluid == Approx(2.96585e-6).epsilon(kRel));
  CHECK(m.pressure.contact() == Approx(0.996664 * 7.26644e-7 + 2.78643e-6 * 2.21371e-3).epsilon(kRel));
}

TEST_CASE("model, inertial: phi = 0.50, gammadot = 1e-3, eta = 1e-5 (St = 100)", "[model]") {
  // P_hard contact = 0.021 · 1e-6 / 0.007225 = 2.90657e-6; fluid = 0.02 · 1e-5 · 1e-3 / 0.007225 = 2.76817e-8
  // P_soft = 0.099 · √1e-3 + 0.55 · 1e-8 = 3.13065e-3 + 5.5e-9 = 3.13066e-3
  // P = (1/2.93425e-6 + 1/3.13066e-3)⁻¹ = 2.93151e-6
  // I_V = 1e-8 / 2.93151e-6 = 3.41121e-3; I_I² = 1e-6 / 2.93151e-6 = 0.341121; K = 3.41121e-3 + 0.102336 = 0.105748
  // μ = 0.38 + 1.2 · 0.325189 + 0.5 · 0.105748 = 0.823100; η_s = 0.8231 · 2.93151e-6 / 1e-8 = 241.292
  const auto m = predict({0.50, 1e-3, 1e-5});
  CHECK(m.pressure.hard_contact == Approx(2.90657e-6).epsilon(kRel));
  CHECK(m.pressure.hard_fluid == Approx(2.76817e-8).epsilon(kRel));
  CHECK(m.pressure.total == Approx(2.93151e-6).epsilon(kRel));
  CHECK(m.k == Approx(0.105748).epsilon(kRel));
  CHECK(m.mu == Approx(0.823100).epsilon(kRel));
  CHECK(m.eta_s == Approx(241.292).epsilon(kRel));
  CHECK(m.regime.name == "inertial");
}

TEST_CASE("model, quasistatic: phi = 0.62, gammadot = 1e-5, eta = 2.15e-3", "[model]") {
  // |φ−φ_c| = 0.035; P_QS = 0.25 · 0.035^(2/3) = 0.25 · 0.106999 = 0.0267497
  // P_soft = 0.099 · √1e-5 + 0.55 · 2.15e-3 · 1e-5 = 3.13065e-4 + 1.1825e-8; P = 0.0267497 + 3.13077e-4 = 0.0270628
  // I_V = 2.15e-8 / 0.0270628 = 7.94449e-7; I_I² = 1e-10 / 0.0270628 = 3.69511e-9; K = 7.95558e-7
  // μ = 0.38 + 1.2 · 8.91941e-4 + 0.5 · 7.95558e-7 = 0.381071; σ = 0.381071 · 0.0270628 = 0.0103128
  const auto m = predict({0.62, 1e-5, 2.15e-3});
  CHECK(m.pressure.hard() == 0.0);
  CHECK(m.pressure.quasistatic == Approx(0.0267497).epsilon(kRel));
  CHECK(m.pressure.total == Approx(0.0270628).epsilon(kRel));
  CHECK(m.k == Approx(7.95558e-7).epsilon(kRel));
  CHECK(m.mu == Approx(0.381071).epsilon(kRel));
  CHECK(m.sigma_xy == Approx(0.0103128).epsilon(kRel));
  CHECK(m.pressure.fluid == Approx(1.1825e-8).epsilon(kRel));  // CM6 above φ_c: the soft fluid term alone
  CHECK(m.regime.name == "quasistatic");
}

TEST_CASE("model, intermediate and soft viscous: phi = 0.62, gammadot = 0.3, eta = 5e-5 and 1e-2", "[model]") {
  // P_soft contact = 0.099 · √0.3 = 0.0542245 > P_QS = 0.0267497: the soft branch dominates the sum.
  // eta = 5e-5: P_soft fluid = 0.55 · 5e-5 · 0.3 = 8.25e-6; P = 0.0267497 + 0.0542245 + 8.25e-6 = 0.0809825
  //   I_V = 1.5e-5/0.0809825 = 1.85225e-4; I_I² = 0.09/0.0809825 = 1.11135; K = 1.85225e-4 + 0.333405 = 0.333591
  //   μ = 0.38 + 1.2 · 0.577573 + 0.5 · 0.333591 = 1.23988; η̂_f = 5e-5 < η̂_fc = 1e-4: intermediate
  const auto a = predict({0.62, 0.3, 5e-5});
  CHECK(a.pressure.total == Approx(0.0809825).epsilon(kRel));
  CHECK(a.k == Approx(0.333591).epsilon(kRel));
  CHECK(a.mu == Approx(1.23988).epsilon(kRel));
  CHECK(a.regime.name == "intermediate");
  // eta = 1e-2: P_soft fluid = 0.55 · 1e-2 · 0.3 = 1.65e-3; P = 0.0826242; I_V = 3e-3/0.0826242 = 0.0363090
  //   I_I² = 0.09/0.0826242 = 1.08927; K = 0.0363090 + 0.326781 = 0.363090; μ = 0.38 + 1.2 · 0.602569 + 0.181545
  //   = 1.28463; η_s = 1.28463 · 0.0826242 / 3e-3 = 35.3805; η̂_f = 1e-2 >= 1e-4: soft viscous
  const auto b = predict({0.62, 0.3, 1e-2});
  CHECK(b.pressure.total == Approx(0.0826242).epsilon(kRel));
  CHECK(b.i_v == Approx(0.0363090).epsilon(kRel));
  CHECK(b.mu == Approx(1.28463).epsilon(kRel));
  CHECK(b.eta_s == Approx(35.3805).epsilon(kRel));
  CHECK(b.regime.name == "soft viscous");
}

TEST_CASE("model, soft branch below phi_c: phi = 0.50, gammadot = 0.5, eta = 1e-3", "[model]") {
  // P_hard = 0.021 · 0.25/0.007225 + 0.02 · 1e-3 · 0.5/0.007225 = 0.726644 + 1.38408e-3 = 0.728028
  // P_soft = 0.099 · √0.5 + 0.55 · 5e-4 = 0.0700036 + 2.75e-4 = 0.0702786 < P_hard: the soft branch sets P
  // P = (1/0.728028 + 1/0.0702786)⁻¹ = 0.0640916; μ(K = 1.17800) = 0.38 + 1.2 · 1.08536 + 0.589 = 2.27143
  const auto m = predict({0.50, 0.5, 1e-3});
  CHECK(m.pressure.total == Approx(0.0640916).epsilon(kRel));
  CHECK(m.k == Approx(1.17800).epsilon(kRel));
  CHECK(m.mu == Approx(2.27143).epsilon(kRel));
  CHECK(m.regime.name == "soft viscous");
  // CM6: u_hard = (0.0702786/0.798306)² = 7.75009e-3, u_soft = (0.728028/0.798306)² = 0.831681;
  // P_fluid = 7.75009e-3 · 1.38408e-3 + 0.831681 · 2.75e-4 = 2.39439e-4
  CHECK(m.pressure.fluid == Approx(2.39439e-4).epsilon(kRel));
}

TEST_CASE("model: the blending limits of Eq. 8", "[model]") {
  const ModelParams params;
  auto pressure = [&](double phi, double rate, double eta) {
    return analysis::model_pressure({phi, rate, eta}, params);
  };
  // Below φ_c the harmonic blend is below both branches and tends to the smaller one.
  for (const double rate : {1e-7, 1e-4, 1e-2, 0.5, 10.0}) {
    const auto p = pressure(0.52, rate, 2.15e-3);
    CHECK(p.total <= std::min(p.hard(), p.soft()));
    CHECK(p.total >= 0.5 * std::min(p.hard(), p.soft()));  // (1/a + 1/b)⁻¹ ≥ min(a, b)/2
  }
  // P_hard/P_soft ∝ γ̂̇^½ at small rates: at 1e-14, 1.0e-13/9.9e-9 = 1e-5.
  CHECK(pressure(0.52, 1e-14, 2.15e-3).total / pressure(0.52, 1e-14, 2.15e-3).hard() == Approx(1.0).margin(1e-4));
  CHECK(pressure(0.52, 1e2, 2.15e-3).total / pressure(0.52, 1e2, 2.15e-3).soft() == Approx(1.0).margin(1e-3));
  // Above φ_c the sum tends to P_QS at small rates (rate independent) and to P_soft at large ones.
  const auto slow = pressure(0.64, 1e-10, 2.15e-3);
  CHECK(slow.total / slow.quasistatic == Approx(1.0).margin(1e-4));
  CHECK(pressure(0.64, 1e-10, 2.15e-3).total == Approx(pressure(0.64, 1e-11, 2.15e-3).total).epsilon(1e-4));
  const auto fast = pressure(0.64, 1e6, 2.15e-3);
  CHECK(fast.total / fast.soft() == Approx(1.0).margin(1e-2));
  // At φ_c both sides meet: P_hard diverges below, P_QS vanishes above, and P_soft remains on both.
  for (const double rate : {1e-5, 1e-3, 0.1}) {
    const double below = pressure(params.phi_c - 1e-7, rate, 2.15e-3).total;
    const double above = pressure(params.phi_c + 1e-7, rate, 2.15e-3).total;
    const double at = pressure(params.phi_c, rate, 2.15e-3).total;
    CHECK(at == Approx(pressure(params.phi_c, rate, 2.15e-3).soft()));
    CHECK(below == Approx(at).epsilon(1e-3));
    CHECK(above == Approx(at).epsilon(0.02));  // P_QS = 0.25 · (1e-7)^(2/3) = 5.4e-6, a little of P_soft
  }
  // Dry: no fluid terms, I_V = 0, η_s and St infinite.
  const auto dry = predict({0.55, 1e-3, 0.0});
  CHECK(dry.pressure.fluid == 0.0);
  CHECK(dry.i_v == 0.0);
  CHECK(std::isinf(dry.eta_s));
  CHECK(std::isinf(dry.st));
  CHECK(dry.regime.name == "inertial");
}

TEST_CASE("model: mu(K) and K", "[model]") {
  const ModelParams params;
  CHECK(analysis::stress_ratio(0.0, params) == 0.38);
  CHECK(analysis::stress_ratio(1.0, params) == Approx(0.38 + 1.2 + 0.5));  // 2.08
  CHECK(analysis::stress_ratio(0.25, params) == Approx(0.38 + 0.6 + 0.125));
  CHECK(analysis::combined_number(0.1, 0.2, params) == Approx(0.1 + 0.3 * 0.04));  // 0.112
  ModelParams p2;
  p2.mu_1 = 0.3;
  p2.mu_a = 1.0;
  p2.mu_b = 0.0;
  p2.alpha_k = 0.635;
  CHECK(analysis::stress_ratio(0.04, p2) == Approx(0.5));  // 0.3 + 1.0 · 0.2
  CHECK(analysis::combined_number(0.0, 1.0, p2) == Approx(0.635));
}

TEST_CASE("model: regime thresholds (dominant pressure term, St* = alpha_f_hard / alpha_c_hard)", "[model]") {
  // On the hard branch fluid > contact ⇔ 0.02 η̂ γ̂̇ > 0.021 γ̂̇² ⇔ St < 0.02/0.021 = 0.952381 (β equal).
  const double eta = 1e-3;
  CHECK(analysis::classify_regime(0.50, 0.95 * eta, eta).name == "viscous");
  CHECK(analysis::classify_regime(0.50, 0.955 * eta, eta).name == "inertial");
  // The parameters move the thresholds: with φ_c = 0.55, φ = 0.56 is above jamming (quasistatic at low rate).
  ModelParams params;
  CHECK(analysis::classify_regime(0.56, 1e-6, eta, params).name == "viscous");
  params.phi_c = 0.55;
  CHECK(analysis::classify_regime(0.56, 1e-6, eta, params).name == "quasistatic");
  params.eta_hat_fc = 1e-2;
  CHECK(analysis::classify_regime(0.62, 0.3, 5e-3, params).name == "intermediate");
  const auto r = analysis::classify_regime(0.62, 0.3, 5e-3);
  CHECK(r.name == "soft viscous");
  CHECK(r.rule.find("eta_hat_fc") != std::string::npos);
}

TEST_CASE("model: changing a parameter changes the prediction as its equation says", "[model]") {
  ModelParams params;
  params.alpha_f_hard = 0.04;  // doubling the viscous term doubles P_hard fluid exactly
  const auto a = predict({0.50, 5e-4, 2.15e-3});
  const auto b = predict({0.50, 5e-4, 2.15e-3}, params);
  CHECK(b.pressure.hard_fluid == Approx(2.0 * a.pressure.hard_fluid));
  CHECK(b.pressure.hard_contact == a.pressure.hard_contact);
  params = ModelParams{};
  params.beta_qs = 1.0;  // P_QS = 0.25 · 0.035 = 8.75e-3
  CHECK(analysis::model_pressure({0.62, 1e-5, 2.15e-3}, params).quasistatic == Approx(8.75e-3));
}

TEST_CASE("model: bad state points and parameters are rejected with their name", "[model]") {
  CHECK_THROWS_WITH(predict({0.0, 1e-3, 1e-3}), Catch::Contains("phi"));
  CHECK_THROWS_WITH(predict({1.2, 1e-3, 1e-3}), Catch::Contains("phi"));
  CHECK_THROWS_WITH(predict({0.5, -1e-3, 1e-3}), Catch::Contains("gammadot_hat"));
  CHECK_THROWS_WITH(predict({0.5, 0.0, 1e-3}), Catch::Contains("gammadot_hat"));
  CHECK_THROWS_WITH(predict({0.5, 1e-3, -1e-3}), Catch::Contains("eta_hat"));
  CHECK_THROWS_WITH(predict({0.5, std::numeric_limits<double>::quiet_NaN(), 1e-3}), Catch::Contains("gammadot_hat"));
  ModelParams params;
  params.alpha_qs = -0.1;
  CHECK_THROWS_WITH(predict({0.5, 1e-3, 1e-3}, params), Catch::Contains("alpha_qs"));
  params = ModelParams{};
  params.phi_c = 1.5;
  CHECK_THROWS_WITH(analysis::validate(params), Catch::Contains("phi_c"));
}

TEST_CASE("model parameter files: JSON (as fit_model.py writes) and TOML", "[model]") {
  const std::string json = write_temp("fit.json", R"({"source": "x.csv", "parameters": {"phi_c": 0.58,
      "alpha_f_hard": {"value": 0.05, "stderr": 0.01}, "beta_qs": 0.7}, "other": [1, 2, {"a": null}]})");
  const auto p = io::read_model_params(json);
  CHECK(p.phi_c == 0.58);
  CHECK(p.alpha_f_hard == 0.05);
  CHECK(p.beta_qs == 0.7);
  CHECK(p.alpha_c_hard == ModelParams{}.alpha_c_hard);  // not in the file: the base value
  const std::string toml = write_temp("params.toml", "[parameters]\nphi_c = 0.59\nalpha_qs = 1\nmu-b = 0.4\n");
  const auto q = io::read_model_params(toml);
  CHECK(q.phi_c == 0.59);
  CHECK(q.alpha_qs == 1.0);
  CHECK(q.mu_b == 0.4);
  CHECK_THROWS_AS(io::read_model_params(write_temp("bad1.json", R"({"parameters": {"phi_cc": 0.5}})")), io::SceneError);
  CHECK_THROWS_WITH(io::read_model_params(write_temp("bad2.json", R"({"parameters": {"phi_c": "a"}})")),
                    Catch::Contains("parameters.phi_c"));
  CHECK_THROWS_WITH(io::read_model_params(write_temp("bad3.json", "{\"parameters\": {\"phi_c\": 0.5,}}")),
                    Catch::Contains("line 1"));
  CHECK_THROWS_WITH(io::read_model_params(write_temp("bad4.toml", "phi_c = 0.5\n")), Catch::Contains("[parameters]"));
  CHECK_THROWS_WITH(io::read_model_params("/nonexistent/model_fit.json"), Catch::Contains("cannot read"));
}

TEST_CASE("Model parameter JSON: Python's NaN tokens, escapes, errors naming the file, line and column", "[model]") {
  // Python's json.dump writes NaN and Infinity (allow_nan): read where they are not parameters, refused where they are.
  const std::string python = write_temp("python.json",
                                        "{\"parameters\": {\"phi_c\": 0.57, \"mu_b\": {\"value\": 0.3,"
                                        " \"stderr\": NaN}},\n \"chi2\": [Infinity, -Infinity],"
                                        " \"note\": \"NaN \\\"Infinity\\\" \\u00e9\"}");
  const auto p = io::read_model_params(python);
  CHECK(p.phi_c == 0.57);
  CHECK(p.mu_b == 0.3);
  const std::string nan = write_temp("nan.json", "{\"parameters\": {\"phi_c\": NaN}}");
  CHECK_THROWS_WITH(io::read_model_params(nan), Catch::Contains(nan) && Catch::Contains("parameters.phi_c") &&
                                                    Catch::Contains("not a finite number"));
  const std::string huge = write_temp("huge.json", "{\"parameters\": {\"phi_c\": 1e999}}");
  CHECK_THROWS_WITH(io::read_model_params(huge),
                    Catch::Contains(huge + ": not valid JSON") && Catch::Contains("1e999"));
  const std::string no_value = write_temp("novalue.json", "{\"parameters\": {\"phi_c\": {\"stderr\": 0.1}}}");
  CHECK_THROWS_WITH(io::read_model_params(no_value), Catch::Contains("parameters.phi_c"));
  const std::string bad_number = write_temp("badnumber.json", "{\n  \"parameters\": {\"phi_c\": 01x}\n}");
  CHECK_THROWS_WITH(io::read_model_params(bad_number), Catch::Contains(bad_number + ": not valid JSON") &&
                                                           Catch::Contains("line 2") &&
                                                           !Catch::Contains("json.exception"));
  CHECK_THROWS_WITH(io::read_model_params(write_temp("open.json", "{\"parameters\": [1, 2")),
                    Catch::Contains("not valid JSON") && Catch::Contains("line 1"));
  CHECK_THROWS_WITH(io::read_model_params(write_temp("trailing.json", "{\"parameters\": {}} x")),
                    Catch::Contains("not valid JSON"));
  CHECK_THROWS_WITH(io::read_model_params(write_temp("array.json", "{\"parameters\": [0.5]}")),
                    Catch::Contains("no \"parameters\" object"));
}
