// When is a sheared run steady, and when is it accurate enough to stop (docs/model.md §M12)?
//
// The end of the start-up transient is found with MSER-5 (White, Simulation 69, 323 (1997); White, Cobb & Spratt,
// Proc. Winter Simulation Conf. 2000, 755): the series is cut into batch means of 5 samples Z_1..Z_m, and the
// truncation d* minimises the marginal standard error
//     MSER(d) = (1 / (m − d)²) Σ_{j>d} (Z_j − Z̄_d)²,
// i.e. the squared half-width of the confidence interval of the mean of what is kept. Dropping a transient lowers
// it (the spread falls faster than the count); dropping steady data raises it. As White recommends, d* counts only
// when it lies in the first half of the series: a minimum in the second half means the series has not settled
// (a drift, or too short a run). σ_xy and P are tested separately and the later truncation is taken.
//
// Over the steady part the standard errors come from block averaging (analysis/BlockAverage.hpp); they count only
// once they have levelled off with the block length (a short series with long correlations looks precise when it
// is not), and a run is accurate when |error / mean| ≤ the target for both σ_xy and P. The decision uses only the
// stress samples, which are identical on every rank (and bit-identical across rank counts in deterministic mode) and
// are restored by a checkpoint, so every rank, and a continued run, takes the same decision at the same step.
#pragma once

#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include "analysis/BlockAverage.hpp"
#include "core/Simulation.hpp"

namespace rheodem::analysis {

inline constexpr std::size_t kMserBatch = 5;

struct Truncation {
  std::size_t first_sample = 0;  ///< first sample of the steady part (a multiple of the batch)
  bool settled = false;          ///< the MSER minimum lies in the first half of the batches
};

/// MSER-5 truncation of `series`. Fewer than 4 batches: not settled.
Truncation mser5(std::span<const double> series);

/// Whether the block-averaged standard error of `series` has levelled off with the block length (the plateau of
/// Flyvbjerg & Petersen): the largest blocks are longer than the correlation time, so the error is not an
/// underestimate. Fewer than 4 kMinBlocks samples: not converged.
bool block_error_converged(std::span<const double> series);
/// The same from the series' error ladder (analysis/BlockAverage.hpp), without recomputing it.
bool block_error_converged(const BlockErrors& errors);

struct SteadyTest {
  double target_error = 0.03;  ///< relative standard error wanted for σ_xy and P
  double min_strain = 0.0;     ///< no stop before this total strain
  /// Samples of the steady part below which its block-averaged error is not trusted: 2 × kMinBlocks.
  std::size_t min_steady_samples = 32;
};

struct SteadyVerdict {
  bool settled = false;          ///< a transient end was found (MSER-5) for both series
  bool accurate = false;         ///< both relative errors at or below the target
  bool may_stop = false;         ///< settled, accurate, enough steady samples and past min_strain
  std::size_t first_sample = 0;  ///< first steady sample
  double transient_end_strain = 0.0;
  std::size_t steady_samples = 0;
  double error_sigma_xy = 0.0, error_pressure = 0.0;  ///< relative standard errors over the steady part
  std::size_t independent_blocks = 0;                 ///< steady samples / the longer of the two error blocks
  bool errors_converged = false;                      ///< block_error_converged for both series
  std::string reason;                                 ///< what is missing when !may_stop (empty otherwise)
};

/// Tests the stress series of `samples` (σ_xy and P of the total stress).
SteadyVerdict test_steady(const std::vector<core::StressSample>& samples, const SteadyTest& test);

}  // namespace rheodem::analysis
