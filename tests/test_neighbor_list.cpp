// The half Verlet list against brute force over all pairs and all images, in sheared boxes.
#include <catch2/catch.hpp>
#include <set>

#include "TestSupport.hpp"
#include "core/Packing.hpp"

using namespace rheodem;
using core::Vec3;

namespace {
std::set<std::pair<std::int64_t, std::int64_t>> brute_force_pairs(const std::vector<core::ParticleState>& ps,
                                                                  const core::Box& box, double gap, double skin) {
  std::set<std::pair<std::int64_t, std::int64_t>> out;
  for (std::size_t i = 0; i < ps.size(); ++i)
    for (std::size_t j = i + 1; j < ps.size(); ++j) {
      const double ri = 0.5 * ps[i].diameter, rj = 0.5 * ps[j].diameter;
      const double cut = ri + rj + gap * 2 * ri * rj / (ri + rj) + skin;
      if (core::norm(test::min_image(box, ps[i].position, ps[j].position)) < cut)
        out.insert({std::min(ps[i].id, ps[j].id), std::max(ps[i].id, ps[j].id)});
    }
  return out;
}
}  // namespace

TEST_CASE("the neighbour list equals brute force at any tilt", "[neighbor]") {
  const double tilt_strain = GENERATE(0.0, 0.3, -0.45);
  core::PackingSpec spec;
  spec.count = 500;
  spec.phi = 0.55;
  spec.seed = 11;
  spec.aspect = {1.0, 1.3, 0.8};
  const core::Packing packing = core::generate_packing(spec);
  const core::Box box(packing.lengths, 0.0, tilt_strain * packing.lengths.x / packing.lengths.y * 0.99);
  std::vector<core::ParticleState> ps;
  for (std::size_t i = 0; i < packing.positions.size(); ++i) {
    // ids scrambled so that id order is not memory order
    ps.push_back(test::particle(static_cast<std::int64_t>((i * 7919) % packing.positions.size()), packing.diameters[i],
                                packing.positions[i]));
  }
  const double gap = 0.05, skin = 0.15;
  test::BuiltStore built(ps, box, gap, skin);
  const auto expected = brute_force_pairs(ps, box, gap, skin);
  std::set<std::pair<std::int64_t, std::int64_t>> listed;
  for (std::size_t i = 0; i < built.list.rows(); ++i)
    for (auto k = built.list.begin(i); k < built.list.end(i); ++k) {
      const auto j = built.list.neighbor(k);
      CHECK(built.store.id[i] < built.store.id[j]);  // canonical orientation
      const bool fresh = listed.insert({built.store.id[i], built.store.id[j]}).second;
      CHECK(fresh);  // each physical pair once
    }
  REQUIRE(expected.size() > 500);
  CHECK(listed == expected);
}
