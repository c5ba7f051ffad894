// `rheodem sweep ... --slurm [--submit]`: DIR/array.sbatch, a Slurm job array with one task per manifest row that is
// not done yet (`--array=LIST%K`, K the throttle), each task `rheodem sweep DIR --run-task $SLURM_ARRAY_TASK_ID`.
//
// Time limits: `--signal=B:USR1@S` has Slurm signal the batch shell S seconds before the limit; its trap passes the
// request to the task, the run writes its checkpoint and stops, the task exits with kExitStopped and the script
// requeues it (`scontrol requeue ARRAYJOB_TASK`, with `--requeue` and `--open-mode=append`); run again, the task
// continues from the checkpoint. `scancel --batch --signal=TERM|USR1 JOB_TASK` takes the same path by hand, and a
// TERM that Slurm sends every process at the limit stops one-rank runs the same way (the run is not signalled
// twice). MPI inside the allocation: `mpirun` (Open MPI reads the allocation), or `--launcher "srun --mpi=pmix"`.
#pragma once

#include <string>
#include <vector>

#include "io/Manifest.hpp"

namespace rheodem::app {

struct SlurmOptions {
  int ranks = 1;                         ///< MPI ranks per run (--ntasks)
  int throttle = 0;                      ///< at most this many tasks at a time (0: no limit)
  std::string partition, account, time;  ///< --partition, --account, --time (empty: the cluster's defaults)
  int signal_seconds = 120;              ///< USR1 this long before the time limit
  std::string launcher = "mpirun -n {ranks}";
  std::vector<std::string> sbatch_options;  ///< further #SBATCH lines, e.g. "--mem-per-cpu=2G"
  bool submit = false;
};

/// The array script for the runs of `manifest` that are not done (empty text when all are).
std::string slurm_script(const io::Manifest& manifest, const SlurmOptions& options, const std::string& executable);

/// Writes DIR/array.sbatch and, with options.submit, submits it with sbatch; returns the exit status.
int write_slurm_array(const io::Manifest& manifest, const SlurmOptions& options);

/// "0-3,5,8-9": task ids as Slurm's --array wants them.
std::string array_ranges(const std::vector<std::size_t>& ids);

}  // namespace rheodem::app
