// The domain decomposition against the one-rank engine, run under mpiexec at 1, 2, 3 and 4 ranks.
//
// Every rank also runs the same scene alone (on MPI_COMM_SELF) as the reference. The parallel run uses the
// accumulating (non-deterministic) kernel, whose summation order depends on the decomposition, so the two
// trajectories part by round-off growing at the flow's Lyapunov rate; over the few hundred steps checked here that
// stays far below the tolerances, while a halo, migration or history bug shows up at once.
#include <mpi.h>

#include <catch2/catch.hpp>
#include <map>
#include <numeric>

#include "TestSupport.hpp"
#include "comm/Communicator.hpp"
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
    comm::Communicator self(MPI_COMM_SELF);
    core::Simulation serial(p, box, start, self);
    for (int k = 0; k < steps; ++k) serial.step();
    reference = serial.owned_state();
    final_box = serial.box();
    *flips = serial.box().flip_count();
  }
  comm::Communicator world(MPI_COMM_WORLD, decomposition);
  std::vector<core::ParticleState> mine;
  for (const auto& q : start)
    if (world.decomposition().owns(q.position, box)) mine.push_back(q);
  std::int64_t n_mine = static_cast<std::int64_t>(mine.size());
  REQUIRE(world.reductions().sum_all(n_mine) == static_cast<std::int64_t>(start.size()));
  core::Simulation parallel(p, box, mine, world);
  for (int k = 0; k < steps; ++k) parallel.step();
  if (repartitions) *repartitions = world.decomposition().repartitions();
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
  p.lubrication.eta = 0.002;
  p.shear_rate = 0.02;
  p.dt = 0.02;
  p.skin = 0.05;  // many rebuilds, hence many migrations
  Vec3 lengths;
  const auto initial = make_state(500, 0.56, 21, core::Box({1, 1, 1}, p.shear_rate), 0.002, &lengths);
  // Shear to strain 0.45 alone, then compare 300 steps that cross the flip at 0.5 (strain 0.12 more).
  std::vector<core::ParticleState> start;
  core::Box box(lengths, p.shear_rate, 0.0);
  {
    comm::Communicator self(MPI_COMM_SELF);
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

  comm::Communicator world(MPI_COMM_WORLD);
  std::vector<core::ParticleState> mine;
  for (const auto& q : start)
    if (world.decomposition().owns(q.position, box)) mine.push_back(q);
  core::Simulation sim(p, box, mine, world);
  auto total_momentum = [&]() {
    Vec3 m = sim.owned_momentum();
    double buf[3] = {m.x, m.y, m.z};
    world.reductions().sum_all(buf);
    return Vec3{buf[0], buf[1], buf[2]};
  };
  const Vec3 p0 = total_momentum();
  for (int k = 0; k < 400; ++k) sim.step();
  CHECK(world.reductions().sum_all(static_cast<std::int64_t>(sim.store().n_owned())) == 400);
  double scale = 0.0;
  for (const auto& q : start) scale += core::sphere_mass(q.diameter) * core::norm(q.velocity);
  CHECK(core::norm(total_momentum() - p0) < 1e-13 * scale);
}

TEST_CASE("deterministic summation: the same bits on any number of ranks over 2000 steps and a flip", "[mpi]") {
  for (const bool lubricated : {false, true}) {
    core::SimulationParams p;
    p.lubrication.eta = lubricated ? 0.002 : 0.0;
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

TEST_CASE("implicit lubrication, deterministic: the same bits on any number of ranks through a flip", "[mpi]") {
  // The solve's iterates go through the deterministic gather and its stopping test through maxima, so the
  // iteration count and every bit follow the one-rank run (core/ImplicitLubrication.hpp, docs/model.md §M16).
  // η̂_f = 0.05 at dt = 0.02: 20 times the explicit lubrication limit.
  core::SimulationParams p;
  p.lubrication.eta = 0.05;
  p.lubrication.implicit = true;
  p.shear_rate = 0.04;  // 800 steps of 0.02: strain 0.64, through the flip at 0.5
  p.dt = 0.02;
  p.skin = 0.05;
  p.deterministic = true;
  Vec3 lengths;
  const auto start = make_state(500, 0.56, 33, core::Box({1, 1, 1}, p.shear_rate), 0.002, &lengths);
  const core::Box box(lengths, p.shear_rate, 0.0);
  std::int64_t flips = 0;
  const Comparison c = compare_runs(p, box, start, 800, &flips);
  INFO("implicit: max |dx| " << c.position << ", |dv'| " << c.velocity << ", |dw| " << c.omega);
  CHECK(flips == 1);
  CHECK(c.position == 0.0);
  CHECK(c.velocity == 0.0);
  CHECK(c.omega == 0.0);
}

TEST_CASE("scenes whose forward exchange carries fewer fields, ids beyond 2^53: the same bits on any number of ranks",
          "[mpi]") {
  // Frictionless: a dry scene's ghosts get x alone, a normal-lubrication one x and v, a tangential one without the
  // surface velocity x and v, with it x, v and ω (core/Simulation.cpp forward_fields). Ids above 2^53 would not
  // survive the trip through a double in the halo, migration or gather.
  struct Variant {
    const char* name;
    double eta;
    bool tangential, surface_velocity;
  };
  for (const Variant& variant : {Variant{"dry", 0.0, false, false}, Variant{"normal lubrication", 0.002, false, false},
                                 Variant{"tangential, translational", 0.002, true, false},
                                 Variant{"tangential, surface velocity", 0.002, true, true}}) {
    core::SimulationParams p;
    p.contact.mu_p = 0.0;
    p.lubrication.eta = variant.eta;
    p.lubrication.tangential = variant.tangential;
    p.lubrication.surface_velocity = variant.surface_velocity;
    p.shear_rate = 0.02;
    p.dt = 0.02;
    p.skin = 0.05;
    p.deterministic = true;
    Vec3 lengths;
    auto start = make_state(400, 0.56, 51, core::Box({1, 1, 1}, p.shear_rate), 0.002, &lengths);
    for (auto& q : start) q.id = (std::int64_t{1} << 60) + 3 * q.id;
    for (auto& q : start) q.omega = {0.001 * static_cast<double>(q.id % 7), 0.0, -0.01};
    const core::Box box(lengths, p.shear_rate, 0.0);
    std::int64_t flips = 0;
    const Comparison c = compare_runs(p, box, start, 1500, &flips);
    INFO(variant.name << ": max |dx| " << c.position << ", |dv'| " << c.velocity << ", |dw| " << c.omega);
    CHECK(flips == 1);
    CHECK(c.position == 0.0);
    CHECK(c.velocity == 0.0);
    CHECK(c.omega == 0.0);
  }
}

TEST_CASE("METIS decomposition, re-partitioned at every rebuild: the same bits as one rank", "[mpi][metis]") {
  core::SimulationParams p;
  p.lubrication.eta = 0.002;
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

TEST_CASE("a sliding frictional contact carried across rank boundaries keeps its tangential history", "[mpi]") {
  // Two touching spheres travel together along x (the axis the ranks are cut along) while sliding past each other
  // along y, so the tangential spring u^t (Eq. 2) builds up while they migrate to other ranks. With the history
  // lost at a migration the tangential force would drop back to k_t |v_t| dt; here it must follow the one-rank run
  // step by step.
  core::SimulationParams p;
  p.dt = 0.02;
  p.skin = 0.1;
  const core::Box box({10.0, 4.0, 4.0}, 0.0);
  const Vec3 common{2.0, 0.0, 0.0}, slide{0.0, 0.025, 0.0};
  const std::vector<core::ParticleState> start = {
      test::particle(0, 1.0, {4.6, 1.5, 1.5}, common + slide),
      test::particle(1, 1.0, {5.59, 1.5, 1.5}, common - slide),  // overlap 0.01 at rest: the widest compression
  };
  // 1.4 length units: 0 crosses x = 5 (2 and 4 ranks), 1 crosses x = 6.67 (3 ranks); the contact (a quarter
  // period π/2 sqrt(m_red/k_n) ≈ 0.8) lasts the whole run.
  constexpr int kSteps = 35;

  std::vector<Vec3> reference_force;
  {
    comm::Communicator self(MPI_COMM_SELF);
    core::Simulation serial(p, box, start, self);
    for (int k = 0; k < kSteps; ++k) {
      serial.step();
      const auto& s = serial.store();
      for (std::size_t i = 0; i < s.n_owned(); ++i)
        if (s.id[i] == 0) reference_force.push_back(s.force[i]);
    }
  }
  comm::Communicator world(MPI_COMM_WORLD);
  std::vector<core::ParticleState> mine;
  for (const auto& q : start)
    if (world.decomposition().owns(q.position, box)) mine.push_back(q);
  core::Simulation parallel(p, box, mine, world);
  int owner_changes = 0;
  int previous_owner[2] = {-1, -1};
  double worst = 0.0;
  for (int k = 0; k < kSteps; ++k) {
    parallel.step();
    const auto& s = parallel.store();
    // force on particle 0, and the rank owning each particle (+1), summed over ranks
    double reduced[5] = {0, 0, 0, 0, 0};
    for (std::size_t i = 0; i < s.n_owned(); ++i) {
      if (s.id[i] == 0) reduced[0] = s.force[i].x, reduced[1] = s.force[i].y, reduced[2] = s.force[i].z;
      reduced[3 + s.id[i]] = world.rank() + 1.0;
    }
    world.reductions().sum_all(reduced);
    const Vec3 f{reduced[0], reduced[1], reduced[2]};
    for (int q = 0; q < 2; ++q) {
      const int owner = static_cast<int>(reduced[3 + q]) - 1;
      if (previous_owner[q] >= 0 && owner != previous_owner[q]) ++owner_changes;
      previous_owner[q] = owner;
    }
    const Vec3& expected = reference_force[static_cast<std::size_t>(k)];
    worst = std::max(worst, core::norm(f - expected) / core::norm(expected));
  }
  int size = 1;
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  INFO("owner changes " << owner_changes << ", worst relative force difference " << worst);
  CHECK(core::norm(reference_force.back()) > 0.0);  // still in contact at the end
  if (size > 1) CHECK(owner_changes >= 1);
  // the spring holds far more than one step's worth k_t |2 v_slide| dt: the history matters
  double largest_tangential = 0.0;
  for (const Vec3& f : reference_force) largest_tangential = std::max(largest_tangential, std::abs(f.y));
  INFO("largest tangential force " << largest_tangential);
  CHECK(largest_tangential > 10.0 * p.contact.kt * 0.05 * p.dt);
  CHECK(worst < 1e-12);
}

TEST_CASE("METIS balances measured work, not particle counts", "[mpi][metis]") {
  // The particles in one corner cube of the box (1/27 of it) cost twenty times as much as the others: 40% of the
  // work in a small region. The partition from the work weights must even out the work; one from particle counts
  // alone does not.
  Vec3 lengths;
  const auto start = make_state(2000, 0.5, 51, core::Box({1, 1, 1}, 0.0), 0.0, &lengths);
  const core::Box box(lengths, 0.0);
  auto work_of = [&](const core::ParticleStore& s) {
    std::vector<std::int64_t> w(s.n_owned());
    for (std::size_t i = 0; i < s.n_owned(); ++i) {
      const bool heavy = s.x[i].x < lengths.x / 3 && s.x[i].y < lengths.y / 3 && s.x[i].z < lengths.z / 3;
      w[i] = heavy ? 20 : 1;
    }
    return w;
  };
  auto work_imbalance = [&](bool weigh_work) {
    comm::DecompositionOptions metis;
    metis.kind = comm::DecompositionOptions::Kind::Metis;
    comm::Communicator world(MPI_COMM_WORLD, metis);
    core::ParticleStore store;
    for (std::size_t i = 0; i < start.size(); ++i)
      if (static_cast<int>(i % static_cast<std::size_t>(world.size())) == world.rank()) store.add_owned(start[i]);
    core::ContactHistoryMap none;
    const auto work = work_of(store);
    world.migration().migrate(store, box, none,
                              weigh_work ? std::span<const std::int64_t>(work) : std::span<const std::int64_t>());
    REQUIRE(world.reductions().sum_all(static_cast<std::int64_t>(store.n_owned())) == 2000);
    const auto after = work_of(store);
    const auto mine = std::accumulate(after.begin(), after.end(), std::int64_t{0});
    const auto total = world.reductions().sum_all(mine);
    double max_work[1] = {static_cast<double>(mine)};
    world.reductions().max_all(max_work);
    return max_work[0] / (static_cast<double>(total) / world.size());
  };
  int size = 1;
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  const double weighted = work_imbalance(true), counted = work_imbalance(false);
  INFO("work imbalance (max / mean): weighted by work " << weighted << ", by particle counts " << counted);
  // One heavy cell (~6 particles × 20) is ~7% of a rank's mean work at 2 ranks: the partition's granularity.
  CHECK(weighted < 1.15);
  if (size > 1) CHECK(counted > 1.3);
}
