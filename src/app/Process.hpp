// POSIX process control for the campaign runners: child processes with their output in a log, advisory locks that
// say "this run is being worked on", and stop requests (SIGTERM/SIGINT/SIGUSR1) turned into clean stops of the runs.
//
// Ownership of a run is an flock(2) on DIR/runs/NAME/.lock. The runner takes it before it starts the run and the
// run's process inherits it, so it is held exactly as long as someone works on the run: it survives the runner
// being killed while the run goes on, and disappears with the last process (SIGKILL, node failure) without any
// stale-lock clean-up. Other locks and files are opened close-on-exec so that no run holds another run's lock.
#pragma once

#include <signal.h>
#include <sys/types.h>

#include <array>
#include <string>
#include <vector>

namespace rheodem::app {

/// An flock(2) held on a file (released when the object and every process that inherited it are gone).
class RunLock {
 public:
  /// Tries to take the lock on `path` (creating the file) without waiting; held() says whether it was taken.
  explicit RunLock(const std::string& path);
  RunLock() = default;  ///< holds nothing
  ~RunLock();
  RunLock(RunLock&& other) noexcept;
  RunLock& operator=(RunLock&& other) noexcept;
  RunLock(const RunLock&) = delete;
  RunLock& operator=(const RunLock&) = delete;

  bool held() const { return fd_ >= 0; }
  int fd() const { return fd_; }
  void release();

 private:
  int fd_ = -1;
};

/// True when some process holds the lock on `path` (checked by trying to take it).
bool lock_is_held(const std::string& path);

/// Starts `argv` (argv[0] looked up in PATH) in its own process group with stdin from /dev/null and stdout and
/// stderr appended to `log`; `inherit_fd` (a RunLock's) stays open in it. Returns the pid; throws on failure.
/// No stop request sent to the child is lost: with `hold_stop_signals` (a `rheodem run` itself) SIGTERM, SIGINT and
/// SIGUSR1 reach it blocked, and stay pending until the run unblocks them with its handlers installed; without (a
/// launcher) they have their default action from the fork on.
pid_t spawn(const std::vector<std::string>& argv, const std::string& log, int inherit_fd, bool hold_stop_signals);

/// The signals that ask a runner or a run to stop with a checkpoint (SIGTERM: Slurm, kill; SIGINT: Ctrl-C; SIGUSR1:
/// mpirun forwards it, `sbatch --signal`).
inline constexpr std::array<int, 3> kStopSignals = {SIGTERM, SIGINT, SIGUSR1};
/// kStopSignals as a set, for sigprocmask.
sigset_t stop_signal_set();

/// Stop requests received by this process (installed by install_stop_requests()).
struct StopRequests {
  int count = 0;        ///< how many SIGTERM/SIGINT/SIGUSR1 arrived
  double first_at = 0;  ///< steady-clock seconds of the first
  double last_at = 0;   ///< and of the last
};
/// SIGTERM, SIGINT and SIGUSR1 only record a request (the runners decide what to do with it).
void install_stop_requests();
StopRequests stop_requests();

/// Seconds on a steady clock (for delays and wall times within one process).
double steady_seconds();
/// Seconds since the epoch (for times written to files).
double unix_seconds();

/// Whether a `rheodem run` process has a stop request already, so that sending another would kill it (its handlers
/// fire once): one of SIGTERM/SIGINT/SIGUSR1 pending, or caught once (its handler reset), per /proc/PID/status.
/// A run started by spawn(..., hold_stop_signals = true) shows a request sent before its handlers are up as pending.
bool run_knows_to_stop(pid_t pid);

/// "exited with status 3", "killed by SIGKILL".
std::string describe_wait_status(int status);

/// This host's short name.
std::string host_name();

/// The absolute path of the running executable (/proc/self/exe).
std::string self_executable();

}  // namespace rheodem::app
