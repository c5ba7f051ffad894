#include "app/CampaignTask.hpp"

#include <sys/stat.h>
#include <sys/wait.h>

#include <csignal>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "io/AtomicFile.hpp"

namespace rheodem::app {

namespace {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

std::optional<Json> read_json(const fs::path& path) {
  std::ifstream in(path);
  if (!in) return std::nullopt;
  try {
    return Json::parse(in);
  } catch (const std::exception&) {
    return std::nullopt;  // half-written by hand or damaged: as if absent (ours are written atomically)
  }
}

/// The scene a summary.json was made from, without the `# --restart --set` lines that extending a run adds (an
/// extended run is still a run of this scene).
std::string summary_scene(const Json& summary) {
  std::string scene = summary.value("scene", "");
  const auto at = scene.find("\n# --restart --set ");
  return at == std::string::npos ? scene : scene.substr(0, at);
}

struct SummaryFacts {
  bool of_this_scene = false;
  bool completed = false;
  double wall_seconds = 0.0;
};

SummaryFacts read_summary(const io::ManifestRun& run) {
  SummaryFacts facts;
  const auto summary = read_json(run.file("summary.json"));
  if (!summary) return facts;
  facts.of_this_scene = io::scene_hash(summary_scene(*summary)) == run.scene_hash;
  facts.completed = summary->value("completed", false);
  facts.wall_seconds = summary->value("wall_seconds", 0.0);
  return facts;
}

std::optional<TaskRecord> read_record(const io::ManifestRun& run) {
  const auto j = read_json(run.file("task.json"));
  if (!j) return std::nullopt;
  TaskRecord r;
  r.scene_hash = j->value("scene_hash", "");
  r.state = j->value("state", "");
  r.action = j->value("action", "");
  r.attempts = j->value("attempts", 0);
  r.host = j->value("host", "");
  r.pid = j->value("pid", 0L);
  r.started = j->value("started", 0.0);
  r.ended = j->value("ended", 0.0);
  r.wall_seconds = j->value("wall_seconds", 0.0);
  r.outcome = j->value("outcome", "");
  r.error = j->value("error", "");
  r.slurm_job = j->value("slurm_job", "");
  r.slurm_restarts = j->value("slurm_restarts", 0);
  return r;
}

void write_record(const io::ManifestRun& run, const TaskRecord& r) {
  Json j;
  j["scene_hash"] = r.scene_hash;
  j["state"] = r.state;
  j["action"] = r.action;
  j["attempts"] = r.attempts;
  j["host"] = r.host;
  j["pid"] = r.pid;
  j["started"] = r.started;
  j["ended"] = r.ended;
  j["wall_seconds"] = r.wall_seconds;
  j["outcome"] = r.outcome;
  j["error"] = r.error;
  if (!r.slurm_job.empty()) {
    j["slurm_job"] = r.slurm_job;
    j["slurm_restarts"] = r.slurm_restarts;
  }
  io::AtomicFile file(run.file("task.json").string());
  file.stream() << j.dump(2) << "\n";
  file.commit();
}

std::string local_time(double unix_time) {
  const std::time_t t = static_cast<std::time_t>(unix_time);
  char buffer[32];
  std::strftime(buffer, sizeof buffer, "%Y-%m-%d %H:%M:%S", std::localtime(&t));
  return buffer;
}

/// The last `rheodem: error:` line the attempt wrote (its log from byte `from` on).
std::string last_error_line(const fs::path& log, std::uintmax_t from) {
  std::ifstream in(log);
  in.seekg(static_cast<std::streamoff>(from));
  std::string line, error;
  while (std::getline(in, line))
    if (line.rfind("rheodem: error:", 0) == 0 || line.rfind("rheodem sweep: cannot start", 0) == 0) error = line;
  return error;
}

std::vector<std::string> command_line(const io::ManifestRun& run, const LaunchOptions& options, bool restart) {
  std::vector<std::string> argv;
  if (options.ranks > 1) {
    std::string launcher = options.launcher;
    for (auto at = launcher.find("{ranks}"); at != std::string::npos; at = launcher.find("{ranks}"))
      launcher.replace(at, 7, std::to_string(options.ranks));
    std::istringstream words(launcher);
    for (std::string w; words >> w;) argv.push_back(w);
  }
  argv.push_back(options.executable.empty() ? self_executable() : options.executable);
  argv.push_back("run");
  if (restart) {
    argv.push_back("--restart");
    argv.push_back(run.file("checkpoint.h5").string());
  } else {
    argv.push_back(run.scene().string());
    // A fresh start replaces whatever an earlier attempt of this run left in its own directory (a failure, a kill
    // before the first checkpoint): the runner has found no finished result and no checkpoint of this scene there.
    argv.push_back("--overwrite");
  }
  argv.push_back("--out");
  argv.push_back(run.dir.string());
  return argv;
}

std::string getenv_or(const char* name, const std::string& fallback) {
  const char* v = std::getenv(name);
  return v ? v : fallback;
}

}  // namespace

const char* state_name(RunState state) {
  switch (state) {
    case RunState::Done:
      return "done";
    case RunState::Running:
      return "running";
    case RunState::Failed:
      return "failed";
    case RunState::Stopped:
      return "stopped";
    case RunState::Pending:
      return "pending";
  }
  return "?";
}

double summary_wall_seconds(const io::ManifestRun& run) {
  return read_summary(run).wall_seconds;
}

RunInfo inspect_run(const io::ManifestRun& run) {
  RunInfo info;
  const SummaryFacts summary = read_summary(run);
  info.record = read_record(run);
  if (info.record && info.record->scene_hash != run.scene_hash) info.record.reset();
  info.wall_seconds = info.record ? info.record->wall_seconds : summary.of_this_scene ? summary.wall_seconds : 0.0;
  info.checkpoint = fs::exists(run.file("checkpoint.h5")) && (info.record || summary.of_this_scene);
  if (summary.of_this_scene && summary.completed) {
    info.state = RunState::Done;
  } else if (fs::exists(run.dir) && lock_is_held(run.file(".lock").string())) {
    info.state = RunState::Running;
  } else if (info.record && info.record->state == "running" && info.record->host != host_name()) {
    info.state = RunState::Running;  // on another node, whose lock this one may not see (a non-shared lock)
  } else if (info.record && info.record->state == "failed") {
    info.state = RunState::Failed;
  } else {
    info.state = info.checkpoint ? RunState::Stopped : RunState::Pending;
  }
  return info;
}

std::optional<Attempt> start_attempt(const io::ManifestRun& run, const LaunchOptions& options, std::string& why) {
  Attempt a;
  a.run = &run;
  a.lock = RunLock(run.file(".lock").string());
  if (!a.lock.held()) {
    why = "running elsewhere (its lock is held)";
    return std::nullopt;
  }
  const RunInfo info = inspect_run(run);  // again, under the lock: another runner may have finished it
  if (info.state == RunState::Done) {
    why = "done";
    return std::nullopt;
  }
  a.ranks = std::max(1, options.ranks);
  a.restart = info.checkpoint;
  a.record = info.record.value_or(TaskRecord{});
  a.record.scene_hash = run.scene_hash;
  a.record.state = "running";
  a.record.action = a.restart ? "restart" : "fresh";
  a.record.attempts += 1;
  a.record.host = host_name();
  a.record.started = a.started_unix = unix_seconds();
  a.record.ended = 0.0;
  a.record.outcome = a.record.error = "";
  a.record.slurm_job = std::getenv("SLURM_ARRAY_JOB_ID")
                           ? getenv_or("SLURM_ARRAY_JOB_ID", "") + "_" + getenv_or("SLURM_ARRAY_TASK_ID", "")
                           : "";
  a.record.slurm_restarts = std::atoi(getenv_or("SLURM_RESTART_COUNT", "0").c_str());
  const auto argv = command_line(run, options, a.restart);
  {
    std::ofstream log(run.file("log.txt"), std::ios::app);
    log << "==== rheodem sweep: attempt " << a.record.attempts << " (" << a.record.action << ") on " << a.record.host
        << " at " << local_time(a.started_unix) << ":";
    for (const auto& w : argv) log << ' ' << w;
    log << std::endl;
  }
  a.record.pid = 0;
  write_record(run, a.record);  // before the run starts: a runner killed now leaves "running" without a lock
  std::error_code ec;
  a.log_offset = fs::file_size(run.file("log.txt"), ec);
  a.started_steady = steady_seconds();
  a.pid = spawn(argv, run.file("log.txt").string(), a.lock.fd(), a.ranks == 1);
  a.record.pid = a.pid;
  write_record(run, a.record);
  return a;
}

AttemptResult finish_attempt(Attempt& a, int wait_status, bool stop_requested) {
  const io::ManifestRun& run = *a.run;
  AttemptResult result;
  result.seconds = steady_seconds() - a.started_steady;
  const SummaryFacts summary = read_summary(run);
  // A summary from this attempt: the run removes the old one before its first step.
  struct stat info {};
  const bool fresh_summary = ::stat(run.file("summary.json").c_str(), &info) == 0 &&
                             static_cast<double>(info.st_mtime) >= a.started_unix - 1.0;
  const bool exited_ok = WIFEXITED(wait_status) && WEXITSTATUS(wait_status) == 0;
  // Ended by a signal after the runner asked it to stop (a launcher in the instant before its handlers were up, or a
  // second Ctrl-C): the next attempt continues from its last checkpoint, if it wrote one, else starts afresh.
  const bool stopped_early = WIFSIGNALED(wait_status) && stop_requested;
  if (exited_ok && summary.of_this_scene && summary.completed && fresh_summary) {
    result.outcome = Outcome::Done;
  } else if ((exited_ok && summary.of_this_scene && fresh_summary) || stopped_early) {
    result.outcome = Outcome::Stopped;  // checkpointed on request; the next attempt continues it
  } else {
    result.outcome = Outcome::Failed;
    const std::string line = last_error_line(run.file("log.txt"), a.log_offset);
    result.message = describe_wait_status(wait_status) + (line.empty() ? "" : ": " + line);
  }
  a.record.state = result.outcome == Outcome::Done ? "done" : result.outcome == Outcome::Stopped ? "stopped" : "failed";
  a.record.ended = unix_seconds();
  a.record.wall_seconds += result.seconds;
  a.record.outcome = describe_wait_status(wait_status);
  a.record.error = result.message;
  write_record(run, a.record);
  a.lock.release();
  return result;
}

void request_stop(Attempt& a) {
  if (a.stop_sent || a.pid <= 0) return;
  a.stop_sent = true;
  if (a.ranks > 1)
    ::kill(a.pid, SIGUSR1);
  else if (!run_knows_to_stop(a.pid))
    ::kill(a.pid, SIGTERM);
}

}  // namespace rheodem::app
