// One run of a campaign: what its directory says about it, and one attempt at it (start, wait, record).
//
// The rules every runner follows (local runner, Slurm array task, status):
//   done     summary.json says completed and its scene hashes to the manifest's: never run again;
//   running  someone holds the run's lock (app/Process.hpp);
//   failed   the last attempt at this scene ended in an error (task.json keeps the message);
//   stopped  there is a checkpoint of this scene (task.json or summary.json of the same hash): continue it with
//            `rheodem run --restart`; a SIGKILLed attempt leaves this state too;
//   pending  nothing of this scene yet: run it afresh (which clears outputs of any older scene).
// DIR/runs/NAME/task.json records the attempts (count, host, pid, times, wall seconds, outcome, error, Slurm ids);
// DIR/runs/NAME/log.txt collects the output of every attempt, each after a header line.
#pragma once

#include <sys/types.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "app/Process.hpp"
#include "io/Manifest.hpp"

namespace rheodem::app {

enum class RunState { Done, Running, Failed, Stopped, Pending };
const char* state_name(RunState state);

/// DIR/runs/NAME/task.json.
struct TaskRecord {
  std::string scene_hash;
  std::string state;   ///< "running", "done", "stopped", "failed"
  std::string action;  ///< "fresh" or "restart" (the last attempt)
  int attempts = 0;
  std::string host;
  long pid = 0;
  double started = 0.0, ended = 0.0;  ///< seconds since the epoch (last attempt)
  double wall_seconds = 0.0;          ///< all attempts together
  std::string outcome;                ///< how the last attempt ended ("exited with status 0", ...)
  std::string error;                  ///< its last `rheodem: error:` line, when it failed
  std::string slurm_job;              ///< ARRAYJOB_TASK of the last attempt under Slurm
  int slurm_restarts = 0;             ///< SLURM_RESTART_COUNT of the last attempt (requeues)
};

struct RunInfo {
  RunState state = RunState::Pending;
  std::optional<TaskRecord> record;  ///< task.json, when it is of this scene
  bool checkpoint = false;           ///< a checkpoint of this scene to continue from
  double wall_seconds = 0.0;         ///< spent on this scene so far (task.json, else summary.json)
};

/// What the run's directory says (takes and drops the run's lock to tell whether it is running).
RunInfo inspect_run(const io::ManifestRun& run);

struct LaunchOptions {
  int ranks = 1;
  /// The command line before `rheodem run` for ranks > 1; {ranks} is replaced. One rank runs the binary itself.
  std::string launcher = "mpiexec --bind-to none -n {ranks}";
  std::string executable;  ///< the rheodem binary (default: this one)
};

/// A running attempt.
struct Attempt {
  const io::ManifestRun* run = nullptr;
  RunLock lock;
  pid_t pid = -1;
  int ranks = 1;
  bool restart = false;
  double started_steady = 0.0, started_unix = 0.0;
  bool stop_sent = false;
  std::uintmax_t log_offset = 0;  ///< where this attempt's output starts in log.txt
  TaskRecord record;
};

enum class Outcome { Done, Stopped, Failed };
struct AttemptResult {
  Outcome outcome = Outcome::Failed;
  std::string message;  ///< the error, for a failed attempt
  double seconds = 0.0;
};

/// Starts the run (afresh or from its checkpoint) unless it is done or someone else holds it; nullopt then, with
/// the reason in `why`.
std::optional<Attempt> start_attempt(const io::ManifestRun& run, const LaunchOptions& options, std::string& why);

/// Records how an attempt ended (`wait_status` from waitpid; `stop_requested`: the runner asked it to stop).
AttemptResult finish_attempt(Attempt& attempt, int wait_status, bool stop_requested);

/// Asks a running attempt to stop with a checkpoint: SIGTERM to a one-rank run that has no stop request yet, SIGUSR1
/// to a launcher (mpirun forwards it; SIGTERM would make it kill the ranks).
void request_stop(Attempt& attempt);

/// The wall seconds of summary.json (0 when absent).
double summary_wall_seconds(const io::ManifestRun& run);

}  // namespace rheodem::app
