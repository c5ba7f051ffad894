// Tests of generate_packing (docs/model.md §M3): species counts and volume fraction from the spec, wrapping,
// determinism, overlaps checked by brute force over all pairs and periodic images, force balance of jammed packings,
// absence of crystalline order (global Steinhardt Q6, with the Q6 code itself checked on FCC), and validation of bad
// specs.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <vector>

#include <catch2/catch.hpp>

#include "core/Packing.hpp"
#include "core/Random.hpp"
#include "core/Vec3.hpp"

namespace {

using rheodem::core::generate_packing;
using rheodem::core::Packing;
using rheodem::core::PackingSpec;
using rheodem::core::Vec3;

constexpr double kPi = 3.14159265358979323846;

PackingSpec make_spec(std::size_t count, double phi, std::uint64_t seed = 1, double ratio = 1.4,
                      Vec3 aspect = {1.0, 1.0, 1.0}) {
  PackingSpec spec;
  spec.count = count;
  spec.phi = phi;
  spec.seed = seed;
  spec.size_ratio = ratio;
  spec.aspect = aspect;
  return spec;
}

Vec3 min_image(Vec3 d, const Vec3& lengths) {
  for (int k = 0; k < 3; ++k) d[k] -= lengths[k] * std::round(d[k] / lengths[k]);
  return d;
}

double solid_fraction(const Packing& p) {
  double solid = 0.0;
  for (const double d : p.diameters) solid += kPi / 6.0 * d * d * d;
  return solid / (p.lengths.x * p.lengths.y * p.lengths.z);
}

struct OverlapStats {
  double max_fraction = 0.0;   ///< max δ / d_ij over all pairs (0 if none overlap)
  double mean_fraction = 0.0;  ///< mean δ / d_ij over overlapping pairs
  std::size_t overlapping = 0;
  double net_force_rms = 0.0;      ///< rms over particles of Σ_j (δ_ij / d_ij²) n_ij
  double contact_force_rms = 0.0;  ///< rms over overlapping pairs of δ_ij / d_ij²
};

/// Brute force over all pairs and all their periodic images within contact (in boxes wider than two diameters that is
/// the minimum image only), and over each sphere's own images; independent of the implementation's neighbour list.
OverlapStats brute_force_overlaps(const Packing& p) {
  OverlapStats s;
  const std::size_t n = p.positions.size();
  double d_max = 0.0;
  for (const double d : p.diameters) d_max = std::max(d_max, d);
  int images[3];
  for (int k = 0; k < 3; ++k) images[k] = static_cast<int>(std::ceil(d_max / p.lengths[k]));
  std::vector<Vec3> net(n);
  double sum_fraction = 0.0, sum_f2 = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = i; j < n; ++j) {
      const Vec3 base = min_image(p.positions[j] - p.positions[i], p.lengths);
      for (int ix = -images[0]; ix <= images[0]; ++ix) {
        for (int iy = -images[1]; iy <= images[1]; ++iy) {
          for (int iz = -images[2]; iz <= images[2]; ++iz) {
            if (i == j && ix == 0 && iy == 0 && iz == 0) continue;
            const Vec3 d = base + Vec3{ix * p.lengths.x, iy * p.lengths.y, iz * p.lengths.z};
            const double r = norm(d);
            const double di = p.diameters[i], dj = p.diameters[j];
            const double dij = di * dj / (di + dj);
            const double delta = 0.5 * (di + dj) - r;
            if (delta <= 0.0) continue;
            const double fraction = delta / dij;
            s.max_fraction = std::max(s.max_fraction, fraction);
            if (i == j) continue;  // a sphere's own images push it both ways equally
            sum_fraction += fraction;
            ++s.overlapping;
            const double f = delta / (dij * dij);
            sum_f2 += f * f;
            const Vec3 fij = (f / r) * d;
            net[j] += fij;
            net[i] -= fij;
          }
        }
      }
    }
  }
  if (s.overlapping > 0) {
    s.mean_fraction = sum_fraction / static_cast<double>(s.overlapping);
    s.contact_force_rms = std::sqrt(sum_f2 / static_cast<double>(s.overlapping));
  }
  double net2 = 0.0;
  for (const auto& f : net) net2 += norm2(f);
  s.net_force_rms = std::sqrt(net2 / static_cast<double>(n));
  return s;
}

/// Real spherical harmonics Y_6m(n̂), m = −6 … 6 at index m + 6 (orthonormal on the unit sphere).
std::array<double, 13> real_y6(const Vec3& n) {
  constexpr int l = 6;
  const double r = norm(n);
  const double x = n.z / r;  // cos θ
  const double phi = std::atan2(n.y, n.x);
  const double s = std::sqrt(std::max(0.0, 1.0 - x * x));  // sin θ
  std::array<double, 13> y{};
  for (int m = 0; m <= l; ++m) {
    // Associated Legendre P_l^m(x) by the standard upward recurrence in l from P_m^m.
    double pmm = 1.0;
    for (int k = 1; k <= m; ++k) pmm *= -(2.0 * k - 1.0) * s;
    double p_prev = pmm, p = pmm;
    if (m < l) {
      p = x * (2.0 * m + 1.0) * pmm;
      for (int ll = m + 2; ll <= l; ++ll) {
        const double next = ((2.0 * ll - 1.0) * x * p - (ll + m - 1.0) * p_prev) / (ll - m);
        p_prev = p;
        p = next;
      }
    }
    double ratio = 1.0;  // (l − m)! / (l + m)!
    for (int k = l - m + 1; k <= l + m; ++k) ratio /= k;
    const double norm_lm = std::sqrt((2.0 * l + 1.0) / (4.0 * kPi) * ratio);
    if (m == 0) {
      y[l] = norm_lm * p;
    } else {
      y[static_cast<std::size_t>(l + m)] = std::sqrt(2.0) * norm_lm * p * std::cos(m * phi);
      y[static_cast<std::size_t>(l - m)] = std::sqrt(2.0) * norm_lm * p * std::sin(m * phi);
    }
  }
  return y;
}

/// Global Q6 = sqrt(4π/13 Σ_m Q6m²), Q6m the mean of Y6m over bonds |r_ij| < factor (r_i + r_j). Y6m is even in n̂, so
/// each bond is counted once. O(N²).
double global_q6(const std::vector<Vec3>& x, const std::vector<double>& d, const Vec3& lengths, double factor = 1.2) {
  std::array<double, 13> q{};
  std::size_t bonds = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    for (std::size_t j = i + 1; j < x.size(); ++j) {
      const Vec3 r = min_image(x[j] - x[i], lengths);
      const double cut = factor * 0.5 * (d[i] + d[j]);
      if (norm2(r) >= cut * cut) continue;
      const auto y = real_y6(r);
      for (std::size_t m = 0; m < 13; ++m) q[m] += y[m];
      ++bonds;
    }
  }
  if (bonds == 0) return 0.0;
  double sum = 0.0;
  for (const double qm : q) sum += (qm / static_cast<double>(bonds)) * (qm / static_cast<double>(bonds));
  return std::sqrt(4.0 * kPi / 13.0 * sum);
}

std::size_t count_large(const Packing& p, double ratio) {
  std::size_t n = 0;
  for (const double d : p.diameters) n += d == ratio ? 1 : 0;
  return n;
}

}  // namespace

TEST_CASE("Packing: species counts, equal species volumes, exact phi and box shape", "[packing]") {
  struct Case {
    std::size_t count;
    double phi, ratio;
    Vec3 aspect;
  };
  const Case cases[] = {{2000, 0.50, 1.4, {1, 1, 1}}, {777, 0.68, 1.4, {1, 2, 1.5}}, {2, 0.30, 1.4, {1, 1, 1}},
                        {3, 0.60, 1.4, {1, 1, 1}},    {600, 0.55, 2.0, {1, 1, 1}},   {500, 0.40, 0.7, {3, 1, 1}}};
  for (const auto& c : cases) {
    CAPTURE(c.count, c.phi, c.ratio);
    const Packing p = generate_packing(make_spec(c.count, c.phi, 3, c.ratio, c.aspect));
    REQUIRE(p.positions.size() == c.count);
    REQUIRE(p.diameters.size() == c.count);
    const std::size_t n_large = count_large(p, c.ratio);
    std::size_t n_small = 0;
    for (const double d : p.diameters) n_small += d == 1.0 ? 1 : 0;
    REQUIRE(n_small + n_large == c.count);  // only the two diameters d_s = 1 and d_l = ratio occur
    REQUIRE(n_large >= 1);
    REQUIRE(n_small >= 1);
    const double r3 = c.ratio * c.ratio * c.ratio;
    const double exact = static_cast<double>(c.count) / (1.0 + r3);
    // N_l = round(N / (1 + ratio³)), unless that would leave a species empty.
    const auto expected = static_cast<std::size_t>(std::llround(exact));
    if (expected >= 1 && expected <= c.count - 1) CHECK(n_large == expected);
    // Volumes: N_l ratio³ − N_s = (N_l − N / (1 + ratio³)) (1 + ratio³), at most half a large + small sphere pair.
    if (c.count >= 100) {
      CHECK(std::abs(static_cast<double>(n_large) * r3 - static_cast<double>(n_small)) <= 0.5 * (1.0 + r3) + 1e-9);
    }
    CHECK(solid_fraction(p) == Approx(c.phi).epsilon(1e-12));
    CHECK(p.lengths.y / p.lengths.x == Approx(c.aspect.y / c.aspect.x).epsilon(1e-12));
    CHECK(p.lengths.z / p.lengths.x == Approx(c.aspect.z / c.aspect.x).epsilon(1e-12));
  }
}

TEST_CASE("Packing: positions lie inside the box, 0 <= x < L on every axis", "[packing]") {
  const PackingSpec specs[] = {make_spec(1000, 0.5, 11), make_spec(1000, 0.68, 12, 1.4, {2, 1, 1}),
                               make_spec(10, 0.6, 13)};
  for (const auto& spec : specs) {
    const Packing p = generate_packing(spec);
    for (const auto& x : p.positions) {
      for (int k = 0; k < 3; ++k) {
        REQUIRE(std::isfinite(x[k]));
        REQUIRE(x[k] >= 0.0);
        REQUIRE(x[k] < p.lengths[k]);
      }
    }
  }
}

TEST_CASE("Packing: species are shuffled over the indices", "[packing]") {
  const std::size_t n = 2000;
  const Packing p = generate_packing(make_spec(n, 0.3, 5));
  const std::size_t n_large = count_large(p, 1.4);
  // A sorted assignment would put all (or none) of the large spheres in the first half and change species once.
  std::size_t large_first_half = 0, changes = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (i < n / 2 && p.diameters[i] == 1.4) ++large_first_half;
    if (i > 0 && p.diameters[i] != p.diameters[i - 1]) ++changes;
  }
  // Binomial: mean N_l / 2 ≈ 267, σ ≈ 14; the band is ±4σ. Changes: mean 2 N_s N_l / N ≈ 780.
  CHECK(std::abs(static_cast<double>(large_first_half) - 0.5 * static_cast<double>(n_large)) <
        0.1 * static_cast<double>(n_large));
  CHECK(changes > n / 4);
  // Another seed gives another assignment.
  const Packing q = generate_packing(make_spec(n, 0.3, 6));
  CHECK(p.diameters != q.diameters);
}

TEST_CASE("Packing: deterministic in the seed", "[packing]") {
  for (const double phi : {0.6, 0.68}) {
    CAPTURE(phi);
    const Packing a = generate_packing(make_spec(400, phi, 42));
    const Packing b = generate_packing(make_spec(400, phi, 42));
    REQUIRE(a.positions.size() == b.positions.size());
    bool identical = a.diameters == b.diameters && a.max_overlap_fraction == b.max_overlap_fraction &&
                     a.lengths.x == b.lengths.x && a.lengths.y == b.lengths.y && a.lengths.z == b.lengths.z;
    for (std::size_t i = 0; i < a.positions.size(); ++i) {
      identical = identical && a.positions[i].x == b.positions[i].x && a.positions[i].y == b.positions[i].y &&
                  a.positions[i].z == b.positions[i].z;
    }
    CHECK(identical);

    const Packing c = generate_packing(make_spec(400, phi, 43));
    std::size_t moved = 0;
    for (std::size_t i = 0; i < a.positions.size(); ++i) moved += norm2(a.positions[i] - c.positions[i]) > 1e-6 ? 1 : 0;
    CHECK(moved > a.positions.size() / 2);
  }
}

TEST_CASE("Packing: no overlaps at phi = 0.50 (brute force over all pairs)", "[packing]") {
  // Small boxes: with an edge under three cut-offs the list searches periodic images instead of cells. With N = 2
  // (edge 1.58) and in the slab (x edge 1.83) an edge is below two large diameters, so a sphere can meet more than
  // one image of its partner.
  const PackingSpec specs[] = {make_spec(500, 0.5, 1), make_spec(500, 0.5, 2, 1.4, {1, 1, 2.5}), make_spec(20, 0.5, 3),
                               make_spec(2, 0.5, 4), make_spec(400, 0.5, 5, 1.4, {0.1, 1, 1})};
  for (const auto& spec : specs) {
    CAPTURE(spec.count, spec.seed);
    const Packing p = generate_packing(spec);
    const OverlapStats s = brute_force_overlaps(p);
    CHECK(s.max_fraction <= 1e-3);
    CHECK(p.max_overlap_fraction <= 1e-3);
    CHECK(p.max_overlap_fraction == Approx(s.max_fraction).margin(1e-12));
  }
}

TEST_CASE("Packing: small force-balanced overlaps at phi = 0.68", "[packing]") {
  // Bounds. A disordered jammed bidisperse packing has φ_J ≳ 0.62 whatever the protocol (≈ 0.64 for a quench).
  // Squeezing an overlap-free packing at φ_J affinely to φ gives every contact δ / (r_i + r_j) = 1 − (φ_J / φ)^(1/3),
  // i.e. δ / d_ij = (d_i + d_j)² / (2 d_i d_j) · (1 − (0.62 / 0.68)^(1/3)) ≈ 0.062 for ratio 1.4; relaxing that state
  // can only lower the energy, so the mean overlap of a minimum should stay below this conservative value (the
  // generator gives ≈ 0.02). The largest overlap sits in the broad tail of the contact-force distribution, a few
  // times the mean: allow three times the uniform value (the generator gives 0.08 – 0.14 for N = 500; a random,
  // unrelaxed state gives ≈ 2).
  const double ratio = 1.4;
  const double geometric = (1.0 + ratio) * (1.0 + ratio) / (2.0 * ratio);
  const double uniform = geometric * (1.0 - std::cbrt(0.62 / 0.68));
  for (const std::uint64_t seed : {1, 2}) {
    CAPTURE(seed);
    const Packing p = generate_packing(make_spec(500, 0.68, seed));
    const OverlapStats s = brute_force_overlaps(p);
    CAPTURE(s.max_fraction, s.mean_fraction, s.overlapping);
    CHECK(s.max_fraction > 1e-3);  // above jamming overlaps cannot vanish
    CHECK(s.mean_fraction < uniform);
    CHECK(s.max_fraction < 3.0 * uniform);
    CHECK(p.max_overlap_fraction == Approx(s.max_fraction).epsilon(1e-9));
    // An energy minimum: net forces are small compared with contact forces (≈ 2 for the random initial state).
    CHECK(s.net_force_rms < 0.05 * s.contact_force_rms);
  }
}

TEST_CASE("Packing: overlaps with periodic images in tiny boxes are counted", "[packing]") {
  // N = 2 at φ = 0.73: box edge 1.39 < d_l = 1.4, so the large sphere overlaps its own images whatever the positions.
  const Packing p = generate_packing(make_spec(2, 0.73, 1));
  const OverlapStats s = brute_force_overlaps(p);
  CHECK(s.max_fraction >= 2.0 * (1.4 - p.lengths.x) / 1.4 - 1e-12);
  CHECK(p.max_overlap_fraction == Approx(s.max_fraction).epsilon(1e-9));
  // A thin slab at φ = 0.68 (x edge 1.50): several images of a partner can touch.
  const Packing q = generate_packing(make_spec(300, 0.68, 2, 1.4, {0.1, 1, 1}));
  CHECK(q.lengths.x < 2.0 * 1.4);
  CHECK(q.max_overlap_fraction == Approx(brute_force_overlaps(q).max_fraction).epsilon(1e-9));
}

TEST_CASE("Packing: Q6 of the test's own order parameter code", "[packing]") {
  // Addition theorem: Σ_m Y6m(n̂)² = 13 / (4π) for every direction.
  rheodem::core::Random rng(99);
  for (int trial = 0; trial < 20; ++trial) {
    const Vec3 n{rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)};
    double sum = 0.0;
    for (const double y : real_y6(n)) sum += y * y;
    CHECK(sum == Approx(13.0 / (4.0 * kPi)).epsilon(1e-12));
  }
  // FCC, 4³ cubic cells, spheres touching their 12 nearest neighbours: Q6 = 0.5745.
  const int cells = 4;
  const double a = std::sqrt(2.0);  // nearest-neighbour distance a / √2 = 1 = diameter
  const Vec3 basis[4] = {{0, 0, 0}, {0.5, 0.5, 0}, {0.5, 0, 0.5}, {0, 0.5, 0.5}};
  std::vector<Vec3> x;
  for (int i = 0; i < cells; ++i)
    for (int j = 0; j < cells; ++j)
      for (int k = 0; k < cells; ++k)
        for (const auto& b : basis) x.push_back(a * (Vec3{double(i), double(j), double(k)} + b));
  const std::vector<double> d(x.size(), 1.0);
  const double box = cells * a;
  CHECK(global_q6(x, d, {box, box, box}) == Approx(0.5745).margin(1e-3));
}

TEST_CASE("Packing: no crystalline order (global Q6)", "[packing]") {
  // For N_b randomly oriented bonds Q6 ≈ 1 / √N_b ≈ 0.01 here; FCC gives 0.5745.
  for (const double phi : {0.60, 0.68}) {
    CAPTURE(phi);
    const Packing p = generate_packing(make_spec(2000, phi, 17));
    const double q6 = global_q6(p.positions, p.diameters, p.lengths);
    CAPTURE(q6);
    CHECK(q6 < 0.1);
  }
}

TEST_CASE("Packing: impossible specs throw std::invalid_argument naming the field", "[packing]") {
  using Catch::Matchers::Contains;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (const std::size_t count : {0, 1}) {
    CHECK_THROWS_WITH(generate_packing(make_spec(count, 0.5)), Contains("count"));
    CHECK_THROWS_AS(generate_packing(make_spec(count, 0.5)), std::invalid_argument);
  }
  for (const double phi : {0.0, -0.1, 0.74, 0.8, nan}) {
    CAPTURE(phi);
    CHECK_THROWS_WITH(generate_packing(make_spec(100, phi)), Contains("phi"));
    CHECK_THROWS_AS(generate_packing(make_spec(100, phi)), std::invalid_argument);
  }
  for (const double ratio : {0.0, -1.4, nan, inf}) {
    CAPTURE(ratio);
    CHECK_THROWS_WITH(generate_packing(make_spec(100, 0.5, 1, ratio)), Contains("size_ratio"));
    CHECK_THROWS_AS(generate_packing(make_spec(100, 0.5, 1, ratio)), std::invalid_argument);
  }
  for (const Vec3 aspect : {Vec3{0, 1, 1}, Vec3{1, -1, 1}, Vec3{1, 1, inf}, Vec3{1, nan, 1}}) {
    CHECK_THROWS_WITH(generate_packing(make_spec(100, 0.5, 1, 1.4, aspect)), Contains("aspect"));
    CHECK_THROWS_AS(generate_packing(make_spec(100, 0.5, 1, 1.4, aspect)), std::invalid_argument);
  }
  // A box edge far thinner than a sphere cannot be searched by images.
  CHECK_THROWS_WITH(generate_packing(make_spec(2000, 0.5, 1, 1.4, {1e-4, 1, 1})), Contains("aspect"));
  CHECK_THROWS_AS(generate_packing(make_spec(2000, 0.5, 1, 1.4, {1e-4, 1, 1})), std::invalid_argument);
  // The edges of the allowed ranges are accepted.
  CHECK_NOTHROW(generate_packing(make_spec(2, 0.01)));
  CHECK_NOTHROW(generate_packing(make_spec(50, 0.7399)));
}
