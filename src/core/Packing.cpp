// Random bidisperse packings (docs/model.md §M3): an ideal gas quenched by FIRE minimisation of the overlap energy.
//
// Method
//   1. Species: N_l = round(N / (1 + ratio³)) large spheres (clamped to [1, N − 1]), the rest small, so the two
//      species have equal total volume up to the rounding of N_l; the diameters are Fisher–Yates shuffled.
//   2. Box: edges s · aspect, with s chosen so that Σ π d_i³ / 6 / V = φ.
//   3. Positions: uniform in the box (an ideal gas at the final size and box), so overlaps are large at first.
//   4. Relaxation: minimise the harmonic overlap energy
//          E = ½ Σ_pairs (δ_ij / d_ij)²,   δ_ij = (1 + m)(r_i + r_j) − |r_ij| > 0,   d_ij = d_i d_j / (d_i + d_j),
//      with FIRE (Bitzek et al., PRL 97, 170201, 2006, with the semi-implicit Euler step and parameters of FIRE 2.0,
//      Guénolé et al., Comput. Mater. Sci. 175, 109584, 2020; unit masses) on a half Verlet list with a skin, built
//      from a periodic cell list. Weighting each pair by 1 / d_ij² makes E the sum of squared overlap fractions, the
//      quantity that is reported, so no pair type is favoured.
//      Below jamming the spheres are first inflated by a margin m > 0 (chosen so that (1 + m)³ φ ≈ 0.62, at most
//      0.02). A relaxed inflated packing has every inflated overlap below m (r_i + r_j), hence no overlap at all at
//      true size, and a stage stops as soon as no pair overlaps at true size: max_overlap_fraction is then exactly 0.
//      If the inflated system does not get there (it jams, or the stage hits its cap of 10⁴ steps) m is halved, down
//      to 1e-3, and a last stage runs with m = 1e-9 (m = 0 from φ = 0.655 up, where the margins could only jam). The
//      last stage (≤ 2·10⁴ steps) stops with no overlap, at force balance (rms net force below 1e-2 of the rms
//      contact force: a jammed packing with its overlaps spread as evenly as E allows), or when the contact forces
//      have decayed to round-off.
//   5. Positions are wrapped into [0, L) and max δ / d_ij (true sizes, all periodic images) is measured on a fresh
//      list.
//
// Results and trade-offs (ratio 1.4; measured for N = 500 … 30000)
//   - An infinitely fast quench from an ideal gas (O'Hern et al., PRE 68, 011306, 2003) is the quickest route to a
//     disordered packing and, for a 1 : 1.4 equal-volume mixture, leaves no time for order to grow: global Q6 is
//     0.01 – 0.02, the 1/√(bonds) level of a random structure (FCC: 0.57). The price is that below jamming the
//     structure is that of a relaxed ideal gas, not of an equilibrium hard-sphere fluid (contact correlations
//     differ); shear erases this memory within a few strain units. A slow growth (Lubachevsky–Stillinger-like)
//     protocol would give a denser jammed state and an equilibrated fluid, but costs many more relaxation steps; a
//     quick growth in steps of 0.01 in φ was tried and gave the same overlaps at φ = 0.68 for five times the cost.
//   - φ ≤ 0.635: no overlaps at all (max_overlap_fraction == 0); N = 30000 at φ = 0.6 takes < 1 s.
//   - The jamming density of this protocol is φ_J ≈ 0.64. Around it relaxation slows down critically: some seeds at
//     φ = 0.64 jam (overlaps ~1e-3 d_ij), others end with overlaps at the 1e-9 level of the last margin or none, and
//     N = 30000 takes ≈ 5 s at φ = 0.635 and ≈ 10 s at 0.64 (against 4 – 6 s at 0.68).
//   - Above φ_J overlaps cannot vanish: at φ = 0.68 the mean δ / d_ij is ≈ 0.02 and the maximum 0.08 – 0.17
//     (the tail of the contact force distribution, growing slowly with N). A force tolerance of 1e-3 instead of 1e-2
//     lowers the maximum by only ~0.01 and needs about four times as many steps (with 1e-2: 4 – 6 s for N = 30000).
//   - Serial code with a fixed arithmetic order: one seed gives bitwise identical packings with one compiler and
//     platform; a different floating-point contraction (FMA) setting may change the last bits and then the packing.
//   - An axis shorter than three list cut-offs (≈ 5 d_s for ratio 1.4: tiny N or extreme aspect) is searched over
//     periodic images instead of cells, so a pair can interact through several images. Spheres wider than the box
//     overlap their own images; that overlap is reported but cannot be relaxed.

#include "core/Packing.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/CellGrid.hpp"
#include "core/Random.hpp"

namespace rheodem::core {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kPhiMax = 0.74;

void validate(const PackingSpec& spec) {
  if (spec.count < 2 || spec.count > std::numeric_limits<std::uint32_t>::max() - 1) {
    throw std::invalid_argument("PackingSpec.count must be in [2, 2^32 - 2] (got " + std::to_string(spec.count) + ")");
  }
  if (!(spec.phi > 0.0 && spec.phi < kPhiMax)) {
    throw std::invalid_argument("PackingSpec.phi must lie in the open interval (0, 0.74) (got " +
                                std::to_string(spec.phi) + ")");
  }
  if (!(spec.size_ratio > 0.0) || !std::isfinite(spec.size_ratio)) {
    throw std::invalid_argument("PackingSpec.size_ratio must be positive and finite, in (0, inf) (got " +
                                std::to_string(spec.size_ratio) + ")");
  }
  for (int k = 0; k < 3; ++k) {
    if (!(spec.aspect[k] > 0.0) || !std::isfinite(spec.aspect[k])) {
      throw std::invalid_argument("PackingSpec.aspect components must be positive and finite, in (0, inf) (aspect[" +
                                  std::to_string(k) + "] = " + std::to_string(spec.aspect[k]) + ")");
    }
  }
}

/// Maps x into [0, L). fmod is exact; a tiny negative remainder whose sum with L rounds up to L maps to 0.
double wrap_coordinate(double x, double length) {
  x = std::fmod(x, length);
  if (x < 0.0) x += length;
  if (x >= length) x = 0.0;
  return x;
}

/// Half Verlet list in CSR form over the relaxer's (cell-sorted) particle order: the neighbours j > i of particle i
/// are nbr[start[i] .. start[i+1]); tag[k] = 4 · image code + pair type, and j is seen from i at x[j] + shifts[code].
/// A pair appears once per periodic image of j within the cut-off (more than one only in a box thinner than two
/// cut-offs).
struct VerletList {
  std::vector<std::uint32_t> start;
  std::vector<std::uint32_t> nbr;
  std::vector<std::uint16_t> tag;
  std::vector<Vec3> shifts;
};

/// Particles [begin, end) seen under periodic image `code`.
struct IndexRange {
  std::uint32_t begin, end;
  std::uint16_t code;
};

/// Per pair type t = 2 s_i + s_j (species s = 0 small, 1 large).
struct PairTable {
  std::array<double, 4> contact{};       ///< (1 + m)(r_i + r_j)
  std::array<double, 4> true_contact{};  ///< r_i + r_j
  std::array<double, 4> stiffness{};     ///< 1 / d_ij²
  std::array<double, 4> inv_dij{};       ///< 1 / d_ij
  std::array<double, 4> list_cut2{};     ///< (contact + skin)²
};

/// FIRE minimiser of E = ½ Σ (δ_ij / d_ij)². It owns a copy of the particles, reordered by cell at every list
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
    set_margin(0.0);
  }

  /// Minimises E with the spheres scaled by 1 + margin, from rest, for at most max_iterations FIRE steps. Stops early
  /// when no pair overlaps at the smaller of true and scaled size (kNoOverlap), or at force balance or vanishing
  /// contact forces (kBalanced).
  Outcome relax(double margin, long max_iterations) {
    set_margin(margin);
    const std::size_t n = x_.size();
    std::fill(v_.begin(), v_.end(), Vec3{});
    build_list();
    double dt = kDtStartFraction * dt_max_;
    double alpha = kAlphaStart;
    long uphill_free = 0;  // steps since the power F·v was last ≤ 0
    ForceSummary summary = compute_forces();
    for (long it = 0;; ++it) {
      if (summary.overlaps == 0) return Outcome::kNoOverlap;
      double f2 = 0.0, power = 0.0;
      for (std::size_t i = 0; i < n; ++i) {
        f2 += norm2(f_[i]);
        power += dot(f_[i], v_[i]);
      }
      const double contact_rms2 = summary.contact_f2 / static_cast<double>(summary.overlaps);
      const bool balanced = f2 < kForceTolerance * kForceTolerance * contact_rms2 * static_cast<double>(n);
      if (balanced || contact_rms2 < kVanishingForce * kVanishingForce) return Outcome::kBalanced;
      if (it == max_iterations) return Outcome::kIterationCap;
      if (power > 0.0) {
        if (++uphill_free > kDelay) {
          dt = std::min(dt * kDtGrow, dt_max_);
          alpha *= kAlphaShrink;
        }
      } else {
        uphill_free = 0;
        dt = std::max(dt * kDtShrink, kDtMinFraction * dt_max_);
        alpha = kAlphaStart;
        for (std::size_t i = 0; i < n; ++i) {
          x_[i] -= (0.5 * dt) * v_[i];
          v_[i] = {};
        }
      }
      // Semi-implicit Euler with the FIRE mixing v ← (1 − α) v + α |v| F / |F| applied to the updated velocity. Each
      // particle's step is capped at max_step_ so that the deep overlaps of the initial state cannot fling it away.
      double v2 = 0.0;
      for (std::size_t i = 0; i < n; ++i) {
        v_[i] += dt * f_[i];
        v2 += norm2(v_[i]);
      }
      const double mix = f2 > 0.0 ? alpha * std::sqrt(v2 / f2) : 0.0;
      const double max_step2 = max_step_ * max_step_;
      double max_disp2 = 0.0;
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

  /// Largest δ / d_ij at true size over all pairs and their periodic images, and over each sphere's own images (0 if
  /// none overlap). Rebuilds the list, so it also wraps and re-sorts the particles.
  double max_overlap_fraction() {
    set_margin(0.0);
    build_list();
    // A sphere wider than the shortest box edge overlaps its own image: δ = d − L_min, d_ii = d / 2.
    const double l_min = std::min({lengths_.x, lengths_.y, lengths_.z});
    double worst = 0.0;
    for (std::size_t s = 0; s < 2; ++s) {
      const bool present = std::find(species_.begin(), species_.end(), s) != species_.end();
      if (present) worst = std::max(worst, 2.0 * (diameters_[s] - l_min) / diameters_[s]);
    }
    for (std::size_t i = 0; i < x_.size(); ++i) {
      for (std::uint32_t k = list_.start[i]; k < list_.start[i + 1]; ++k) {
        const std::size_t t = list_.tag[k] & 3u;
        const double r = norm(x_[list_.nbr[k]] + list_.shifts[list_.tag[k] >> 2] - x_[i]);
        worst = std::max(worst, (table_.true_contact[t] - r) * table_.inv_dij[t]);
      }
    }
    return worst;
  }

  /// Positions wrapped into [0, L), in the caller's particle order.
  std::vector<Vec3> positions() const {
    std::vector<Vec3> out(x_.size());
    for (std::size_t i = 0; i < x_.size(); ++i) {
      out[id_[i]] = {wrap_coordinate(x_[i].x, lengths_.x), wrap_coordinate(x_[i].y, lengths_.y),
                     wrap_coordinate(x_[i].z, lengths_.z)};
    }
    return out;
  }

 private:
  // Lengths and times in units of the smaller diameter d_min (unit mass and stiffness 1 / d_ij² give √(m / k) = d_ij).
  static constexpr double kSkin = 0.25;     // Verlet skin
  static constexpr double kMaxStep = 0.05;  // largest displacement of one particle in one step
  static constexpr double kDtMax = 0.25;    // just below the stability limit ≈ 2 / √(2 z k_max) ≈ 0.26 at z ≈ 7
  static constexpr double kDtStartFraction = 0.2, kDtMinFraction = 0.02;
  // FIRE 2.0 recommended N_delay, f_inc, f_dec, α_start and f_α (Guénolé et al. 2020).
  static constexpr long kDelay = 20;
  static constexpr double kDtGrow = 1.1, kDtShrink = 0.5, kAlphaStart = 0.25, kAlphaShrink = 0.99;
  // Balance: rms net force / rms contact force. 1e-3 lowers the largest overlap at φ = 0.68 by only ~0.01.
  static constexpr double kForceTolerance = 1e-2;
  // Contact forces below 1e-12 / d_ij (overlaps ~1e-12 d_ij) are the round-off floor of an unjammed state, which
  // further steps cannot remove; only a run with margin 0 just below jamming can get there.
  static constexpr double kVanishingForce = 1e-12;
  // Periodic images searched on each side along a box edge shorter than three cut-offs; (2 · 8 + 1)³ · 4 pair tags
  // fit the 16-bit tag.
  static constexpr int kMaxImages = 8;

  struct ForceSummary {
    long overlaps = 0;      ///< pairs closer than min(r_i + r_j, (1 + m)(r_i + r_j))
    double contact_f2 = 0;  ///< Σ |f_pair|² over those pairs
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

  /// Net forces f = −∂E/∂x, E = ½ Σ k_t (σ_t − r)² over pairs with r < σ_t (k_t = 1 / d_ij², σ_t = (1 + m)(r_i + r_j)).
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
        if (r2 >= sigma * sigma || r2 == 0.0) continue;  // a branch: cheaper than the division for the ~1/3 apart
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

  /// Wraps the particles into the box, sorts them by cell (x, v, species and id together) and rebuilds the half list
  /// with per-type cut-offs contact + skin.
  ///
  /// An axis at least three cut-offs long is cut into cells no shorter than the cut-off, with a ±1 cell stencil and
  /// periodic wrap; every pair found is then its minimum image. A shorter axis is one cell, and the stencil runs over
  /// the images −n … n with n = ceil(cut / L), so that every image within the cut-off is found (a sphere's own images
  /// are left out: their forces cancel).
  void build_list() {
    for (auto& p : x_) {
      p.x = wrap_coordinate(p.x, lengths_.x);
      p.y = wrap_coordinate(p.y, lengths_.y);
      p.z = wrap_coordinate(p.z, lengths_.z);
    }
    choose_cells();
    sort_by_cell();
    find_pairs();
  }

  /// Cells per axis (no shorter than the list cut-off) or, on an axis shorter than three cut-offs, one cell searched
  /// over the periodic images ±images[k]; and the shift of every image code.
  void choose_cells() {
    for (int k = 0; k < 3; ++k) {
      cells_[k] = static_cast<int>(std::floor(lengths_[k] / list_cut_));
      images_[k] = 1;
      if (cells_[k] < 3) {
        cells_[k] = 1;
        images_[k] = static_cast<int>(std::ceil(list_cut_ / lengths_[k]));
        if (images_[k] > kMaxImages) {
          throw std::invalid_argument("PackingSpec.aspect: box edge " + std::to_string(lengths_[k]) + " is below 1/" +
                                      std::to_string(kMaxImages) + " of the neighbour cut-off " +
                                      std::to_string(list_cut_) + "; use a less extreme aspect or more spheres");
        }
      }
    }
    // Cells are z-fastest (the pair search merges consecutive z cells into one index range): the shared cell index
    // with its axes given in the order z, y, x.
    grid_ = CellGrid{{cells_[2], cells_[1], cells_[0]}};
    const std::array<int, 3> width{2 * images_[0] + 1, 2 * images_[1] + 1, 2 * images_[2] + 1};
    list_.shifts.resize(static_cast<std::size_t>(width[0]) * static_cast<std::size_t>(width[1]) *
                        static_cast<std::size_t>(width[2]));
    for (int ix = -images_[0]; ix <= images_[0]; ++ix) {
      for (int iy = -images_[1]; iy <= images_[1]; ++iy) {
        for (int iz = -images_[2]; iz <= images_[2]; ++iz) {
          list_.shifts[static_cast<std::size_t>(image_code(ix, iy, iz))] = {ix * lengths_.x, iy * lengths_.y,
                                                                            iz * lengths_.z};
        }
      }
    }
  }

  int image_code(int ix, int iy, int iz) const {
    const int wy = 2 * images_[1] + 1, wz = 2 * images_[2] + 1;
    return ((ix + images_[0]) * wy + (iy + images_[1])) * wz + (iz + images_[2]);
  }
  std::size_t cell_index(int cx, int cy, int cz) const { return grid_.index(cz, cy, cx); }

  /// Stable counting sort of x, v, species and id by cell.
  void sort_by_cell() {
    const std::size_t n = x_.size();
    auto cell_coord = [&](double value, int k) { return grid_.coordinate(value * cells_[k] / lengths_[k], 2 - k); };
    cell_start_.assign(grid_.count() + 1, 0);
    owner_.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      owner_[i] = static_cast<std::uint32_t>(
          cell_index(cell_coord(x_[i].x, 0), cell_coord(x_[i].y, 1), cell_coord(x_[i].z, 2)));
      ++cell_start_[owner_[i] + 1];
    }
    for (std::size_t c = 0; c + 1 < cell_start_.size(); ++c) cell_start_[c + 1] += cell_start_[c];
    fill_.assign(cell_start_.begin(), cell_start_.end() - 1);
    reference_.resize(n);
    scratch_v_.resize(n);
    scratch_species_.resize(n);
    scratch_id_.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint32_t to = fill_[owner_[i]]++;
      reference_[to] = x_[i];
      scratch_v_[to] = v_[i];
      scratch_species_[to] = species_[i];
      scratch_id_[to] = id_[i];
    }
    x_ = reference_;
    v_.swap(scratch_v_);
    species_.swap(scratch_species_);
    id_.swap(scratch_id_);
  }

  // Stencil along one axis from cell c: (neighbour cell, image) pairs.
  struct Step {
    int cell, image;
  };
  using Stencil = std::array<Step, 2 * kMaxImages + 1>;
  std::size_t stencil(int c, int k, Stencil& out) const {
    std::size_t m = 0;
    if (cells_[k] == 1) {
      for (int e = -images_[k]; e <= images_[k]; ++e) out[m++] = {0, e};
    } else {
      for (int a = -1; a <= 1; ++a) {
        const int image = c + a < 0 ? -1 : (c + a >= cells_[k] ? 1 : 0);
        out[m++] = {c + a - image * cells_[k], image};
      }
    }
    return m;
  }

  /// The index ranges (with their image code) of the cells in the stencil of cell (cx, cy, cz). Particles of a cell
  /// are contiguous and cells are z-fastest, so consecutive z cells with the same image merge into one range, and
  /// "j > i" is a range start.
  void stencil_ranges(const Stencil& sx, std::size_t mx, const Stencil& sy, std::size_t my, const Stencil& sz,
                      std::size_t mz) {
    ranges_.clear();
    for (std::size_t a = 0; a < mx; ++a) {
      for (std::size_t b = 0; b < my; ++b) {
        for (std::size_t c = 0; c < mz; ++c) {
          const std::uint32_t begin = cell_start_[cell_index(sx[a].cell, sy[b].cell, sz[c].cell)];
          const std::uint32_t end = cell_start_[cell_index(sx[a].cell, sy[b].cell, sz[c].cell) + 1];
          const auto code = static_cast<std::uint16_t>(image_code(sx[a].image, sy[b].image, sz[c].image));
          if (!ranges_.empty() && ranges_.back().end == begin && ranges_.back().code == code) {
            ranges_.back().end = end;  // extend the previous range along z
          } else {
            ranges_.push_back({begin, end, code});
          }
        }
      }
    }
  }

  /// The half list with per-type cut-offs contact + skin, cell by cell.
  void find_pairs() {
    Stencil sx{}, sy{}, sz{};
    list_.start.assign(x_.size() + 1, 0);
    list_.nbr.clear();
    list_.tag.clear();
    for (int cx = 0; cx < cells_[0]; ++cx) {
      const std::size_t mx = stencil(cx, 0, sx);
      for (int cy = 0; cy < cells_[1]; ++cy) {
        const std::size_t my = stencil(cy, 1, sy);
        for (int cz = 0; cz < cells_[2]; ++cz) {
          stencil_ranges(sx, mx, sy, my, sz, stencil(cz, 2, sz));
          const std::size_t home = cell_index(cx, cy, cz);
          for (std::uint32_t i = cell_start_[home]; i < cell_start_[home + 1]; ++i) {
            const Vec3 xi = x_[i];
            const std::size_t si = 2u * species_[i];
            for (const auto& range : ranges_) {
              const Vec3 shift = list_.shifts[range.code];
              // On a one-cell axis the home cell comes back under other images: j > i there too (a pair is listed
              // once per image from its lower index; a sphere's own images are skipped).
              for (std::uint32_t j = std::max(i + 1, range.begin); j < range.end; ++j) {
                const std::size_t t = si + species_[j];
                if (norm2(x_[j] + shift - xi) < table_.list_cut2[t]) {
                  list_.nbr.push_back(j);
                  list_.tag.push_back(static_cast<std::uint16_t>(4 * range.code + t));
                }
              }
            }
            list_.start[i + 1] = static_cast<std::uint32_t>(list_.nbr.size());
          }
        }
      }
    }
  }

  Vec3 lengths_;
  std::array<double, 2> diameters_;
  std::vector<Vec3> x_, v_, f_, reference_;  // reference_: positions at the last list build
  std::vector<std::uint8_t> species_;
  std::vector<std::uint32_t> id_;
  // Scratch for build_list, kept to avoid reallocation.
  std::vector<IndexRange> ranges_;
  std::vector<std::uint32_t> cell_start_, owner_, fill_, scratch_id_;
  std::vector<Vec3> scratch_v_;
  std::vector<std::uint8_t> scratch_species_;
  double skin_ = 0.0, max_step_ = 0.0, dt_max_ = 0.0, list_cut_ = 0.0;
  std::array<int, 3> cells_{}, images_{};  // images_: stencil half-width in periodic images on a one-cell axis
  CellGrid grid_;
  PairTable table_;
  VerletList list_;
};

}  // namespace

std::size_t large_sphere_count(std::size_t count, double size_ratio) {
  const double n_large_exact = static_cast<double>(count) / (1.0 + size_ratio * size_ratio * size_ratio);
  return std::clamp<std::size_t>(static_cast<std::size_t>(std::llround(n_large_exact)), 1, count - 1);
}

Vec3 packing_box(const PackingSpec& spec) {
  validate(spec);
  const std::size_t n_large = large_sphere_count(spec.count, spec.size_ratio);
  const double ratio3 = spec.size_ratio * spec.size_ratio * spec.size_ratio;
  const double solid = kPi / 6.0 * (static_cast<double>(spec.count - n_large) + static_cast<double>(n_large) * ratio3);
  const double scale = std::cbrt(solid / spec.phi / (spec.aspect.x * spec.aspect.y * spec.aspect.z));
  return scale * spec.aspect;
}

Packing generate_packing(const PackingSpec& spec) {
  validate(spec);
  const std::size_t n = spec.count;
  const double ratio = spec.size_ratio;
  const std::array<double, 2> diameters{1.0, ratio};

  // Species: equal total volume, N_l = round(N / (1 + ratio³)), each species present at least once; shuffled.
  const std::size_t n_large = large_sphere_count(n, ratio);
  std::vector<std::uint8_t> species(n, 0);
  std::fill(species.begin(), species.begin() + static_cast<std::ptrdiff_t>(n_large), std::uint8_t{1});
  Random rng(spec.seed);
  for (std::size_t i = n - 1; i > 0; --i) std::swap(species[i], species[rng.below(i + 1)]);

  // Box: aspect scaled so that Σ π d³ / 6 / V = φ.
  double solid = 0.0;
  for (const auto s : species) solid += kPi / 6.0 * diameters[s] * diameters[s] * diameters[s];
  const double scale = std::cbrt(solid / spec.phi / (spec.aspect.x * spec.aspect.y * spec.aspect.z));
  Packing packing;
  packing.lengths = scale * spec.aspect;

  std::vector<Vec3> x(n);
  for (auto& p : x) {
    p.x = rng.uniform(0.0, packing.lengths.x);
    p.y = rng.uniform(0.0, packing.lengths.y);
    p.z = rng.uniform(0.0, packing.lengths.z);
  }

  // Margin ladder (see the file comment). Above kPhiNoMargin the inflated stages would only jam: go straight to m = 0.
  // The last stage keeps a margin at round-off level: an unjammed packing then ends with exactly no overlap rather
  // than with the ~1e-12 residue where contact forces stop moving anything; a jammed one changes by ~1e-9 d_ij.
  constexpr double kPhiInflated = 0.62, kPhiNoMargin = 0.655, kMaxMargin = 0.02, kMinMargin = 1e-3;
  constexpr double kRoundOffMargin = 1e-9;
  constexpr long kStageIterations = 10000, kFinalIterations = 20000;
  OverlapRelaxer relaxer(packing.lengths, diameters, species, std::move(x));
  bool overlap_free = false;
  if (spec.phi < kPhiNoMargin) {
    for (double margin = std::clamp(std::cbrt(kPhiInflated / spec.phi) - 1.0, kMinMargin, kMaxMargin);
         margin >= kMinMargin && !overlap_free; margin *= 0.5) {
      overlap_free = relaxer.relax(margin, kStageIterations) == OverlapRelaxer::Outcome::kNoOverlap;
    }
  }
  if (!overlap_free) relaxer.relax(spec.phi < kPhiNoMargin ? kRoundOffMargin : 0.0, kFinalIterations);

  packing.max_overlap_fraction = relaxer.max_overlap_fraction();
  packing.positions = relaxer.positions();
  packing.diameters.resize(n);
  for (std::size_t i = 0; i < n; ++i) packing.diameters[i] = diameters[species[i]];
  return packing;
}

}  // namespace rheodem::core
