// Steady-state statistics of the microstructure (docs/model.md §M10, §M11; docs/analysis.md): the per-frame fabric
// and radial sums and the per-window correlation sums of analysis/Microstructure.hpp, laid out as flat rows (one a
// frame or window) that ranks fill round robin and add together, turned into means with block errors, normalised
// distributions, c(r) with its fit, and the stress contributions over the same steady state.
//
// A row holds only numbers one frame or window gave, so adding rows that exactly one rank filled (the others hold
// zeros) is exact and the results do not depend on the rank count.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "analysis/BlockAverage.hpp"
#include "analysis/Microstructure.hpp"
#include "core/Box.hpp"
#include "core/Simulation.hpp"

namespace rheodem::analysis {

/// A fabric row: the contact A (9, row-major), the lubrication A (9), the contact and lubricated pair counts.
inline constexpr std::size_t kFabricRowWidth = 20;
/// Fills `row` (kFabricRowWidth numbers) from one frame's fabric.
void fabric_row(const FabricSample& sample, std::span<double> row);

struct FabricStatistics {
  /// series[c][q]: column c of the fabric row of steady pair frame q.
  std::vector<std::vector<double>> series;
  /// Block averages of the 18 tensor components (contact 0-8, lubrication 9-17) over the frames where the network
  /// has pairs; NaN for a network empty in every frame.
  std::vector<MeanError> mean;
  std::array<bool, 2> empty{true, true};  ///< contact, lubrication network without pairs in any frame
  std::size_t frames() const { return series.empty() ? 0 : series[0].size(); }
  const std::vector<double>& pairs(std::size_t network) const { return series[18 + network]; }
};
/// The statistics of `frames` fabric rows laid end to end.
FabricStatistics fabric_statistics(std::span<const double> rows, std::size_t frames);

/// A radial row: the five sums of RadialSums (contact force, contact pairs, lubrication force, lubrication pairs,
/// velocity pairs), `bins` numbers each.
std::size_t radial_row_width(std::size_t bins);
void radial_row(const RadialSums& sums, std::span<double> row);

struct RadialProfiles {
  std::vector<double> theta;              ///< bin centres
  std::vector<double> contact_force;      ///< mean |F^C| per bin, divided by its largest
  std::vector<double> lubrication_force;  ///< mean |F^L| per bin, divided by its largest
  std::vector<double> relative_velocity;  ///< share of the pairs per direction of v'_i − v'_j (sums to 1)
};
/// Adds `frames` radial rows of `bins` bins and normalises them.
RadialProfiles radial_profiles(std::span<const double> rows, std::size_t frames, std::size_t bins);

/// Adds one frame, weighted by `weight`, to the window means of the fluctuating velocities v' = v − u(y): u(y) is
/// the box's streaming velocity (core::Box::streaming_velocity, §M7), so v' is invariant under the Lees–Edwards
/// image shift (v + γ̇ L_y at y + L_y).
void add_fluctuating_velocity(std::span<core::Vec3> mean, std::span<const core::Vec3> x, std::span<const core::Vec3> v,
                              const core::Box& flow, double weight);

/// A correlation row: VelocityCorrelation::Sums of one window, the products then the pair counts (2 bins).
void correlation_row(const VelocityCorrelation::Sums& sums, std::span<double> row);

struct CorrelationResult {
  std::vector<double> r, c, pairs, product;  ///< per bin: centre, c(r) (NaN without pairs), Σ pairs, Σ v̄_i·v̄_j
  std::optional<ExponentialFit> fit;         ///< absent when the fit failed (then fit_error says why)
  std::string fit_error;
  std::string xi_error_method = "fit covariance";
  double fit_covariance_xi_error = 0.0;  ///< ξ's error from the fit's residuals, whatever xi_error_method says
};
/// c(r) over `windows` correlation rows and its exponential fit (§M11): from r = 1 d (closer pairs barely exist) to
/// where c(r) first stops being positive; ξ's error by jackknife over the windows when there are 4 or more.
CorrelationResult correlation_result(std::span<const double> rows, std::size_t windows,
                                     const VelocityCorrelation& correlation, double r_max);

/// The shear-stress contributions over the steady state (the stress records at strain >= from_strain).
struct StressContributions {
  std::vector<std::int64_t> step;
  std::vector<double> strain, sigma_xy, contact, fluid, kinetic;  ///< σ_xy and σ^C_xy, σ^F_xy, σ^K_xy
  std::vector<double> contact_fraction, fluid_fraction;           ///< σ^C_xy/σ_xy, σ^F_xy/σ_xy per record
  std::optional<MeanError> contact_share, fluid_share;            ///< ratios of the means (with 2 or more records)
};
/// `block`: the block length of the errors (the steady state's, 1 without one).
StressContributions stress_contributions(const std::vector<core::StressSample>& samples, double from_strain,
                                         std::size_t block);

}  // namespace rheodem::analysis
