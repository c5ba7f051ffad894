#include "app/CampaignStatus.hpp"

#include <algorithm>
#include <cmath>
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

CampaignStatus campaign_status(const io::Manifest& manifest) {
  CampaignStatus st;
  const double now = unix_seconds();
  double done_wall = 0.0, running_left = 0.0;
  std::vector<double> running_elapsed;
  for (const auto& run : manifest.runs) {
    RunInfo info = inspect_run(run);
    st.wall_seconds += info.wall_seconds;
    switch (info.state) {
      case RunState::Done:
        ++st.done;
        done_wall += info.wall_seconds > 0 ? info.wall_seconds : summary_wall_seconds(run);
        break;
      case RunState::Running:
        ++st.running;
        if (info.record && info.record->started > 0) running_elapsed.push_back(now - info.record->started);
        break;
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
  for (const double e : running_elapsed) st.wall_seconds += e;
  st.concurrency = st.running > 0 ? static_cast<int>(st.running) : recorded_concurrency(manifest);
  const std::size_t left = st.pending + st.stopped + st.running;
  if (st.done > 0 && left > 0) {
    st.mean_done_seconds = done_wall / static_cast<double>(st.done);
    for (const double e : running_elapsed) running_left += std::max(0.0, st.mean_done_seconds - e);
    running_left += static_cast<double>(st.running - running_elapsed.size()) * st.mean_done_seconds;
    st.eta_seconds =
        (static_cast<double>(st.pending + st.stopped) * st.mean_done_seconds + running_left) / st.concurrency;
  } else if (st.done > 0) {
    st.mean_done_seconds = done_wall / static_cast<double>(st.done);
  }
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
    out << "  ETA unknown until a run is done\n";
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
