// Random bidisperse packings (PHYSICS.md, "Packing"): instantaneous quench of an ideal gas by FIRE energy minimisation.
//
// Method
//   1. Species: N_l = round(N / (1 + ratio³)) large spheres (clamped to [1, N − 1]), the rest small, so both species
//      have (nearly) equal total volume; the list of diameters is Fisher–Yates shuffled with the seeded RNG.
//   2. Box: edges s·aspect with s chosen so that Σ π d_i³ / 6 / V = φ.
//   3. Positions: uniform in the box (a Poisson "ideal gas" at the final size), so overlaps are large at first.
//   4. Relaxation: minimise the harmonic overlap energy
//          E = ½ Σ_pairs (δ_ij / d_ij)²,   δ_ij = (1 + m)(r_i + r_j) − |r_ij| > 0,   d_ij = d_i d_j / (d_i + d_j),
//      with FIRE 2.0 (Guénolé et al., Comput. Mater. Sci. 175, 109584, 2020; semi-implicit Euler, unit masses) on a
//      half Verlet list with a skin, built from a periodic cell list. Weighting each pair by 1 / d_ij² makes E the
//      sum of squared overlap fractions, the quantity that is reported, so small–small contacts are not favoured.
//      The spheres are inflated by a margin m > 0 at first: a minimum of the inflated system in which every
//      inflated overlap is below m (r_i + r_j) has *no* overlap at true size, so below jamming the loop stops as
//      soon as no true overlap is left and max_overlap_fraction is exactly 0. If the inflated system jams, m is
//      halved (down to 1e-3) and finally set to 0; at m = 0 the run stops at a force-balanced minimum (rms net force
//      below 1e-3 of the rms contact force), which is the state with the overlaps of a jammed packing at φ.
//   5. Positions are wrapped into [0, L) and max δ / d_ij (true sizes, minimum image) is measured on a fresh list.
//
// Trade-offs
//   - An infinitely fast quench from a random state (O'Hern et al., PRE 68, 011306, 2003) is the quickest route to a
//     disordered packing and, with a 1 : 1.4 equal-volume mixture, cannot crystallise: there is no dynamics that
//     would let order grow. The price is that the structure below jamming is that of a relaxed ideal gas, not of an
//     equilibrium hard-sphere fluid (pair correlations differ at contact); shear erases this memory within a few
//     strain units. A growth (Lubachevsky–Stillinger-like) protocol gives an equilibrated fluid but costs far more
//     relaxation steps and, if slow enough, risks crystallising.
//   - The jamming density of this protocol is φ_J ≈ 0.64–0.65. Above it overlaps cannot vanish; they are spread as
//     evenly as harmonic energy minimisation allows, but the maximum is a few times the mean. Between ≈ 0.62 and φ_J
//     convergence slows down critically; each relaxation stage is capped, so there a few tiny overlaps may remain
//     (reported in max_overlap_fraction) rather than the run taking minutes.
//   - Everything is serial and the arithmetic order is fixed, so a seed gives bitwise identical packings on one
//     platform and compiler; different floating-point contraction (FMA) settings may change the last bits.
//   - Pairs interact through their minimum image only. In a box with an edge shorter than three list cut-offs the
//     neighbour list falls back to an O(N²) minimum-image search (only tiny systems reach this branch).
#include "core/Packing.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>
#ifdef PACKING_DEBUG
#include <cstdio>
#include <chrono>
#include <cstdlib>
#endif

#include "core/Random.hpp"

namespace rheodem::core {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kPhiMax = 0.74;

void validate(const PackingSpec& spec) {
  if (spec.count < 2) {
    throw std::invalid_argument("PackingSpec.count must be at least 2 (got " + std::to_string(spec.count) + ")");
  }
  if (!(spec.phi > 0.0 && spec.phi < kPhiMax)) {
    throw std::invalid_argument("PackingSpec.phi must lie in the open interval (0, 0.74) (got " +
                                std::to_string(spec.phi) + ")");
  }
  if (!(spec.size_ratio > 0.0) || !std::isfinite(spec.size_ratio)) {
    throw std::invalid_argument("PackingSpec.size_ratio must be positive and finite (got " +
                                std::to_string(spec.size_ratio) + ")");
  }
  for (int k = 0; k < 3; ++k) {
    if (!(spec.aspect[k] > 0.0) || !std::isfinite(spec.aspect[k])) {
      throw std::invalid_argument("PackingSpec.aspect components must be positive and finite (aspect[" +
                                  std::to_string(k) + "] = " + std::to_string(spec.aspect[k]) + ")");
    }
  }
}

/// Maps x into [0, L): fmod is exact, and a tiny negative value whose sum with L rounds to L goes to 0.
double wrap_coordinate(double x, double length) {
  x = std::fmod(x, length);
  if (x < 0.0) x += length;
  if (x >= length) x = 0.0;
  return x;
}

/// Half Verlet list in CSR form over the relaxer's (cell-sorted) particle order: the neighbours j > i of particle i
/// are nbr[start[i] .. start[i+1]); tag[k] = 4 · image code + pair type, and j is seen from i at x[j] + shifts[code].
struct VerletList {
  std::vector<std::uint32_t> start;
  std::vector<std::uint32_t> nbr;
  std::vector<std::uint8_t> tag;
  std::array<Vec3, 27> shifts{};
};

/// Per pair type t = 2 s_i + s_j (s = 0 small, 1 large).
struct PairTable {
  std::array<double, 4> contact{};       ///< (1 + m)(r_i + r_j)
  std::array<double, 4> true_contact{};  ///< r_i + r_j
  std::array<double, 4> stiffness{};     ///< 1 / d_ij²
  std::array<double, 4> inv_dij{};       ///< 1 / d_ij
  std::array<double, 4> list_cut2{};     ///< (contact + skin)²
};

/// FIRE minimiser of E = ½ Σ (δ_ij / d_ij)². It keeps its own copy of the particles, reordered by cell at every list
/// rebuild so that neighbours are close in memory; id_ maps back to the caller's order.
class OverlapRelaxer {
 public:
  enum class Outcome { kNoOverlap, kBalanced, kIterationCap };

  OverlapRelaxer(const Vec3& lengths, const std::array<double, 2>& diameters, std::vector<std::uint8_t> species,
                 std::vector<Vec3> positions)
      : lengths_(lengths), diameters_(diameters), x_(std::move(positions)), species_(std::move(species)) {
    const std::size_t n = x_.size();
    v_.assign(n, Vec3{});
    f_.assign(n, Vec3{});
    id_.resize(n);
    for (std::size_t i = 0; i < n; ++i) id_[i] = static_cast<std::uint32_t>(i);
    const double d_min = std::min(diameters[0], diameters[1]);
    skin_ = kSkin * d_min;
    max_step_ = kMaxStep * d_min;
    dt_max_ = kDtMax * d_min;
#ifdef PACKING_DEBUG
    if (std::getenv("DTMAX")) dt_max_ = std::atof(std::getenv("DTMAX"));
    if (std::getenv("MAXSTEP")) max_step_ = std::atof(std::getenv("MAXSTEP"));
    if (std::getenv("SKIN")) skin_ = std::atof(std::getenv("SKIN"));
#endif
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        for (int c = 0; c < 3; ++c)
          list_.shifts[static_cast<std::size_t>(9 * a + 3 * b + c)] = {(a - 1) * lengths.x, (b - 1) * lengths.y,
                                                                        (c - 1) * lengths.z};
    set_margin(0.0);
  }

  /// Minimises E with the spheres scaled by 1 + margin, from rest, for at most max_iterations FIRE steps. Stops early
  /// when no pair overlaps at the smaller of true and scaled size (kNoOverlap) or at force balance (kBalanced).
  Outcome relax(double margin, long max_iterations) {
    set_margin(margin);
    const std::size_t n = x_.size();
    std::fill(v_.begin(), v_.end(), Vec3{});
    build_list();
    double dt = kDtStartFraction * dt_max_;
    double alpha = kAlphaStart;
    long since_negative = 0;
    ForceSummary summary = compute_forces();
    for (long it = 0;; ++it) {
      if (summary.overlaps == 0) return Outcome::kNoOverlap;
      double f2 = 0.0, power = 0.0;
      for (std::size_t i = 0; i < n; ++i) {
        f2 += norm2(f_[i]);
        power += dot(f_[i], v_[i]);
      }
      // Force balance: rms net force per particle below kForceTolerance × rms contact force.
      const double contact_rms2 = summary.contact_f2 / static_cast<double>(summary.overlaps);
      const bool balanced = f2 < kForceTolerance * kForceTolerance * contact_rms2 * static_cast<double>(n);
#ifdef PACKING_DEBUG
      if ((std::getenv("VERB") && it % 500 == 0) || balanced || it == max_iterations)
        std::fprintf(stderr, "m=%g it=%ld overlaps=%ld frms=%g crms=%g builds=%ld dt=%g pairs=%zu\n", margin, it,
                     summary.overlaps, std::sqrt(f2 / n), std::sqrt(contact_rms2), builds_, dt, list_.nbr.size());
#endif
      if (balanced) return Outcome::kBalanced;
      if (it == max_iterations) return Outcome::kIterationCap;
      if (power > 0.0) {
        if (++since_negative > kDelay) {
          dt = std::min(dt * kDtGrow, dt_max_);
          alpha *= kAlphaShrink;
        }
      } else {
        since_negative = 0;
        dt = std::max(dt * kDtShrink, kDtMinFraction * dt_max_);
        alpha = kAlphaStart;
        for (std::size_t i = 0; i < n; ++i) {
          x_[i] -= (0.5 * dt) * v_[i];
          v_[i] = {};
        }
      }
      // Semi-implicit Euler with the FIRE mixing v <- (1 - alpha) v + alpha |v| F / |F| on the updated velocity; each
      // particle's step is capped at max_step_ so that the deep overlaps of the initial state cannot fling it away.
      double v2 = 0.0;
      for (std::size_t i = 0; i < n; ++i) {
        v_[i] += dt * f_[i];
        v2 += norm2(v_[i]);
      }
      const double mix = f2 > 0.0 ? alpha * std::sqrt(v2 / f2) : 0.0;
      double max_disp2 = 0.0;
      const double max_step2 = max_step_ * max_step_;
      for (std::size_t i = 0; i < n; ++i) {
        v_[i] = (1.0 - alpha) * v_[i] + mix * f_[i];
        Vec3 step = dt * v_[i];
        const double s2 = norm2(step);
        if (s2 > max_step2) {
          const double shrink = max_step_ / std::sqrt(s2);
          step *= shrink;
          v_[i] *= shrink;
        }
        x_[i] += step;
        max_disp2 = std::max(max_disp2, norm2(x_[i] - reference_[i]));
      }
      if (max_disp2 > 0.25 * skin_ * skin_) build_list();
      summary = compute_forces();
    }
  }

  /// Largest δ / d_ij at true size over all minimum-image pairs (0 if none overlap), positions wrapped.
  double max_overlap_fraction() {
    set_margin(0.0);
    build_list();
#ifdef PACKING_DEBUG
    if (std::getenv("BENCHF")) {
      double best_f = 1e9, best_b = 1e9;
      for (int rep = 0; rep < 7; ++rep) {
        auto t0 = std::chrono::steady_clock::now();
        for (int r = 0; r < 50; ++r) compute_forces();
        auto t1 = std::chrono::steady_clock::now();
        for (int r = 0; r < 5; ++r) build_list();
        auto t2 = std::chrono::steady_clock::now();
        best_f = std::min(best_f, std::chrono::duration<double>(t1 - t0).count() * 20);
        best_b = std::min(best_b, std::chrono::duration<double>(t2 - t1).count() * 200);
      }
      std::fprintf(stderr, "force %.3f ms  build %.3f ms pairs %zu\n", best_f, best_b, list_.nbr.size());
    }
#endif
    double worst = 0.0;
    for (std::size_t i = 0; i < x_.size(); ++i) {
      for (std::uint32_t k = list_.start[i]; k < list_.start[i + 1]; ++k) {
        const std::size_t t = list_.tag[k] & 3u;
        const double r = norm(x_[list_.nbr[k]] + list_.shifts[list_.tag[k] >> 2] - x_[i]);
        worst = std::max(worst, (table_.true_contact[t] - r) * table_.inv_dij[t]);
      }
    }
    return worst;
  }

  /// Wrapped positions in the caller's particle order.
  std::vector<Vec3> positions() const {
    std::vector<Vec3> out(x_.size());
    for (std::size_t i = 0; i < x_.size(); ++i) {
      out[id_[i]] = {wrap_coordinate(x_[i].x, lengths_.x), wrap_coordinate(x_[i].y, lengths_.y),
                     wrap_coordinate(x_[i].z, lengths_.z)};
    }
    return out;
  }

 private:
  // Lengths in units of the smaller diameter, times in units of sqrt(m d²/k) with unit mass.
  static constexpr double kSkin = 0.25;    // Verlet skin
  static constexpr double kMaxStep = 0.05;  // largest displacement of one particle in one step
  static constexpr double kDtMax = 0.25;   // below the stability limit ≈ 2 / sqrt(2 z k_max) of the stiffest mode
  static constexpr double kDtStartFraction = 0.2, kDtMinFraction = 0.02;
  static constexpr double kDtGrow = 1.1, kDtShrink = 0.5;
#ifdef PACKING_DEBUG
  const long kDelay = std::getenv("DELAY") ? std::atol(std::getenv("DELAY")) : 5;
  const double kAlphaStart = std::getenv("ASTART") ? std::atof(std::getenv("ASTART")) : 0.1;
  const double kForceTolerance = std::getenv("FTOL") ? std::atof(std::getenv("FTOL")) : 1e-2;
#else
  static constexpr long kDelay = 5;
  static constexpr double kAlphaStart = 0.1;
  static constexpr double kForceTolerance = 1e-2;  // rms net force / rms contact force at balance
#endif
  static constexpr double kAlphaShrink = 0.99;

  struct ForceSummary {
    long overlaps = 0;      ///< pairs closer than min(r_i + r_j, (1 + m)(r_i + r_j))
    double contact_f2 = 0;  ///< Σ |f_pair|² over those pairs (where r < (1 + m)(r_i + r_j))
  };

  void set_margin(double margin) {
    for (std::size_t si = 0; si < 2; ++si) {
      for (std::size_t sj = 0; sj < 2; ++sj) {
        const std::size_t t = 2 * si + sj;
        const double di = diameters_[si], dj = diameters_[sj];
        const double dij = di * dj / (di + dj);
        table_.true_contact[t] = 0.5 * (di + dj);
        table_.contact[t] = (1.0 + margin) * table_.true_contact[t];
        table_.stiffness[t] = 1.0 / (dij * dij);
        table_.inv_dij[t] = 1.0 / dij;
        const double cut = table_.contact[t] + skin_;
        table_.list_cut2[t] = cut * cut;
      }
    }
    list_cut_ = std::sqrt(*std::max_element(table_.list_cut2.begin(), table_.list_cut2.end()));
  }

  /// Net forces f = −∂E/∂x.
  ForceSummary compute_forces() {
    std::fill(f_.begin(), f_.end(), Vec3{});
    ForceSummary s;
    const std::size_t n = x_.size();
    for (std::size_t i = 0; i < n; ++i) {
      const Vec3 xi = x_[i];
      Vec3 fi{};
      for (std::uint32_t k = list_.start[i]; k < list_.start[i + 1]; ++k) {
        const std::uint32_t j = list_.nbr[k];
        const std::size_t t = list_.tag[k] & 3u;
        const Vec3 d = x_[j] + list_.shifts[list_.tag[k] >> 2] - xi;
        const double r2 = norm2(d);
        const double sigma = table_.contact[t];
        if (r2 >= sigma * sigma || r2 == 0.0) continue;
        const double r = std::sqrt(r2);
        if (r >= sigma) continue;  // r² < σ² can still round to r = σ: no force, no contact
        const double magnitude = table_.stiffness[t] * (sigma - r);  // −∂E/∂r
        // With margin ≤ 0 every contact is an overlap at true size; with margin > 0 only those below r_i + r_j.
        if (r < table_.true_contact[t]) {
          ++s.overlaps;
          s.contact_f2 += magnitude * magnitude;
        }
        const Vec3 fij = (magnitude / r) * d;  // force on j
        fi -= fij;
        f_[j] += fij;
      }
      f_[i] += fi;
    }
    return s;
  }

  /// Wraps the particles into the box, sorts them by cell and rebuilds the half list (per-pair cut contact + skin).
  void build_list() {
#ifdef PACKING_DEBUG
    ++builds_;
#endif
    const std::size_t n = x_.size();
    for (auto& p : x_) {
      p.x = wrap_coordinate(p.x, lengths_.x);
      p.y = wrap_coordinate(p.y, lengths_.y);
      p.z = wrap_coordinate(p.z, lengths_.z);
    }
    std::array<int, 3> cells{};
    bool use_cells = true;
    for (int k = 0; k < 3; ++k) {
      cells[k] = static_cast<int>(std::floor(lengths_[k] / list_cut_));
      if (cells[k] < 3) use_cells = false;  // the 27-cell stencil would visit a cell twice
    }
    list_.start.assign(n + 1, 0);
    list_.nbr.clear();
    list_.tag.clear();
    if (!use_cells) {
      reference_ = x_;
      build_brute_force();
      return;
    }
    auto cell_coord = [&](double value, int k) {
      return std::min(static_cast<int>(value * cells[k] / lengths_[k]), cells[k] - 1);
    };
    auto cell_index = [&](int cx, int cy, int cz) {
      return (static_cast<std::size_t>(cx) * static_cast<std::size_t>(cells[1]) + static_cast<std::size_t>(cy)) *
                 static_cast<std::size_t>(cells[2]) +
             static_cast<std::size_t>(cz);
    };
    // Stable counting sort by cell; x, v, species and id are permuted together.
    const std::size_t n_cells = static_cast<std::size_t>(cells[0]) * static_cast<std::size_t>(cells[1]) *
                                static_cast<std::size_t>(cells[2]);
    cell_start_.assign(n_cells + 1, 0);
    owner_.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      owner_[i] = static_cast<std::uint32_t>(
          cell_index(cell_coord(x_[i].x, 0), cell_coord(x_[i].y, 1), cell_coord(x_[i].z, 2)));
      ++cell_start_[owner_[i] + 1];
    }
    for (std::size_t c = 0; c < n_cells; ++c) cell_start_[c + 1] += cell_start_[c];
    {
      std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
      reference_.resize(n);
      std::vector<Vec3> v(n);
      std::vector<std::uint8_t> species(n);
      std::vector<std::uint32_t> id(n);
      for (std::size_t i = 0; i < n; ++i) {
        const std::uint32_t to = fill[owner_[i]]++;
        reference_[to] = x_[i];
        v[to] = v_[i];
        species[to] = species_[i];
        id[to] = id_[i];
      }
      x_ = reference_;
      v_.swap(v);
      species_.swap(species);
      id_.swap(id);
    }
    // Particles of a cell are contiguous and cells are z-fastest, so the three z-neighbours of a column are one index
    // range unless the stencil crosses the z boundary; "j > i" is then a range start. At most 9 × 2 ranges per cell.
    struct Range {
      std::uint32_t begin, end;
      std::uint8_t code;
    };
    std::array<Range, 18> ranges{};
    for (int cx = 0; cx < cells[0]; ++cx) {
      for (int cy = 0; cy < cells[1]; ++cy) {
        for (int cz = 0; cz < cells[2]; ++cz) {
          std::size_t n_ranges = 0;
          for (int a = -1; a <= 1; ++a) {
            for (int b = -1; b <= 1; ++b) {
              const int ix = cx + a < 0 ? -1 : (cx + a >= cells[0] ? 1 : 0);
              const int iy = cy + b < 0 ? -1 : (cy + b >= cells[1] ? 1 : 0);
              const int nx = cx + a - ix * cells[0], ny = cy + b - iy * cells[1];
              auto add = [&](int z_lo, int z_hi, int iz) {  // cells z_lo .. z_hi of column (nx, ny), image iz
                ranges[n_ranges++] = {cell_start_[cell_index(nx, ny, z_lo)], cell_start_[cell_index(nx, ny, z_hi) + 1],
                                      static_cast<std::uint8_t>(9 * (ix + 1) + 3 * (iy + 1) + (iz + 1))};
              };
              if (cz == 0) {
                add(cells[2] - 1, cells[2] - 1, -1);
                add(0, 1, 0);
              } else if (cz == cells[2] - 1) {
                add(cz - 1, cz, 0);
                add(0, 0, 1);
              } else {
                add(cz - 1, cz + 1, 0);
              }
            }
          }
          const std::size_t home = cell_index(cx, cy, cz);
          for (std::uint32_t i = cell_start_[home]; i < cell_start_[home + 1]; ++i) {
            const Vec3 xi = x_[i];
            const std::size_t si = 2u * species_[i];
            for (std::size_t w = 0; w < n_ranges; ++w) {
              const Vec3 shift = list_.shifts[ranges[w].code];
              for (std::uint32_t j = std::max(i + 1, ranges[w].begin); j < ranges[w].end; ++j) {
                const std::size_t t = si + species_[j];
                if (norm2(x_[j] + shift - xi) < table_.list_cut2[t]) {
                  list_.nbr.push_back(j);
                  list_.tag.push_back(static_cast<std::uint8_t>(4 * ranges[w].code + t));
                }
              }
            }
            list_.start[i + 1] = static_cast<std::uint32_t>(list_.nbr.size());
          }
        }
      }
    }
  }

  /// O(N²) minimum-image list for boxes too small for the cell stencil.
  void build_brute_force() {
    const std::size_t n = x_.size();
    for (std::size_t i = 0; i < n; ++i) {
      for (std::size_t j = i + 1; j < n; ++j) {
        const Vec3 d = x_[j] - x_[i];
        int image[3];
        for (int k = 0; k < 3; ++k) image[k] = d[k] > 0.5 * lengths_[k] ? -1 : (d[k] < -0.5 * lengths_[k] ? 1 : 0);
        const auto code = static_cast<std::uint8_t>(9 * (image[0] + 1) + 3 * (image[1] + 1) + (image[2] + 1));
        const std::size_t t = 2u * species_[i] + species_[j];
        if (norm2(d + list_.shifts[code]) < table_.list_cut2[t]) {
          list_.nbr.push_back(static_cast<std::uint32_t>(j));
          list_.tag.push_back(static_cast<std::uint8_t>(4 * code + t));
        }
      }
      list_.start[i + 1] = static_cast<std::uint32_t>(list_.nbr.size());
    }
  }

  Vec3 lengths_;
  std::array<double, 2> diameters_;
  std::vector<Vec3> x_, v_, f_, reference_;
  std::vector<std::uint8_t> species_;
  std::vector<std::uint32_t> id_;
  std::vector<std::uint32_t> cell_start_, owner_;
  double skin_ = 0.0, max_step_ = 0.0, dt_max_ = 0.0, list_cut_ = 0.0;
  PairTable table_;
  VerletList list_;
#ifdef PACKING_DEBUG
  long builds_ = 0;
#endif
};

}  // namespace

Packing generate_packing(const PackingSpec& spec) {
  validate(spec);
  const std::size_t n = spec.count;
  const double ratio = spec.size_ratio;
  const std::array<double, 2> diameters{1.0, ratio};

  // Species: equal total volume, N_l = round(N / (1 + ratio³)), each species present at least once.
  const double n_large_exact = static_cast<double>(n) / (1.0 + ratio * ratio * ratio);
  const auto n_large = std::clamp<std::size_t>(static_cast<std::size_t>(std::llround(n_large_exact)), 1, n - 1);
  std::vector<std::uint8_t> species(n, 0);
  std::fill(species.begin(), species.begin() + static_cast<std::ptrdiff_t>(n_large), std::uint8_t{1});
  Random rng(spec.seed);
  for (std::size_t i = n - 1; i > 0; --i) std::swap(species[i], species[rng.below(i + 1)]);

  // Box: scaled aspect with Σ π d³ / 6 / V = φ.
  double solid = 0.0;
  for (const auto s : species) solid += kPi / 6.0 * diameters[s] * diameters[s] * diameters[s];
  const double volume = solid / spec.phi;
  const double scale = std::cbrt(volume / (spec.aspect.x * spec.aspect.y * spec.aspect.z));
  Packing packing;
  packing.lengths = scale * spec.aspect;

  std::vector<Vec3> x(n);
  for (auto& p : x) {
    p.x = rng.uniform(0.0, packing.lengths.x);
    p.y = rng.uniform(0.0, packing.lengths.y);
    p.z = rng.uniform(0.0, packing.lengths.z);
  }

  // Margin ladder: start inflated so that a relaxed dilute packing has no true overlaps; halve on jamming.
  OverlapRelaxer relaxer(packing.lengths, diameters, species, std::move(x));
  constexpr double kPhiInflated = 0.62, kMaxMargin = 0.02, kMinMargin = 1e-3;
  constexpr long kStageIterations = 20000, kFinalIterations = 50000;
  double margin = std::min(kMaxMargin, std::cbrt(kPhiInflated / spec.phi) - 1.0);
  bool done = false;
  while (margin >= kMinMargin && !done) {
    done = relaxer.relax(margin, kStageIterations) == OverlapRelaxer::Outcome::kNoOverlap;
    margin *= 0.5;
  }
  if (!done) relaxer.relax(0.0, kFinalIterations);

  packing.max_overlap_fraction = relaxer.max_overlap_fraction();
  packing.positions = relaxer.positions();
  packing.diameters.resize(n);
  for (std::size_t i = 0; i < n; ++i) packing.diameters[i] = diameters[species[i]];
  return packing;
}

}  // namespace rheodem::core
