// The files a run leaves in its output directory: stress.csv (the stress time series by source), summary.json (the
// run and its steady-state rheology) and final_state.csv (the particles, readable as initial.file).
#pragma once

#include <string>
#include <vector>

#include "analysis/Rheology.hpp"
#include "analysis/SteadyDetection.hpp"
#include "core/Simulation.hpp"
#include "core/TimeStep.hpp"
#include "io/Scene.hpp"

namespace rheodem::io {

void write_stress_csv(const std::string& path, const std::vector<core::StressSample>& samples);

/// How the run ended against the steady-state test (analysis/SteadyDetection.hpp): summary.json "stopping".
struct StoppingReport {
  std::string mode = "length";  ///< run.until: "length" or "steady"
  double target_error = 0.03;
  double transient_end_strain = 0.0;
  analysis::SteadyVerdict test;
  std::string warning;  ///< a fixed-length run whose discarded start-up is shorter than the transient
  /// Steady: a transient end was found, with enough steady samples after it for an error.
  bool steady() const { return test.settled && test.steady_samples >= analysis::SteadyTest{}.min_steady_samples; }
  /// The accuracy target reached: errors known (levelled off with the block length) and at or below the target.
  bool target_reached() const { return steady() && test.errors_converged && test.accurate; }
};

/// Everything summary.json holds besides the scene.
struct RunReport {
  std::size_t n_particles = 0;
  double phi = 0.0;
  core::Vec3 box_lengths;
  double box_tilt = 0.0;
  double strain = 0.0;                    ///< accumulated strain at the end
  std::int64_t steps = 0;                 ///< steps done in all (the run's step count at the end)
  std::int64_t steps_this_run = 0;        ///< of which this invocation did (fewer when continued from a checkpoint)
  std::int64_t steps_wanted = 0;          ///< from run.steps or run.strain
  std::int64_t restarted_from_step = -1;  ///< the checkpoint's step, or −1 for a fresh run
  bool completed = true;                  ///< false when stopped by a signal before steps_wanted
  std::string stopped_by;                 ///< the signal that stopped it ("SIGTERM"), empty otherwise
  std::int64_t checkpoints = 0;           ///< checkpoints written by this invocation
  double checkpoint_seconds = 0.0;        ///< wall time spent writing them (part of timers.output)
  double dt = 0.0;
  core::TimeStepLimits dt_limits;
  double wall_seconds = 0.0;
  core::PhaseTimers timers;
  std::int64_t run_file_frames = 0;       ///< trajectory frames in run.h5
  std::int64_t run_file_pair_frames = 0;  ///< pair-record frames in run.h5
  double run_file_seconds = 0.0;          ///< wall time spent writing frames and pair records (part of timers.output)
  std::int64_t rebuilds = 0;
  double neighbor_pairs_per_particle = 0.0;  ///< half-list entries per particle at the end
  int ranks = 1;
  /// Decomposition figures at the end of the run, over ranks.
  struct Parallel {
    double owned_min = 0, owned_max = 0, owned_mean = 0, ghosts_mean = 0;
    double halo_bytes_per_step = 0, halo_messages_per_step = 0;  ///< forward exchange, summed over ranks
    double work_max = 0, work_mean = 0;                          ///< neighbor + force seconds per rank
  } parallel;
  std::string kernel;                           ///< which compiled pair-kernel variant ran
  std::optional<analysis::SteadyState> steady;  ///< absent when the run was too short to average
  std::string steady_error;                     ///< why `steady` is absent
  StoppingReport stopping;
  /// The energy balance (docs/model.md §M15) over the averaged samples, or over all samples without a steady state.
  analysis::EnergyBalance energy;
  std::string energy_verdict;  ///< "ok", "warning" (|ε| > kEnergyResidualWarn), "unstable" or "undefined"
  /// The largest upper and lower bounds λ dt on the lubrication damping met at a rebuild (docs/model.md §M8).
  double lubrication_damping_dt = 0.0, lubrication_damping_lower_dt = 0.0;
  /// fluid.integration = "implicit" (docs/model.md §M16): the integration and the lubrication solves' sweeps.
  std::string integration = "explicit";
  double implicit_sweeps_mean = 0.0, implicit_condition_max = 0.0;
  std::int64_t implicit_sweeps_max = 0, implicit_unconverged = 0;
};

void write_summary_json(const std::string& path, const Scene& scene, const RunReport& report);

}  // namespace rheodem::io
