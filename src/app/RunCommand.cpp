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
#include "app/SteadyStop.hpp"
#include "comm/HaloExchange.hpp"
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
  std::string s = p.fluid.enabled()
                      ? (p.fluid.tangential_enabled() ? "lubrication(normal+tangential)" : "lubrication(normal)")
                      : "dry";
  s += p.contact.friction() ? " + frictional contact" : " + frictionless contact";
  if (p.fluid.enabled() && p.fluid.implicit) s += ", implicit lubrication (docs/model.md M16)";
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
/// the run cleanly. The handler is reset after the first signal, so a second one kills at once.
void install_stop_handlers() {
  struct sigaction action {};
  action.sa_handler = on_stop_signal;
  sigemptyset(&action.sa_mask);
  // SA_RESTART: system calls the signal interrupts (writes to a pipe, MPI-IO) resume instead of failing.
  action.sa_flags = SA_RESETHAND | SA_RESTART;
  sigaction(SIGTERM, &action, nullptr);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGUSR1, &action, nullptr);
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

int run_and_write(const RunOptions& options, comm::MpiContext& mpi) {
  const bool root = mpi.rank() == 0;
  const bool resuming = !options.restart.empty();
  if (resuming == !options.scene.empty()) throw io::SceneError("give a scene file or --restart CHECKPOINT (not both)");

  // The scene: from its file, or as resolved in the checkpoint with the overrides a continued run may make.
  io::Scene scene;
  io::CheckpointMeta resume;
  if (resuming) {
    resume = io::read_checkpoint_meta(mpi.comm(), options.restart);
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
    std::string resolved = resume.scene_resolved;
    for (const auto& o : options.overrides) {
      const std::string key = o.substr(0, o.find('='));
      if (key == "run.steps") resolved = drop_resolved_key(resolved, "run", "strain");
      if (key == "run.strain") resolved = drop_resolved_key(resolved, "run", "steps");
      if (key == "output.trajectory_strain") resolved = drop_resolved_key(resolved, "output", "trajectory_every");
    }
    scene = io::parse_scene(resolved, options.restart + " (scene_resolved)", overrides);
    scene.text = resume.scene_text;
    for (const auto& o : options.overrides) scene.text += "\n# --restart --set " + o;
    scene.source = resume.scene_file;
  } else {
    scene = io::load_scene(options.scene, options.overrides);
  }
  const std::string out_dir = output_directory_of(options);
  auto path = [&](const char* name) {
    return (std::filesystem::path(out_dir.empty() ? "." : out_dir) / name).string();
  };
  io::check_before_run(scene, out_dir, resuming, mpi.comm());  // output directory, memory, initial state (exit 2)
  // Earlier results and the run's own inputs are protected before the initial state is made (a packing may take
  // minutes); the directory is cleared only once the input has passed every check below.
  OutputPlan output_plan;
  output_plan.dir = out_dir;
  output_plan.overwrite = options.overwrite;
  output_plan.continued_checkpoint = options.restart;
  for (const std::string& input : {options.scene, scene.initial_file, options.restart})
    if (!input.empty()) output_plan.inputs.push_back(input);
  if (const std::string problem = comm::broadcast(mpi.comm(), root ? output_directory_conflict(output_plan) : "");
      !problem.empty())
    throw io::SceneError(problem);

  comm::DecompositionOptions decomposition;
  decomposition.kind = scene.decomposition == "metis" ? comm::DecompositionOptions::Kind::Metis
                                                      : comm::DecompositionOptions::Kind::Cartesian;
  decomposition.rebalance_every = static_cast<int>(scene.rebalance_every);
  decomposition.rebalance_threshold = scene.rebalance_threshold;
  comm::HaloExchange exchange(mpi.comm(), decomposition);

  // This rank's particles: from the checkpoint, or its share of the initial state every rank made.
  std::optional<io::RestoredState> restored;
  std::vector<core::ParticleState> mine;
  core::Vec3 lengths;
  double box_strain = scene.box_strain;
  std::size_t n_total = 0;
  if (resuming) {
    // Another decomposition than the one that wrote it: the particles are dealt out afresh, as on another rank count.
    restored = io::read_checkpoint(
        mpi.comm(), options.restart, [&](const core::Vec3& x, const core::Box& b) { return exchange.owns(x, b); },
        resume.decomposition == scene.decomposition);
    if (restored->same_layout) exchange.restore_decomposition_state(restored->decomposition);
    lengths = restored->local.rebuild_box.lengths;
    for (std::size_t i = 0; i < restored->local.id.size(); ++i)
      mine.push_back({restored->local.id[i], restored->local.diameter[i], {}, {}, {}});
    n_total = static_cast<std::size_t>(resume.particles);
  } else {
    const InitialState init = make_initial_state(scene);
    lengths = init.lengths;
    box_strain = init.strain;
    n_total = init.particles.size();
    if (std::abs(box_strain * lengths.y) > 0.5 * lengths.x) {
      throw io::SceneError(scene.source + ": box.strain = " + std::to_string(box_strain) +
                           " gives a tilt beyond Lx/2 for this box; |box.strain| must be <= Lx / (2 Ly) = " +
                           std::to_string(0.5 * lengths.x / lengths.y));
    }
    const core::Box initial_box(init.lengths, scene.gammadot_hat, box_strain);
    for (const auto& p : init.particles)
      if (exchange.owns(p.position, initial_box)) mine.push_back(p);
  }
  double extremes[2] = {1e300, 0.0};  // −d_min, solid volume; reduced below
  for (const auto& p : mine) {
    extremes[0] = std::min(extremes[0], p.diameter);
    extremes[1] += std::numbers::pi * p.diameter * p.diameter * p.diameter / 6.0;
  }
  double d_min = -exchange.max_all(-extremes[0]);
  exchange.sum_all(std::span<double>(&extremes[1], 1));
  const double solid_volume = extremes[1];

  const core::SimulationParams params = scene.simulation_params(d_min);
  if (resuming && params.dt != resume.dt)
    throw io::CheckpointError(options.restart + ": its run.dt " + std::to_string(resume.dt) +
                              " differs from the scene's; a continued run keeps its time step");
  const core::TimeStepLimits limits = core::automatic_time_step(params.contact, params.fluid, d_min, params.shear_rate);
  const core::Box box =
      resuming ? core::Box::from_state(restored->local.box) : core::Box(lengths, params.shear_rate, box_strain);
  const double phi = solid_volume / box.volume();
  if (!(phi < 0.74)) {
    throw io::SceneError(scene.source + ": the particles fill phi = " + std::to_string(phi) +
                         " of the box (must be < 0.74); check box.lengths");
  }
  if (scene.dt && *scene.dt > 2.0 * limits.chosen && root && !resuming) {
    std::cerr << "rheodem: warning: run.dt = " << *scene.dt << " exceeds 2x the automatic step " << limits.chosen
              << " (" << limits.limited_by << " limit); beyond that the stresses were measured to go wrong or the "
              << "run unstable (bench/bench_accuracy.py)\n";
  }
  const double strain_to_run = scene.stops_when_steady() ? *scene.max_strain : scene.strain.value_or(0.0);
  const double wanted_steps = scene.steps ? static_cast<double>(*scene.steps)
                                          : std::ceil(strain_to_run / (params.shear_rate * params.dt) - 1e-9);
  if (!(wanted_steps <= 1e13)) {
    throw io::SceneError(scene.source + ": " + (scene.stops_when_steady() ? "run.max_strain" : "run.strain") +
                         " / (shear.gammadot_hat * dt) = " + std::to_string(wanted_steps) +
                         " steps; at most 1e13 are allowed: raise the shear rate or lower the strain");
  }
  const auto n_steps = static_cast<std::int64_t>(wanted_steps);
  const SteadyStop steady_stop(scene, params.shear_rate * params.dt);
  io::check_run_length(scene, n_steps, params.dt);  // discard_steps / discard_strain against the run length

  // The constructor builds the halo (checking the box against the cut-off) and evaluates the initial forces; all
  // ranks fail it together.
  std::optional<core::Simulation> constructed;
  try {
    if (resuming)
      constructed.emplace(params, restored->local, exchange);
    else
      constructed.emplace(params, box, mine, exchange);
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
  restored.reset();
  core::Simulation& sim = *constructed;
  const std::int64_t first_step = sim.step_count();

  // Input is valid: only now is anything written or removed (OutputDirectory.hpp: what a run may replace).
  if (const std::string problem = comm::first_error(
          mpi.comm(), root ? capture_error([&] { prepare_output_directory(output_plan); }) : std::string());
      !problem.empty())
    throw io::SceneError(problem);
  const std::int64_t trajectory_every = scene.trajectory_interval(params.dt);
  io::RunFileInfo file_info;
  file_info.scene_text = scene.text;
  file_info.scene_resolved = io::resolved_scene_toml(scene, params.dt);
  file_info.scene_file = scene.source;
  file_info.dt = params.dt;
  file_info.trajectory_every = trajectory_every;
  file_info.observables_every = scene.observables_interval();
  file_info.pairs_every = scene.pairs_every;
  // The run's identity, shared by its run.h5 and its checkpoints: a restart continues only its own run file.
  std::string run_id = resume.run_id;
  if (!resuming) {
    char id[17] = {};
    if (root) {
      std::random_device device;
      const std::uint64_t word = (static_cast<std::uint64_t>(device()) << 32) ^ device() ^
                                 static_cast<std::uint64_t>(Clock::now().time_since_epoch().count());
      std::snprintf(id, sizeof id, "%016llx", static_cast<unsigned long long>(word));
    }
    run_id = comm::broadcast(mpi.comm(), id);
  }
  file_info.run_id = run_id;
  std::optional<io::RunFile> run_file_storage;
  if (resuming && std::filesystem::exists(path("run.h5"))) {
    // Rank 0 looks first (alone, read-only), so that every rank takes the same branch below.
    const std::string problem = comm::broadcast(
        mpi.comm(), root ? io::RunFile::reopen_problem(path("run.h5"), run_id, n_total) : std::string());
    if (problem.empty()) {
      run_file_storage.emplace(mpi.comm(), path("run.h5"), sim.store(), file_info, first_step);
    } else {
      // Keep what may still be read from it and start a new one from here.
      const std::string aside = path("run.h5") + ".unreadable";
      if (root) {
        std::cerr << "rheodem: warning: " << problem << "; moved to " << aside << ", a new run.h5 starts at step "
                  << first_step << std::endl;
        std::filesystem::rename(path("run.h5"), aside);
      }
      MPI_Barrier(mpi.comm());
    }
  }
  if (!run_file_storage) run_file_storage.emplace(mpi.comm(), path("run.h5"), sim.store(), file_info);
  io::RunFile& run_file = *run_file_storage;
  // A continued run may have dropped frames written after its checkpoint: the XDMF lists what run.h5 holds now.
  if (resuming && root) {
    if (run_file.frames() > 0)
      io::write_run_xdmf(path("run.xdmf"), "run.h5", run_file.particles(), run_file.frame_times());
    else
      std::filesystem::remove(path("run.xdmf"));
  }
  double frame_seconds = 0.0, checkpoint_seconds = 0.0;
  std::int64_t checkpoints = 0;
  auto write_frame = [&]() {
    const auto t0 = Clock::now();
    run_file.write_frame(sim.step_count(), sim.time(), sim.box(), sim.store());
    run_file.write_observables(sim.samples());
    run_file.flush();
    if (root) io::write_run_xdmf(path("run.xdmf"), "run.h5", run_file.particles(), run_file.frame_times());
    const double spent = std::chrono::duration<double>(Clock::now() - t0).count();
    sim.timers().output += spent;
    frame_seconds += spent;
  };
  io::CheckpointMeta checkpoint_meta;
  checkpoint_meta.scene_text = scene.text;
  checkpoint_meta.scene_resolved = file_info.scene_resolved;
  checkpoint_meta.scene_file = scene.source;
  checkpoint_meta.dt = params.dt;
  checkpoint_meta.decomposition = scene.decomposition;
  checkpoint_meta.run_id = run_id;
  auto last_checkpoint = Clock::now();
  auto write_checkpoint = [&]() {
    const auto t0 = Clock::now();
    // run.h5 first (on disk), so that it holds every record up to the checkpoint's step when the checkpoint exists.
    run_file.write_observables(sim.samples());
    run_file.sync();
    io::write_checkpoint(mpi.comm(), path("checkpoint.h5"), sim.checkpoint(), checkpoint_meta,
                         exchange.decomposition_state());
    last_checkpoint = Clock::now();
    const double spent = std::chrono::duration<double>(last_checkpoint - t0).count();
    sim.timers().output += spent;
    checkpoint_seconds += spent;
    ++checkpoints;
  };
  if (trajectory_every > 0 && !resuming) write_frame();
  if (root) {
    std::cout << "rheodem: N = " << n_total << " on " << mpi.size() << " rank(s), phi = " << phi
              << ", gammadot_hat = " << scene.gammadot_hat << ", eta_hat = " << scene.eta_hat << ", St = "
              << (scene.eta_hat > 0 ? std::to_string(scene.gammadot_hat / scene.eta_hat) : std::string("inf"))
              << "\nrheodem: box " << box.lengths().x << " x " << box.lengths().y << " x " << box.lengths().z
              << ", dt = " << params.dt << " ("
              << (scene.dt && !resuming ? "run.dt"
                  : resuming            ? "from the checkpoint"
                                        : limits.limited_by + " limit")
              << "), " << (scene.stops_when_steady() ? "until steady (at most " : "") << n_steps << " steps"
              << (scene.stops_when_steady() ? ")" : "") << ", kernel " << kernel_name(params) << "\nrheodem: output in "
              << out_dir << std::endl;
    if (resuming) std::cout << "rheodem: continuing from " << options.restart << " at step " << first_step << std::endl;
  }

  install_stop_handlers();
  const auto start = Clock::now();
  auto last_report = start;
  int stopped_by = 0;
  bool stopped_steady = false;
  std::size_t energy_checked = sim.samples().size();
  try {
    while (sim.step_count() < n_steps) {
      core::StepRequests requests;
      requests.stop = g_stop_signal != 0;
      requests.checkpoint =
          scene.checkpoint_seconds > 0.0 &&
          std::chrono::duration<double>(Clock::now() - last_checkpoint).count() >= scene.checkpoint_seconds;
      sim.post_requests(requests);
      const bool pair_step = scene.pairs_every > 0 && (sim.step_count() + 1) % scene.pairs_every == 0;
      if (pair_step) sim.record_pairs_next_step();
      sim.step();
      check_energy_window(sim.samples(), energy_checked, root);
      const std::int64_t step = sim.step_count();
      if (pair_step) {
        const auto t0 = Clock::now();
        run_file.write_pairs(step, sim.time(), sim.pair_records());
        run_file.flush();
        const double spent = std::chrono::duration<double>(Clock::now() - t0).count();
        sim.timers().output += spent;
        frame_seconds += spent;
      }
      if (trajectory_every > 0 && step % trajectory_every == 0) write_frame();
      const core::StepRequests& agreed = sim.agreed_requests();
      if (agreed.stop) {
        stopped_by = g_stop_signal != 0 ? static_cast<int>(g_stop_signal) : SIGTERM;
        break;
      }
      if (steady_stop.checks_at(step) && steady_stop.test(sim.samples()).may_stop) {
        stopped_steady = true;
        break;
      }
      if (step < n_steps && (agreed.checkpoint || (scene.checkpoint_every > 0 && step % scene.checkpoint_every == 0)))
        write_checkpoint();
      if (root && scene.progress_seconds > 0.0) {
        const auto now = Clock::now();
        if (std::chrono::duration<double>(now - last_report).count() >= scene.progress_seconds) {
          last_report = now;
          const double elapsed = std::chrono::duration<double>(now - start).count();
          const double rate = static_cast<double>(step - first_step) / elapsed;
          std::ostringstream line;
          line.precision(4);
          line << "rheodem: step " << step << "/" << n_steps << "  strain " << sim.box().total_strain() << "  "
               << static_cast<long>(rate) << " steps/s  ETA " << format_duration((n_steps - step) / rate);
          if (!sim.samples().empty()) line << "  sigma_xy " << sim.samples().back().total()(0, 1);
          std::cout << line.str() << std::endl;
        }
      }
    }
  } catch (const std::exception& e) {
    // Keep what is known to be good. After an instability every rank is here together, so the state can be
    // gathered; after any other error on many ranks the others may be waiting in a collective (main aborts them).
    const bool collective = dynamic_cast<const core::InstabilityError*>(&e) != nullptr;
    std::string salvage_failure;
    if (collective || mpi.size() == 1) {
      salvage_failure = capture_error([&] {
        run_file.write_observables(sim.samples());
        run_file.flush();
        const auto good = comm::gather_particles(mpi.comm(), sim.last_good_state());
        if (root) {
          write_state(path("last_good_state.csv"), good, sim.last_good_box(),
                      "last state that passed the stability checks, step " + std::to_string(sim.last_good_step()));
          io::write_stress_csv(path("stress.csv"), sim.samples());
        }
      });
    }
    // The first failure is the one to report; one met while saving what was good only adds to it.
    if (!salvage_failure.empty())
      throw std::runtime_error(std::string(e.what()) + "; then saving the last good state failed: " + salvage_failure);
    throw;
  }
  const double wall = std::chrono::duration<double>(Clock::now() - start).count();
  // The last checkpoint holds the end state, so a finished run can be extended (--restart with a larger
  // run.strain) and a stopped one continued.
  write_checkpoint();

  const auto output_start = Clock::now();
  io::RunReport report;
  report.n_particles = n_total;
  report.phi = phi;
  report.box_lengths = sim.box().lengths();
  report.box_tilt = sim.box().tilt();
  report.strain = sim.box().total_strain();
  report.steps = sim.step_count();
  report.steps_this_run = sim.step_count() - first_step;
  report.steps_wanted = n_steps;
  report.restarted_from_step = resuming ? first_step : -1;
  report.completed = stopped_steady || sim.step_count() >= n_steps;
  if (stopped_by != 0 && !report.completed) report.stopped_by = signal_name(stopped_by);
  report.dt = params.dt;
  report.dt_limits = limits;
  report.wall_seconds = wall;
  report.rebuilds = sim.rebuild_count();
  report.neighbor_pairs_per_particle =
      static_cast<double>(exchange.sum_all(static_cast<std::int64_t>(sim.pair_count()))) / static_cast<double>(n_total);
  report.ranks = mpi.size();
  {
    const double owned = static_cast<double>(sim.store().n_owned());
    const double work = sim.timers().neighbor + sim.timers().force;
    double sums[5] = {owned, static_cast<double>(exchange.ghost_count()), static_cast<double>(exchange.forward_bytes()),
                      static_cast<double>(exchange.forward_messages()), work};
    exchange.sum_all(sums);
    double maxima[3] = {owned, -owned, work};
    exchange.max_all(maxima);
    const double p = mpi.size();
    report.parallel = {-maxima[1], maxima[0], sums[0] / p, sums[1] / p, sums[2], sums[3], maxima[2], sums[4] / p};
  }
  report.kernel = kernel_name(params);
  try {
    report.stopping = steady_stop.verdict(sim.samples(), scene);
    // A steady-targeted run averages from the transient end it found; a fixed-length one from its discard keys.
    report.steady = analysis::steady_state(
        sim.samples(), params.shear_rate, params.fluid.eta, n_total,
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

  run_file.write_observables(sim.samples());
  run_file.write_energy_residual(report.energy.residual);
  run_file.flush();
  const auto final_state = comm::gather_particles(mpi.comm(), sim.owned_state());
  if (root) {
    write_state(path("final_state.csv"), final_state, sim.box(),
                "final state, step " + std::to_string(sim.step_count()));
    io::write_stress_csv(path("stress.csv"), sim.samples());
  }
  sim.timers().output += std::chrono::duration<double>(Clock::now() - output_start).count();
  report.timers = sim.timers();
  report.run_file_frames = run_file.frames();
  report.run_file_pair_frames = run_file.pair_frames();
  report.run_file_seconds = frame_seconds;
  report.checkpoints = checkpoints;
  report.checkpoint_seconds = checkpoint_seconds;
  if (root) io::write_summary_json(path("summary.json"), scene, report);

  if (root && !report.completed) {
    std::cout << "rheodem: stopped by " << report.stopped_by << " at step " << report.steps << " of " << n_steps
              << "; continue with: rheodem run --restart " << path("checkpoint.h5") << std::endl;
  }
  if (root) {
    std::cout << "rheodem: " << (report.completed ? "done, " : "stopped, ") << report.steps_this_run << " steps in "
              << format_duration(wall) << " ("
              << static_cast<double>(report.n_particles) * static_cast<double>(report.steps_this_run) / wall
              << " particle-steps/s)\n";
    if (report.steady) {
      const auto& s = *report.steady;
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
    } else {
      std::cout << "rheodem: no steady-state average: " << report.steady_error << "\n";
    }
    print_stopping(report.stopping, report.strain);
    print_energy_balance(report);
    std::cout << "rheodem: wrote " << path("summary.json") << ", stress.csv, final_state.csv, run.h5 ("
              << run_file.frames() << " frames), checkpoint.h5" << std::endl;
  }
  if (root) remove_stale_outputs(out_dir);
  if (report.energy_verdict == "unstable") {
    // Every state of the run passed the per-step checks; the last good one is written as after any instability.
    const auto good = comm::gather_particles(mpi.comm(), sim.last_good_state());
    if (root)
      write_state(path("last_good_state.csv"), good, sim.last_good_box(),
                  "last state that passed the stability checks, step " + std::to_string(sim.last_good_step()));
    throw core::InstabilityError(energy_instability(report), root);
  }
  return 0;
}

}  // namespace

int run_command(const RunOptions& options, comm::MpiContext& mpi) {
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
