#include "app/CampaignRunner.hpp"

#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <ctime>
#include <iostream>
#include <thread>

#include "app/CampaignStatus.hpp"
#include "io/Scene.hpp"

namespace rheodem::app {

namespace {

/// How long a stop request waits before it is passed on: when Slurm signals every process of a job, the runs get
/// theirs within this time and run_knows_to_stop sees it.
constexpr double kForwardDelay = 0.3;
constexpr auto kPoll = std::chrono::milliseconds(100);
/// A stop request this long after the first is a second one, which kills the runs (local runner only).
constexpr double kSecondRequest = 1.0;

const char* outcome_name(Outcome o) {
  return o == Outcome::Done ? "done" : o == Outcome::Stopped ? "stopped" : "FAILED";
}

void report(const Attempt& a, const AttemptResult& r, std::size_t done, std::size_t total) {
  std::cout << "rheodem sweep: [" << done << "/" << total << " done] " << outcome_name(r.outcome) << "  " << a.run->name
            << " (" << format_seconds(r.seconds) << (a.restart ? ", continued" : "") << ")";
  if (r.outcome == Outcome::Failed)
    std::cout << "\n    " << r.message << "\n    log: " << a.run->file("log.txt").string();
  std::cout << std::endl;
}

/// The runs a local runner should take on, in manifest order, with the counts of the others.
std::vector<const io::ManifestRun*> runs_to_do(const io::Manifest& m, const LocalRunOptions& options,
                                               CampaignStatus& status) {
  status = campaign_status(m);
  std::vector<const io::ManifestRun*> todo;
  for (std::size_t i = 0; i < m.runs.size(); ++i) {
    const RunState s = status.runs[i].state;
    if (s == RunState::Pending || s == RunState::Stopped || (s == RunState::Failed && options.retry_failed))
      todo.push_back(&m.runs[i]);
  }
  return todo;
}

/// Passes a stop request on to the runs once it has settled. With `escalate`, a second request a while after the
/// first (a second Ctrl-C) kills them; requests that come together (Slurm signalling every process, and the batch
/// shell passing its signal on) count as one.
void pass_on_stop(std::vector<Attempt>& active, bool escalate, bool& killed) {
  const StopRequests stop = stop_requests();
  if (stop.count == 0 || steady_seconds() - stop.first_at < kForwardDelay) return;
  for (auto& a : active) request_stop(a);
  if (escalate && stop.count >= 2 && stop.last_at - stop.first_at > kSecondRequest && !killed) {
    for (auto& a : active) ::kill(-a.pid, SIGKILL);  // its process group: the launcher and its ranks
    killed = true;
  }
}

}  // namespace

int run_local(const io::Manifest& m, const LocalRunOptions& options) {
  install_stop_requests();
  CampaignStatus status;
  const auto todo = runs_to_do(m, options, status);
  std::size_t done = status.done, failed_now = 0;
  std::cout << "rheodem sweep: " << m.runs.size() << " runs in " << m.dir.string() << ": " << status.done << " done, "
            << status.running << " running elsewhere, " << status.failed << " failed"
            << (options.retry_failed ? " (to be retried)" : "") << "; " << todo.size() << " to run on "
            << options.workers << " worker(s) x " << options.launch.ranks << " rank(s)" << std::endl;
  write_runner_json(m, "local", options.workers, options.launch.ranks);
  std::vector<Attempt> active;
  std::size_t next = 0;
  bool killed = false;
  for (;;) {
    while (stop_requests().count == 0 && active.size() < static_cast<std::size_t>(options.workers) &&
           next < todo.size()) {
      std::string why;
      if (auto a = start_attempt(*todo[next++], options.launch, why))
        active.push_back(std::move(*a));
      else if (why != "done")
        std::cout << "rheodem sweep: skipping " << todo[next - 1]->name << ": " << why << std::endl;
    }
    pass_on_stop(active, true, killed);
    if (active.empty() && (stop_requests().count > 0 || next >= todo.size())) break;
    int wait_status = 0;
    for (pid_t pid; (pid = ::waitpid(-1, &wait_status, WNOHANG)) > 0;) {
      for (auto it = active.begin(); it != active.end(); ++it) {
        if (it->pid != pid) continue;
        const AttemptResult r = finish_attempt(*it, wait_status, it->stop_sent);
        done += r.outcome == Outcome::Done;
        failed_now += r.outcome == Outcome::Failed;
        report(*it, r, done, m.runs.size());
        active.erase(it);
        write_status_json(m, campaign_status(m));
        break;
      }
    }
    std::this_thread::sleep_for(kPoll);
  }
  const CampaignStatus final_status = campaign_status(m);
  write_status_json(m, final_status);
  print_status(std::cout, m, final_status, false);
  if (stop_requests().count > 0) {
    std::cout << "rheodem sweep: stopped; continue with `rheodem sweep " << m.dir.string() << " --run`" << std::endl;
    return kExitStopped;
  }
  return final_status.failed > 0 || failed_now > 0 ? 1 : 0;
}

namespace {

constexpr const char* kStoppedBeforeStart = "stop requested before it started";

/// Takes the run, waiting up to `patience` seconds for an earlier instance of the task (a requeued one being torn
/// down) to let go of it.
std::optional<Attempt> start_when_free(const io::ManifestRun& run, const LaunchOptions& launch, std::string& why) {
  constexpr double patience = 120.0;
  const double begin = steady_seconds();
  for (;;) {
    // A stop request that arrives while the task waits (a Slurm warning, a scancel) ends the wait: the task is to
    // end and be requeued, not to start a run only to stop it.
    if (stop_requests().count > 0) {
      why = kStoppedBeforeStart;
      return std::nullopt;
    }
    auto a = start_attempt(run, launch, why);
    if (a || why == "done" || steady_seconds() - begin > patience) return a;
    std::this_thread::sleep_for(std::chrono::seconds(1));
  }
}

}  // namespace

int run_task(const io::Manifest& m, std::size_t task, const LaunchOptions& launch) {
  if (task >= m.runs.size())
    throw io::SceneError("--run-task " + std::to_string(task) + ": the manifest has tasks 0 to " +
                         std::to_string(m.runs.size() - 1));
  install_stop_requests();
  const io::ManifestRun& run = m.runs[task];
  std::string why;
  auto attempt = start_when_free(run, launch, why);
  if (!attempt) {
    // Done, or another process (a local runner, a duplicate task) works on it: nothing for this task to do.
    std::cout << "rheodem sweep: task " << task << " (" << run.name << "): " << why << std::endl;
    return why == kStoppedBeforeStart ? kExitStopped : 0;  // asked to stop before it could start: requeue, run later
  }
  std::cout << "rheodem sweep: task " << task << " (" << run.name
            << "): " << (attempt->restart ? "continuing from its checkpoint" : "starting") << ", attempt "
            << attempt->record.attempts << ", log " << run.file("log.txt").string() << std::endl;
  int wait_status = 0;
  bool killed = false;
  std::vector<Attempt> active;
  active.push_back(std::move(*attempt));
  // Under Slurm the job's KillWait SIGKILL is the escalation: a time-limit TERM after the early USR1 must not cut
  // short the checkpoint the run is writing.
  while (::waitpid(active.front().pid, &wait_status, WNOHANG) == 0) {
    pass_on_stop(active, false, killed);
    std::this_thread::sleep_for(kPoll);
  }
  const AttemptResult r = finish_attempt(active.front(), wait_status, active.front().stop_sent);
  std::cout << "rheodem sweep: task " << task << " (" << run.name << "): " << outcome_name(r.outcome) << " after "
            << format_seconds(r.seconds) << (r.message.empty() ? "" : ": " + r.message) << std::endl;
  return r.outcome == Outcome::Done ? 0 : r.outcome == Outcome::Stopped ? kExitStopped : 1;
}

}  // namespace rheodem::app
