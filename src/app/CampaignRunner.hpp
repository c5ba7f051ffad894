// Running a campaign's manifest: on this machine with N workers (`rheodem sweep DIR --run`), or one row of it as a
// Slurm array task (`rheodem sweep DIR --run-task ID`). Both go through app/CampaignTask.hpp, so they share the
// rules: done runs are skipped, a run with a checkpoint of its scene continues with `rheodem run --restart`, a failed
// run is recorded with its message and the others go on.
//
// Stopping. A runner that gets SIGTERM, SIGINT or SIGUSR1 asks its runs to checkpoint and stop (SIGTERM to a
// one-rank run, SIGUSR1 to a launcher such as mpirun) and starts no more; a second signal kills them. The runs sit
// in their own process groups, so a Ctrl-C reaches them only through the runner, once. Under Slurm, where the time
// limit signals every process of the job, a one-rank run that already has the signal is not sent another
// (app/Process.hpp, run_knows_to_stop), which would kill it before its checkpoint.
#pragma once

#include "app/CampaignTask.hpp"
#include "io/Manifest.hpp"

namespace rheodem::app {

/// Exit status of a runner whose runs stopped with a checkpoint, to be continued (EX_TEMPFAIL): the Slurm script
/// requeues its task on it.
inline constexpr int kExitStopped = 75;

struct LocalRunOptions {
  LaunchOptions launch;
  int workers = 1;
  bool retry_failed = false;  ///< run failed runs again (by default they are reported and left)
};

/// Runs every run that is not done; returns 0 when all are done, 1 when some failed, kExitStopped when stopped.
int run_local(const io::Manifest& manifest, const LocalRunOptions& options);

/// Runs manifest row `task` (an array task); returns 0 when it is done (or another process holds it for over two
/// minutes: that one works on it), 1 when it failed, kExitStopped when it stopped with a checkpoint or was asked to
/// stop before it could start.
int run_task(const io::Manifest& manifest, std::size_t task, const LaunchOptions& launch);

}  // namespace rheodem::app
