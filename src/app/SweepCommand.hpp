// `rheodem sweep`: expand a sweep file into a campaign directory, and run, submit or follow it.
//
//   rheodem sweep SWEEP.toml [--out DIR]                     expand: DIR/manifest.{json,tsv}, DIR/runs/NAME/scene.toml
//   rheodem sweep SWEEP.toml|DIR --run [--workers N] [--ranks R] [--launcher CMD] [--retry-failed]
//   rheodem sweep SWEEP.toml|DIR --slurm [--submit] [--throttle K] [--ranks R] [--partition P] [--account A]
//                                [--time T] [--signal-seconds S] [--sbatch OPTION]...
//   rheodem sweep DIR --status [--all]
//   rheodem sweep DIR --run-task ID                            one manifest row (what a Slurm array task runs)
//
// A sweep file given with an action is expanded first (into DIR, default sweeps/<sweep name>), so editing the sweep
// and running it again brings the campaign up to date: runs whose scene is unchanged keep their results. Expansion
// errors exit with status 2 and one message before anything is written (io/Sweep.hpp).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "app/CampaignTask.hpp"
#include "app/SlurmScript.hpp"

namespace rheodem::app {

struct SweepOptions {
  std::string input;  ///< a sweep file or a campaign directory
  std::string out;    ///< campaign directory for a sweep file
  bool run = false, status = false, status_all = false, slurm = false, retry_failed = false;
  std::optional<std::size_t> run_task;
  int workers = 1;
  int ranks = 1;
  std::string launcher;  ///< empty: mpiexec --bind-to none -n {ranks} (local), mpirun -n {ranks} (Slurm)
  SlurmOptions slurm_options;
};

/// Returns the process exit status; bad input throws io::SceneError (status 2).
int sweep_command(const SweepOptions& options);

}  // namespace rheodem::app
