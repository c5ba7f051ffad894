// The files of `rheodem analyze` (docs/analysis.md): fabric.csv, radial.csv, correlation.csv,
// stress_contributions.csv, analysis.json and analysis.h5 (every result with its provenance), written together:
// each to a temporary file first, all renamed at the end, so a failure leaves an earlier analysis as it was.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "analysis/ConstitutiveModel.hpp"
#include "analysis/MicrostructureStatistics.hpp"
#include "analysis/Rheology.hpp"

namespace rheodem::io {

/// Everything an analysis found, with what it was made from.
struct AnalysisReport {
  std::string input;  ///< absolute path of the run file
  double from_strain = 0.0;
  double phi = 0.0, gammadot = 0.0, eta = 0.0;
  std::int64_t particles = 0, ranks = 1;
  double seconds = 0.0;
  // The steady frames: the pair frames, and the trajectory frames in whole averaging windows of T (§M11).
  std::vector<std::int64_t> pair_steps;
  std::vector<double> pair_strains;
  std::vector<std::int64_t> velocity_steps;
  double window_time = 0.0;
  std::size_t frames_per_window = 0, windows = 0;

  analysis::FabricStatistics fabric;
  analysis::RadialProfiles radial;
  analysis::CorrelationResult correlation;
  double cell = 0.5, bin = 0.5;  ///< correlation grid cell and bin width, in d
  std::optional<analysis::SteadyState> steady;
  std::string steady_error;  ///< why there is no steady state
  analysis::StressContributions stress;
  analysis::Regime regime;
  double model_pressure = 0.0;  ///< the constitutive model's P̂ at (φ, γ̂̇, η̂_f) (CM1-CM5)
};

/// Writes the six files into `out_dir` (created if missing).
void write_analysis(const std::string& out_dir, const AnalysisReport& report);

}  // namespace rheodem::io
