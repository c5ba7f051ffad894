// The energy balance of docs/model.md §M15 in closed-form cases: one lubricated pair, one sliding contact, an elastic
// collision, the surface_velocity = false form of F^{l,t}, and the lubrication damping bound of §M8.
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

#include "TestSupport.hpp"
#include "analysis/Rheology.hpp"
#include "core/PairForces.hpp"
#include "core/PairLaws.hpp"

using namespace rheodem;
using core::Vec3;
using std::numbers::pi;

namespace {

/// Two particles in a big box, forces and the sampling tally evaluated once by the pair driver.
struct Pair {
  test::BuiltStore built;
  std::vector<Vec3> history;
  core::SimulationParams params;
  core::PairTally tally;
  Pair(const core::ParticleState& a, const core::ParticleState& b, const core::SimulationParams& p)
      : built({a, b}, core::Box({30.0, 30.0, 30.0}, 0.0), p.lubrication.enabled() ? p.lubrication.h_outer : 0.0, 0.2),
        params(p) {}
  void evaluate() {
    auto& s = built.store;
    std::fill(s.force.begin(), s.force.end(), Vec3{});
    std::fill(s.torque.begin(), s.torque.end(), Vec3{});
    core::PairForceStats stats;
    tally = {};
    core::compute_pair_forces(core::kernel_variant(params, true), s, built.list, history, params, &tally, stats);
    built.exchange.halo().reverse(s);
  }
  /// The power of the pair's forces and torques on both particles, Σ F·v + τ·ω.
  double power() const {
    const auto& s = built.store;
    double p = 0.0;
    for (std::size_t i = 0; i < 2; ++i) p += core::dot(s.force[i], s.v[i]) + core::dot(s.torque[i], s.omega[i]);
    return p;
  }
};

core::SimulationParams lubricated(double eta, bool surface_velocity = true) {
  core::SimulationParams p;
  p.lubrication.eta = eta;
  p.lubrication.surface_velocity = surface_velocity;
  p.contact.mu_p = 0.0;
  p.dt = 0.01;
  return p;
}

}  // namespace

TEST_CASE("one lubricated pair: the tallied dissipation is c_n (v.n)^2 + c_t |v_s,t|^2 and equals minus its power",
          "[energy]") {
  // Unit spheres along x at gap h, approaching along x, sliding along y and spinning about z.
  const double h = 0.01, eta = 0.02, vn = -0.03, vt = 0.02, w = 0.05;
  Pair pair(test::particle(0, 1.0, {10.0, 10.0, 10.0}, {-vn, vt, 0.0}, {0.0, 0.0, w}),
            test::particle(1, 1.0, {9.0 - h, 10.0, 10.0}), lubricated(eta));
  pair.evaluate();
  const double d_ij = 0.5;
  const double c_n = 3.0 * pi * eta * d_ij * d_ij / (2.0 * h);
  const double c_t = 0.8 * pi * eta * d_ij * 1.25 * std::log(d_ij / h);
  // n = +x (from j to i); v_ij = (−vn, vt, 0); v_s = v_ij − (r_i ω_i) × n = v_ij − 0.5 w (e_z × e_x) = vt − w/2 along
  // y.
  const double vs = vt - 0.5 * w;
  const core::PairEnergy& e = pair.tally.energy;
  CHECK(e.lubrication_normal == Approx(c_n * vn * vn).epsilon(1e-12));
  CHECK(e.lubrication_tangential == Approx(c_t * vs * vs).epsilon(1e-12));
  CHECK(e.lubrication_normal + e.lubrication_tangential == Approx(-pair.power()).epsilon(1e-12));
  CHECK(e.sliding == 0.0);
  CHECK(e.elastic_normal == 0.0);
}

TEST_CASE("one sliding contact: dissipation mu_p F_n slip / dt, elastic energies 1/2 k_n delta^2 and 1/2 k_t u^2",
          "[energy]") {
  core::SimulationParams p;
  p.contact = {1.0, 2.0 / 7.0, 0.5};
  p.dt = 0.01;
  const double delta = 0.02, vt = 0.3;  // the history grows by vt dt a step and reaches the cap after ~12
  Pair pair(test::particle(0, 1.0, {10.0, 10.0, 10.0}, {0.0, vt, 0.0}), test::particle(1, 1.0, {9.0 + delta, 10, 10}),
            p);
  // Steps of sticking until the cap; after it each evaluation slides by vt dt.
  double capped = 0.0;
  for (int k = 0; k < 200 && pair.tally.energy.sliding == 0.0; ++k) {
    pair.evaluate();
    capped = k;
  }
  REQUIRE(capped > 1);  // it stuck first, then slid
  pair.evaluate();      // a full sliding step: the history starts at the cap
  const double fn = p.contact.kn * delta, cap = p.contact.mu_p * fn;
  const core::PairEnergy& e = pair.tally.energy;
  // The trial history is u_cap + vt dt along the slip, so the slip is vt dt and the dissipation rate cap × vt.
  CHECK(e.sliding == Approx(cap * vt).epsilon(1e-9));
  CHECK(e.elastic_normal == Approx(0.5 * p.contact.kn * delta * delta).epsilon(1e-12));
  CHECK(e.elastic_tangential == Approx(0.5 * cap * cap / p.contact.kt).epsilon(1e-12));
  // The dissipation is minus the power of the tangential force on the sliding surfaces, −F^t·v_s = cap vt.
  CHECK(e.sliding == Approx(-pair.power()).epsilon(1e-9));
}

TEST_CASE("surface_velocity = false: tangential lubrication cannot put energy into a pair", "[energy]") {
  // Spheres spinning in the same sense about z while sliding past each other: with the translational velocity and
  // the torques of the surface form, F^{l,t}·v_s = +c_t (0.01)(0.02) > 0 here.
  const double eta = 0.02, h = 0.01;
  for (const double w : {-0.03, 0.0, 0.03, 0.1}) {
    Pair pair(test::particle(0, 1.0, {10.0, 10.0, 10.0}, {0.0, 0.01, 0.0}, {0.0, 0.0, w}),
              test::particle(1, 1.0, {9.0 - h, 10.0, 10.0}, {}, {0.0, 0.0, w}), lubricated(eta, false));
    pair.evaluate();
    CAPTURE(w);
    CHECK(pair.power() < 0.0);
    CHECK(pair.tally.energy.lubrication_tangential == Approx(-pair.power()).epsilon(1e-12));
    // No torque: the force acts on the centres.
    CHECK(core::norm(pair.built.store.torque[0]) == 0.0);
  }
  // Random pairs and velocities: never positive.
  std::uint64_t state = 12345;
  auto uniform = [&state] {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return static_cast<double>(state >> 11) * 0x1.0p-53 * 2.0 - 1.0;
  };
  for (int trial = 0; trial < 200; ++trial) {
    const Vec3 raw{uniform(), uniform(), uniform()};
    const Vec3 dir = (1.0 / core::norm(raw)) * raw;
    Pair pair(
        test::particle(0, 1.0, Vec3{10, 10, 10} + (1.0 + 0.02 * (uniform() + 1.0) * 0.5) * dir,
                       {uniform(), uniform(), uniform()}, {uniform(), uniform(), uniform()}),
        test::particle(1, 1.0, {10, 10, 10}, {uniform(), uniform(), uniform()}, {uniform(), uniform(), uniform()}),
        lubricated(eta, false));
    pair.evaluate();
    CHECK(pair.power() <= 0.0);
  }
}

TEST_CASE("an elastic head-on collision keeps K + U_n in the samples and gives the velocities back", "[energy]") {
  // Dry, frictionless: the kinetic energy turns into ½ k_n δ² and back (velocity Verlet: to O(dt²)).
  const double u = 0.05;
  core::SimulationParams p;
  p.contact.mu_p = 0.0;
  p.dt = 0.005;
  p.sample_every = 1;
  comm::Communicator exchange(MPI_COMM_WORLD);
  core::Simulation sim(
      p, core::Box({10.0, 10.0, 10.0}, 0.0),
      {test::particle(0, 1.0, {4.45, 5, 5}, {u, 0, 0}), test::particle(1, 1.0, {5.55, 5, 5}, {-u, 0, 0})}, exchange);
  const double e0 = core::sphere_mass(1.0) * u * u;
  double worst = 0.0, elastic_peak = 0.0;
  for (int k = 0; k < 2000; ++k) {
    sim.step();
    const core::EnergySample& e = sim.samples().back().energy;
    worst = std::max(worst, std::abs(e.energy() - e0) / e0);
    elastic_peak = std::max(elastic_peak, e.elastic_normal);
    CHECK(e.dissipation() == 0.0);
    CHECK(e.power_in == 0.0);
  }
  CHECK(elastic_peak > 0.9 * e0);  // it did collide: nearly all of it was stored
  CHECK(worst < 1e-3);
  const auto& s = sim.store();
  CHECK(std::abs(s.v[0].x) == Approx(u).epsilon(1e-3));
  // No shear: no power in, the residual is undefined.
  CHECK(std::isnan(analysis::energy_balance(sim.samples()).residual));
}

TEST_CASE("lubrication damping bounds: a light sphere clamped between six heavy ones stops the run",
          "[energy][timestep]") {
  // Normal lubrication only, gaps below the inner cut-off. One equal pair: both bounds are c/m_red (the pair mode).
  const double eta = 2e-3;
  core::SimulationParams p = lubricated(eta);
  p.lubrication.tangential = false;
  const Vec3 o{5, 5, 5};
  {
    const double c = 1.5 * pi * eta * 0.5 / p.lubrication.h_inner, m_red = 0.5 * core::sphere_mass(1.0);
    p.dt = 1.5 * m_red / c;
    comm::Communicator exchange(MPI_COMM_WORLD);
    core::Simulation sim(
        p, core::Box({10.0, 10.0, 10.0}, 0.0),
        {test::particle(0, 1.0, o), test::particle(1, 1.0, o + Vec3{1.0 + 0.25 * p.lubrication.h_inner, 0, 0})},
        exchange);
    CHECK(sim.max_lubrication_damping_dt() == Approx(1.5).epsilon(1e-9));
    CHECK(sim.max_lubrication_damping_lower_dt() == Approx(1.5).epsilon(1e-9));
  }
  // A sphere of d = 0.5 and neighbours of d = 1 (d_ij = 1/3): its own mode has rate 2c/m_s with two neighbours
  // along an axis, against the pair mode's c (1/m_s + 1/m_b) = 1.125 c/m_s. At a step where the pair mode is
  // at λ dt = 1.5 the sphere's is at 2.67 > 2: the run stops, naming it.
  const double d_ij = 1.0 / 3.0, c = 1.5 * pi * eta * d_ij / p.lubrication.h_inner;
  const double m_s = core::sphere_mass(0.5), m_b = core::sphere_mass(1.0);
  p.dt = 1.5 / (c * (1.0 / m_s + 1.0 / m_b));
  const double reach = 0.75 + 0.5 * p.lubrication.h_inner * d_ij;
  std::vector<core::ParticleState> one_axis = {test::particle(0, 0.5, o),
                                               test::particle(1, 1.0, o + Vec3{reach, 0, 0})};
  {
    comm::Communicator exchange(MPI_COMM_WORLD);
    core::Simulation sim(p, core::Box({10.0, 10.0, 10.0}, 0.0), one_axis, exchange);
    CHECK(sim.max_lubrication_damping_lower_dt() == Approx(1.5).epsilon(1e-9));
    CHECK(sim.max_lubrication_damping_dt() == Approx(2.0 * 1.5 / 1.125).epsilon(1e-9));
  }
  std::vector<core::ParticleState> six = {test::particle(0, 0.5, o)};
  for (int axis = 0; axis < 3; ++axis) {
    for (const double sign : {1.0, -1.0}) {
      Vec3 e{};
      (axis == 0 ? e.x : axis == 1 ? e.y : e.z) = sign * reach;
      six.push_back(test::particle(static_cast<std::int64_t>(six.size()), 1.0, o + e));
    }
  }
  try {
    comm::Communicator exchange(MPI_COMM_WORLD);
    core::Simulation sim(p, core::Box({10.0, 10.0, 10.0}, 0.0), six, exchange);
    sim.step();  // the initial state's check fails at the first step, which keeps that state as the last good one
    FAIL("six clamped neighbours were accepted");
  } catch (const core::InstabilityError& e) {
    CHECK_THAT(e.what(), Catch::Contains("unstable at step 0: particle 0") && Catch::Contains("lower run.dt"));
    CHECK_THAT(e.what(), Catch::Contains("lambda dt = 2.66667"));
  }
}

TEST_CASE("the residual of a window: (<P_in> - <D> - dE/dt) / |<P_in>|", "[energy]") {
  // P_in = 1, D = 0.9 and E growing by 0.05 per unit time: ε = 0.05. A negative power in against the same
  // dissipation (a broken run) gives ε ≤ −1, not a flipped sign.
  std::vector<core::StressSample> window(11);
  for (std::size_t k = 0; k < window.size(); ++k) {
    window[k].time = 2.0 * static_cast<double>(k);
    window[k].energy.power_in = k % 2 ? 1.2 : 0.8;
    window[k].energy.dissipation_lubrication_normal = 0.5;
    window[k].energy.dissipation_sliding = 0.4;
    window[k].energy.kinetic_translational = 3.0 + 0.05 * window[k].time;
  }
  window.back().energy.power_in = 1.0;  // mean 1 over the 11 samples (5 × 1.2, 5 × 0.8, 1 × 1)
  const analysis::EnergyBalance b = analysis::energy_balance(window);
  CHECK(b.power_in == Approx(1.0));
  CHECK(b.dissipation == Approx(0.9));
  CHECK(b.energy_rate == Approx(0.05));
  CHECK(b.residual == Approx(0.05));
  CHECK(b.imbalance == Approx(0.05));  // over max(|P_in|, D, |dE/dt|) = P_in
  for (auto& s : window) s.energy.power_in = -0.1;
  CHECK(analysis::energy_balance(window).residual == Approx((-0.1 - 0.9 - 0.05) / 0.1));
  CHECK(analysis::energy_balance(window).imbalance == Approx((-0.1 - 0.9 - 0.05) / 0.9));  // over D
  CHECK(std::isnan(analysis::energy_balance(std::span<const core::StressSample>()).residual));
}
