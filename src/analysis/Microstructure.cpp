#include "analysis/Microstructure.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>
#include <stdexcept>
#include <unsupported/Eigen/FFT>

namespace rheodem::analysis {

using core::Tensor3;
using core::Vec3;

Network network_of(double gap, double d_ij, double h_out) {
  if (gap < 0.0) return Network::Contact;
  if (gap > 0.0 && gap <= h_out * d_ij) return Network::Lubrication;
  return Network::Neither;
}

Tensor3 fabric_of(std::span<const Vec3> normals) {
  Tensor3 a;
  if (normals.empty()) return a;
  for (const Vec3& n : normals) a.add_outer(n, n);
  a *= 1.0 / static_cast<double>(normals.size());
  for (int k = 0; k < 3; ++k) a(k, k) -= 1.0 / 3.0;
  return a;
}

FabricSample fabric(const PairFrame& frame, const DiameterOf& diameter, double h_out) {
  std::vector<Vec3> contact, lubrication;
  for (std::size_t p = 0; p < frame.size(); ++p) {
    const double di = diameter(frame.id_i[p]), dj = diameter(frame.id_j[p]);
    switch (network_of(frame.gap[p], di * dj / (di + dj), h_out)) {
      case Network::Contact:
        contact.push_back(frame.normal[p]);
        break;
      case Network::Lubrication:
        lubrication.push_back(frame.normal[p]);
        break;
      case Network::Neither:
        break;
    }
  }
  FabricSample s;
  s.contact = fabric_of(contact);
  s.lubrication = fabric_of(lubrication);
  s.contacts = static_cast<std::int64_t>(contact.size());
  s.lubricated = static_cast<std::int64_t>(lubrication.size());
  return s;
}

std::size_t RadialSums::bin_of(double theta) const {
  const double two_pi = 2.0 * std::numbers::pi;
  double t = std::fmod(theta, two_pi);
  if (t < 0.0) t += two_pi;
  return std::min(bins() - 1, static_cast<std::size_t>(t / two_pi * static_cast<double>(bins())));
}

double RadialSums::centre(std::size_t bin) const {
  return (static_cast<double>(bin) + 0.5) * 2.0 * std::numbers::pi / static_cast<double>(bins());
}

void add_radial(RadialSums& sums, const PairFrame& frame, const DiameterOf& diameter, const core::Box& flow,
                double h_out) {
  for (std::size_t p = 0; p < frame.size(); ++p) {
    const double di = diameter(frame.id_i[p]), dj = diameter(frame.id_j[p]);
    const Network network = network_of(frame.gap[p], di * dj / (di + dj), h_out);
    if (network == Network::Neither) continue;
    const Vec3& n = frame.normal[p];
    const double theta = std::atan2(n.y, n.x);
    for (const double angle : {theta, theta + std::numbers::pi}) {
      const std::size_t b = sums.bin_of(angle);
      if (network == Network::Contact) {
        sums.contact_force[b] += norm(frame.contact_force[p]);
        sums.contact_pairs[b] += 1.0;
      } else {
        sums.lubrication_force[b] += norm(frame.lubrication_force[p]);
        sums.lubrication_pairs[b] += 1.0;
      }
    }
    const double r_y = n.y * (frame.gap[p] + 0.5 * (di + dj));
    // Less the streaming part u(y_i) − u(y_j) (§M7).
    const Vec3 dv = frame.relative_velocity[p] - flow.streaming_velocity_difference(r_y);
    if (dv.x == 0.0 && dv.y == 0.0) continue;
    const double phi = std::atan2(dv.y, dv.x);
    sums.velocity_pairs[sums.bin_of(phi)] += 1.0;
    sums.velocity_pairs[sums.bin_of(phi + std::numbers::pi)] += 1.0;
  }
}

VelocityCorrelation::VelocityCorrelation(const Vec3& lengths, double cell, double bin, double r_max)
    : lengths_(lengths), bin_(bin) {
  if (!(cell > 0.0) || !(bin > 0.0) || !(r_max > 0.0))
    throw std::invalid_argument("velocity correlation: cell, bin and r_max must be positive");
  for (int a = 0; a < 3; ++a) {
    // An even count keeps the FFT lengths friendly; at least 4 cells per axis.
    int m = std::max(4, static_cast<int>(std::lround(lengths[a] / cell)));
    m += m % 2;
    cells_[static_cast<std::size_t>(a)] = m;
  }
  bins_ = static_cast<std::size_t>(std::ceil(r_max / bin_));
}

namespace {

/// In-place 3D FFT of a complex grid (x fastest) by 1D transforms along each axis.
void fft3(std::vector<std::complex<double>>& grid, const std::array<int, 3>& m, bool inverse) {
  Eigen::FFT<double> fft;
  std::vector<std::complex<double>> line, out;
  const std::size_t nx = static_cast<std::size_t>(m[0]), ny = static_cast<std::size_t>(m[1]),
                    nz = static_cast<std::size_t>(m[2]);
  const std::size_t stride[3] = {1, nx, nx * ny};
  const std::size_t length[3] = {nx, ny, nz};
  for (int axis = 0; axis < 3; ++axis) {
    const std::size_t n = length[axis], s = stride[axis];
    line.resize(n);
    for (std::size_t base = 0; base < grid.size(); ++base) {
      // `base` is the first element of a line along `axis` when its coordinate on that axis is 0.
      if ((base / s) % n != 0) continue;
      for (std::size_t k = 0; k < n; ++k) line[k] = grid[base + k * s];
      if (inverse)
        fft.inv(out, line);
      else
        fft.fwd(out, line);
      for (std::size_t k = 0; k < n; ++k) grid[base + k * s] = out[k];
    }
  }
}

/// Σ_a f_a g_{a+Δ} for every Δ, for real fields given as complex grids (transformed in place).
std::vector<double> autocorrelation(std::vector<std::vector<std::complex<double>>>& fields,
                                    const std::array<int, 3>& m) {
  std::vector<std::complex<double>> power(fields.front().size(), 0.0);
  for (auto& f : fields) {
    fft3(f, m, false);
    for (std::size_t k = 0; k < f.size(); ++k) power[k] += std::norm(f[k]);
  }
  fft3(power, m, true);  // Eigen's inverse is scaled by 1/n per axis: the plain sum over a
  std::vector<double> out(power.size());
  for (std::size_t k = 0; k < power.size(); ++k) out[k] = power[k].real();
  return out;
}

}  // namespace

VelocityCorrelation::Sums VelocityCorrelation::window(std::span<const Vec3> x, std::span<const Vec3> v,
                                                      double tilt) const {
  const std::size_t nx = static_cast<std::size_t>(cells_[0]), ny = static_cast<std::size_t>(cells_[1]),
                    nz = static_cast<std::size_t>(cells_[2]);
  const std::size_t cells = nx * ny * nz;
  std::vector<std::vector<std::complex<double>>> velocity(3, std::vector<std::complex<double>>(cells, 0.0));
  std::vector<std::vector<std::complex<double>>> count(1, std::vector<std::complex<double>>(cells, 0.0));
  double self_product = 0.0;
  auto cell_index = [](double s, std::size_t m) {
    double f = s - std::floor(s);  // periodic: fractional coordinate in [0, 1)
    return std::min(m - 1, static_cast<std::size_t>(f * static_cast<double>(m)));
  };
  for (std::size_t i = 0; i < x.size(); ++i) {
    // Fractional coordinates of the cell sheared about its mid-plane (core/Box.hpp).
    const double sy = x[i].y / lengths_.y;
    const double sx = (x[i].x - tilt * (sy - 0.5)) / lengths_.x, sz = x[i].z / lengths_.z;
    const std::size_t c = (cell_index(sz, nz) * ny + cell_index(sy, ny)) * nx + cell_index(sx, nx);
    for (int a = 0; a < 3; ++a) velocity[static_cast<std::size_t>(a)][c] += v[i][a];
    count[0][c] += 1.0;
    self_product += dot(v[i], v[i]);
  }
  const std::vector<double> product = autocorrelation(velocity, cells_);
  const std::vector<double> pairs = autocorrelation(count, cells_);

  Sums sums;
  sums.product.assign(bins_, 0.0);
  sums.pairs.assign(bins_, 0.0);
  auto wrapped = [](std::size_t k, std::size_t m) {  // displacement in cells, in [−m/2, m/2)
    const auto d = static_cast<long>(k);
    const auto half = static_cast<long>(m / 2);
    return static_cast<double>(d >= half ? d - static_cast<long>(m) : d) / static_cast<double>(m);
  };
  for (std::size_t kz = 0; kz < nz; ++kz) {
    const double dz = lengths_.z * wrapped(kz, nz);
    for (std::size_t ky = 0; ky < ny; ++ky) {
      const double dsy = wrapped(ky, ny);
      const double dy = lengths_.y * dsy;
      for (std::size_t kx = 0; kx < nx; ++kx) {
        const double dx = lengths_.x * wrapped(kx, nx) + tilt * dsy;
        const double r = std::sqrt(dx * dx + dy * dy + dz * dz);
        const auto b = static_cast<std::size_t>(r / bin_);
        if (b >= bins_) continue;
        const std::size_t c = (kz * ny + ky) * nx + kx;
        double p = product[c], n = pairs[c];
        if (c == 0) {  // the same cell: take out each particle's pairing with itself
          p -= self_product;
          n -= static_cast<double>(x.size());
        }
        sums.product[b] += p;
        sums.pairs[b] += n;
      }
    }
  }
  // Ordered pairs (i, j) and (j, i) were both counted: halve to pairs i < j (round the counts, which the FFT gives
  // to round-off).
  for (std::size_t b = 0; b < bins_; ++b) {
    sums.product[b] *= 0.5;
    sums.pairs[b] = std::round(0.5 * sums.pairs[b]);
  }
  return sums;
}

ExponentialFit fit_exponential(std::span<const double> r, std::span<const double> c, double r_min, double r_max) {
  std::vector<double> rr, cc;
  for (std::size_t k = 0; k < r.size(); ++k) {
    if (r[k] < r_min || r[k] > r_max || !std::isfinite(c[k])) continue;
    rr.push_back(r[k]);
    cc.push_back(c[k]);
  }
  // Start from a straight line through log c of the positive points.
  Eigen::MatrixXd a(0, 2);
  std::vector<double> lr, lc;
  for (std::size_t k = 0; k < rr.size(); ++k)
    if (cc[k] > 0.0) lr.push_back(rr[k]), lc.push_back(std::log(cc[k]));
  if (lr.size() < 3)
    throw std::runtime_error("velocity correlation: fewer than 3 positive points of c(r) between r = " +
                             std::to_string(r_min) + " and " + std::to_string(r_max) + " to fit k exp(-r/xi)");
  a.resize(static_cast<Eigen::Index>(lr.size()), 2);
  Eigen::VectorXd b(static_cast<Eigen::Index>(lr.size()));
  for (std::size_t k = 0; k < lr.size(); ++k) {
    a(static_cast<Eigen::Index>(k), 0) = 1.0;
    a(static_cast<Eigen::Index>(k), 1) = lr[k];
    b(static_cast<Eigen::Index>(k)) = lc[k];
  }
  const Eigen::Vector2d line = a.colPivHouseholderQr().solve(b);
  double k = std::exp(line(0)), xi = line(1) < 0.0 ? -1.0 / line(1) : (r_max - r_min);
  const auto n = static_cast<Eigen::Index>(rr.size());
  Eigen::MatrixXd jac(n, 2);
  Eigen::VectorXd res(n);
  auto evaluate = [&](double kk, double xx) {
    for (Eigen::Index q = 0; q < n; ++q) {
      const double e = std::exp(-rr[static_cast<std::size_t>(q)] / xx);
      res(q) = cc[static_cast<std::size_t>(q)] - kk * e;
      jac(q, 0) = e;
      jac(q, 1) = kk * e * rr[static_cast<std::size_t>(q)] / (xx * xx);
    }
    return res.squaredNorm();
  };
  // Gauss–Newton with step halving (Levenberg–Marquardt would do too; the start is already close).
  double cost = evaluate(k, xi);
  for (int iteration = 0; iteration < 100; ++iteration) {
    const Eigen::Vector2d step = (jac.transpose() * jac).ldlt().solve(jac.transpose() * res);
    double scale = 1.0, trial = cost;
    double k_new = k, xi_new = xi;
    for (int h = 0; h < 30; ++h, scale *= 0.5) {
      k_new = k + scale * step(0);
      xi_new = xi + scale * step(1);
      if (xi_new <= 0.0) continue;
      trial = evaluate(k_new, xi_new);
      if (trial <= cost) break;
    }
    if (!(trial <= cost) || xi_new <= 0.0) break;
    const bool converged = std::abs(xi_new - xi) <= 1e-12 * xi && std::abs(k_new - k) <= 1e-12 * std::abs(k);
    k = k_new, xi = xi_new, cost = trial;
    if (converged) break;
  }
  cost = evaluate(k, xi);
  ExponentialFit fit;
  fit.k = k;
  fit.xi = xi;
  fit.r_min = r_min;
  fit.r_max = r_max;
  fit.points = rr.size();
  if (n > 2) {
    const Eigen::Matrix2d covariance = (jac.transpose() * jac).inverse() * (cost / static_cast<double>(n - 2));
    fit.k_error = std::sqrt(std::max(0.0, covariance(0, 0)));
    fit.xi_error = std::sqrt(std::max(0.0, covariance(1, 1)));
  }
  return fit;
}

}  // namespace rheodem::analysis
