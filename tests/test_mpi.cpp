// The domain decomposition against the one-rank engine, run under mpiexec at 1, 2, 3 and 4 ranks.
//
// Every rank also runs the same scene alone (on MPI_COMM_SELF) as the reference. The parallel run uses the
// accumulating (non-deterministic) kernel, whose summation order depends on the decomposition, so the two
// trajectories part by round-off growing at the flow's Lyapunov rate; over the few hundred steps checked here that
// stays far below the tolerances, while a halo, migration or history bug shows up at once.
#include <mpi.h>

#include <catch2/catch.hpp>
#include <map>

#include "TestSupport.hpp"
#include "comm/HaloExchange.hpp"
#include "core/Packing.hpp"
#include "core/Random.hpp"

using namespace rheodem;
using core::Vec3;

namespace {

int world_rank() {
  int r = 0;
  MPI_Comm_rank(MPI_COMM_WORLD, &r);
  return r;
}

std::vector<core::ParticleState> make_state(std::size_t n, double phi, std::uint64_t seed, const core::Box& box0,
                                            double noise, Vec3* lengths) {
  core::PackingSpec spec;
  spec.count = n;
  spec.phi = phi;
  spec.seed = seed;
  const auto packing = core::generate_packing(spec);
  *lengths = packing.lengths;
  core::Random rng(seed + 7);
  const core::Box box(packing.lengths, box0.shear_rate(), 0.0);
  std::vector<core::ParticleState> ps;
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3 v = box.streaming_velocity(packing.positions[i].y) +
                   noise * Vec3{rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)};
    ps.push_back(test::particle(static_cast<std::int64_t>(i), packing.diameters[i], packing.positions[i], v));
  }
  return ps;
}

std::map<std::int64_t, core::ParticleState> by_id(const std::vector<core::ParticleState>& ps) {
  std::map<std::int64_t, core::ParticleState> out;
  for (const auto& p : ps) out[p.id] = p;
  return out;
}

struct Comparison {
  double position = 0.0, velocity = 0.0, omega = 0.0;
};

/// Runs `steps` steps on MPI_COMM_SELF and on MPI_COMM_WORLD from the same state; returns the largest differences.
Comparison compare_runs(const core::SimulationParams& p, const core::Box& box,
                        const std::vector<core::ParticleState>& start, int steps, std::int64_t* flips,
                        comm::DecompositionOptions decomposition = {}, int* repartitions = nullptr) {
  std::vector<core::ParticleState> reference;
  core::Box final_box = box;
  {
    comm::HaloExchange self(MPI_COMM_SELF);
    core::Simulation serial(p, box, start, self);
    for (int k = 0; k < steps; ++k) serial.step();
    reference = serial.owned_state();
    final_box = serial.box();
    *flips = serial.box().flip_count();
  }
  comm::HaloExchange world(MPI_COMM_WORLD, decomposition);
  std::vector<core::ParticleState> mine;
  for (const auto& q : start)
    if (world.owns(q.position, box)) mine.push_back(q);
  std::int64_t n_mine = static_cast<std::int64_t>(mine.size());
  REQUIRE(world.sum_all(n_mine) == static_cast<std::int64_t>(start.size()));
  core::Simulation parallel(p, box, mine, world);
  for (int k = 0; k < steps; ++k) parallel.step();
  if (repartitions) *repartitions = world.repartitions();
  const auto gathered = comm::gather_particles(MPI_COMM_WORLD, parallel.owned_state());
  Comparison c;
  if (world_rank() == 0) {
    REQUIRE(gathered.size() == start.size());
    const auto ref = by_id(reference);
    for (const auto& q : gathered) {
      const auto& r = ref.at(q.id);
      c.position = std::max(c.position, core::norm(test::min_image(final_box, q.position, r.position)));
      Vec3 vq = q.velocity, vr = r.velocity, xq = q.position, xr = r.position;
      // compare velocities in the same image: remove the streaming part at each particle's own position
      c.velocity = std::max(c.velocity, core::norm((vq - final_box.streaming_velocity(xq.y)) -
                                                   (vr - final_box.streaming_velocity(xr.y))));
      c.omega = std::max(c.omega, core::norm(q.omega - r.omega));
    }
  }
  return c;
}

}  // namespace

TEST_CASE("a sheared lubricated suspension through a box flip: parallel equals serial", "[mpi]") {
  core::SimulationParams p;
  p.fluid.eta = 0.002;
  p.shear_rate = 0.02;
  p.dt = 0.02;
  p.skin = 0.05;  // many rebuilds, hence many migrations
  Vec3 lengths;
  const auto initial = make_state(500, 0.56, 21, core::Box({1, 1, 1}, p.shear_rate), 0.002, &lengths);
  // Shear to strain 0.45 alone, then compare 300 steps that cross the flip at 0.5 (strain 0.12 more).
  std::vector<core::ParticleState> start;
  core::Box box(lengths, p.shear_rate, 0.0);
  {
    comm::HaloExchange self(MPI_COMM_SELF);
    core::Simulation warmup(p, box, initial, self);
    while (warmup.box().strain() < 0.45) warmup.step();
    start = warmup.owned_state();
    box = warmup.box();
  }
  std::int64_t flips = 0;
  const Comparison c = compare_runs(p, box, start, 300, &flips);
  CHECK(flips == 1);
  INFO("max |dx| " << c.position << ", |dv'| " << c.velocity << ", |dw| " << c.omega);
  if (world_rank() == 0) WARN("parallel vs serial: max |dx| " << c.position << ", |dv'| " << c.velocity);
  CHECK(c.position < 1e-9);
  CHECK(c.velocity < 1e-9);
  CHECK(c.omega < 1e-8);
}

TEST_CASE("a dry frictional granular gas: parallel equals serial, particles and momentum conserved", "[mpi]") {
  core::SimulationParams p;
  p.dt = 0.02;
  p.skin = 0.05;
  Vec3 lengths;
  // No shear: agitated spheres with friction, so contacts form, slide and migrate with their history.
  const auto start = make_state(400, 0.5, 5, core::Box({1, 1, 1}, 0.0), 0.05, &lengths);
  const core::Box box(lengths, 0.0);
  std::int64_t flips = 0;
  const Comparison c = compare_runs(p, box, start, 400, &flips);
  INFO("max |dx| " << c.position << ", |dv| " << c.velocity);
  CHECK(c.position < 1e-9);
  CHECK(c.velocity < 1e-9);

  comm::HaloExchange world(MPI_COMM_WORLD);
  std::vector<core::ParticleState> mine;
  for (const auto& q : start)
    if (world.owns(q.position, box)) mine.push_back(q);
  core::Simulation sim(p, box, mine, world);
  auto total_momentum = [&]() {
    Vec3 m = sim.owned_momentum();
    double buf[3] = {m.x, m.y, m.z};
    world.sum_all(buf);
    return Vec3{buf[0], buf[1], buf[2]};
  };
  const Vec3 p0 = total_momentum();
  for (int k = 0; k < 400; ++k) sim.step();
  CHECK(world.sum_all(static_cast<std::int64_t>(sim.store().n_owned())) == 400);
  double scale = 0.0;
  for (const auto& q : start) scale += core::sphere_mass(q.diameter) * core::norm(q.velocity);
  CHECK(core::norm(total_momentum() - p0) < 1e-13 * scale);
}

TEST_CASE("deterministic summation: the same bits on any number of ranks over 2000 steps and a flip", "[mpi]") {
  for (const bool lubricated : {false, true}) {
    core::SimulationParams p;
    p.fluid.eta = lubricated ? 0.002 : 0.0;
    p.shear_rate = 0.02;  // 2000 steps of 0.02: strain 0.8, through the flip at 0.5
    p.dt = 0.02;
    p.skin = 0.05;
    p.deterministic = true;
    Vec3 lengths;
    const auto start = make_state(500, 0.56, lubricated ? 31 : 32, core::Box({1, 1, 1}, p.shear_rate), 0.002, &lengths);
    const core::Box box(lengths, p.shear_rate, 0.0);
    std::int64_t flips = 0;
    const Comparison c = compare_runs(p, box, start, 2000, &flips);
    INFO((lubricated ? "lubricated" : "dry") << ": max |dx| " << c.position << ", |dv'| " << c.velocity);
    CHECK(flips == 1);
    CHECK(c.position == 0.0);
    CHECK(c.velocity == 0.0);
    CHECK(c.omega == 0.0);
  }
}

TEST_CASE("METIS decomposition, re-partitioned at every rebuild: the same bits as one rank", "[mpi][metis]") {
  core::SimulationParams p;
  p.fluid.eta = 0.002;
  p.shear_rate = 0.02;
  p.dt = 0.02;
  p.skin = 0.05;
  p.deterministic = true;
  Vec3 lengths;
  const auto start = make_state(500, 0.56, 41, core::Box({1, 1, 1}, p.shear_rate), 0.002, &lengths);
  const core::Box box(lengths, p.shear_rate, 0.0);
  comm::DecompositionOptions metis;
  metis.kind = comm::DecompositionOptions::Kind::Metis;
  metis.rebalance_every = 1;
  metis.rebalance_threshold = 1.0;  // any imbalance at all: re-partition (and migrate) at every rebuild
  std::int64_t flips = 0;
  int repartitions = 0;
  const Comparison c = compare_runs(p, box, start, 2000, &flips, metis, &repartitions);
  int size = 1;
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  INFO("max |dx| " << c.position << ", repartitions " << repartitions);
  CHECK(flips == 1);
  if (size > 1) CHECK(repartitions > 5);
  CHECK(c.position == 0.0);
  CHECK(c.velocity == 0.0);
}
