// Two-body force laws (Eq. 1, Eq. 2 as in docs/model.md §M5, §M6) against values derived by hand, and through the pair
// driver.
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

#include "TestSupport.hpp"
#include "core/PairForces.hpp"
#include "core/PairLaws.hpp"

using namespace rheodem;
using core::Vec3;
using std::numbers::pi;

namespace {
core::ContactParams contact_params() {
  return {1.0, 2.0 / 7.0, 1.0};
}
core::LubricationParams lubrication_params(double eta) {
  core::LubricationParams p;
  p.eta = eta;
  return p;
}
void check_vec(const Vec3& a, const Vec3& b, double tol = 1e-12) {
  CHECK(a.x == Approx(b.x).margin(tol));
  CHECK(a.y == Approx(b.y).margin(tol));
  CHECK(a.z == Approx(b.z).margin(tol));
}

/// Two particles in a big box, with forces evaluated once by the pair driver.
struct TwoBody {
  test::BuiltStore built;
  std::vector<Vec3> history;
  core::SimulationParams params;
  TwoBody(const core::ParticleState& a, const core::ParticleState& b, const core::SimulationParams& p)
      : built({a, b}, core::Box({30.0, 30.0, 30.0}, 0.0), p.lubrication.enabled() ? p.lubrication.h_outer : 0.0, 0.2),
        params(p) {}
  void evaluate() {
    auto& s = built.store;
    std::fill(s.force.begin(), s.force.end(), Vec3{});
    std::fill(s.torque.begin(), s.torque.end(), Vec3{});
    core::PairForceStats stats;
    core::PairTally tally;
    core::compute_pair_forces(core::kernel_variant(params, true), s, built.list, history, params, &tally, stats);
    built.exchange.halo().reverse(s);
  }
  std::size_t index_of(std::int64_t id) const { return built.store.id[0] == id ? 0 : 1; }
  Vec3 force(std::int64_t id) const { return built.store.force[index_of(id)]; }
  Vec3 torque(std::int64_t id) const { return built.store.torque[index_of(id)]; }
};
}  // namespace

TEST_CASE("normal contact force is k_n delta n", "[laws][contact]") {
  const auto g = core::make_geometry({0.99, 0.0, 0.0}, 0.5, 0.5);
  Vec3 ut{};
  const auto c = core::contact_force<true>(g, Vec3{}, contact_params(), 0.01, ut);
  check_vec(c.normal, {0.01, 0.0, 0.0});
  check_vec(c.tangential, {});
}

TEST_CASE("tangential contact force accumulates -k_t u_t from the surface velocity", "[laws][contact]") {
  const auto g = core::make_geometry({0.99, 0.0, 0.0}, 0.5, 0.5);
  Vec3 ut{};
  const auto c = core::contact_force<true>(g, {0.3, 0.1, 0.0}, contact_params(), 0.01, ut);  // normal part dropped
  check_vec(ut, {0.0, 0.001, 0.0});
  check_vec(c.tangential, {0.0, -2.0 / 7.0 * 0.001, 0.0});
  CHECK_FALSE(c.sliding);
}

TEST_CASE("sliding caps the tangential force at mu_p |F_n| and rescales u_t", "[laws][contact]") {
  const auto g = core::make_geometry({0.99, 0.0, 0.0}, 0.5, 0.5);
  Vec3 ut{0.0, 1.0, 0.0};
  auto p = contact_params();
  p.mu_p = 0.5;
  const auto c = core::contact_force<true>(g, Vec3{}, p, 0.01, ut);
  CHECK(c.sliding);
  check_vec(c.tangential, {0.0, -0.5 * 0.01, 0.0});
  check_vec(ut, {0.0, 0.5 * 0.01 / (2.0 / 7.0), 0.0});
}

TEST_CASE("contact history is turned into the new contact plane, keeping its length", "[laws][contact]") {
  const double theta = 0.1;
  const auto g = core::make_geometry({0.99 * std::cos(theta), 0.99 * std::sin(theta), 0.0}, 0.5, 0.5);
  Vec3 ut{0.0, 0.002, 0.0};  // tangential to the old normal (1, 0, 0)
  core::contact_force<true>(g, Vec3{}, contact_params(), 0.01, ut);
  CHECK(std::abs(core::dot(ut, g.n)) < 1e-15);
  CHECK(core::norm(ut) == Approx(0.002).epsilon(1e-12));
  check_vec(ut, {-0.002 * std::sin(theta), 0.002 * std::cos(theta), 0.0});
}

TEST_CASE("contact history is erased when the contact opens", "[laws][contact]") {
  core::SimulationParams p;
  p.dt = 0.01;
  TwoBody two(test::particle(0, 1.0, {10.0, 10.0, 10.0}, {0.0, 0.05, 0.0}), test::particle(1, 1.0, {10.99, 10.0, 10.0}),
              p);
  two.evaluate();
  REQUIRE(two.history.size() == 1);
  CHECK(two.history[0].y == Approx(0.0005));
  CHECK(two.force(0).y == Approx(-2.0 / 7.0 * 0.0005));  // resists i sliding past j
  two.built.store.x[1].x = 11.001;                       // gap opens
  two.evaluate();
  check_vec(two.history[0], {});
  check_vec(two.force(0), {});
}

TEST_CASE("normal lubrication: -(3 pi eta d_ij^2 / 2h)(v_ij . n) n", "[laws][lubrication]") {
  // d_i = d_j = 1: d_ij = 1/2; h = 0.01; approach at 0.2.
  const auto g = core::make_geometry({1.01, 0.0, 0.0}, 0.5, 0.5);
  const auto l = core::lubrication_force<true>(g, {-0.2, 0.0, 0.0}, {-0.2, 0.0, 0.0}, lubrication_params(0.1));
  check_vec(l.normal, {3.0 * pi * 0.1 * 0.25 / (2.0 * 0.01) * 0.2, 0.0, 0.0});
  check_vec(l.tangential, {});
}

TEST_CASE("tangential lubrication: -(4 pi eta d_ij / 5)(1 + 1/4) ln(d_ij / h) v_t for equal spheres",
          "[laws][lubrication]") {
  const auto g = core::make_geometry({1.01, 0.0, 0.0}, 0.5, 0.5);
  const Vec3 v{0.0, 0.1, 0.0};
  const auto l = core::lubrication_force<true>(g, v, v, lubrication_params(0.1));
  check_vec(l.tangential, {0.0, -(4.0 * pi * 0.1 * 0.5 / 5.0) * 1.25 * std::log(0.5 / 0.01) * 0.1, 0.0});
  check_vec(l.normal, {});
}

TEST_CASE("lubrication is clamped at the inner cut-off, also in overlap", "[laws][lubrication]") {
  const Vec3 v{-0.2, 0.1, 0.0};
  const auto at_inner =
      core::lubrication_force<true>(core::make_geometry({1.0005, 0, 0}, 0.5, 0.5), v, v, lubrication_params(0.1));
  for (double dist : {1.0001, 0.99}) {
    const auto l =
        core::lubrication_force<true>(core::make_geometry({dist, 0, 0}, 0.5, 0.5), v, v, lubrication_params(0.1));
    check_vec(l.normal, at_inner.normal, 1e-9);
    check_vec(l.tangential, at_inner.tangential, 1e-9);
  }
  CHECK(at_inner.normal.x == Approx(3.0 * pi * 0.1 * 0.25 / (2.0 * 0.0005) * 0.2));
}

TEST_CASE("lubrication stops at the outer cut-off h_out = 0.05 d_ij", "[laws][lubrication]") {
  core::SimulationParams p;
  p.lubrication.eta = 0.1;
  p.contact.mu_p = 0.0;
  p.dt = 0.01;
  for (const auto& [gap, active] : {std::pair{0.0249, true}, std::pair{0.0251, false}}) {
    TwoBody two(test::particle(0, 1.0, {10.0, 10.0, 10.0}, {0.01, 0.0, 0.0}),
                test::particle(1, 1.0, {11.0 + gap, 10.0, 10.0}), p);
    two.evaluate();
    if (active) {
      CHECK(two.force(0).x == Approx(-3.0 * pi * 0.1 * 0.25 / (2.0 * gap) * 0.01));
    } else {
      check_vec(two.force(0), {});
    }
  }
}

TEST_CASE("unequal spheres: the laws are symmetric in i and j and Newton's third law is exact", "[laws]") {
  const double ri = 0.5, rj = 0.7;
  const Vec3 r{0.3, 1.2, -0.15};
  const Vec3 rr = (1.0 / core::norm(r)) * (ri + rj + 0.01) * r;  // gap 0.01 < 0.05 d_ij = 0.029
  const Vec3 vi{0.01, -0.02, 0.005}, vj{-0.015, 0.01, 0.0}, wi{0.1, 0.2, -0.3}, wj{-0.2, 0.05, 0.1};
  const auto lubrication = lubrication_params(0.02);
  const auto gij = core::make_geometry(rr, ri, rj);
  const auto gji = core::make_geometry(-rr, rj, ri);
  const auto lij =
      core::lubrication_force<true>(gij, vi - vj, core::surface_velocity(gij, vi - vj, wi, wj), lubrication);
  const auto lji =
      core::lubrication_force<true>(gji, vj - vi, core::surface_velocity(gji, vj - vi, wj, wi), lubrication);
  check_vec(lij.normal, -lji.normal, 1e-15);
  check_vec(lij.tangential, -lji.tangential, 1e-15);
  // d_ij = 2 r_i r_j / (r_i + r_j) and the shape factor with (d_i − d_j)/(d_i + d_j) = −1/6.
  const double d_ij = 2 * ri * rj / (ri + rj);
  const Vec3 vs = core::surface_velocity(gij, vi - vj, wi, wj);
  const Vec3 expected_t = -(4 * pi * 0.02 * d_ij / 5) * (1 + d_ij / 2.4 + 1.0 / 36) * std::log(d_ij / 0.01) *
                          core::tangential_part(vs, gij.n);
  check_vec(lij.tangential, expected_t, 1e-14);

  core::SimulationParams p;
  p.lubrication = lubrication;
  p.dt = 0.01;
  TwoBody two(test::particle(5, 2 * ri, Vec3{10, 10, 10} + rr, vi, wi), test::particle(3, 2 * rj, {10, 10, 10}, vj, wj),
              p);
  two.evaluate();
  const Vec3 sum = two.force(5) + two.force(3);
  CHECK(sum.x == 0.0);
  CHECK(sum.y == 0.0);
  CHECK(sum.z == 0.0);
  check_vec(two.force(5), lij.normal + lij.tangential, 1e-14);
  // Torques: r (−n) × F^t on both, scaled by each radius.
  check_vec(two.torque(5), ri * core::cross(-gij.n, lij.tangential), 1e-14);
  check_vec(two.torque(3), rj * core::cross(-gij.n, lij.tangential), 1e-14);
}
