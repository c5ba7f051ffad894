#include "app/AnalyzeCommand.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <numeric>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "analysis/MicrostructureStatistics.hpp"
#include "analysis/Regime.hpp"
#include "app/BuildInfo.hpp"
#include "comm/MpiContext.hpp"
#include "io/AnalysisOutput.hpp"
#include "io/RunFileReader.hpp"

namespace rheodem::app {

namespace {

namespace h5 = io::h5;
using Clock = std::chrono::steady_clock;

/// Every rank throws the first failing rank's message together (comm::first_error).
void agree(MPI_Comm comm, const std::string& error) {
  const std::string message = comm::first_error(comm, error);
  if (!message.empty()) throw io::SceneError(message);
}

/// Sums rows that exactly one rank filled (the others hold zeros): exact, so the totals do not depend on the
/// rank count; then every rank adds the rows in order.
void combine(MPI_Comm comm, std::vector<double>& rows) {
  MPI_Allreduce(MPI_IN_PLACE, rows.data(), static_cast<int>(rows.size()), MPI_DOUBLE, MPI_SUM, comm);
}

/// Runs work(k) for the items k = rank, rank + ranks, ... below `items`; a failure on any rank ends every rank with
/// its message.
template <class Work>
void round_robin(comm::MpiContext& mpi, std::size_t items, const std::string& input, const Work& work) {
  std::string error;
  try {
    for (auto k = static_cast<std::size_t>(mpi.rank()); k < items; k += static_cast<std::size_t>(mpi.size())) work(k);
  } catch (const std::exception& e) {
    error = std::string("cannot analyze ") + input + ": " + e.what();
  }
  agree(mpi.comm(), error);
}

void check_options(const AnalyzeOptions& options) {
  if (options.angular_bins < 4 || options.angular_bins > 3600)
    throw io::SceneError("--angular-bins must lie in [4, 3600]");
  if (!(options.cell > 0.0 && std::isfinite(options.cell)) || !(options.bin > 0.0 && std::isfinite(options.bin)))
    throw io::SceneError("--cell and --bin must be positive (finite lengths in d)");
  if (options.from_strain && !(*options.from_strain >= 0.0 && *options.from_strain <= io::kMaxStrain))
    throw io::SceneError("--from-strain must be a finite number >= 0 (a strain in [0, 1e6])");
}

std::string output_directory(const AnalyzeOptions& options) {
  if (!options.out_dir.empty()) return options.out_dir;
  const std::filesystem::path parent = std::filesystem::path(options.input).parent_path();
  return parent.empty() ? std::string(".") : parent.string();
}

/// The run file, opened and read by each rank by itself (read-only, no collective I/O needed).
struct OpenRun {
  h5::Handle file;
  io::RunInfo info;
};
OpenRun open_run(const std::string& input, MPI_Comm comm) {
  OpenRun run;
  std::string error;
  try {
    run.file = h5::open_file(input, MPI_COMM_SELF, false);
    run.info = io::read_run_info(run.file, input);
  } catch (const std::exception& e) {
    error = std::string("cannot analyze ") + input + ": " + e.what();
  }
  agree(comm, error);
  if (!(run.info.scene.gammadot_hat > 0.0))
    throw io::SceneError(input +
                         ": an unsheared run (shear.gammadot_hat = 0) has no steady shear flow to "
                         "analyze");
  return run;
}

/// Indices of the frames at times `time` whose strain γ̇ t is at least from_strain.
std::vector<std::size_t> frames_from_strain(const std::vector<double>& time, double gammadot, double from_strain) {
  std::vector<std::size_t> frames;
  for (std::size_t k = 0; k < time.size(); ++k)
    if (gammadot * time[k] >= from_strain - 1e-12) frames.push_back(k);
  return frames;
}

/// The steady state's frames: pair frames, and trajectory frames grouped into whole averaging windows.
struct SteadyFrames {
  std::vector<std::size_t> pair;      ///< indices into RunInfo::pair_step
  std::vector<std::size_t> velocity;  ///< indices into RunInfo::frame_step; the first windows × per_window are used
  double window_time = 0.0;
  std::size_t per_window = 0, windows = 0;
};

std::vector<std::size_t> steady_pair_frames(const std::string& input, const io::RunInfo& info, double from_strain) {
  if (info.pair_step.empty())
    throw io::SceneError(input +
                         " has no pair records: run with output.pairs_every = K (a multiple of "
                         "run.sample_every, e.g. " +
                         std::to_string(10 * info.scene.sample_every) +
                         ") to get the fabric and the radial distributions");
  const double gammadot = info.scene.gammadot_hat;
  std::vector<std::size_t> frames = frames_from_strain(info.pair_time, gammadot, from_strain);
  if (frames.empty())
    throw io::SceneError(input + ": no pair frames at strain >= " + std::to_string(from_strain) +
                         " (the last is at strain " + std::to_string(gammadot * info.pair_time.back()) +
                         "): run longer or lower --from-strain");
  return frames;
}

/// The velocity frames and the averaging window T = 2 d / (γ̇ L_y) (docs/model.md §M11).
SteadyFrames steady_frames(const std::string& input, const io::RunInfo& info, double from_strain) {
  SteadyFrames s;
  s.pair = steady_pair_frames(input, info, from_strain);
  const double gammadot = info.scene.gammadot_hat;
  s.velocity = frames_from_strain(info.frame_time, gammadot, from_strain);
  s.window_time = 2.0 / (gammadot * info.lengths.y);
  const std::string window = "averaging window T = 2 d / (gammadot Ly) = " + std::to_string(s.window_time) + " t0";
  if (s.velocity.size() < 2)
    throw io::SceneError(input + ": " + std::to_string(s.velocity.size()) +
                         " trajectory frame(s) at strain >= " + std::to_string(from_strain) +
                         "; the velocity correlation needs frames over at least one window T = 2 d / (gammadot Ly) "
                         "= " +
                         std::to_string(s.window_time) + " t0: run longer or write frames more often");
  const double spacing = (info.frame_time[s.velocity.back()] - info.frame_time[s.velocity.front()]) /
                         static_cast<double>(s.velocity.size() - 1);
  s.per_window = static_cast<std::size_t>(std::floor(s.window_time / spacing + 1e-9));
  if (s.per_window < 1)
    throw io::SceneError(input + ": trajectory frames are " + std::to_string(spacing) + " t0 apart, more than the " +
                         window + ": write frames at least every " +
                         std::to_string(static_cast<long long>(s.window_time / info.dt)) +
                         " steps (output.trajectory_every)");
  s.windows = s.velocity.size() / s.per_window;
  if (s.windows == 0)
    throw io::SceneError(input + ": the " + std::to_string(s.velocity.size()) +
                         " trajectory frames at strain >= " + std::to_string(from_strain) + " span less than one " +
                         window + " (" + std::to_string(s.per_window) + " frames): run longer or lower --from-strain");
  return s;
}

/// The sums over the steady frames, one row a pair frame (fabric, radial) or a velocity window (correlation), in
/// frame order on every rank (analysis/MicrostructureStatistics.hpp).
struct SteadySums {
  std::size_t bins = 0;  ///< angular bins of the radial rows
  std::vector<double> fabric, radial, correlation;
};

/// Per steady pair frame (round robin over ranks) its fabric row and its radial row.
void pair_frame_rows(comm::MpiContext& mpi, const OpenRun& run, const SteadyFrames& frames, const std::string& input,
                     SteadySums& sums) {
  const io::RunInfo& info = run.info;
  const std::size_t bins = sums.bins, radial_width = analysis::radial_row_width(bins);
  std::vector<double>& fabric_rows = sums.fabric;
  std::vector<double>& radial_rows = sums.radial;
  fabric_rows.assign(frames.pair.size() * analysis::kFabricRowWidth, 0.0);
  radial_rows.assign(frames.pair.size() * radial_width, 0.0);
  const analysis::DiameterOf diameter = [&info](std::int64_t id) { return info.diameter_of(id); };
  const core::Box flow(info.lengths, info.scene.gammadot_hat);
  round_robin(mpi, frames.pair.size(), input, [&](std::size_t q) {
    const analysis::PairFrame frame = io::read_pair_frame(run.file, info, frames.pair[q]);
    analysis::fabric_row(analysis::fabric(frame, diameter, info.scene.h_outer),
                         std::span(fabric_rows).subspan(q * analysis::kFabricRowWidth, analysis::kFabricRowWidth));
    analysis::RadialSums radial(bins);
    analysis::add_radial(radial, frame, diameter, flow, info.scene.h_outer);
    analysis::radial_row(radial, std::span(radial_rows).subspan(q * radial_width, radial_width));
  });
  combine(mpi.comm(), fabric_rows);
  combine(mpi.comm(), radial_rows);
}

/// Per velocity window (round robin over ranks) the correlation sums of its mean fluctuating velocities.
std::vector<double> correlation_rows(comm::MpiContext& mpi, const OpenRun& run, const SteadyFrames& frames,
                                     const analysis::VelocityCorrelation& correlation, const std::string& input) {
  const io::RunInfo& info = run.info;
  const std::size_t n = info.ids.size(), width = 2 * correlation.bins();
  std::vector<double> rows(frames.windows * width, 0.0);
  const core::Box flow(info.lengths, info.scene.gammadot_hat);
  std::optional<io::TrajectoryReader> trajectory;
  round_robin(mpi, frames.windows, input, [&](std::size_t w) {
    if (!trajectory) trajectory.emplace(run.file, n);
    std::vector<core::Vec3> mean(n), x0;
    for (std::size_t f = 0; f < frames.per_window; ++f) {
      const io::TrajectoryFrame frame = trajectory->frame(frames.velocity[w * frames.per_window + f]);
      if (f == 0) x0 = frame.x;
      analysis::add_fluctuating_velocity(mean, frame.x, frame.v, flow, 1.0 / static_cast<double>(frames.per_window));
    }
    const double tilt = info.frame_tilt[frames.velocity[w * frames.per_window]];
    analysis::correlation_row(correlation.window(x0, mean, tilt), std::span(rows).subspan(w * width, width));
  });
  combine(mpi.comm(), rows);
  return rows;
}

/// The statistics over the steady state: fabric, radial distributions, c(r) and ξ, stresses, regime.
io::AnalysisReport steady_statistics(const io::RunInfo& info, const SteadyFrames& frames, double from_strain,
                                     const SteadySums& sums, const analysis::VelocityCorrelation& correlation,
                                     double r_max) {
  const double gammadot = info.scene.gammadot_hat, eta = info.scene.eta_hat;
  io::AnalysisReport r;
  r.from_strain = from_strain;
  r.phi = info.phi, r.gammadot = gammadot, r.eta = eta;
  r.particles = static_cast<std::int64_t>(info.ids.size());
  for (const std::size_t k : frames.pair) {
    r.pair_steps.push_back(info.pair_step[k]);
    r.pair_strains.push_back(gammadot * info.pair_time[k]);
  }
  for (std::size_t k = 0; k < frames.windows * frames.per_window; ++k)
    r.velocity_steps.push_back(info.frame_step[frames.velocity[k]]);
  r.window_time = frames.window_time, r.frames_per_window = frames.per_window, r.windows = frames.windows;
  r.fabric = analysis::fabric_statistics(sums.fabric, frames.pair.size());
  r.radial = analysis::radial_profiles(sums.radial, frames.pair.size(), sums.bins);
  r.correlation = analysis::correlation_result(sums.correlation, frames.windows, correlation, r_max);
  try {
    r.steady = analysis::steady_state(info.samples, gammadot, eta, info.ids.size(), from_strain, 0);
  } catch (const std::exception& e) {
    r.steady_error = e.what();
  }
  r.stress = analysis::stress_contributions(info.samples, from_strain, r.steady ? r.steady->block : 1);
  r.regime = analysis::classify_regime(info.phi, gammadot, eta);
  r.model_pressure = analysis::model_pressure({info.phi, gammadot, eta}, {}).total;
  return r;
}

void print_summary(const std::string& input, const std::string& out_dir, const io::AnalysisReport& r, double h_outer) {
  const analysis::FabricStatistics& fabric = r.fabric;
  const std::optional<analysis::ExponentialFit>& fit = r.correlation.fit;
  std::printf("rheodem analyze: %s, strain >= %.3g: %zu pair frames, %zu velocity frames (%zu windows of %zu)\n",
              input.c_str(), r.from_strain, r.pair_steps.size(), r.velocity_steps.size(), r.windows,
              r.frames_per_window);
  std::printf(
      "  contact fabric A_12      %.4g +- %.2g (%.0f contacts per frame)\n", fabric.mean[1].mean, fabric.mean[1].error,
      std::accumulate(fabric.pairs(0).begin(), fabric.pairs(0).end(), 0.0) / static_cast<double>(r.pair_steps.size()));
  if (fabric.empty[1])
    std::printf("  lubrication fabric       empty network (no pairs with 0 < h <= %g d_ij)\n", h_outer);
  else
    std::printf("  lubrication fabric A_12  %.4g +- %.2g\n", fabric.mean[10].mean, fabric.mean[10].error);
  if (fit)
    std::printf("  correlation length xi    %.4g +- %.2g d (fit over r in [%.2g, %.2g]; error: %s)\n", fit->xi,
                fit->xi_error, fit->r_min, fit->r_max, r.correlation.xi_error_method.c_str());
  else
    std::printf("  correlation length: %s\n", r.correlation.fit_error.c_str());
  if (r.stress.contact_share && r.stress.fluid_share)
    std::printf("  sigma^C_xy/sigma_xy      %.4g +- %.2g\n  sigma^F_xy/sigma_xy      %.4g +- %.2g\n",
                r.stress.contact_share->mean, r.stress.contact_share->error, r.stress.fluid_share->mean,
                r.stress.fluid_share->error);
  std::printf("  regime                   %s (%s)\n", r.regime.name.c_str(), r.regime.rule.c_str());
  std::printf(
      "rheodem analyze: wrote %s/analysis.h5, analysis.json, fabric.csv, radial.csv, correlation.csv, "
      "stress_contributions.csv in %.1f s\n",
      out_dir.c_str(), r.seconds);
  std::fflush(stdout);
}

/// The figures, by scripts/plot_analysis.py: the installed copy next to the executable, else the source tree's
/// (app/BuildInfo.hpp). A missing script or interpreter, or a failing script, is reported, not an error.
void make_figures(const std::string& out_dir) {
  std::string tried;
  const std::optional<std::string> script = find_script("plot_analysis.py", &tried);
  if (!script) {
    std::cout << "rheodem analyze: no figures (plot_analysis.py not found: " << tried << ")" << std::endl;
  } else if (!std::filesystem::exists("/usr/bin/python3")) {
    std::cout << "rheodem analyze: no figures (/usr/bin/python3 not found)" << std::endl;
  } else {
    std::cout << "rheodem analyze: figures by " << *script << std::endl;
    const std::string command = "/usr/bin/python3 '" + *script + "' '" + out_dir + "'";
    if (std::system(command.c_str()) != 0)
      std::cerr << "rheodem analyze: warning: the figures were not made (" << command << " failed)" << std::endl;
  }
}

}  // namespace

int analyze_command(const AnalyzeOptions& options, comm::MpiContext& mpi) {
  const auto start = Clock::now();
  check_options(options);
  const std::string out_dir = output_directory(options);
  const OpenRun run = open_run(options.input, mpi.comm());
  const io::RunInfo& info = run.info;
  const double from_strain = options.from_strain ? *options.from_strain : info.scene.discard_strain;
  const SteadyFrames frames = steady_frames(options.input, info, from_strain);

  SteadySums sums;
  sums.bins = static_cast<std::size_t>(options.angular_bins);
  pair_frame_rows(mpi, run, frames, options.input, sums);
  const double r_max = 0.5 * std::min({info.lengths.x, info.lengths.y, info.lengths.z});
  const analysis::VelocityCorrelation correlation(info.lengths, options.cell, options.bin, r_max);
  sums.correlation = correlation_rows(mpi, run, frames, correlation, options.input);

  io::AnalysisReport report = steady_statistics(info, frames, from_strain, sums, correlation, r_max);
  report.input = std::filesystem::absolute(options.input).string();
  report.ranks = mpi.size();
  report.cell = options.cell, report.bin = options.bin;
  report.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  if (mpi.rank() == 0) {
    io::write_analysis(out_dir, report);
    print_summary(options.input, out_dir, report, info.scene.h_outer);
    if (options.plots) make_figures(out_dir);
  }
  MPI_Barrier(mpi.comm());
  return 0;
}

}  // namespace rheodem::app
