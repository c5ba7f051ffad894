// Microstructure analysis with known answers: fabric of isotropic, aligned and sheared networks; radial histograms
// of pairs at known angles; velocity correlation of an uncorrelated field and of a field with a known exponential
// correlation length; the exponential fit itself.
#include <catch2/catch.hpp>
#include <cmath>
#include <complex>
#include <numbers>
#include <unsupported/Eigen/FFT>

#include "analysis/Microstructure.hpp"
#include "analysis/Regime.hpp"
#include "core/Random.hpp"

using namespace rheodem;
using analysis::PairFrame;
using core::Vec3;

namespace {

Vec3 random_unit(core::Random& rng) {
  // Uniform on the sphere: z uniform in [−1, 1], azimuth uniform.
  const double z = 2.0 * rng.uniform() - 1.0, phi = 2.0 * std::numbers::pi * rng.uniform();
  const double s = std::sqrt(1.0 - z * z);
  return {s * std::cos(phi), s * std::sin(phi), z};
}

double gaussian(core::Random& rng) {
  const double u = 1.0 - rng.uniform(), v = rng.uniform();
  return std::sqrt(-2.0 * std::log(u)) * std::cos(2.0 * std::numbers::pi * v);
}

/// A pair frame of equal spheres (d = 1) with the given normals, gaps and forces.
PairFrame frame_of(const std::vector<Vec3>& normals, double gap, const Vec3& force = {1.0, 0.0, 0.0}) {
  PairFrame f;
  for (std::size_t k = 0; k < normals.size(); ++k) {
    f.id_i.push_back(static_cast<std::int64_t>(2 * k));
    f.id_j.push_back(static_cast<std::int64_t>(2 * k + 1));
    f.normal.push_back(normals[k]);
    f.gap.push_back(gap);
    f.contact_force.push_back(gap < 0 ? force : Vec3{});
    f.lubrication_force.push_back(gap > 0 ? force : Vec3{});
    f.relative_velocity.push_back({});
  }
  return f;
}

const analysis::DiameterOf unit_diameter = [](std::int64_t) { return 1.0; };

}  // namespace

TEST_CASE("an isotropic random contact network has zero fabric within its statistical error", "[analysis]") {
  core::Random rng(11);
  std::vector<Vec3> normals(20000);
  for (auto& n : normals) n = random_unit(rng);
  const analysis::FabricSample a = analysis::fabric(frame_of(normals, -0.01), unit_diameter, 0.05);
  CHECK(a.contacts == 20000);
  CHECK(a.lubricated == 0);
  const double n = static_cast<double>(normals.size());
  // Standard deviations of the mean of n_a n_b over the sphere: off-diagonal sqrt(1/15 / N), diagonal sqrt(4/45 / N).
  for (int p = 0; p < 3; ++p)
    for (int q = 0; q < 3; ++q) {
      const double sigma = std::sqrt((p == q ? 4.0 / 45.0 : 1.0 / 15.0) / n);
      INFO("A(" << p << "," << q << ") = " << a.contact(p, q) << ", sigma " << sigma);
      CHECK(std::abs(a.contact(p, q)) < 4.0 * sigma);
    }
  CHECK(std::abs(a.contact.trace()) < 1e-12);  // traceless by construction
}

TEST_CASE("contacts all along one direction give A = nn - I/3 exactly", "[analysis]") {
  const Vec3 n = (1.0 / std::sqrt(14.0)) * Vec3{1.0, -2.0, 3.0};
  const analysis::FabricSample a = analysis::fabric(frame_of(std::vector<Vec3>(7, n), -0.02), unit_diameter, 0.05);
  for (int p = 0; p < 3; ++p)
    for (int q = 0; q < 3; ++q)
      CHECK(a.contact(p, q) == Approx(n[p] * n[q] - (p == q ? 1.0 / 3.0 : 0.0)).margin(1e-15));
  CHECK(a.lubrication.trace() == 0.0);  // an empty network has zero fabric
}

TEST_CASE("a sheared frame with contacts along the compressive axis has A_12 < 0, lubrication on the other",
          "[analysis]") {
  core::Random rng(5);
  std::vector<Vec3> compressive, extensional;
  for (int k = 0; k < 500; ++k) {
    // Around (1, −1, 0)/√2 (the compressive axis of simple shear with flow x, gradient y) with some scatter.
    Vec3 c{1.0 + 0.3 * gaussian(rng), -1.0 + 0.3 * gaussian(rng), 0.3 * gaussian(rng)};
    Vec3 e{1.0 + 0.3 * gaussian(rng), 1.0 + 0.3 * gaussian(rng), 0.3 * gaussian(rng)};
    compressive.push_back((1.0 / norm(c)) * c);
    extensional.push_back((1.0 / norm(e)) * e);
  }
  PairFrame f = frame_of(compressive, -0.01);
  const PairFrame lub = frame_of(extensional, 0.01);  // 0 < h = 0.01 ≤ 0.05 d_ij = 0.025
  for (std::size_t k = 0; k < lub.size(); ++k) {
    f.id_i.push_back(lub.id_i[k] + 10000);
    f.id_j.push_back(lub.id_j[k] + 10000);
    f.normal.push_back(lub.normal[k]);
    f.gap.push_back(lub.gap[k]);
    f.contact_force.push_back({});
    f.lubrication_force.push_back(lub.lubrication_force[k]);
    f.relative_velocity.push_back({});
  }
  const analysis::FabricSample a = analysis::fabric(f, unit_diameter, 0.05);
  CHECK(a.contacts == 500);
  CHECK(a.lubricated == 500);
  CHECK(a.contact(0, 1) < -0.3);
  CHECK(a.lubrication(0, 1) > 0.3);
  // Beyond the lubrication range (h > 0.05 d_ij) a pair is in neither network.
  CHECK(analysis::network_of(0.026, 0.5, 0.05) == analysis::Network::Neither);
  CHECK(analysis::network_of(0.025, 0.5, 0.05) == analysis::Network::Lubrication);
  CHECK(analysis::network_of(-1e-9, 0.5, 0.05) == analysis::Network::Contact);
  // The window is the run's fluid.h_outer: with 0.1 the same pairs at 0.026 < h <= 0.05 are lubricated.
  CHECK(analysis::network_of(0.026, 0.5, 0.1) == analysis::Network::Lubrication);
  CHECK(analysis::network_of(0.051, 0.5, 0.1) == analysis::Network::Neither);
  const PairFrame wide = frame_of(extensional, 0.04);  // 0.025 < h = 0.04 <= 0.1 d_ij = 0.05
  CHECK(analysis::fabric(wide, unit_diameter, 0.05).lubricated == 0);
  CHECK(analysis::fabric(wide, unit_diameter, 0.1).lubricated == 500);
}

TEST_CASE("radial histograms put pairs at known angles into the right bins, both ways", "[analysis]") {
  const std::size_t bins = 36;  // 10° each
  auto unit_at = [](double degrees) {
    const double t = degrees * std::numbers::pi / 180.0;
    return Vec3{std::cos(t), std::sin(t), 0.0};
  };
  // Contacts at 35° (bin 3) with |F| = 2 and at 125° (bin 12) with |F| = 1; lubrication at 275° (bin 27).
  PairFrame f = frame_of({unit_at(35.0), unit_at(35.0), unit_at(125.0)}, -0.01, {2.0, 0.0, 0.0});
  f.contact_force[2] = {0.0, 1.0, 0.0};
  const PairFrame lub = frame_of({unit_at(275.0)}, 0.01, {0.0, 0.0, 3.0});
  f.id_i.push_back(100), f.id_j.push_back(101), f.normal.push_back(lub.normal[0]), f.gap.push_back(0.01);
  f.contact_force.push_back({}), f.lubrication_force.push_back({0.0, 0.0, 3.0});
  // Relative velocities: pair 0 moves apart along 80° (bin 8) in the fluctuating frame: with γ̇ = 0.1 and
  // r_y = sin 35° (h + 1), v_i − v_j = v' + γ̇ r_y e_x.
  f.relative_velocity = {Vec3{}, Vec3{}, Vec3{}, Vec3{}};
  const double gammadot = 0.1, r_y = std::sin(35.0 * std::numbers::pi / 180.0) * (1.0 - 0.01);
  f.relative_velocity[0] = unit_at(80.0) + Vec3{gammadot * r_y, 0.0, 0.0};
  f.relative_velocity[1] = unit_at(80.0) + Vec3{gammadot * r_y, 0.0, 0.0};
  f.relative_velocity[2] = unit_at(80.0) + Vec3{gammadot * std::sin(125.0 * std::numbers::pi / 180.0) * 0.99, 0.0, 0.0};
  f.relative_velocity[3] = unit_at(80.0) + Vec3{gammadot * std::sin(275.0 * std::numbers::pi / 180.0) * 1.01, 0.0, 0.0};

  analysis::RadialSums sums(bins);
  analysis::add_radial(sums, f, unit_diameter, core::Box({10.0, 10.0, 10.0}, gammadot), 0.05);
  for (std::size_t b = 0; b < bins; ++b) {
    INFO("bin " << b);
    const double contacts = b == 3 || b == 21 ? 2.0 : (b == 12 || b == 30 ? 1.0 : 0.0);
    CHECK(sums.contact_pairs[b] == contacts);
    CHECK(sums.contact_force[b] == Approx(b == 3 || b == 21 ? 4.0 : contacts).margin(1e-12));
    const double lubricated = b == 27 || b == 9 ? 1.0 : 0.0;
    CHECK(sums.lubrication_pairs[b] == lubricated);
    CHECK(sums.lubrication_force[b] == Approx(3.0 * lubricated).margin(1e-12));
    CHECK(sums.velocity_pairs[b] == (b == 8 || b == 26 ? 4.0 : 0.0));
  }
  CHECK(sums.bin_of(-0.01) == bins - 1);
  CHECK(sums.bin_of(2.0 * std::numbers::pi + 0.01) == 0);
  CHECK(sums.centre(3) == Approx(35.0 * std::numbers::pi / 180.0));
}

TEST_CASE("an uncorrelated velocity field gives c(r > 0) = 0 within its statistical error", "[analysis]") {
  core::Random rng(3);
  const Vec3 lengths{20.0, 20.0, 20.0};
  std::vector<Vec3> x(20000), v(20000);
  for (std::size_t i = 0; i < x.size(); ++i) {
    x[i] = {lengths.x * rng.uniform(), lengths.y * rng.uniform(), lengths.z * rng.uniform()};
    v[i] = {gaussian(rng), gaussian(rng), gaussian(rng)};
  }
  const analysis::VelocityCorrelation corr(lengths, 0.5, 0.5, 10.0);
  const auto sums = corr.window(x, v, 3.0);  // a tilted cell: the grid is in its fractional coordinates
  double all_pairs = 0.0;
  for (std::size_t b = 0; b < corr.bins(); ++b) {
    all_pairs += sums.pairs[b];
    if (sums.pairs[b] < 100) continue;
    // v_i·v_j of independent unit Gaussians has variance 3.
    const double c = sums.product[b] / sums.pairs[b], sigma = std::sqrt(3.0 / sums.pairs[b]);
    INFO("r = " << corr.centre(b) << ": c = " << c << ", sigma " << sigma);
    CHECK(std::abs(c) < 5.0 * sigma);
  }
  // Pairs within r_max: about N²/2 × (4/3 π r_max³) / V.
  const double expected = 0.5 * 20000.0 * 20000.0 * (4.0 / 3.0 * std::numbers::pi * 1000.0) / 8000.0;
  CHECK(all_pairs == Approx(expected).epsilon(0.03));
}

TEST_CASE("the cell-binned correlation equals the all-pairs sum for particles at cell centres", "[analysis]") {
  core::Random rng(9);
  const Vec3 lengths{6.0, 6.0, 6.0};
  const analysis::VelocityCorrelation corr(lengths, 0.5, 0.5, 3.0);
  std::vector<Vec3> x(300), v(300);
  for (std::size_t i = 0; i < x.size(); ++i) {
    const auto cell = [&](double l) { return (std::floor(rng.uniform() * 12.0) + 0.5) * l / 12.0; };
    x[i] = {cell(lengths.x), cell(lengths.y), cell(lengths.z)};
    v[i] = {gaussian(rng), gaussian(rng), gaussian(rng)};
  }
  const auto sums = corr.window(x, v, 0.0);
  std::vector<double> product(corr.bins(), 0.0), pairs(corr.bins(), 0.0);
  for (std::size_t i = 0; i < x.size(); ++i)
    for (std::size_t j = i + 1; j < x.size(); ++j) {
      Vec3 d = x[i] - x[j];
      for (int a = 0; a < 3; ++a) d[a] -= lengths[a] * std::round(d[a] / lengths[a]);
      const auto b = static_cast<std::size_t>(norm(d) / 0.5 + 1e-9);
      if (b >= corr.bins()) continue;
      product[b] += dot(v[i], v[j]);
      pairs[b] += 1.0;
    }
  for (std::size_t b = 0; b < corr.bins(); ++b) {
    INFO("bin " << b);
    CHECK(sums.pairs[b] == pairs[b]);
    CHECK(sums.product[b] == Approx(product[b]).margin(1e-9));
  }
}

TEST_CASE("a field with a known exponential correlation length gives it back within 10%", "[analysis]") {
  // A Gaussian random field on a periodic grid with covariance e^{−r/ξ}: spectrum 8π ξ³ / (1 + k²ξ²)², filtered
  // white noise by FFT; particles at random points take the value of their grid cell (one cell = the analysis
  // cell). Averaged over independent windows, as the analysis averages over time.
  const double xi = 2.5, l = 24.0, h = 0.5;
  const int m = static_cast<int>(l / h);
  const Vec3 lengths{l, l, l};
  core::Random rng(21);
  const analysis::VelocityCorrelation corr(lengths, h, 0.5, 0.5 * l);
  std::vector<double> product(corr.bins(), 0.0), pairs(corr.bins(), 0.0);
  Eigen::FFT<double> fft;
  const auto mm = static_cast<std::size_t>(m);
  for (int window = 0; window < 4; ++window) {
    std::vector<std::vector<double>> field(3);
    for (auto& component : field) {
      std::vector<std::complex<double>> grid(mm * mm * mm);
      for (auto& g : grid) g = gaussian(rng);
      auto transform = [&](bool inverse) {
        std::vector<std::complex<double>> line(mm), out;
        const std::size_t stride[3] = {1, mm, mm * mm};
        for (int axis = 0; axis < 3; ++axis)
          for (std::size_t base = 0; base < grid.size(); ++base) {
            if ((base / stride[axis]) % mm != 0) continue;
            for (std::size_t k = 0; k < mm; ++k) line[k] = grid[base + k * stride[axis]];
            if (inverse)
              fft.inv(out, line);
            else
              fft.fwd(out, line);
            for (std::size_t k = 0; k < mm; ++k) grid[base + k * stride[axis]] = out[k];
          }
      };
      transform(false);
      for (std::size_t kz = 0; kz < mm; ++kz)
        for (std::size_t ky = 0; ky < mm; ++ky)
          for (std::size_t kx = 0; kx < mm; ++kx) {
            auto wave = [&](std::size_t k) {
              const double kk = static_cast<double>(k < mm / 2 ? static_cast<long>(k) : static_cast<long>(k) - m);
              return 2.0 * std::numbers::pi * kk / l;
            };
            const double k2 = wave(kx) * wave(kx) + wave(ky) * wave(ky) + wave(kz) * wave(kz);
            const double spectrum = 8.0 * std::numbers::pi * xi * xi * xi / std::pow(1.0 + k2 * xi * xi, 2.0);
            grid[(kz * mm + ky) * mm + kx] *= std::sqrt(spectrum / (h * h * h));
          }
      transform(true);
      component.resize(grid.size());
      for (std::size_t c = 0; c < grid.size(); ++c) component[c] = grid[c].real();
    }
    std::vector<Vec3> x(30000), v(30000);
    for (std::size_t i = 0; i < x.size(); ++i) {
      x[i] = {l * rng.uniform(), l * rng.uniform(), l * rng.uniform()};
      const std::size_t c = (static_cast<std::size_t>(x[i].z / h) * mm + static_cast<std::size_t>(x[i].y / h)) * mm +
                            static_cast<std::size_t>(x[i].x / h);
      v[i] = {field[0][c], field[1][c], field[2][c]};
    }
    const auto sums = corr.window(x, v, 0.0);
    for (std::size_t b = 0; b < corr.bins(); ++b) product[b] += sums.product[b], pairs[b] += sums.pairs[b];
  }
  std::vector<double> r(corr.bins()), c(corr.bins());
  for (std::size_t b = 0; b < corr.bins(); ++b) {
    r[b] = corr.centre(b);
    c[b] = pairs[b] > 0 ? product[b] / pairs[b] : 0.0;
  }
  const analysis::ExponentialFit fit = analysis::fit_exponential(r, c, 1.0, 3.0 * xi);
  INFO("xi = " << fit.xi << " +- " << fit.xi_error << ", k = " << fit.k);
  CHECK(std::abs(fit.xi - xi) < 0.1 * xi);
  CHECK(fit.xi_error > 0.0);
}

TEST_CASE("the exponential fit recovers k and xi of exact data and rejects too few points", "[analysis]") {
  std::vector<double> r, c;
  for (int k = 0; k < 20; ++k) {
    r.push_back(0.25 + 0.5 * k);
    c.push_back(0.7 * std::exp(-r.back() / 1.8));
  }
  const analysis::ExponentialFit fit = analysis::fit_exponential(r, c, 0.0, 100.0);
  CHECK(fit.xi == Approx(1.8).epsilon(1e-9));
  CHECK(fit.k == Approx(0.7).epsilon(1e-9));
  CHECK(fit.points == 20);
  CHECK_THROWS_WITH(analysis::fit_exponential(r, c, 0.0, 0.8), Catch::Contains("fewer than 3 positive points"));
}

TEST_CASE("the flow regime follows the model's dominant pressure term", "[analysis]") {
  CHECK(analysis::classify_regime(0.50, 1e-4, 2.15e-3).name == "viscous");  // St = 0.05
  CHECK(analysis::classify_regime(0.50, 1e-3, 1e-5).name == "inertial");    // St = 100
  CHECK(analysis::classify_regime(0.62, 1e-5, 2.15e-3).name == "quasistatic");
  CHECK(analysis::classify_regime(0.62, 0.3, 5e-5).name == "intermediate");  // soft, small eta
  CHECK(analysis::classify_regime(0.62, 0.3, 1e-2).name == "soft viscous");  // soft, large eta
  const auto p = analysis::model_pressure({0.5, 1e-4, 2.15e-3}, {});
  CHECK(p.total == Approx(1.0 / (1.0 / p.hard() + 1.0 / p.soft())));
  CHECK(analysis::classify_regime(0.50, 1e-4, 2.15e-3).rule.find("St") != std::string::npos);
}
