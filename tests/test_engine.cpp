// The engine end to end: closed-form lubrication approach, Lees–Edwards boundary, momentum, contact history.
#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>

#include "TestSupport.hpp"
#include "comm/CellDecomposition.hpp"
#include "core/CellGrid.hpp"
#include "core/FieldPack.hpp"
#include "core/Packing.hpp"
#include "core/Random.hpp"
#include "io/ParticleCsv.hpp"
#include "io/Scene.hpp"

using namespace rheodem;
using core::Vec3;

namespace {
std::filesystem::path scratch_dir(const std::string& name) {
  auto dir = std::filesystem::temp_directory_path() / ("rheodem-test-" + name);
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

std::vector<core::ParticleState> random_state(std::size_t n, double phi, std::uint64_t seed, core::Vec3* lengths,
                                              double velocity_scale) {
  core::PackingSpec spec;
  spec.count = n;
  spec.phi = phi;
  spec.seed = seed;
  const auto packing = core::generate_packing(spec);
  *lengths = packing.lengths;
  core::Random rng(seed + 100);
  std::vector<core::ParticleState> ps;
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3 v{rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)};
    const Vec3 w{rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)};
    ps.push_back(test::particle(static_cast<std::int64_t>(i), packing.diameters[i], packing.positions[i],
                                velocity_scale * v, velocity_scale * w));
  }
  return ps;
}
}  // namespace

TEST_CASE("head-on lubrication approach follows v(h) = v0 + (3 pi eta d_ij^2 / 2 m_red) ln(h0/h)", "[engine]") {
  // Two unit spheres approaching head-on, from a CSV scene read by the same code as `rheodem run`.
  const auto dir = scratch_dir("approach");
  const double h0 = 0.02, u0 = -0.1, eta = 0.01;
  {
    std::ofstream csv(dir / "pair.csv");
    csv.precision(17);
    csv << io::kParticleCsvHeader << "\n";
    csv << "0,1,4.5,5,5," << -0.5 * u0 << ",0,0,0,0,0\n";
    csv << "1,1," << 5.5 + h0 << ",5,5," << 0.5 * u0 << ",0,0,0,0,0\n";
    std::ofstream scene(dir / "scene.toml");
    scene << "[initial]\nfile = \"pair.csv\"\n[box]\nlengths = [10, 10, 10]\n[fluid]\neta_hat = " << eta
          << "\n[run]\nsteps = 40000\ndt = 1e-4\n";
  }
  const io::Scene scene = io::load_scene((dir / "scene.toml").string(), {});
  const auto particles = io::read_particle_csv(scene.initial_file, *scene.box_lengths);
  comm::Communicator exchange(MPI_COMM_WORLD);
  core::Simulation sim(scene.simulation_params(1.0), core::Box(*scene.box_lengths, 0.0), particles, exchange);

  const double m_red = 0.5 * core::sphere_mass(1.0), d_ij = 0.5;
  const double c = 3.0 * std::numbers::pi * eta * d_ij * d_ij / (2.0 * m_red);
  int checked = 0;
  double worst = 0.0;
  for (int step = 0; step < *scene.steps; ++step) {
    sim.step();
    const auto& s = sim.store();
    const std::size_t a = s.id[0] == 0 ? 0 : 1, b = 1 - a;
    const double h = s.x[b].x - s.x[a].x - 1.0;
    const double u = s.v[b].x - s.v[a].x;
    if (u > -0.005) break;
    if (step % 200 == 0) {
      const double predicted = u0 + c * std::log(h0 / h);
      worst = std::max(worst, std::abs(u - predicted) / (predicted - u0));
      ++checked;
    }
    REQUIRE(h > 0.0005);  // stays above the inner cut-off: pure Eq. 1 lubrication
  }
  CHECK(checked > 10);
  CHECK(worst < 2e-3);
}

TEST_CASE("a pair across the y boundary sees the Lees-Edwards shifted velocity", "[engine][halo]") {
  const double gammadot = 0.01, L = 10.0;
  const core::Box box({L, L, L}, gammadot, 0.2);
  const Vec3 offset = (1.0 / std::sqrt(0.09 + 0.9216 + 0.01)) * 0.995 * Vec3{0.3, 0.96, 0.1};  // overlap 0.005
  const Vec3 fluctuation_a{0.002, -0.001, 0.0005}, fluctuation_b{-0.001, 0.003, 0.0};
  const Vec3 wa{0.01, 0.0, -0.02}, wb{0.0, 0.01, 0.03};
  core::SimulationParams p;
  p.lubrication.eta = 0.01;
  p.shear_rate = gammadot;
  p.dt = 0.01;

  auto force_on_a = [&](double ya) {
    Vec3 xa{5.0, ya, 5.0}, xb = xa + offset;
    Vec3 va = box.streaming_velocity(xa.y) + fluctuation_a, vb = box.streaming_velocity(xb.y) + fluctuation_b;
    box.wrap(xb, vb);  // B as a user would give it: inside the box, with the velocity of its image
    comm::Communicator exchange(MPI_COMM_WORLD);
    core::Simulation sim(p, box, {test::particle(0, 1.0, xa, va, wa), test::particle(1, 1.0, xb, vb, wb)}, exchange);
    const auto& s = sim.store();
    return std::pair{s.force[s.id[0] == 0 ? 0 : 1], s.torque[s.id[0] == 0 ? 0 : 1]};
  };
  const auto [f_interior, t_interior] = force_on_a(4.0);
  const auto [f_across, t_across] = force_on_a(L - 0.3);  // B's image lies beyond the top face
  REQUIRE(core::norm(f_interior) > 1e-4);
  CHECK(core::norm(f_across - f_interior) < 1e-12 * core::norm(f_interior));
  CHECK(core::norm(t_across - t_interior) < 1e-12 * core::norm(t_interior));
}

TEST_CASE("total momentum is conserved to round-off", "[engine]") {
  Vec3 lengths;
  const auto ps = random_state(300, 0.55, 5, &lengths, 0.01);
  core::SimulationParams p;
  p.lubrication.eta = 0.01;
  p.dt = 0.01;
  p.skin = 0.02;
  comm::Communicator exchange(MPI_COMM_WORLD);
  core::Simulation sim(p, core::Box(lengths, 0.0), ps, exchange);
  const Vec3 p0 = sim.owned_momentum();
  double scale = 0.0;
  for (const auto& q : ps) scale += core::sphere_mass(q.diameter) * core::norm(q.velocity);
  for (int k = 0; k < 500; ++k) sim.step();
  REQUIRE(sim.rebuild_count() > 2);
  CHECK(core::norm(sim.owned_momentum() - p0) < 1e-13 * scale);
}

TEST_CASE("contact history survives neighbour-list rebuilds and a box flip", "[engine][history]") {
  Vec3 lengths;
  const auto ps = random_state(300, 0.58, 9, &lengths, 0.0);
  const double gammadot = 0.01;
  core::SimulationParams p;
  p.lubrication.eta = 0.002;
  p.shear_rate = gammadot;
  p.dt = 0.02;
  // Shear from rest to strain 0.48, then continue for 400 steps (strain 0.08) through the flip at 0.5 twice:
  // with a skin so large that the list is hardly rebuilt, and with a small skin and frequent re-sorting.
  std::vector<core::ParticleState> start;
  core::Box box(lengths, gammadot, 0.0);
  {
    comm::Communicator exchange(MPI_COMM_WORLD);
    core::Simulation warmup(p, box, ps, exchange);
    while (warmup.box().strain() < 0.48) warmup.step();
    start = warmup.owned_state();
    box = warmup.box();
  }
  auto run = [&](double skin, std::size_t sort_every) {
    core::SimulationParams q = p;
    q.skin = skin;
    q.sort_every = sort_every;
    comm::Communicator exchange(MPI_COMM_WORLD);
    core::Simulation sim(q, box, start, exchange);
    for (int k = 0; k < 400; ++k) sim.step();
    REQUIRE(sim.box().flip_count() == 1);
    auto state = sim.owned_state();
    std::sort(state.begin(), state.end(), [](auto& a, auto& b) { return a.id < b.id; });
    return std::tuple{state, sim.rebuild_count(), sim.box()};
  };
  const auto [few, few_rebuilds, final_box] = run(0.4, 0);
  const auto [many, many_rebuilds, unused] = run(0.01, 3);
  CHECK(many_rebuilds > 20);
  CHECK(many_rebuilds > 5 * few_rebuilds);
  double worst = 0.0;
  for (std::size_t i = 0; i < few.size(); ++i) {
    REQUIRE(few[i].id == many[i].id);
    worst = std::max(worst, core::norm(test::min_image(final_box, few[i].position, many[i].position)));
  }
  CHECK(worst < 1e-9);
}

TEST_CASE("the first force evaluation does not advance the tangential history", "[engine][history]") {
  core::SimulationParams p;
  p.dt = 0.01;
  comm::Communicator exchange(MPI_COMM_WORLD);
  // In contact (overlap 0.01), sliding tangentially at 0.1: F^t must start at zero and grow by k_t v dt per step.
  core::Simulation sim(
      p, core::Box({10, 10, 10}, 0.0),
      {test::particle(0, 1.0, {4.5, 5, 5}, {0, 0.05, 0}), test::particle(1, 1.0, {5.49, 5, 5}, {0, -0.05, 0})},
      exchange);
  const auto& s = sim.store();
  CHECK(s.force[0].y == 0.0);
  sim.step();
  CHECK(std::abs(s.force[s.id[0] == 0 ? 0 : 1].y) == Approx(2.0 / 7.0 * 0.1 * 0.01).epsilon(0.05));
}

TEST_CASE("contact-history keys are distinct for any two pairs of 64-bit ids", "[engine][history]") {
  constexpr std::int64_t k32 = std::int64_t{1} << 32;
  // Pairs that a key packing each id into 32 bits confused: (0, 2^32 + 5) and (1, 5); (2^32, 0) and (0, 0); a
  // negative id, whose sign bits spill into the other half.
  const std::vector<std::pair<std::int64_t, std::int64_t>> pairs = {
      {0, k32 + 5},
      {1, 5},
      {k32, 0},
      {0, 0},
      {-1, 3},
      {0, -1},
      {k32 - 1, k32},
      {k32 - 1, 0},
      {std::numeric_limits<std::int64_t>::max(), std::numeric_limits<std::int64_t>::min()}};
  core::ContactHistoryMap map;
  for (std::size_t k = 0; k < pairs.size(); ++k)
    map.emplace(core::pair_key(pairs[k].first, pairs[k].second), Vec3{static_cast<double>(k), 0, 0});
  REQUIRE(map.size() == pairs.size());
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    const core::PairKey key = core::pair_key(pairs[k].first, pairs[k].second);
    CHECK(key.first == pairs[k].first);
    CHECK(key.second == pairs[k].second);
    CHECK(map.at(key).x == static_cast<double>(k));
  }
  // Pairs of neighbouring ids spread over the buckets (no pile-up in a few).
  core::ContactHistoryMap dense;
  for (std::int64_t i = 0; i < 200; ++i)
    for (std::int64_t j = i + 1; j < i + 8; ++j) dense.emplace(core::pair_key(i, j), Vec3{});
  std::size_t longest = 0;
  for (std::size_t b = 0; b < dense.bucket_count(); ++b) longest = std::max(longest, dense.bucket_size(b));
  CHECK(longest <= 8);
}

TEST_CASE("contacts of particles with ids of 2^32 and more keep their own histories across rebuilds",
          "[engine][history]") {
  // Two sliding contacts, (1, 5) and (0, 2^32 + 5), whose keys coincided when each id was packed into 32 bits:
  // through the rebuilds a small skin forces, each must keep its own u^t, i.e. give the same bits as the same
  // particles with the ids 0, 1, 2, 3 (the same order, so every pair has the same orientation and list place).
  constexpr std::int64_t big = (std::int64_t{1} << 32) + 5;
  auto run = [](const std::array<std::int64_t, 4>& ids) {
    core::SimulationParams p;
    p.dt = 0.01;
    p.skin = 0.002;
    comm::Communicator exchange(MPI_COMM_WORLD);
    core::Simulation sim(p, core::Box({10, 10, 10}, 0.0),
                         {test::particle(ids[1], 1.0, {2.5, 2, 2}, {0, 0.01, 0}),
                          test::particle(ids[2], 1.0, {3.49, 2, 2}, {0, -0.01, 0}),
                          test::particle(ids[0], 1.0, {2.5, 7, 7}, {0, 0, 0.02}),
                          test::particle(ids[3], 1.0, {3.49, 7, 7}, {0, 0, -0.02})},
                         exchange);
    for (int k = 0; k < 60; ++k) sim.step();
    REQUIRE(sim.rebuild_count() >= 4);
    auto state = sim.owned_state();
    std::sort(state.begin(), state.end(), [](auto& a, auto& b) { return a.id < b.id; });
    return state;
  };
  const auto large = run({0, 1, 5, big});
  const auto small = run({0, 1, 2, 3});
  REQUIRE(large.size() == 4);
  REQUIRE(small.size() == 4);
  const auto same_bits = [](const Vec3& a, const Vec3& b) { return a.x == b.x && a.y == b.y && a.z == b.z; };
  for (std::size_t i = 0; i < 4; ++i) {
    CHECK(same_bits(large[i].position, small[i].position));
    CHECK(same_bits(large[i].velocity, small[i].velocity));
    CHECK(same_bits(large[i].omega, small[i].omega));
  }
  // The histories differ (different sliding speeds), so a shared key would have shown: the spins differ too.
  CHECK(std::abs(small[3].omega.y) > 1.5 * std::abs(small[2].omega.z));
}

TEST_CASE("unwrapped positions stay continuous through wraps and box flips", "[engine][box]") {
  Vec3 lengths;
  const auto ps = random_state(200, 0.5, 4, &lengths, 0.0);
  core::SimulationParams p;
  p.lubrication.eta = 0.002;
  p.shear_rate = 0.05;
  p.dt = 0.02;
  comm::Communicator exchange(MPI_COMM_WORLD);
  core::Box box(lengths, p.shear_rate, 0.0);
  std::vector<core::ParticleState> start;
  for (const auto& q : ps) {
    core::ParticleState r = q;
    r.velocity = box.streaming_velocity(q.position.y);
    start.push_back(r);
  }
  core::Simulation sim(p, box, start, exchange);
  auto unwrapped = [&]() {
    std::map<std::int64_t, Vec3> out;
    const auto& s = sim.store();
    for (std::size_t i = 0; i < s.n_owned(); ++i) out[s.id[i]] = s.x[i] + sim.box().image_shift(s.image[i]);
    return out;
  };
  auto before = unwrapped();
  double worst = 0.0;
  while (sim.box().flip_count() < 2) {
    sim.step();
    auto now = unwrapped();
    for (const auto& [id, x] : now) worst = std::max(worst, core::norm(x - before[id]));
    before = std::move(now);
  }
  CHECK(worst < 0.1);  // no jump by a box length or a tilt
}

TEST_CASE("deterministic summation: trajectories do not depend on the particles' memory order",
          "[engine][deterministic]") {
  Vec3 lengths;
  const auto ps = random_state(300, 0.58, 12, &lengths, 0.0);
  core::SimulationParams p;
  p.lubrication.eta = 0.002;
  p.shear_rate = 0.01;
  p.dt = 0.02;
  p.deterministic = true;
  const core::Box box(lengths, p.shear_rate, 0.0);
  std::vector<core::ParticleState> start;
  for (const auto& q : ps) {
    core::ParticleState r = q;
    r.velocity = box.streaming_velocity(q.position.y);
    start.push_back(r);
  }
  auto run = [&](std::vector<core::ParticleState> input, std::size_t sort_every, bool deterministic) {
    core::SimulationParams q = p;
    q.sort_every = sort_every;
    q.deterministic = deterministic;
    comm::Communicator exchange(MPI_COMM_WORLD);
    core::Simulation sim(q, box, input, exchange);
    for (int k = 0; k < 600; ++k) sim.step();
    REQUIRE(sim.rebuild_count() > 3);
    auto out = sim.owned_state();
    std::sort(out.begin(), out.end(), [](auto& a, auto& b) { return a.id < b.id; });
    return out;
  };
  std::vector<core::ParticleState> reversed(start.rbegin(), start.rend());
  const auto a = run(start, 20, true);
  const auto b = run(reversed, 3, true);
  const auto c = run(start, 20, false);
  std::size_t identical = 0;
  double worst_plain = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    identical +=
        (a[i].position.x == b[i].position.x && a[i].position.y == b[i].position.y &&
         a[i].position.z == b[i].position.z && a[i].velocity.x == b[i].velocity.x && a[i].omega.z == b[i].omega.z);
    worst_plain = std::max(worst_plain, core::norm(a[i].position - c[i].position));
  }
  CHECK(identical == a.size());  // bit for bit
  CHECK(worst_plain < 1e-8);     // and the same physics as the accumulating kernel (round-off apart)
}

TEST_CASE("the field table's packers: a block round-trips bit for bit, ids beyond 2^53 exact", "[engine][fields]") {
  // A double holds integers exactly only up to 2^53: these ids would come back rounded if they travelled as doubles.
  constexpr std::int64_t kBig = (std::int64_t{1} << 60) + 1;
  core::ParticleStore from;
  for (int k = 0; k < 5; ++k) {
    from.add_owned(test::particle(kBig + 2 * k, 1.0 + 0.1 * k, {0.1 * k, -0.3, 1e-17 * k}, {k * 0.25, -0.0, 3.0}));
    from.image[static_cast<std::size_t>(k)] = {k, -k, 2};
    from.force[static_cast<std::size_t>(k)] = {1.0 / 3.0, -k * 1e300, 0.0};
  }
  const core::FieldSet all = (core::FieldSet{1} << core::kParticleFieldCount) - 1;
  REQUIRE(core::bytes_per_particle(all) ==
          5 * sizeof(Vec3) + 3 * sizeof(double) + sizeof(std::int64_t) + sizeof(core::Int3));
  const std::vector<std::uint32_t> order{3, 0, 4};
  std::vector<std::byte> block(order.size() * core::bytes_per_particle(all));
  std::byte* end = core::pack_fields(
      from, all, order.size(), [&](std::size_t m) { return order[m]; }, block.data());
  CHECK(end == block.data() + block.size());

  core::ParticleStore to;
  to.append_owned(order.size());
  CHECK(core::unpack_fields(to, all, 0, order.size(), block.data()) == block.data() + block.size());
  for (std::size_t m = 0; m < order.size(); ++m) {
    const std::size_t i = order[m];
    CHECK(to.id[m] == from.id[i]);
    CHECK(std::memcmp(&to.x[m], &from.x[i], sizeof(Vec3)) == 0);
    CHECK(std::memcmp(&to.v[m], &from.v[i], sizeof(Vec3)) == 0);  // −0.0 kept
    CHECK(std::memcmp(&to.force[m], &from.force[i], sizeof(Vec3)) == 0);
    CHECK(to.radius[m] == from.radius[i]);
    CHECK(to.inv_mass[m] == from.inv_mass[i]);
    CHECK(to.image[m] == from.image[i]);
  }
  CHECK(to.id[0] == kBig + 6);

  // The transfers carry what the engine relies on: migration keeps every state the step needs, the halo build
  // what the pair kernel reads, the reverse exchange the forces.
  CHECK(core::fields_of(core::kMigrate) == (all & ~(core::field_bit("force") | core::field_bit("torque"))));
  CHECK(core::fields_of(core::kReverse) == (core::field_bit("force") | core::field_bit("torque")));
  CHECK(core::fields_of(core::kForward) == (core::field_bit("x") | core::field_bit("v") | core::field_bit("omega")));
  CHECK((core::fields_of(core::kHaloBuild) & core::field_bit("radius")) != 0);
  CHECK(core::field_bit("no such field") == 0);

  // The reverse exchange's add: ghost forces into their sources, in order.
  const std::vector<std::uint32_t> targets{1, 1};
  std::vector<std::byte> forces(2 * core::bytes_per_particle(core::fields_of(core::kReverse)));
  core::pack_fields(
      from, core::fields_of(core::kReverse), 2, [](std::size_t m) { return m + 2; }, forces.data());
  const Vec3 before = from.force[1];
  core::add_fields(
      from, core::fields_of(core::kReverse), 2, [&](std::size_t m) { return targets[m]; }, forces.data());
  CHECK(from.force[1].y == (before.y + from.force[2].y) + from.force[3].y);
}

TEST_CASE("the cell index: truncation clamped into the grid, x fastest", "[engine][cells]") {
  const core::CellGrid grid{{4, 3, 2}};
  CHECK(grid.count() == 24);
  CHECK(grid.coordinate(-1e-12 * 4, 0) == 0);  // a hair below the lower face
  CHECK(grid.coordinate(3.999999, 0) == 3);
  CHECK(grid.coordinate(4.0, 0) == 3);  // a point rounded onto the upper face
  CHECK(grid.index(1, 2, 1) == (1 * 3 + 2) * 4 + 1);
  CHECK(grid.cell_of({0.99, 0.0, 0.5}) == grid.index(3, 0, 1));
}

TEST_CASE("a decomposition's neighbour ranks are symmetric and hold every rank a halo can reach", "[engine][halo]") {
  // Every rank a periodic image of a point owned by r reaches (for_each_rank_near, as build_halo asks it) must be
  // among r's neighbour ranks, and the relation must be symmetric: the two sides of a link exchange counts.
  std::vector<int> table(6 * 5 * 4);
  core::Random rng(5);
  for (auto& r : table) r = static_cast<int>(rng.uniform(0, 5));
  const comm::CartesianDecomposition grid({3, 2, 2}), slabs({5, 1, 1});
  const comm::CellDecomposition cells({6, 5, 4}, table);
  struct Case {
    const comm::Decomposition* decomposition;
    int ranks;
    Vec3 w;
  };
  for (const Case& c : {Case{&grid, 12, {0.1, 0.2, 0.3}}, Case{&slabs, 5, {0.45, 0.1, 0.1}},
                        Case{&slabs, 5, {0.05, 0.1, 0.1}}, Case{&cells, 5, {0.1, 0.2, 0.05}}}) {
    std::vector<std::vector<int>> near(static_cast<std::size_t>(c.ranks));
    for (int r = 0; r < c.ranks; ++r) near[static_cast<std::size_t>(r)] = c.decomposition->neighbour_ranks(r, c.w);
    for (int r = 0; r < c.ranks; ++r)
      for (const int q : near[static_cast<std::size_t>(r)])
        CHECK(
            std::binary_search(near[static_cast<std::size_t>(q)].begin(), near[static_cast<std::size_t>(q)].end(), r));
    int missing = 0;
    for (int k = 0; k < 20000; ++k) {
      const Vec3 s{rng.uniform(0, 1), rng.uniform(0, 1), rng.uniform(0, 1)};
      const auto& mine = near[static_cast<std::size_t>(c.decomposition->owner(s))];
      for (int nz = -1; nz <= 1; ++nz)
        for (int ny = -1; ny <= 1; ++ny)
          for (int nx = -1; nx <= 1; ++nx)
            c.decomposition->for_each_rank_near(s + Vec3{double(nx), double(ny), double(nz)}, c.w, [&](int q) {
              missing += !std::binary_search(mine.begin(), mine.end(), q);
            });
    }
    CHECK(missing == 0);
  }
  CHECK(slabs.neighbour_ranks(2, {0.05, 0.1, 0.1}) == std::vector<int>{1, 2, 3});
}
