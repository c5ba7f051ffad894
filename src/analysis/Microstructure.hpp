// Microstructure of a sheared suspension (docs/model.md §M11; the paper's Section IV): fabric tensors
// of the contact and lubrication networks, radial distributions of pair forces and relative velocities in the
// flow–gradient plane, and the spatial correlation of window-averaged fluctuating velocities.
//
// Everything here works on one frame (or one window) at a time and returns sums that the caller adds over frames,
// so memory stays at a few frames whatever the length of the run, and the frames can be shared among ranks.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <span>
#include <vector>

#include "core/Box.hpp"
#include "core/Vec3.hpp"

namespace rheodem::analysis {

/// One frame of pair records (run.h5 pairs/, docs/output.md).
struct PairFrame {
  std::int64_t step = 0;
  double strain = 0.0;
  std::vector<std::int64_t> id_i, id_j;
  std::vector<core::Vec3> normal, contact_force, lubrication_force, relative_velocity;
  std::vector<double> gap;
  std::size_t size() const { return gap.size(); }
};

/// Diameter of a particle, by id.
using DiameterOf = std::function<double(std::int64_t)>;

enum class Network { Contact, Lubrication, Neither };
/// Contact network: h < 0; lubrication network: 0 < h ≤ h_out d_ij, with h_out the run's outer lubrication cut-off
/// (fluid.h_outer, 0.05 by default): the network is what the kernel lubricated.
Network network_of(double gap, double d_ij, double h_out);

struct FabricSample {
  core::Tensor3 contact, lubrication;  ///< A = (1/N_c) Σ n n − I/3 (zero for an empty network)
  std::int64_t contacts = 0, lubricated = 0;
};

/// Fabric of both networks in one frame.
FabricSample fabric(const PairFrame& frame, const DiameterOf& diameter, double h_out);
/// A = (1/N) Σ n n − I/3 of a set of unit vectors.
core::Tensor3 fabric_of(std::span<const core::Vec3> normals);

/// Per-angular-bin sums in the flow–gradient (x–y) plane, θ = atan2(y, x) in [0, 2π) from +x towards +y. A pair
/// enters at θ(n_ij) and at θ(−n_ij) (it is the same pair seen from j), and its fluctuating relative velocity
/// v'_i − v'_j both ways, so every distribution has the pair's inversion symmetry.
struct RadialSums {
  explicit RadialSums(std::size_t bins = 72)
      : contact_force(bins),
        contact_pairs(bins),
        lubrication_force(bins),
        lubrication_pairs(bins),
        velocity_pairs(bins) {}
  std::vector<double> contact_force, contact_pairs;          ///< Σ |F^C| and count, contact network
  std::vector<double> lubrication_force, lubrication_pairs;  ///< Σ |F^L| and count, lubrication network
  std::vector<double> velocity_pairs;                        ///< interacting pairs per direction of v'_i − v'_j
  std::size_t bins() const { return contact_force.size(); }
  /// Bin of angle θ (any real angle).
  std::size_t bin_of(double theta) const;
  double centre(std::size_t bin) const;
};

/// Adds one frame. v'_i − v'_j = (v_i − v_j) − γ̇ (r_ij · e_y) e_x with r_ij = n_ij (h + a_i + a_j).
/// `flow`: the run's box, for its streaming velocity.
void add_radial(RadialSums& sums, const PairFrame& frame, const DiameterOf& diameter, const core::Box& flow,
                double h_out);

/// Velocity correlation c(r) = Σ_{i<j} v̄_i·v̄_j δ(r_ij − r) / Σ_{i<j} δ(r_ij − r), with cell binning: the velocities
/// are summed on a periodic grid of cells in the fractional coordinates of the (sheared) cell, the grid's
/// autocorrelation Σ_a V_a·V_{a+Δ} is taken by FFT for every cell displacement Δ at once, and each Δ is binned by
/// its Cartesian length |H Δs|. Pairs within one cell are at r = 0 (binned there after the self terms are taken
/// out); a pair's distance is resolved to about one cell. O(M log M) per window for M cells, instead of O(N²).
class VelocityCorrelation {
 public:
  /// Cells of about `cell` (in d) along each axis of a box of `lengths`; bins of width `bin` up to `r_max`.
  VelocityCorrelation(const core::Vec3& lengths, double cell, double bin, double r_max);

  struct Sums {
    std::vector<double> product;  ///< Σ over pairs in the bin of v̄_i·v̄_j
    std::vector<double> pairs;    ///< pairs in the bin
  };
  /// One window: positions (primary cell, or up to a skin outside), velocities, the box tilt.
  Sums window(std::span<const core::Vec3> x, std::span<const core::Vec3> v, double tilt) const;

  std::size_t bins() const { return bins_; }
  double bin_width() const { return bin_; }
  double centre(std::size_t k) const { return (static_cast<double>(k) + 0.5) * bin_; }
  const std::array<int, 3>& cells() const { return cells_; }

 private:
  core::Vec3 lengths_;
  std::array<int, 3> cells_{};
  double bin_ = 0.5;
  std::size_t bins_ = 0;
};

/// Least-squares fit of C(r) = k exp(−r/ξ) to the points with r in [r_min, r_max] (Gauss–Newton on the
/// unweighted residuals, started from a line through log c), with standard errors from the residual variance and
/// the curvature (JᵀJ)⁻¹.
struct ExponentialFit {
  double k = 0.0, xi = 0.0;
  double k_error = 0.0, xi_error = 0.0;
  double r_min = 0.0, r_max = 0.0;
  std::size_t points = 0;
};
/// Throws std::runtime_error when fewer than 3 points with c > 0 lie in the range.
ExponentialFit fit_exponential(std::span<const double> r, std::span<const double> c, double r_min, double r_max);

}  // namespace rheodem::analysis
