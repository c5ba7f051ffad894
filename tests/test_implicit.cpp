// Implicit lubrication (core/ImplicitLubrication.hpp, docs/model.md §M16) against hand-computed cases.
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

#include "TestSupport.hpp"
#include "core/ImplicitLubrication.hpp"
#include "core/Packing.hpp"
#include "core/PairLaws.hpp"
#include "core/Random.hpp"

using namespace rheodem;
using core::Vec3;

namespace {

struct Kicked {
  Vec3 v[2], w[2];
};

/// One solve of M16.1 for two spheres, and the velocities the kick then gives: U⁻ + h M⁻¹ F. With `last_kick`,
/// the solve starts from U⁻ + h M⁻¹ (that force and torque per sphere id) (Eq. M16.1a).
Kicked solve_pair(const core::SimulationParams& p, double gap, const Vec3 v[2], const Vec3 w[2], double h,
                  core::ImplicitLubricationStats* stats = nullptr, const Kicked* last_kick = nullptr) {
  const core::Box box({10, 10, 10}, 0.0);
  test::BuiltStore b(
      {test::particle(0, 1.0, {5, 5, 5}, v[0], w[0]), test::particle(1, 1.0, {6 + gap, 5.02, 5}, v[1], w[1])}, box,
      p.lubrication.h_outer, 0.1);
  core::ImplicitLubrication solver;
  const core::Communication comm = b.exchange;
  if (last_kick) {
    for (std::size_t k = 0; k < 2; ++k) {
      b.store.force[k] = last_kick->v[b.store.id[k]];
      b.store.torque[k] = last_kick->w[b.store.id[k]];
    }
    solver.keep_last_kick(b.store, true);
    for (std::size_t k = 0; k < 2; ++k) b.store.force[k] = b.store.torque[k] = Vec3{};  // no contact force
  }
  solver.solve(b.store, b.list, box, p, comm.halo, comm.reductions, {}, h, nullptr);
  if (stats) *stats = solver.stats();
  Kicked out;
  for (std::size_t i = 0; i < 2; ++i) {
    const std::size_t k = b.store.id[0] == static_cast<std::int64_t>(i) ? 0 : 1;
    out.v[i] = b.store.v[k] + (h * b.store.inv_mass[k]) * b.store.force[k];
    out.w[i] = b.store.omega[k] + (h * b.store.inv_inertia[k]) * b.store.torque[k];
  }
  return out;
}

}  // namespace

TEST_CASE("implicit lubrication, one pair: the exact backward-Euler solution where explicit Euler diverges",
          "[implicit]") {
  // Normal lubrication only: the relative normal velocity w = (v_0 − v_1)·n obeys m_red ẇ = −c w, so backward Euler
  // gives w⁺ = w⁻ / (1 + h c / m_red); the tangential relative velocity and the centre-of-mass velocity keep theirs.
  core::SimulationParams p;
  p.lubrication.eta = 0.25;
  p.lubrication.tangential = false;
  p.lubrication.implicit = true;
  p.lubrication.implicit_tolerance = 1e-12;
  const double gap = 0.002;  // above the clamp h_in d_ij = 5e-4
  const Vec3 r = {-(1.0 + gap), -0.02, 0.0};
  const double dist = core::norm(r);
  const Vec3 n = (1.0 / dist) * r;
  const double h_gap = dist - 1.0, d_ij = 0.5;
  const double c = 1.5 * std::numbers::pi * p.lubrication.eta * d_ij * d_ij / h_gap;
  const double m = core::sphere_mass(1.0), m_red = 0.5 * m;
  const double h = 0.1;
  REQUIRE(h * c / m_red > 40.0);  // explicit Euler would multiply w by 1 − h c/m_red < −39
  const Vec3 v[2] = {{0.3, 0.1, 0.0}, {-0.2, 0.0, 0.05}}, w[2] = {};
  core::ImplicitLubricationStats stats;
  const Kicked k = solve_pair(p, gap, v, w, h, &stats);
  const Vec3 rel0 = v[0] - v[1], rel = k.v[0] - k.v[1];
  const double wn0 = core::dot(rel0, n);
  CHECK(core::dot(rel, n) == Approx(wn0 / (1.0 + h * c / m_red)).epsilon(1e-9));
  const Vec3 t0 = rel0 - core::dot(rel0, n) * n, t1 = rel - core::dot(rel, n) * n;
  CHECK(core::norm(t1 - t0) < 1e-12);
  const Vec3 p0 = m * (v[0] + v[1]), p1 = m * (k.v[0] + k.v[1]);
  CHECK(core::norm(p1 - p0) < 1e-15);  // momentum to round-off
  const double e0 = 0.5 * m * (core::norm2(v[0]) + core::norm2(v[1]));
  const double e1 = 0.5 * m * (core::norm2(k.v[0]) + core::norm2(k.v[1]));
  CHECK(e1 < e0);
  CHECK(stats.solves == 1);
  CHECK(stats.unconverged == 0);
  INFO("sweeps " << stats.max_sweeps << ", condition bound " << stats.max_condition);
  CHECK(stats.max_condition >= 1.0 + h * c / m);  // the bound covers the pair's stiff mode
}

TEST_CASE(
    "implicit lubrication with the surface-velocity tangential law: the backward-Euler equations hold, "
    "momentum is conserved and energy decreases",
    "[implicit]") {
  core::SimulationParams p;
  p.lubrication.eta = 0.5;
  p.lubrication.implicit = true;
  p.lubrication.implicit_tolerance = 1e-12;
  const double gap = 0.0002;  // below the clamp: h_eff = h_in d_ij
  const double h = 0.05;
  const Vec3 v[2] = {{0.3, 0.1, -0.2}, {-0.2, 0.0, 0.05}}, w[2] = {{0.0, 0.4, 1.0}, {-0.3, 0.0, 0.2}};
  const Kicked k = solve_pair(p, gap, v, w, h);
  // M(U⁺ − U⁻) = h F_L(U⁺), with F_L from the explicit pair law (core/PairLaws.hpp) at U⁺.
  const Vec3 r_ij = Vec3{5, 5, 5} - Vec3{6 + gap, 5.02, 5};
  const core::PairGeometry g = core::make_geometry(r_ij, 0.5, 0.5);
  const Vec3 v_ij = k.v[0] - k.v[1];
  const core::LubricationForce l =
      core::lubrication_force<true>(g, v_ij, core::surface_velocity(g, v_ij, k.w[0], k.w[1]), p.lubrication);
  const Vec3 f = l.normal + l.tangential, arm = core::cross(-g.n, l.tangential);
  const double m = core::sphere_mass(1.0), inertia = core::sphere_inertia(1.0);
  const double scale = core::norm(v[0] - v[1]) * m;
  CHECK(core::norm(m * (k.v[0] - v[0]) - h * f) < 1e-9 * scale);
  CHECK(core::norm(m * (k.v[1] - v[1]) + h * f) < 1e-9 * scale);
  CHECK(core::norm(inertia * (k.w[0] - w[0]) - h * 0.5 * arm) < 1e-9 * scale);
  CHECK(core::norm(inertia * (k.w[1] - w[1]) - h * 0.5 * arm) < 1e-9 * scale);
  CHECK(core::norm(m * (k.v[0] + k.v[1]) - m * (v[0] + v[1])) < 1e-15);
  auto energy = [&](const Vec3* vv, const Vec3* ww) {
    return 0.5 * m * (core::norm2(vv[0]) + core::norm2(vv[1])) +
           0.5 * inertia * (core::norm2(ww[0]) + core::norm2(ww[1]));
  };
  CHECK(energy(k.v, k.w) < energy(v, w));
}

TEST_CASE("implicit lubrication started from the last kick: the same solution, in one sweep when the kick repeats",
          "[implicit]") {
  // The start x₀ = U⁻ + h M⁻¹ F^n (Eq. M16.1a) changes where the iteration begins, never what it converges to.
  core::SimulationParams converged;
  converged.lubrication.eta = 0.5;
  converged.lubrication.implicit = true;
  converged.lubrication.implicit_tolerance = 1e-13;
  core::SimulationParams p = converged;
  p.lubrication.implicit_tolerance = 1e-6;
  const double gap = 0.001, h = 0.05;
  const Vec3 v[2] = {{0.3, 0.1, -0.2}, {-0.2, 0.0, 0.05}}, w[2] = {{0.0, 0.4, 1.0}, {-0.3, 0.0, 0.2}};
  const Kicked k = solve_pair(converged, gap, v, w, h);
  // The force and torque whose kick gives the solution: F = M (U* − U⁻) / h; and one pointing the wrong way.
  const double m = core::sphere_mass(1.0), inertia = core::sphere_inertia(1.0);
  Kicked exact, reversed;
  for (std::size_t i = 0; i < 2; ++i) {
    exact.v[i] = (m / h) * (k.v[i] - v[i]);
    exact.w[i] = (inertia / h) * (k.w[i] - w[i]);
    reversed.v[i] = -3.0 * exact.v[i];
    reversed.w[i] = -3.0 * exact.w[i];
  }
  core::ImplicitLubricationStats cold, warm, wrong;
  const Kicked from_rest = solve_pair(p, gap, v, w, h, &cold);
  const Kicked from_exact = solve_pair(p, gap, v, w, h, &warm, &exact);
  const Kicked from_wrong = solve_pair(p, gap, v, w, h, &wrong, &reversed);
  INFO("sweeps from U⁻ " << cold.max_sweeps << ", from the exact kick " << warm.max_sweeps << ", from a wrong one "
                         << wrong.max_sweeps);
  CHECK(cold.max_sweeps > 3);
  CHECK(warm.max_sweeps == 1);  // the first residual already passes the stop test
  CHECK(wrong.unconverged == 0);
  const double scale = core::norm(k.v[0] - v[0]);  // the velocity change of the step
  for (const Kicked* other : {&from_rest, &from_exact, &from_wrong}) {
    for (std::size_t i = 0; i < 2; ++i) {
      CHECK(core::norm(other->v[i] - k.v[i]) < 1e-5 * scale);
      CHECK(core::norm(other->w[i] - k.w[i]) < 1e-5 * scale);
    }
  }
}

TEST_CASE("implicit lubrication: a suspension at eta_hat = 1 runs stably at the contact step, conserving momentum",
          "[implicit]") {
  // Unsheared (a Lees–Edwards wrap changes the momentum by m γ̇ L_y), random velocities that the fluid damps.
  core::SimulationParams p;
  p.lubrication.eta = 1.0;
  p.lubrication.implicit = true;
  p.dt = 0.07;  // the contact step; the explicit lubrication limit would be 0.2 · 2 m_red / c ≈ 1.1e-4
  p.skin = 0.1;
  core::PackingSpec spec;
  spec.count = 200;
  spec.phi = 0.5;
  spec.seed = 3;
  const auto packing = core::generate_packing(spec);
  const core::Box box(packing.lengths, 0.0, 0.0);
  core::Random rng(5);
  std::vector<core::ParticleState> ps;
  for (std::size_t i = 0; i < spec.count; ++i)
    ps.push_back(test::particle(static_cast<std::int64_t>(i), packing.diameters[i], packing.positions[i],
                                0.01 * Vec3{rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)},
                                0.02 * Vec3{rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)}));
  comm::Communicator exchange(MPI_COMM_WORLD);
  core::Simulation sim(p, box, ps, exchange);
  auto kinetic = [&]() {
    double e = 0.0;
    for (const auto& q : sim.owned_state())
      e += 0.5 * core::sphere_mass(q.diameter) * core::norm2(q.velocity) +
           0.5 * core::sphere_inertia(q.diameter) * core::norm2(q.omega);
    return e;
  };
  const Vec3 p0 = sim.owned_momentum();
  const double e0 = kinetic();
  for (int s = 0; s < 300; ++s) sim.step();
  CHECK(core::norm(sim.owned_momentum() - p0) < 1e-13);
  CHECK(kinetic() < 0.5 * e0);  // damped, not blown up
  CHECK(sim.implicit_lubrication_stats().unconverged == 0);
  CHECK(sim.implicit_lubrication_stats().solves == 301);
  CHECK(sim.max_lubrication_damping_lower_dt() == 0.0);  // the explicit damping check does not apply
}
