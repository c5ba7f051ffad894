// The sheared periodic box: fractional coordinates, wrapping with Lees–Edwards velocity shifts, and the flip.
#include <catch2/catch.hpp>

#include "TestSupport.hpp"
#include "core/Box.hpp"
#include "core/Packing.hpp"
#include "core/Random.hpp"

using namespace rheodem;
using core::Box;
using core::Vec3;

TEST_CASE("fractional coordinates round-trip and follow the affine shear", "[box]") {
  Box box({10.0, 8.0, 6.0}, 0.01, 0.3);
  const Vec3 x{3.2, 7.1, -1.0};
  const Vec3 back = box.from_fractional(box.to_fractional(x));
  CHECK(back.x == Approx(x.x).margin(1e-13));
  CHECK(back.y == Approx(x.y).margin(1e-13));
  CHECK(back.z == Approx(x.z).margin(1e-13));
  // A point moving with u(y) = γ̇ (y − y_c) keeps its fractional coordinates while the tilt grows.
  const Vec3 s0 = box.to_fractional(x);
  const double dt = 3.0;
  const Vec3 moved = x + dt * box.streaming_velocity(x.y);
  box.advance(dt);
  const Vec3 s1 = box.to_fractional(moved);
  CHECK(s1.x == Approx(s0.x).margin(1e-13));
  CHECK(s1.y == Approx(s0.y).margin(1e-13));
}

TEST_CASE("wrapping across the y face shifts x by the tilt and v by the Lees-Edwards velocity", "[box]") {
  const double gammadot = 0.02;
  Box box({10.0, 10.0, 10.0}, gammadot, 0.2);  // tilt 2
  Vec3 x{5.0, 10.5, 5.0}, v{0.1, 0.0, 0.0};
  const Vec3 x0 = x, v0 = v;
  const core::Int3 n = box.wrap(x, v);
  CHECK(n.y == 1);
  CHECK(x.y == Approx(0.5));
  CHECK(x.x == Approx(x0.x - 2.0 - 10.0 * n.x));
  CHECK(v.x == Approx(v0.x - gammadot * 10.0));
  // Undoing the image restores the original point and velocity.
  const Vec3 restored = x + box.image_shift(n), vr = v + box.image_velocity_shift(n);
  CHECK(restored.x == Approx(x0.x));
  CHECK(restored.y == Approx(x0.y));
  CHECK(vr.x == Approx(v0.x));
}

TEST_CASE("the box flips at tilt Lx/2 to the equivalent lattice", "[box]") {
  Box box({10.0, 10.0, 10.0}, 0.1, 0.49);
  const bool flipped = box.advance(0.2);  // tilt 4.9 + 0.2 = 5.1 > 5
  REQUIRE(flipped);
  CHECK(box.tilt() == Approx(5.1 - 10.0));
  CHECK(box.flip_count() == 1);
  CHECK(box.total_strain() == Approx(0.02));
  CHECK_FALSE(box.advance(0.01));
}

TEST_CASE("a box flip leaves every pair distance and relative velocity unchanged", "[box][halo]") {
  core::PackingSpec spec;
  spec.count = 300;
  spec.phi = 0.45;
  spec.seed = 7;
  const core::Packing packing = core::generate_packing(spec);
  const double gammadot = 0.05;
  // Tilt +Lx/2 and −Lx/2: the same lattice before and after the flip, with different fractional coordinates.
  const Box before(packing.lengths, gammadot, 0.5 * packing.lengths.x / packing.lengths.y);
  const Box after(packing.lengths, gammadot, -0.5 * packing.lengths.x / packing.lengths.y);
  core::Random rng(3);
  std::vector<core::ParticleState> particles;
  for (std::size_t i = 0; i < packing.positions.size(); ++i) {
    const Vec3 v = before.streaming_velocity(packing.positions[i].y) +
                   Vec3{rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01)};
    particles.push_back(test::particle(static_cast<std::int64_t>(i), packing.diameters[i], packing.positions[i], v));
  }
  test::BuiltStore a(particles, before, 0.05, 0.2);
  test::BuiltStore b(particles, before, 0.05, 0.2);
  b.rebuild(after, 0.05, 0.2);  // re-wraps and re-images every particle for the flipped cell
  const auto pa = a.pairs(), pb = b.pairs();
  REQUIRE(pa.size() > 100);
  REQUIRE(pa.size() == pb.size());
  for (const auto& [key, value] : pa) {
    const auto it = pb.find(key);
    REQUIRE(it != pb.end());
    CHECK(core::norm(value.first - it->second.first) < 1e-12);
    CHECK(core::norm(value.second - it->second.second) < 1e-12);
  }
}

TEST_CASE("wrapping into the orthogonal cell keeps the tilt shift at round-off edges", "[box]") {
  const double gammadot = 0.01;
  const Box box({10.0, 10.0, 10.0}, gammadot, 0.3);  // tilt 3
  Vec3 x{5.0, -1e-16, 5.0}, v{0.0, 0.0, 0.0};
  const core::Int3 n = box.wrap_orthogonal(x, v);
  // Either still at y ≈ 0 with no shift, or one image up with the tilt and velocity shift applied: never half.
  if (n.y == 0) {
    CHECK(x.x == Approx(5.0));
    CHECK(v.x == 0.0);
  } else {
    CHECK(n.y == -1);
    CHECK(x.x == Approx(8.0));
    CHECK(v.x == Approx(gammadot * 10.0));
  }
  CHECK(x.y >= 0.0);
  CHECK(x.y < 10.0);
}
