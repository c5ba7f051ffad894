// `rheodem analyze RUN.h5 [--from-strain S] [--out DIR]`: the microstructure of a run's steady state (the paper's
// Section IV) from its run file — fabric tensors of the contact and lubrication networks, radial distributions of
// pair forces and relative velocities, the velocity correlation length, the stress contributions and the flow
// regime — written to DIR/analysis.h5, analysis.json, CSV files and (with Python) PNG figures. docs/analysis.md.
#pragma once

#include <optional>
#include <string>

#include "comm/MpiContext.hpp"

namespace rheodem::app {

struct AnalyzeOptions {
  std::string input;                  ///< RUN.h5
  std::optional<double> from_strain;  ///< first strain of the steady state (default: the run's run.discard_strain)
  std::string out_dir;                ///< default: the directory of RUN.h5
  int angular_bins = 72;
  double cell = 0.5;  ///< correlation grid cell, in d
  double bin = 0.5;   ///< correlation bin width, in d
  bool plots = true;  ///< run scripts/plot_analysis.py on the results
};

/// Returns the exit code. Input problems throw io::SceneError (exit 2) on every rank together, before anything
/// is written.
int analyze_command(const AnalyzeOptions& options, comm::MpiContext& mpi);

}  // namespace rheodem::app
