#include "app/RunCommand.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <numbers>
#include <optional>
#include <random>
#include <span>
#include <sstream>

#include "analysis/Rheology.hpp"
#include "analysis/SteadyDetection.hpp"
#include "app/OutputDirectory.hpp"
#include "app/Process.hpp"
#include "app/SteadyStop.hpp"
#include "comm/Communicator.hpp"
#include "core/Packing.hpp"
#include "core/Simulation.hpp"
#include "core/TimeStep.hpp"
#include "io/Checkpoint.hpp"
#include "io/LammpsData.hpp"
#include "io/ParticleCsv.hpp"
#include "io/Preflight.hpp"
#include "io/RunFile.hpp"
#include "io/RunOutput.hpp"
#include "io/Scene.hpp"
#include "io/Xdmf.hpp"

namespace rheodem::app {

namespace {

using Clock = std::chrono::steady_clock;

struct InitialState {
  std::vector<core::ParticleState> particles;
  core::Vec3 lengths;
  double strain = 0.0;  ///< initial box strain: box.strain, or the tilt of a LAMMPS data file
};

InitialState make_initial_state(const io::Scene& scene) {
  InitialState init;
  init.strain = scene.box_strain;
  if (!scene.initial_file.empty() && scene.initial_lammps) {
    // Box and strain from the file; particles at rest unless it has a Velocities section (io/LammpsData.hpp).
    io::LammpsData data = io::read_lammps_data(scene.initial_file);
    init.lengths = data.lengths;
    init.strain = data.strain;
    init.particles = std::move(data.particles);
    return init;
  }
  if (!scene.initial_file.empty()) {
    init.lengths = *scene.box_lengths;
    init.particles = io::read_particle_csv(scene.initial_file, init.lengths);
    return init;
  }
  core::PackingSpec spec;
  spec.count = scene.count;
  spec.phi = scene.phi;
  spec.size_ratio = scene.size_ratio;
  spec.seed = scene.seed;
  if (scene.box_lengths) spec.aspect = *scene.box_lengths;
  const core::Packing packing = core::generate_packing(spec);
  init.lengths = packing.lengths;
  // Start in the streaming flow: v = u(y), ω = −γ̇/2 e_z (docs/model.md §M3).
  const core::Box box(init.lengths, scene.gammadot_hat, 0.0);
  for (std::size_t i = 0; i < packing.positions.size(); ++i) {
    core::ParticleState p;
    p.id = static_cast<std::int64_t>(i);
    p.diameter = packing.diameters[i];
    p.position = packing.positions[i];
    p.velocity = box.streaming_velocity(p.position.y);
    p.omega = {0.0, 0.0, -0.5 * scene.gammadot_hat};
    init.particles.push_back(p);
  }
  return init;
}

std::string format_duration(double seconds) {
  std::ostringstream out;
  if (seconds < 120)
    out << static_cast<int>(seconds + 0.5) << " s";
  else if (seconds < 7200)
    out << static_cast<int>(seconds / 60) << " min " << static_cast<int>(std::fmod(seconds, 60.0)) << " s";
  else
    out << static_cast<int>(seconds / 3600) << " h " << static_cast<int>(std::fmod(seconds, 3600.0) / 60) << " min";
  return out.str();
}

/// Writes particles in the orthogonal cell [0, L) of `box` (shifting velocities by any Lees–Edwards offset crossed),
/// with a first line giving the box and strain needed to continue from them as initial.file.
void write_state(const std::string& path, std::vector<core::ParticleState> state, const core::Box& box,
                 const std::string& what) {
  for (auto& p : state) box.wrap_orthogonal(p.position, p.velocity);
  std::ostringstream line;
  line.precision(17);
  line << "box lx=" << box.lengths().x << " ly=" << box.lengths().y << " lz=" << box.lengths().z
       << " strain=" << box.strain() << " (set box.lengths and box.strain to continue from this state)";
  io::write_particle_csv(path, std::move(state), {line.str(), what});
}

/// The message of what `action` threw, or "" when it returned.
template <class Action>
std::string capture_error(Action action) {
  try {
    action();
  } catch (const std::exception& e) {
    return e.what();
  }
  return {};
}

/// `message`, with the likely cause added when the file system of `dir` is (nearly) full: a failed write's own
/// error (an HDF5 call, a stream) seldom says so.
std::string with_disk_hint(std::string message, const std::string& dir) {
  std::error_code ec;
  const auto space = std::filesystem::space(dir.empty() ? "." : dir, ec);
  constexpr std::uintmax_t kNearlyFull = 4u << 20;  // less than a frame of a 30 000-particle run
  if (!ec && space.available < kNearlyFull)
    message += " (the file system of '" + dir + "' is full: " + std::to_string(space.available / 1024) +
               " KiB free; free some space or choose another --out)";
  return message;
}

std::string kernel_name(const core::SimulationParams& p) {
  std::string s = p.lubrication.enabled()
                      ? (p.lubrication.tangential_enabled() ? "lubrication(normal+tangential)" : "lubrication(normal)")
                      : "dry";
  s += p.contact.friction() ? " + frictional contact" : " + frictionless contact";
  if (p.lubrication.enabled() && p.lubrication.implicit) s += ", implicit lubrication (docs/model.md M16)";
  return s;
}

}  // namespace

namespace {

// Set by the SIGTERM/SIGINT handler; read (and agreed over ranks) once per step.
volatile std::sig_atomic_t g_stop_signal = 0;

extern "C" void on_stop_signal(int signal_number) {
  g_stop_signal = signal_number;
}

/// SIGTERM (what SLURM sends before killing a job), SIGINT and SIGUSR1 (what `mpirun` forwards to its ranks and
/// `sbatch --signal=USR1@SECONDS` sends ahead of the time limit) finish the current step, write a checkpoint and end
/// the run cleanly. The handler is reset after the first signal, so a second one kills at once. A campaign runner
/// starts its runs with these signals blocked (app/Process.hpp, spawn): one sent before this point is pending, and is
/// delivered to the handler on the unblocking. Installed once, before the set-up; the step loop reads the flag, so a
/// request during the set-up stops the run after its first step.
void install_stop_handlers() {
  struct sigaction action {};
  action.sa_handler = on_stop_signal;
  sigemptyset(&action.sa_mask);
  // SA_RESTART: system calls the signal interrupts (writes to a pipe, MPI-IO) resume instead of failing.
  action.sa_flags = SA_RESETHAND | SA_RESTART;
  for (const int s : kStopSignals) sigaction(s, &action, nullptr);
  const sigset_t stop_signals = stop_signal_set();
  sigprocmask(SIG_UNBLOCK, &stop_signals, nullptr);
}

const char* signal_name(int signal_number) {
  return signal_number == SIGTERM   ? "SIGTERM"
         : signal_number == SIGINT  ? "SIGINT"
         : signal_number == SIGUSR1 ? "SIGUSR1"
                                    : "a signal";
}

/// Scene keys a continued run may change: how long it runs, what it writes, how it is spread over ranks. The rest
/// would make it another run (start one from final_state.csv instead).
bool restart_may_change(const std::string& key) {
  for (const char* prefix : {"run.strain", "run.steps", "run.progress_seconds", "run.discard_strain",
                             "run.discard_steps", "run.target_error", "run.max_strain", "run.min_strain", "output.",
                             "parallel.decomposition", "parallel.rebalance_"})
    if (key.rfind(prefix, 0) == 0) return true;
  return false;
}

/// The resolved scene (io::resolved_scene_toml: one `key = value` line per key, sections in brackets) without
/// `key` of `[section]`.
std::string drop_resolved_key(const std::string& text, const std::string& section, const std::string& key) {
  std::istringstream in(text);
  std::ostringstream out;
  std::string line, current;
  while (std::getline(in, line)) {
    if (!line.empty() && line.front() == '[') current = line.substr(1, line.find(']') - 1);
    if (current == section && line.rfind(key + " = ", 0) == 0) continue;
    out << line << '\n';
  }
  return out.str();
}

/// The console's account of the steady-state test: what was found, and a warning when the result is not steady.
void print_stopping(const io::StoppingReport& s, double strain) {
  const analysis::SteadyVerdict& t = s.test;
  if (s.steady()) {
    std::printf(
        "rheodem: steady from strain %.3g (MSER-5): relative errors sigma_xy %.2g%%, P %.2g%% over %zu "
        "independent blocks",
        s.transient_end_strain, 100.0 * t.error_sigma_xy, 100.0 * t.error_pressure, t.independent_blocks);
    if (s.mode == "steady") std::printf(", target %.2g%% reached at strain %.4g", 100.0 * s.target_error, strain);
    std::printf("\n");
  } else {
    std::cerr << "rheodem: warning: not steady" << (s.mode == "steady" ? " at the end of the run" : "") << ": "
              << t.reason << std::endl;
  }
  if (!s.warning.empty()) std::cerr << "rheodem: warning: " << s.warning << std::endl;
  std::fflush(stdout);
}

/// The run's energy balance (docs/model.md §M15) over its averaged samples (all of them without a steady state)
/// and its verdict against the thresholds measured in docs/accuracy.md.
void assess_energy_balance(io::RunReport& report, const std::vector<core::StressSample>& samples) {
  report.energy = report.steady ? report.steady->energy : analysis::energy_balance(samples);
  const double residual = std::abs(report.energy.residual);
  report.energy_verdict = !std::isfinite(residual)                                            ? "undefined"
                          : std::abs(report.energy.imbalance) > analysis::kEnergyResidualStop ? "unstable"
                          : residual > analysis::kEnergyResidualWarn                          ? "warning"
                                                                                              : "ok";
}

/// The console's line on the energy balance; the error that ends an "unstable" run (exit 3), after its outputs.
void print_energy_balance(const io::RunReport& report) {
  const analysis::EnergyBalance& e = report.energy;
  if (report.energy_verdict == "undefined") {
    std::printf("rheodem: energy balance residual undefined (no power in: no shear or too few samples)\n");
  } else {
    std::printf(
        "rheodem: energy balance residual %.3g (power in %.6g, dissipation %.6g, dE/dt %.3g; docs/model.md M15)\n",
        e.residual, e.power_in, e.dissipation, e.energy_rate);
  }
  std::fflush(stdout);
  if (report.energy_verdict == "warning")
    std::cerr << "rheodem: warning: the energy balance is off by " << 100.0 * e.residual << "% (more than "
              << 100.0 * analysis::kEnergyResidualWarn << "%): the time step dt = " << report.dt
              << " is likely too large for the results to be accurate; compare a run at half the step" << std::endl;
}

std::string energy_instability(const io::RunReport& report) {
  std::ostringstream msg;
  msg << "unstable: the energy balance residual is " << report.energy.residual << ", off by " << report.energy.imbalance
      << " of its largest term (power in " << report.energy.power_in << ", dissipation " << report.energy.dissipation
      << ", dE/dt " << report.energy.energy_rate << "), beyond " << analysis::kEnergyResidualStop
      << ": the integration does not conserve energy and its stresses are wrong (docs/accuracy.md); the time step "
      << "dt = " << report.dt << " is likely too large (lower run.dt or leave it automatic); the run's outputs are "
      << "written but must not be used";
  return msg.str();
}

/// Samples per energy-balance check during a run.
constexpr std::size_t kEnergyWindow = 100;

/// After every kEnergyWindow-th sample (counted from the run's start, so a continued run checks the same windows),
/// the energy balance of the last kEnergyWindow samples (docs/model.md §M15, which holds in the transient too): far
/// off, the run stops as unstable now instead of at its end. The samples are the same on every rank: all stop
/// together.
void check_energy_window(const std::vector<core::StressSample>& samples, std::size_t& checked, bool root) {
  if (samples.size() == checked || samples.size() % kEnergyWindow != 0) return;
  checked = samples.size();
  const auto window = std::span<const core::StressSample>(samples).last(kEnergyWindow);
  const analysis::EnergyBalance e = analysis::energy_balance(window);
  if (!(std::abs(e.imbalance) > analysis::kEnergyResidualStop)) return;
  std::ostringstream msg;
  msg << "unstable at step " << window.back().step << ": the energy balance of the last " << kEnergyWindow
      << " samples (steps " << window.front().step << "-" << window.back().step << ") is off by " << e.imbalance
      << " of its largest term (power in " << e.power_in << ", dissipation " << e.dissipation << ", dE/dt "
      << e.energy_rate << "), beyond " << analysis::kEnergyResidualStop
      << ": the integration does not conserve energy and its "
      << "stresses are wrong (docs/accuracy.md); the time step is likely too large (lower run.dt or leave it "
      << "automatic)";
  throw core::InstabilityError(msg.str(), root);
}

/// The directory a run writes to: --out, else the checkpoint's directory for a continued run, else
/// runs/<scene name>.
std::string output_directory_of(const RunOptions& options) {
  if (!options.out_dir.empty()) return options.out_dir;
  if (!options.restart.empty()) return std::filesystem::path(options.restart).parent_path().string();
  return "runs/" + std::filesystem::path(options.scene).stem().string();
}

/// The files of the run's directory by name ("" is the working directory).
struct OutputPaths {
  std::string dir;
  std::string operator()(const char* name) const {
    return (std::filesystem::path(dir.empty() ? "." : dir) / name).string();
  }
};

// ---- set-up ----

/// The scene of a run and, for a continued one, its checkpoint's metadata.
struct RunScene {
  io::Scene scene;
  io::CheckpointMeta resume;  ///< empty for a new run
};

/// The scene as resolved in the checkpoint of a continued run, with the overrides a continued run may make.
RunScene continued_scene(const RunOptions& options, MPI_Comm comm) {
  RunScene run;
  run.resume = io::read_checkpoint_meta(comm, options.restart);
  std::vector<std::string> overrides{"initial.file=\"\""};  // the state comes from the checkpoint
  for (const auto& o : options.overrides) {
    const std::string key = o.substr(0, o.find('='));
    if (!restart_may_change(key))
      throw io::SceneError("--set " + key +
                           " cannot change when a run is continued (--restart): it would not be "
                           "the same run; start a new run from final_state.csv as initial.file instead");
    overrides.push_back(o);
  }
  // An override that replaces a resolved key of another name takes that key out: run.steps for run.strain (and
  // back), output.trajectory_strain for the trajectory_every it was resolved into.
  std::string resolved = run.resume.scene_resolved;
  for (const auto& o : options.overrides) {
    const std::string key = o.substr(0, o.find('='));
    if (key == "run.steps") resolved = drop_resolved_key(resolved, "run", "strain");
    if (key == "run.strain") resolved = drop_resolved_key(resolved, "run", "steps");
    if (key == "output.trajectory_strain") resolved = drop_resolved_key(resolved, "output", "trajectory_every");
  }
  run.scene = io::parse_scene(resolved, options.restart + " (scene_resolved)", overrides);
  run.scene.text = run.resume.scene_text;
  for (const auto& o : options.overrides) run.scene.text += "\n# --restart --set " + o;
  run.scene.source = run.resume.scene_file;
  return run;
}

/// Earlier results and the run's own inputs are protected before the initial state is made (a packing may take
/// minutes); the directory is cleared only once the input has passed every check (prepare_outputs).
OutputPlan protect_outputs(const RunOptions& options, const io::Scene& scene, const std::string& out_dir, MPI_Comm comm,
                           bool root) {
  OutputPlan plan;
  plan.dir = out_dir;
  plan.overwrite = options.overwrite;
  plan.continued_checkpoint = options.restart;
  for (const std::string& input : {options.scene, scene.initial_file, options.restart})
    if (!input.empty()) plan.inputs.push_back(input);
  if (const std::string problem = comm::broadcast(comm, root ? output_directory_conflict(plan) : ""); !problem.empty())
    throw io::SceneError(problem);
  return plan;
}

/// Input is valid: only now is anything written or removed (OutputDirectory.hpp: what a run may replace).
void prepare_outputs(const OutputPlan& plan, MPI_Comm comm, bool root) {
  if (const std::string problem =
          comm::first_error(comm, root ? capture_error([&] { prepare_output_directory(plan); }) : std::string());
      !problem.empty())
    throw io::SceneError(problem);
}

comm::DecompositionOptions decomposition_options(const io::Scene& scene) {
  comm::DecompositionOptions decomposition;
  decomposition.kind = scene.decomposition == "metis" ? comm::DecompositionOptions::Kind::Metis
                                                      : comm::DecompositionOptions::Kind::Cartesian;
  decomposition.rebalance_every = static_cast<int>(scene.rebalance_every);
  decomposition.rebalance_threshold = scene.rebalance_threshold;
  return decomposition;
}

/// This rank's particles: from the checkpoint, or its share of the initial state every rank made.
struct LocalParticles {
  std::optional<io::RestoredState> restored;  ///< a continued run's state
  std::vector<core::ParticleState> mine;      ///< a new run's particles (a continued run's: id and diameter)
  core::Vec3 lengths;
  double box_strain = 0.0;
  std::size_t n_total = 0;
};

LocalParticles local_particles(const RunOptions& options, const RunScene& run, comm::Communicator& communicator,
                               MPI_Comm comm) {
  const io::Scene& scene = run.scene;
  LocalParticles local;
  local.box_strain = scene.box_strain;
  if (!options.restart.empty()) {
    // Another decomposition than the one that wrote it: the particles are dealt out afresh, as on another rank count.
    local.restored = io::read_checkpoint(
        comm, options.restart,
        [&](const core::Vec3& x, const core::Box& b) { return communicator.decomposition().owns(x, b); },
        run.resume.decomposition == scene.decomposition);
    const core::SimulationCheckpoint& c = local.restored->local;
    if (local.restored->same_layout) communicator.decomposition().restore(local.restored->decomposition);
    local.lengths = c.rebuild_box.lengths;
    for (std::size_t i = 0; i < c.particles.n_owned(); ++i)
      local.mine.push_back({c.particles.id[i], 2.0 * c.particles.radius[i], {}, {}, {}});
    local.n_total = static_cast<std::size_t>(run.resume.particles);
    return local;
  }
  const InitialState init = make_initial_state(scene);
  local.lengths = init.lengths;
  local.box_strain = init.strain;
  local.n_total = init.particles.size();
  if (std::abs(local.box_strain * local.lengths.y) > 0.5 * local.lengths.x) {
    throw io::SceneError(scene.source + ": box.strain = " + std::to_string(local.box_strain) +
                         " gives a tilt beyond Lx/2 for this box; |box.strain| must be <= Lx / (2 Ly) = " +
                         std::to_string(0.5 * local.lengths.x / local.lengths.y));
  }
  const core::Box initial_box(init.lengths, scene.gammadot_hat, local.box_strain);
  for (const auto& p : init.particles)
    if (communicator.decomposition().owns(p.position, initial_box)) local.mine.push_back(p);
  return local;
}

/// What the engine runs: its parameters, the time step's limits, the box, the solid fraction and the steps wanted.
struct RunPlan {
  core::SimulationParams params;
  core::TimeStepLimits limits;
  core::Box box;
  double phi = 0.0;
  std::int64_t n_steps = 0;
};

/// The smallest diameter and the solid volume over all ranks.
std::pair<double, double> smallest_diameter_and_volume(const std::vector<core::ParticleState>& mine,
                                                       comm::Communicator& communicator) {
  double extremes[2] = {1e300, 0.0};  // −d_min, solid volume; reduced below
  for (const auto& p : mine) {
    extremes[0] = std::min(extremes[0], p.diameter);
    extremes[1] += std::numbers::pi * p.diameter * p.diameter * p.diameter / 6.0;
  }
  const double d_min = -communicator.reductions().max_all(-extremes[0]);
  communicator.reductions().sum_all(std::span<double>(&extremes[1], 1));
  return {d_min, extremes[1]};
}

RunPlan plan_run(const RunOptions& options, const RunScene& run, const LocalParticles& local,
                 comm::Communicator& communicator, bool root) {
  const io::Scene& scene = run.scene;
  const bool resuming = !options.restart.empty();
  const auto [d_min, solid_volume] = smallest_diameter_and_volume(local.mine, communicator);
  RunPlan plan{scene.simulation_params(d_min), {}, {}, 0.0, 0};
  const core::SimulationParams& params = plan.params;
  if (resuming && params.dt != run.resume.dt)
    throw io::CheckpointError(options.restart + ": its run.dt " + std::to_string(run.resume.dt) +
                              " differs from the scene's; a continued run keeps its time step");
  plan.limits = core::automatic_time_step(params.contact, params.lubrication, d_min, params.shear_rate);
  plan.box = resuming ? core::Box::from_state(local.restored->local.box)
                      : core::Box(local.lengths, params.shear_rate, local.box_strain);
  plan.phi = solid_volume / plan.box.volume();
  if (!(plan.phi < 0.74)) {
    throw io::SceneError(scene.source + ": the particles fill phi = " + std::to_string(plan.phi) +
                         " of the box (must be < 0.74); check box.lengths");
  }
  if (scene.dt && *scene.dt > 2.0 * plan.limits.chosen && root && !resuming) {
    std::cerr << "rheodem: warning: run.dt = " << *scene.dt << " exceeds 2x the automatic step " << plan.limits.chosen
              << " (" << plan.limits.limited_by << " limit); beyond that the stresses were measured to go wrong or "
              << "the run unstable (bench/bench_accuracy.py)\n";
  }
  const double strain_to_run = scene.stops_when_steady() ? *scene.max_strain : scene.strain.value_or(0.0);
  const double wanted_steps = scene.steps ? static_cast<double>(*scene.steps)
                                          : std::ceil(strain_to_run / (params.shear_rate * params.dt) - 1e-9);
  if (!(wanted_steps <= 1e13)) {
    throw io::SceneError(scene.source + ": " + (scene.stops_when_steady() ? "run.max_strain" : "run.strain") +
                         " / (shear.gammadot_hat * dt) = " + std::to_string(wanted_steps) +
                         " steps; at most 1e13 are allowed: raise the shear rate or lower the strain");
  }
  plan.n_steps = static_cast<std::int64_t>(wanted_steps);
  return plan;
}

/// The constructor builds the halo (checking the box against the cut-off) and evaluates the initial forces; all
/// ranks fail it together.
core::Simulation make_simulation(const RunPlan& plan, const LocalParticles& local, comm::Communicator& communicator) {
  const bool resuming = local.restored.has_value();
  try {
    if (resuming) return core::Simulation(plan.params, local.restored->local, communicator);
    return core::Simulation(plan.params, plan.box, local.mine, communicator);
  } catch (const std::invalid_argument& e) {
    // The constructor's input checks (box against the cut-off, dt) see the same global values on every rank and
    // fail together: bad input. Anything else (an allocation, a length limit) may strike one rank alone while the
    // others wait in a collective call, so it goes on to main, which aborts them all with its message.
    throw io::SceneError(
        std::string(resuming ? "the checkpoint cannot be continued: " : "the initial state cannot be run: ") +
        e.what());
  } catch (const core::InstabilityError& e) {  // the initial overlap check, reduced over ranks
    throw io::SceneError(
        std::string(resuming ? "the checkpoint cannot be continued: " : "the initial state cannot be run: ") +
        e.what());
  }
}

/// The run's identity, shared by its run.h5 and its checkpoints (a restart continues only its own run file): a
/// continued run's, or a new random one.
std::string run_identity(const RunScene& run, bool resuming, MPI_Comm comm, bool root) {
  if (resuming) return run.resume.run_id;
  char id[17] = {};
  if (root) {
    std::random_device device;
    const std::uint64_t word = (static_cast<std::uint64_t>(device()) << 32) ^ device() ^
                               static_cast<std::uint64_t>(Clock::now().time_since_epoch().count());
    std::snprintf(id, sizeof id, "%016llx", static_cast<unsigned long long>(word));
  }
  return comm::broadcast(comm, id);
}

/// What the run writes while it runs: run.h5 (trajectory frames, pair records, observables) with its XDMF, and
/// checkpoints; each write's time is booked as the engine's output phase.
class RunWriter {
 public:
  RunWriter(comm::MpiContext& mpi, const OutputPaths& path, const io::Scene& scene, const std::string& run_id,
            core::Simulation& sim, comm::Communicator& communicator, std::size_t n_total, bool resuming);

  io::RunFile& run_file() { return *run_file_; }
  const io::CheckpointMeta& checkpoint_meta() const { return checkpoint_meta_; }
  std::int64_t trajectory_every() const { return trajectory_every_; }
  bool frame_due(std::int64_t step) const { return trajectory_every_ > 0 && step % trajectory_every_ == 0; }
  /// Whether run.checkpoint_seconds of wall-clock time passed since the last checkpoint.
  bool checkpoint_time(double every_seconds) const {
    return every_seconds > 0.0 &&
           std::chrono::duration<double>(Clock::now() - last_checkpoint_).count() >= every_seconds;
  }

  void write_frame();
  void write_pairs();
  /// run.h5 first (on disk), so that it holds every record up to the checkpoint's step when the checkpoint exists.
  void write_checkpoint();

  double frame_seconds = 0.0, checkpoint_seconds = 0.0;
  std::int64_t checkpoints = 0;

 private:
  /// run.h5 of a continued run, when it can be continued; a damaged or foreign one is moved aside.
  void reopen_run_file(const io::RunFileInfo& info, std::size_t n_total, const std::string& run_id);
  void book_output(Clock::time_point start, double& sink);

  comm::MpiContext& mpi_;
  OutputPaths path_;
  core::Simulation& sim_;
  comm::Communicator& communicator_;
  bool root_;
  std::int64_t trajectory_every_;
  std::optional<io::RunFile> run_file_;
  io::CheckpointMeta checkpoint_meta_;
  Clock::time_point last_checkpoint_ = Clock::now();
};

RunWriter::RunWriter(comm::MpiContext& mpi, const OutputPaths& path, const io::Scene& scene, const std::string& run_id,
                     core::Simulation& sim, comm::Communicator& communicator, std::size_t n_total, bool resuming)
    : mpi_(mpi),
      path_(path),
      sim_(sim),
      communicator_(communicator),
      root_(mpi.rank() == 0),
      trajectory_every_(scene.trajectory_interval(sim.params().dt)) {
  const double dt = sim.params().dt;
  io::RunFileInfo info;
  info.scene_text = scene.text;
  info.scene_resolved = io::resolved_scene_toml(scene, dt);
  info.scene_file = scene.source;
  info.dt = dt;
  info.trajectory_every = trajectory_every_;
  info.observables_every = scene.observables_interval();
  info.pairs_every = scene.pairs_every;
  info.run_id = run_id;
  if (resuming && std::filesystem::exists(path_("run.h5"))) reopen_run_file(info, n_total, run_id);
  if (!run_file_) run_file_.emplace(mpi_.comm(), path_("run.h5"), sim_.store(), info);
  // A continued run may have dropped frames written after its checkpoint: the XDMF lists what run.h5 holds now.
  if (resuming && root_) {
    if (run_file_->frames() > 0)
      io::write_run_xdmf(path_("run.xdmf"), "run.h5", run_file_->particles(), run_file_->frame_times());
    else
      std::filesystem::remove(path_("run.xdmf"));
  }
  checkpoint_meta_.scene_text = scene.text;
  checkpoint_meta_.scene_resolved = info.scene_resolved;
  checkpoint_meta_.scene_file = scene.source;
  checkpoint_meta_.dt = dt;
  checkpoint_meta_.decomposition = scene.decomposition;
  checkpoint_meta_.run_id = run_id;
}

void RunWriter::reopen_run_file(const io::RunFileInfo& info, std::size_t n_total, const std::string& run_id) {
  // Rank 0 looks first (alone, read-only), so that every rank takes the same branch below.
  const std::string problem = comm::broadcast(
      mpi_.comm(), root_ ? io::RunFile::reopen_problem(path_("run.h5"), run_id, n_total) : std::string());
  if (problem.empty()) {
    run_file_.emplace(mpi_.comm(), path_("run.h5"), sim_.store(), info, sim_.step_count());
    return;
  }
  // Keep what may still be read from it and start a new one from here.
  const std::string aside = path_("run.h5") + ".unreadable";
  if (root_) {
    std::cerr << "rheodem: warning: " << problem << "; moved to " << aside << ", a new run.h5 starts at step "
              << sim_.step_count() << std::endl;
    std::filesystem::rename(path_("run.h5"), aside);
  }
  MPI_Barrier(mpi_.comm());
}

void RunWriter::book_output(Clock::time_point start, double& sink) {
  const double spent = std::chrono::duration<double>(Clock::now() - start).count();
  sim_.timers().output += spent;
  sink += spent;
}

void RunWriter::write_frame() {
  const auto t0 = Clock::now();
  run_file_->write_frame(sim_.step_count(), sim_.time(), sim_.box(), sim_.store());
  run_file_->write_observables(sim_.samples());
  run_file_->flush();
  if (root_) io::write_run_xdmf(path_("run.xdmf"), "run.h5", run_file_->particles(), run_file_->frame_times());
  book_output(t0, frame_seconds);
}

void RunWriter::write_pairs() {
  const auto t0 = Clock::now();
  run_file_->write_pairs(sim_.step_count(), sim_.time(), sim_.pair_records());
  run_file_->flush();
  book_output(t0, frame_seconds);
}

void RunWriter::write_checkpoint() {
  const auto t0 = Clock::now();
  run_file_->write_observables(sim_.samples());
  run_file_->sync();
  io::write_checkpoint(mpi_.comm(), path_("checkpoint.h5"), sim_.checkpoint(), checkpoint_meta_,
                       communicator_.decomposition().state());
  last_checkpoint_ = Clock::now();
  book_output(t0, checkpoint_seconds);
  ++checkpoints;
}

void print_run_start(const RunOptions& options, const io::Scene& scene, const RunPlan& plan, std::size_t n_total,
                     int ranks, const std::string& out_dir, std::int64_t first_step) {
  const bool resuming = !options.restart.empty();
  const core::Box& box = plan.box;
  std::cout << "rheodem: N = " << n_total << " on " << ranks << " rank(s), phi = " << plan.phi
            << ", gammadot_hat = " << scene.gammadot_hat << ", eta_hat = " << scene.eta_hat << ", St = "
            << (scene.eta_hat > 0 ? std::to_string(scene.gammadot_hat / scene.eta_hat) : std::string("inf"))
            << "\nrheodem: box " << box.lengths().x << " x " << box.lengths().y << " x " << box.lengths().z
            << ", dt = " << plan.params.dt << " ("
            << (scene.dt && !resuming ? "run.dt"
                : resuming            ? "from the checkpoint"
                                      : plan.limits.limited_by + " limit")
            << "), " << (scene.stops_when_steady() ? "until steady (at most " : "") << plan.n_steps << " steps"
            << (scene.stops_when_steady() ? ")" : "") << ", kernel " << kernel_name(plan.params)
            << "\nrheodem: output in " << out_dir << std::endl;
  if (resuming) std::cout << "rheodem: continuing from " << options.restart << " at step " << first_step << std::endl;
}

// ---- the loop ----

/// How the loop ended: the signal that stopped it (0: none), whether the steady-state test did, its wall time.
struct LoopEnd {
  int stopped_by = 0;
  bool stopped_steady = false;
  double wall_seconds = 0.0;
};

void print_progress(const core::Simulation& sim, std::int64_t n_steps, std::int64_t first_step, double elapsed) {
  const std::int64_t step = sim.step_count();
  const double rate = static_cast<double>(step - first_step) / elapsed;
  std::ostringstream line;
  line.precision(4);
  line << "rheodem: step " << step << "/" << n_steps << "  strain " << sim.box().total_strain() << "  "
       << static_cast<long>(rate) << " steps/s  ETA " << format_duration((n_steps - step) / rate);
  if (!sim.samples().empty()) line << "  sigma_xy " << sim.samples().back().total()(0, 1);
  std::cout << line.str() << std::endl;
}

/// Steps until n_steps, a stop signal or (for a steady-targeted run) a steady state, writing frames, pair records
/// and checkpoints on their cadences.
LoopEnd run_steps(core::Simulation& sim, const io::Scene& scene, std::int64_t n_steps, const SteadyStop& steady_stop,
                  RunWriter& writer, bool root) {
  const std::int64_t first_step = sim.step_count();
  const auto start = Clock::now();
  auto last_report = start;
  LoopEnd end;
  std::size_t energy_checked = sim.samples().size();
  while (sim.step_count() < n_steps) {
    core::StepRequests requests;
    requests.stop = g_stop_signal != 0;
    requests.checkpoint = writer.checkpoint_time(scene.checkpoint_seconds);
    sim.post_requests(requests);
    const bool pair_step = scene.pairs_every > 0 && (sim.step_count() + 1) % scene.pairs_every == 0;
    if (pair_step) sim.record_pairs_next_step();
    sim.step();
    check_energy_window(sim.samples(), energy_checked, root);
    const std::int64_t step = sim.step_count();
    if (pair_step) writer.write_pairs();
    if (writer.frame_due(step)) writer.write_frame();
    const core::StepRequests& agreed = sim.agreed_requests();
    if (agreed.stop) {
      end.stopped_by = g_stop_signal != 0 ? static_cast<int>(g_stop_signal) : SIGTERM;
      break;
    }
    if (steady_stop.checks_at(step) && steady_stop.test(sim.samples()).may_stop) {
      end.stopped_steady = true;
      break;
    }
    if (step < n_steps && (agreed.checkpoint || (scene.checkpoint_every > 0 && step % scene.checkpoint_every == 0)))
      writer.write_checkpoint();
    if (root && scene.progress_seconds > 0.0) {
      const auto now = Clock::now();
      if (std::chrono::duration<double>(now - last_report).count() >= scene.progress_seconds) {
        last_report = now;
        print_progress(sim, n_steps, first_step, std::chrono::duration<double>(now - start).count());
      }
    }
  }
  end.wall_seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return end;
}

/// Writes last_good_state.csv (the last state that passed the stability checks) and the samples so far.
void write_last_good_state(const core::Simulation& sim, const OutputPaths& path, MPI_Comm comm, bool root) {
  const auto good = comm::gather_particles(comm, sim.last_good_state());
  if (root)
    write_state(path("last_good_state.csv"), good, sim.last_good_box(),
                "last state that passed the stability checks, step " + std::to_string(sim.last_good_step()));
}

/// run_steps, keeping what is known to be good when it fails. After an instability every rank is here together, so
/// the state can be gathered; after any other error on many ranks the others may be waiting in a collective (main
/// aborts them).
LoopEnd run_steps_keeping_good_state(core::Simulation& sim, const io::Scene& scene, std::int64_t n_steps,
                                     const SteadyStop& steady_stop, RunWriter& writer, const OutputPaths& path,
                                     comm::MpiContext& mpi) {
  const bool root = mpi.rank() == 0;
  try {
    return run_steps(sim, scene, n_steps, steady_stop, writer, root);
  } catch (const std::exception& e) {
    const bool collective = dynamic_cast<const core::InstabilityError*>(&e) != nullptr;
    std::string salvage_failure;
    if (collective || mpi.size() == 1) {
      salvage_failure = capture_error([&] {
        writer.run_file().write_observables(sim.samples());
        writer.run_file().flush();
        write_last_good_state(sim, path, mpi.comm(), root);
        if (root) io::write_stress_csv(path("stress.csv"), sim.samples());
      });
    }
    // The first failure is the one to report; one met while saving what was good only adds to it.
    if (!salvage_failure.empty())
      throw std::runtime_error(std::string(e.what()) + "; then saving the last good state failed: " + salvage_failure);
    throw;
  }
}

// ---- finish ----

/// What the stages after the set-up share.
struct RunContext {
  const io::Scene& scene;
  const RunPlan& plan;
  const OutputPaths& path;
  std::size_t n_total;
  std::int64_t first_step;
  bool resuming;
};

/// The report's account of the run itself: its length, how it ended, its time step and its parallel work.
io::RunReport run_account(core::Simulation& sim, const RunContext& run, const LoopEnd& end,
                          comm::Communicator& communicator) {
  const RunPlan& plan = run.plan;
  const std::size_t n_total = run.n_total;
  io::RunReport report;
  report.n_particles = n_total;
  report.phi = plan.phi;
  report.box_lengths = sim.box().lengths();
  report.box_tilt = sim.box().tilt();
  report.strain = sim.box().total_strain();
  report.steps = sim.step_count();
  report.steps_this_run = sim.step_count() - run.first_step;
  report.steps_wanted = plan.n_steps;
  report.restarted_from_step = run.resuming ? run.first_step : -1;
  report.completed = end.stopped_steady || sim.step_count() >= plan.n_steps;
  if (end.stopped_by != 0 && !report.completed) report.stopped_by = signal_name(end.stopped_by);
  report.dt = plan.params.dt;
  report.dt_limits = plan.limits;
  report.wall_seconds = end.wall_seconds;
  report.rebuilds = sim.rebuild_count();
  report.neighbor_pairs_per_particle =
      static_cast<double>(communicator.reductions().sum_all(static_cast<std::int64_t>(sim.pair_count()))) /
      static_cast<double>(n_total);
  report.ranks = communicator.size();
  const double owned = static_cast<double>(sim.store().n_owned());
  const double work = sim.timers().neighbor + sim.timers().force;
  double sums[5] = {owned, static_cast<double>(communicator.halo().ghost_count()),
                    static_cast<double>(communicator.halo().forward_bytes()),
                    static_cast<double>(communicator.halo().forward_messages()), work};
  communicator.reductions().sum_all(sums);
  double maxima[3] = {owned, -owned, work};
  communicator.reductions().max_all(maxima);
  const double p = communicator.size();
  report.parallel = {-maxima[1], maxima[0], sums[0] / p, sums[1] / p, sums[2], sums[3], maxima[2], sums[4] / p};
  report.kernel = kernel_name(plan.params);
  return report;
}

/// The report's results: the steady-state test and averages, the energy balance, the lubrication damping bounds.
void assess_results(io::RunReport& report, const core::Simulation& sim, const io::Scene& scene,
                    const SteadyStop& steady_stop, std::size_t n_total) {
  const core::SimulationParams& params = sim.params();
  try {
    report.stopping = steady_stop.verdict(sim.samples(), scene);
    // A steady-targeted run averages from the transient end it found; a fixed-length one from its discard keys.
    report.steady = analysis::steady_state(
        sim.samples(), params.shear_rate, params.lubrication.eta, n_total,
        scene.stops_when_steady() ? report.stopping.transient_end_strain : scene.discard_strain, scene.discard_steps);
  } catch (const std::runtime_error& e) {
    report.steady_error = e.what();
  }
  assess_energy_balance(report, sim.samples());
  report.lubrication_damping_dt = sim.max_lubrication_damping_dt();
  report.lubrication_damping_lower_dt = sim.max_lubrication_damping_lower_dt();
  if (sim.implicit_lubrication()) {
    const core::ImplicitLubricationStats& st = sim.implicit_lubrication_stats();
    report.integration = "implicit";
    report.implicit_sweeps_mean = st.mean_sweeps();
    report.implicit_sweeps_max = st.max_sweeps;
    report.implicit_condition_max = st.max_condition;
    report.implicit_unconverged = st.unconverged;
  }
}

void print_steady_state(const analysis::SteadyState& s) {
  auto line = [](const char* name, const analysis::MeanError& m) {
    std::printf("  %-18s %.6g +- %.2g\n", name, m.mean, m.error);
  };
  std::printf("rheodem: steady state over %zu samples from strain %.3g:\n", s.samples, s.from_strain);
  line("sigma_xy", s.sigma_xy);
  line("pressure", s.pressure);
  line("sigma_xy_contact", s.sigma_xy_contact);
  line("sigma_xy_fluid", s.sigma_xy_fluid);
  line("sigma_xy_kinetic", s.sigma_xy_kinetic);
  if (s.eta_s) line("eta_s", *s.eta_s);
  if (s.mu) line("mu", *s.mu);
  if (s.i_v) line("I_V", *s.i_v);
  if (s.i_i) line("I_I", *s.i_i);
}

/// The console's account of the finished run (rank 0).
void print_run_end(const io::RunReport& report, const OutputPaths& path, std::int64_t frames) {
  if (!report.completed) {
    std::cout << "rheodem: stopped by " << report.stopped_by << " at step " << report.steps << " of "
              << report.steps_wanted << "; continue with: rheodem run --restart " << path("checkpoint.h5") << std::endl;
  }
  std::cout << "rheodem: " << (report.completed ? "done, " : "stopped, ") << report.steps_this_run << " steps in "
            << format_duration(report.wall_seconds) << " ("
            << static_cast<double>(report.n_particles) * static_cast<double>(report.steps_this_run) /
                   report.wall_seconds
            << " particle-steps/s)\n";
  if (report.steady)
    print_steady_state(*report.steady);
  else
    std::cout << "rheodem: no steady-state average: " << report.steady_error << "\n";
  print_stopping(report.stopping, report.strain);
  print_energy_balance(report);
  std::cout << "rheodem: wrote " << path("summary.json") << ", stress.csv, final_state.csv, run.h5 (" << frames
            << " frames), checkpoint.h5" << std::endl;
}

/// After the loop: the report, the run file's last records, final_state.csv, stress.csv and summary.json; an
/// energy balance far off ends the run as unstable after them (exit 3).
int finish_run(core::Simulation& sim, const RunContext& run, const LoopEnd& end, const SteadyStop& steady_stop,
               RunWriter& writer, comm::Communicator& communicator, MPI_Comm comm) {
  const bool root = communicator.rank() == 0;
  const OutputPaths& path = run.path;
  const auto output_start = Clock::now();
  io::RunReport report = run_account(sim, run, end, communicator);
  assess_results(report, sim, run.scene, steady_stop, run.n_total);
  io::RunFile& run_file = writer.run_file();
  run_file.write_observables(sim.samples());
  run_file.write_energy_residual(report.energy.residual);
  run_file.flush();
  const auto final_state = comm::gather_particles(comm, sim.owned_state());
  if (root) {
    write_state(path("final_state.csv"), final_state, sim.box(),
                "final state, step " + std::to_string(sim.step_count()));
    io::write_stress_csv(path("stress.csv"), sim.samples());
  }
  sim.timers().output += std::chrono::duration<double>(Clock::now() - output_start).count();
  report.timers = sim.timers();
  report.run_file_frames = run_file.frames();
  report.run_file_pair_frames = run_file.pair_frames();
  report.run_file_seconds = writer.frame_seconds;
  report.checkpoints = writer.checkpoints;
  report.checkpoint_seconds = writer.checkpoint_seconds;
  if (root) {
    io::write_summary_json(path("summary.json"), run.scene, report);
    print_run_end(report, path, run_file.frames());
    remove_stale_outputs(path.dir);
  }
  if (report.energy_verdict == "unstable") {
    // Every state of the run passed the per-step checks; the last good one is written as after any instability.
    write_last_good_state(sim, path, comm, root);
    throw core::InstabilityError(energy_instability(report), root);
  }
  return 0;
}

int run_and_write(const RunOptions& options, comm::MpiContext& mpi) {
  const bool root = mpi.rank() == 0;
  const bool resuming = !options.restart.empty();
  if (resuming == !options.scene.empty()) throw io::SceneError("give a scene file or --restart CHECKPOINT (not both)");
  const RunScene run =
      resuming ? continued_scene(options, mpi.comm()) : RunScene{io::load_scene(options.scene, options.overrides), {}};
  const io::Scene& scene = run.scene;
  const OutputPaths path{output_directory_of(options)};
  io::check_before_run(scene, path.dir, resuming, mpi.comm());  // output directory, memory, initial state (exit 2)
  const OutputPlan output_plan = protect_outputs(options, scene, path.dir, mpi.comm(), root);

  comm::Communicator communicator(mpi.comm(), decomposition_options(scene));
  LocalParticles local = local_particles(options, run, communicator, mpi.comm());
  const RunPlan plan = plan_run(options, run, local, communicator, root);
  const SteadyStop steady_stop(scene, plan.params.shear_rate * plan.params.dt);
  io::check_run_length(scene, plan.n_steps, plan.params.dt);  // discard_steps / discard_strain against the length
  core::Simulation sim = make_simulation(plan, local, communicator);
  local.restored.reset();
  const std::int64_t first_step = sim.step_count();

  prepare_outputs(output_plan, mpi.comm(), root);
  RunWriter writer(mpi, path, scene, run_identity(run, resuming, mpi.comm(), root), sim, communicator, local.n_total,
                   resuming);
  if (writer.trajectory_every() > 0 && !resuming) writer.write_frame();
  if (root) print_run_start(options, scene, plan, local.n_total, mpi.size(), path.dir, first_step);

  const LoopEnd end = run_steps_keeping_good_state(sim, scene, plan.n_steps, steady_stop, writer, path, mpi);
  // The last checkpoint holds the end state, so a finished run can be extended (--restart with a larger
  // run.strain) and a stopped one continued.
  writer.write_checkpoint();
  const RunContext context{scene, plan, path, local.n_total, first_step, resuming};
  return finish_run(sim, context, end, steady_stop, writer, communicator, mpi.comm());
}

}  // namespace

int run_command(const RunOptions& options, comm::MpiContext& mpi) {
  // Before the set-up (packing, neighbour lists, reading a checkpoint: seconds to minutes at N = 30 000), so that a
  // request during it stops the run after its first step, with a checkpoint, on every rank, instead of killing it.
  install_stop_handlers();
  try {
    return run_and_write(options, mpi);
  } catch (const io::SceneError&) {
    throw;
  } catch (const core::InstabilityError&) {
    throw;
  } catch (const std::exception& e) {
    // A failed write (HDF5, a stream) seldom says that the disk is full: say it when it is.
    throw std::runtime_error(with_disk_hint(e.what(), output_directory_of(options)));
  }
}

}  // namespace rheodem::app
