#include "app/CampaignStatus.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "io/AtomicFile.hpp"

namespace rheodem::app {

namespace {

using Json = nlohmann::ordered_json;

int recorded_concurrency(const io::Manifest& manifest) {
  std::ifstream in(manifest.dir / "runner.json");
  if (!in) return 1;
  try {
    return std::max(1, Json::parse(in).value("concurrency", 1));
  } catch (const std::exception&) {
    return 1;
  }
}

}  // namespace

std::string format_seconds(double seconds) {
  std::ostringstream out;
  const long s = std::lround(std::max(0.0, seconds));
  if (s < 120)
    out << s << " s";
  else if (s < 7200)
    out << s / 60 << " min " << s % 60 << " s";
  else
    out << s / 3600 << " h " << (s % 3600) / 60 << " min";
  return out.str();
}

namespace {

/// A running run: how long its attempt has run, and the fraction of the attempt's steps done when its log says.
struct Progress {
  double elapsed = 0.0;
  std::optional<double> fraction;
};

/// The last progress line of the current attempt ("rheodem: step 1200/58050 ...", every run.progress_seconds) and,
/// for a continued run, its first step ("continuing from ... at step K"), from the end of its log.
std::optional<double> progress_fraction(const std::filesystem::path& log) {
  std::ifstream in(log, std::ios::binary);
  if (!in) return std::nullopt;
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg(), tail = std::min<std::streamoff>(size, 16384);
  in.seekg(size - tail);
  std::string text(static_cast<std::size_t>(tail), '\0');
  in.read(text.data(), tail);
  const auto attempt = text.rfind("==== rheodem sweep: attempt");
  if (attempt != std::string::npos) text = text.substr(attempt);
  double first = 0.0, step = 0.0, steps = 0.0;
  const auto resumed = text.find(" at step ");
  if (text.find("rheodem: continuing from") != std::string::npos && resumed != std::string::npos)
    first = std::strtod(text.c_str() + resumed + 9, nullptr);
  const auto at = text.rfind("rheodem: step ");
  if (at == std::string::npos || std::sscanf(text.c_str() + at, "rheodem: step %lf/%lf", &step, &steps) != 2)
    return std::nullopt;
  if (!(steps > first) || step < first) return std::nullopt;
  return (step - first) / (steps - first);
}

/// The ETA of the module comment, with running runs' own progress where their logs give it; w̄ from the done runs,
/// else from the running runs' projected totals.
std::optional<double> estimate_eta(const CampaignStatus& st, double done_wall, const std::vector<Progress>& running) {
  std::optional<double> typical;
  if (st.done > 0) typical = done_wall / static_cast<double>(st.done);
  if (!typical) {
    double sum = 0.0;
    int n = 0;
    for (const auto& r : running)
      if (r.fraction && *r.fraction > 0.01) sum += r.elapsed / *r.fraction, ++n;
    if (n > 0) typical = sum / n;
  }
  const std::size_t waiting = st.pending + st.stopped;
  if (waiting + running.size() == 0 || (waiting > 0 && !typical)) return std::nullopt;
  double left = static_cast<double>(waiting) * typical.value_or(0.0);
  for (const auto& r : running) {
    if (r.fraction && *r.fraction > 0.01)
      left += r.elapsed * (1.0 - *r.fraction) / *r.fraction;
    else if (typical)
      left += std::max(0.0, *typical - r.elapsed);
    else
      return std::nullopt;
  }
  return left / st.concurrency;
}

}  // namespace

CampaignStatus campaign_status(const io::Manifest& manifest) {
  CampaignStatus st;
  const double now = unix_seconds();
  double done_wall = 0.0;
  std::vector<Progress> running;
  for (const auto& run : manifest.runs) {
    RunInfo info = inspect_run(run);
    st.wall_seconds += info.wall_seconds;
    switch (info.state) {
      case RunState::Done:
        ++st.done;
        done_wall += info.wall_seconds > 0 ? info.wall_seconds : summary_wall_seconds(run);
        break;
      case RunState::Running: {
        ++st.running;
        Progress p;
        if (info.record && info.record->started > 0) p.elapsed = now - info.record->started;
        p.fraction = progress_fraction(run.file("log.txt"));
        st.wall_seconds += p.elapsed;
        running.push_back(p);
        break;
      }
      case RunState::Failed:
        ++st.failed;
        break;
      case RunState::Stopped:
        ++st.stopped;
        break;
      case RunState::Pending:
        ++st.pending;
        break;
    }
    st.runs.push_back(std::move(info));
  }
  st.concurrency = st.running > 0 ? static_cast<int>(st.running) : recorded_concurrency(manifest);
  if (st.done > 0) st.mean_done_seconds = done_wall / static_cast<double>(st.done);
  st.eta_seconds = estimate_eta(st, done_wall, running);
  return st;
}

void print_status(std::ostream& out, const io::Manifest& manifest, const CampaignStatus& st, bool all) {
  out << "campaign " << manifest.name << " (" << manifest.dir.string() << "): " << manifest.runs.size() << " runs, "
      << manifest.points << " state points\n";
  out << "  done " << st.done << ", running " << st.running << ", failed " << st.failed << ", pending "
      << st.pending + st.stopped << " (" << st.stopped << " of them with a checkpoint to continue from)\n";
  out << "  wall time spent " << format_seconds(st.wall_seconds);
  if (st.done > 0) out << "; a done run took " << format_seconds(st.mean_done_seconds) << " on average";
  out << "\n";
  if (st.eta_seconds)
    out << "  ETA " << format_seconds(*st.eta_seconds) << " at " << st.concurrency << " run(s) at a time\n";
  else if (st.done == manifest.runs.size())
    out << "  complete: `rheodem collect " << manifest.dir.string() << "` writes the flow curve\n";
  else if (st.pending + st.stopped + st.running > 0)
    out << "  ETA unknown until a run is done or reports its progress\n";
  else if (st.failed > 0)
    out << "  nothing left to run but the failed runs: `rheodem sweep " << manifest.dir.string()
        << " --run --retry-failed` runs them again\n";
  for (std::size_t i = 0; i < manifest.runs.size(); ++i) {
    const RunInfo& info = st.runs[i];
    const bool failed = info.state == RunState::Failed;
    if (!all && !failed) continue;
    out << "  " << state_name(info.state) << "  " << i << "  " << manifest.runs[i].name;
    if (info.record && info.record->attempts > 0) out << "  (attempts " << info.record->attempts << ")";
    if (failed && info.record)
      out << "\n      " << info.record->error << "\n      log: " << manifest.runs[i].file("log.txt").string();
    out << "\n";
  }
}

void write_status_json(const io::Manifest& manifest, const CampaignStatus& st) {
  Json j;
  j["campaign"] = manifest.name;
  j["updated"] = unix_seconds();
  j["counts"] = {{"done", st.done},       {"running", st.running}, {"failed", st.failed},
                 {"stopped", st.stopped}, {"pending", st.pending}, {"total", manifest.runs.size()}};
  j["wall_seconds"] = st.wall_seconds;
  j["mean_done_seconds"] = st.mean_done_seconds;
  j["eta_seconds"] = st.eta_seconds ? Json(*st.eta_seconds) : Json(nullptr);
  j["runs"] = Json::array();
  for (std::size_t i = 0; i < manifest.runs.size(); ++i) {
    const RunInfo& info = st.runs[i];
    Json r = {{"task", i},
              {"name", manifest.runs[i].name},
              {"state", state_name(info.state)},
              {"wall_seconds", info.wall_seconds},
              {"attempts", info.record ? info.record->attempts : 0}};
    if (info.state == RunState::Failed && info.record) r["error"] = info.record->error;
    j["runs"].push_back(std::move(r));
  }
  io::AtomicFile file((manifest.dir / "status.json").string());
  file.stream() << j.dump(2) << "\n";
  file.commit();
}

void write_runner_json(const io::Manifest& manifest, const std::string& mode, int concurrency, int ranks,
                       const std::string& slurm_job) {
  Json j = {{"mode", mode},
            {"concurrency", concurrency},
            {"ranks", ranks},
            {"host", host_name()},
            {"started", unix_seconds()}};
  if (!slurm_job.empty()) j["slurm_job"] = slurm_job;
  io::AtomicFile file((manifest.dir / "runner.json").string());
  file.stream() << j.dump(2) << "\n";
  file.commit();
}

}  // namespace rheodem::app
