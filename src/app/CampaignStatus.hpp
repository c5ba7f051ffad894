// `rheodem sweep DIR --status`: how far a campaign is. Counts of done / running / failed / stopped (a checkpoint to
// continue from) / pending runs, the wall time spent (task.json of every run, all attempts) and an ETA:
//
//   ETA = [ (pending + stopped) · w̄ + Σ_running left_i ] / concurrency,
//
// left_i = elapsed_i (1 − f_i)/f_i for a running run whose log gives the fraction f_i of its steps done (its progress
// lines), else max(0, w̄ − elapsed_i); w̄ the mean wall time of the done runs (before any is done: the mean projected
// total elapsed_i/f_i of the running ones); concurrency the number of runs going now (else the workers or Slurm
// throttle of the last runner, DIR/runner.json). Stopped runs are counted whole: an upper bound. Runs of one campaign
// can differ in cost by orders of magnitude (the steps grow as 1/γ̇), so the ETA is a rough guide early on.
#pragma once

#include <filesystem>
#include <optional>
#include <ostream>
#include <vector>

#include "app/CampaignTask.hpp"
#include "io/Manifest.hpp"

namespace rheodem::app {

struct CampaignStatus {
  std::vector<RunInfo> runs;  ///< per manifest row
  std::size_t done = 0, running = 0, failed = 0, stopped = 0, pending = 0;
  double wall_seconds = 0.0;  ///< all attempts of all runs, plus the running ones so far
  double mean_done_seconds = 0.0;
  int concurrency = 1;
  std::optional<double> eta_seconds;  ///< unknown until a run is done, or when nothing is left
};

CampaignStatus campaign_status(const io::Manifest& manifest);

/// The counts, times and the failed runs with their messages; `all`: a line per run.
void print_status(std::ostream& out, const io::Manifest& manifest, const CampaignStatus& status, bool all);

/// DIR/status.json: the counts, times and every run's state (what the local runner keeps up to date).
void write_status_json(const io::Manifest& manifest, const CampaignStatus& status);

/// DIR/runner.json: how the campaign was last launched ("local" with its workers, or "slurm" with its throttle).
void write_runner_json(const io::Manifest& manifest, const std::string& mode, int concurrency, int ranks,
                       const std::string& slurm_job = "");

/// "1 h 12 min", "3 min 5 s", "42 s".
std::string format_seconds(double seconds);

}  // namespace rheodem::app
