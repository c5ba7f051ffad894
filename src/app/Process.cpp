#include "app/Process.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace rheodem::app {

namespace {
/// flock failed for want of support (a Lustre mount without -o flock, some NFS set-ups), not because it is held.
bool locks_unsupported(int error) {
  return error == ENOSYS || error == ENOLCK || error == EOPNOTSUPP || error == EINVAL;
}
}  // namespace

RunLock::RunLock(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error("cannot open the lock file '" + path + "': " + std::strerror(errno));
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    if (!locks_unsupported(error)) {
      ::close(fd);  // held by someone else
      return;
    }
    static bool warned = false;
    if (!warned)
      std::fprintf(stderr,
                   "rheodem sweep: warning: no file locks on the file system of %s (%s): runners cannot tell a run "
                   "that another runner works on; run one runner per campaign\n",
                   path.c_str(), std::strerror(error));
    warned = true;
  }
  fd_ = fd;
}

RunLock::~RunLock() {
  release();
}

RunLock::RunLock(RunLock&& other) noexcept : fd_(other.fd_) {
  other.fd_ = -1;
}

RunLock& RunLock::operator=(RunLock&& other) noexcept {
  if (this != &other) {
    release();
    fd_ = other.fd_;
    other.fd_ = -1;
  }
  return *this;
}

void RunLock::release() {
  if (fd_ >= 0) ::close(fd_);  // the lock goes with the last descriptor (a finished child held the other)
  fd_ = -1;
}

bool lock_is_held(const std::string& path) {
  // Read-only, so that a campaign copied somewhere without write access can still be inspected and collected.
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;
  const bool held = ::flock(fd, LOCK_SH | LOCK_NB) != 0 && !locks_unsupported(errno);
  ::close(fd);
  return held;
}

sigset_t stop_signal_set() {
  sigset_t set;
  sigemptyset(&set);
  for (const int s : kStopSignals) sigaddset(&set, s);
  return set;
}

pid_t spawn(const std::vector<std::string>& argv, const std::string& log, int inherit_fd, bool hold_stop_signals) {
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const int log_fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (log_fd < 0) throw std::runtime_error("cannot write the log '" + log + "': " + std::strerror(errno));
  // Until it execs, the child carries this runner's record_stop handlers: a stop request sent to it in that window
  // would be recorded in the child's copy of the runner and lost. The stop signals are blocked across the fork, so
  // that the child's handlers are reset before any can arrive; a held child keeps them blocked through exec, pending
  // until `rheodem run` has its own handlers up (install_stop_handlers unblocks them).
  const sigset_t stop_signals = stop_signal_set();
  sigset_t before;
  ::sigprocmask(SIG_BLOCK, &stop_signals, &before);
  const pid_t pid = ::fork();
  if (pid < 0) {
    const int error = errno;
    ::sigprocmask(SIG_SETMASK, &before, nullptr);
    ::close(log_fd);
    throw std::runtime_error(std::string("fork failed: ") + std::strerror(error));
  }
  if (pid == 0) {
    for (const int s : kStopSignals) ::signal(s, SIG_DFL);
    if (!hold_stop_signals) ::sigprocmask(SIG_SETMASK, &before, nullptr);
    // Own process group: a Ctrl-C at the terminal reaches the runner only, which stops each run the way its launcher
    // needs (a second signal would kill a run before its checkpoint).
    ::setpgid(0, 0);
    const int null_fd = ::open("/dev/null", O_RDONLY);
    ::dup2(null_fd, 0);
    ::dup2(log_fd, 1);
    ::dup2(log_fd, 2);
    if (inherit_fd >= 0) ::fcntl(inherit_fd, F_SETFD, 0);  // the run holds its lock for as long as it lives
    ::execvp(args[0], args.data());
    const std::string why = "rheodem sweep: cannot start " + argv[0] + ": " + std::strerror(errno) + "\n";
    (void)!::write(2, why.c_str(), why.size());
    ::_exit(127);
  }
  ::sigprocmask(SIG_SETMASK, &before, nullptr);
  ::close(log_fd);
  return pid;
}

namespace {
volatile std::sig_atomic_t g_stop_count = 0;
double g_first_stop = 0.0;  // written once, by the first handler call, before g_stop_count is raised
double g_last_stop = 0.0;

extern "C" void record_stop(int) {
  const double now = steady_seconds();  // clock_gettime: async-signal-safe
  if (g_stop_count == 0) g_first_stop = now;
  g_last_stop = now;
  g_stop_count = g_stop_count + 1;
}
}  // namespace

void install_stop_requests() {
  struct sigaction action {};
  action.sa_handler = record_stop;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;
  for (const int s : kStopSignals) sigaction(s, &action, nullptr);
}

StopRequests stop_requests() {
  return {static_cast<int>(g_stop_count), g_first_stop, g_last_stop};
}

double steady_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double unix_seconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

namespace {
/// A signal mask line of /proc/PID/status ("SigCgt:\t0000000000004a02"), as bits.
unsigned long long status_mask(const std::string& status, const std::string& field) {
  const auto at = status.find(field + ":");
  if (at == std::string::npos) return 0;
  return std::stoull(status.substr(at + field.size() + 1), nullptr, 16);
}
}  // namespace

bool run_knows_to_stop(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  if (!in) return true;  // gone: nothing to tell
  std::stringstream s;
  s << in.rdbuf();
  const std::string status = s.str();
  unsigned long long stop_bits = 0;
  for (const int signal_number : kStopSignals) stop_bits |= 1ull << (signal_number - 1);
  const unsigned long long pending = status_mask(status, "SigPnd") | status_mask(status, "ShdPnd");
  const unsigned long long caught = status_mask(status, "SigCgt") & stop_bits;
  if (pending & stop_bits) return true;
  // All three caught: the run waits for its first request. None: it has not reached its step loop yet (a request
  // sent now waits for it, blocked, when spawn held the stop signals).
  return caught != stop_bits && caught != 0;
}

std::string describe_wait_status(int status) {
  if (WIFEXITED(status)) return "exited with status " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) {
    const int s = WTERMSIG(status);
    const char* name = s == SIGKILL ? "SIGKILL" : s == SIGTERM ? "SIGTERM" : s == SIGSEGV ? "SIGSEGV" : nullptr;
    return "killed by " + (name ? std::string(name) : "signal " + std::to_string(s));
  }
  return "ended with wait status " + std::to_string(status);
}

std::string host_name() {
  char buffer[256] = {};
  ::gethostname(buffer, sizeof buffer - 1);
  std::string name = buffer;
  return name.substr(0, name.find('.'));
}

std::string self_executable() {
  // After a rebuild the link reads "PATH (deleted)": the runs then start the new binary at PATH.
  std::string path = std::filesystem::read_symlink("/proc/self/exe").string();
  const std::string deleted = " (deleted)";
  if (path.size() > deleted.size() && path.compare(path.size() - deleted.size(), deleted.size(), deleted) == 0)
    path.resize(path.size() - deleted.size());
  return path;
}

}  // namespace rheodem::app
