// Steady-state means with standard errors by block averaging (Flyvbjerg & Petersen, J. Chem. Phys. 91, 461 (1989)).
//
// Successive samples of a sheared suspension are correlated, so the naive error σ/√n is too small. The series is
// cut into blocks of 1, 2, 4, ... samples; the standard error of the block means grows with the block size until
// blocks are longer than the correlation time, then levels off. We take the largest estimate among block sizes that
// still leave at least kMinBlocks blocks: conservative, and it needs no fit of the plateau.
#pragma once

#include <cstddef>
#include <functional>
#include <span>
#include <vector>

namespace rheodem::analysis {

inline constexpr std::size_t kMinBlocks = 16;

struct MeanError {
  double mean = 0.0;
  double error = 0.0;     ///< standard error of the mean
  std::size_t block = 1;  ///< block length (samples) the error was taken at
  std::size_t samples = 0;
};

/// A series' mean and its error ladder: the standard errors of its block means for blocks of 1, 2, 4, ... samples,
/// ladder[k] for blocks of 2^k: block 1 always, longer blocks while they leave at least kMinBlocks blocks.
struct BlockErrors {
  double mean = 0.0;
  std::size_t samples = 0;
  std::vector<double> ladder;
  /// The mean with the largest error of the ladder (the first block length that reaches it).
  MeanError average() const;
};
/// One pass over the block lengths (n ≥ 1).
BlockErrors block_errors(std::span<const double> series);

/// Mean and blocked standard error of a series (n ≥ 1; with fewer than 2 kMinBlocks samples, the naive error):
/// block_errors(series).average().
MeanError block_average(std::span<const double> series);

/// Standard error of the block means of `series` for blocks of `block` samples (the trailing partial block dropped).
double block_standard_error(std::span<const double> series, std::size_t block);

/// A derived quantity f(means of several series): its value at the overall means, and a standard error from the
/// spread of f over block means (blocks of `block` samples), f being smooth so the delta method applies.
MeanError derived_average(const std::vector<std::span<const double>>& series, std::size_t block,
                          const std::function<double(const std::vector<double>&)>& f);

}  // namespace rheodem::analysis
