#include "app/RunCommand.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <numbers>
#include <optional>
#include <sstream>

#include "analysis/Rheology.hpp"
#include "comm/HaloExchange.hpp"
#include "core/Packing.hpp"
#include "core/Simulation.hpp"
#include "core/TimeStep.hpp"
#include "io/ParticleCsv.hpp"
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
};

InitialState make_initial_state(const io::Scene& scene) {
  InitialState init;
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
  // Start in the streaming flow: v = u(y), ω = −γ̇/2 e_z (PHYSICS.md, "Simple shear").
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

std::string kernel_name(const core::SimulationParams& p) {
  std::string s = p.fluid.enabled()
                      ? (p.fluid.tangential_enabled() ? "lubrication(normal+tangential)" : "lubrication(normal)")
                      : "dry";
  s += p.contact.friction() ? " + frictional contact" : " + frictionless contact";
  return s;
}

}  // namespace

int run_command(const RunOptions& options, comm::MpiContext& mpi) {
  const bool root = mpi.rank() == 0;
  const io::Scene scene = io::load_scene(options.scene, options.overrides);
  const InitialState init = make_initial_state(scene);

  double d_min = 1e300, solid_volume = 0.0;
  for (const auto& p : init.particles) {
    d_min = std::min(d_min, p.diameter);
    solid_volume += std::numbers::pi * p.diameter * p.diameter * p.diameter / 6.0;
  }
  const core::SimulationParams params = scene.simulation_params(d_min);
  const core::TimeStepLimits limits = core::automatic_time_step(params.contact, params.fluid, d_min, params.shear_rate);
  if (std::abs(scene.box_strain * init.lengths.y) > 0.5 * init.lengths.x) {
    throw io::SceneError(scene.source + ": box.strain = " + std::to_string(scene.box_strain) +
                         " gives a tilt beyond Lx/2 for this box; |box.strain| must be <= Lx / (2 Ly) = " +
                         std::to_string(0.5 * init.lengths.x / init.lengths.y));
  }
  const core::Box box(init.lengths, params.shear_rate, scene.box_strain);
  const double phi = solid_volume / box.volume();
  if (!(phi < 0.74)) {
    throw io::SceneError(scene.source + ": the particles fill phi = " + std::to_string(phi) +
                         " of the box (must be < 0.74); check box.lengths");
  }
  if (scene.dt && *scene.dt > 2.0 * limits.chosen && root) {
    std::cerr << "rheodem: warning: run.dt = " << *scene.dt << " exceeds 2x the automatic step " << limits.chosen
              << " (" << limits.limited_by << " limit); beyond that the stresses were measured to go wrong or the "
              << "run unstable (bench/bench_accuracy.py)\n";
  }
  const double wanted_steps = scene.steps ? static_cast<double>(*scene.steps)
                                          : std::ceil(*scene.strain / (params.shear_rate * params.dt) - 1e-9);
  if (!(wanted_steps <= 1e13)) {
    throw io::SceneError(scene.source + ": run.strain / (shear.gammadot_hat * dt) = " + std::to_string(wanted_steps) +
                         " steps; at most 1e13 are allowed: raise the shear rate or lower the strain");
  }
  const auto n_steps = static_cast<std::int64_t>(wanted_steps);

  const std::string out_dir =
      options.out_dir.empty() ? "runs/" + std::filesystem::path(options.scene).stem().string() : options.out_dir;

  comm::DecompositionOptions decomposition;
  decomposition.kind = scene.decomposition == "metis" ? comm::DecompositionOptions::Kind::Metis
                                                      : comm::DecompositionOptions::Kind::Cartesian;
  decomposition.rebalance_every = static_cast<int>(scene.rebalance_every);
  decomposition.rebalance_threshold = scene.rebalance_threshold;
  comm::HaloExchange exchange(mpi.comm(), decomposition);
  // Every rank made the same initial state; each keeps the particles in its region.
  std::vector<core::ParticleState> mine;
  for (const auto& p : init.particles)
    if (exchange.owns(p.position, box)) mine.push_back(p);
  const std::size_t n_total = init.particles.size();
  // The constructor builds the halo (checking the box against the cut-off) and evaluates the initial forces; all
  // ranks fail it together.
  std::optional<core::Simulation> constructed;
  try {
    constructed.emplace(params, box, mine, exchange);
  } catch (const std::exception& e) {
    throw io::SceneError(std::string("the initial state cannot be run: ") + e.what());
  }
  core::Simulation& sim = *constructed;

  // Input is valid: only now is anything written. Outputs of an earlier run in the same directory go first, so
  // that the directory never mixes two runs.
  auto path = [&](const char* name) { return (std::filesystem::path(out_dir) / name).string(); };
  if (root) {
    std::filesystem::create_directories(out_dir);
    for (const char* name :
         {"summary.json", "stress.csv", "final_state.csv", "last_good_state.csv", "run.h5", "run.xdmf"})
      std::filesystem::remove(path(name));
  }
  // Every rank waits for the directory before the collective create of run.h5.
  MPI_Barrier(mpi.comm());
  const std::int64_t trajectory_every = scene.trajectory_interval(params.dt);
  io::RunFileInfo file_info;
  file_info.scene_text = scene.text;
  file_info.scene_resolved = io::resolved_scene_toml(scene, params.dt);
  file_info.scene_file = scene.source;
  file_info.dt = params.dt;
  file_info.trajectory_every = trajectory_every;
  file_info.observables_every = scene.observables_interval();
  io::RunFile run_file(mpi.comm(), path("run.h5"), sim.store(), file_info);
  double frame_seconds = 0.0;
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
  if (trajectory_every > 0) write_frame();
  if (root) {
    std::cout << "rheodem: N = " << n_total << " on " << mpi.size() << " rank(s), phi = " << phi
              << ", gammadot_hat = " << scene.gammadot_hat << ", eta_hat = " << scene.eta_hat << ", St = "
              << (scene.eta_hat > 0 ? std::to_string(scene.gammadot_hat / scene.eta_hat) : std::string("inf"))
              << "\nrheodem: box " << box.lengths().x << " x " << box.lengths().y << " x " << box.lengths().z
              << ", dt = " << params.dt << " (" << (scene.dt ? "run.dt" : limits.limited_by + " limit") << "), "
              << n_steps << " steps, kernel " << kernel_name(params) << "\nrheodem: output in " << out_dir << std::endl;
  }

  const auto start = Clock::now();
  auto last_report = start;
  try {
    for (std::int64_t step = 0; step < n_steps; ++step) {
      sim.step();
      if (trajectory_every > 0 && sim.step_count() % trajectory_every == 0) write_frame();
      if (root && scene.progress_seconds > 0.0) {
        const auto now = Clock::now();
        if (std::chrono::duration<double>(now - last_report).count() >= scene.progress_seconds) {
          last_report = now;
          const double elapsed = std::chrono::duration<double>(now - start).count();
          const double rate = static_cast<double>(step + 1) / elapsed;
          std::ostringstream line;
          line.precision(4);
          line << "rheodem: step " << step + 1 << "/" << n_steps << "  strain " << sim.box().total_strain() << "  "
               << static_cast<long>(rate) << " steps/s  ETA " << format_duration((n_steps - step - 1) / rate);
          if (!sim.samples().empty()) line << "  sigma_xy " << sim.samples().back().total()(0, 1);
          std::cout << line.str() << std::endl;
        }
      }
    }
  } catch (const std::exception& e) {
    // Keep what is known to be good. After an instability every rank is here together, so the state can be
    // gathered; after any other error on many ranks the others may be waiting in a collective (main aborts them).
    const bool collective = dynamic_cast<const core::InstabilityError*>(&e) != nullptr;
    if (collective || mpi.size() == 1) {
      run_file.write_observables(sim.samples());
      run_file.flush();
      const auto good = comm::gather_particles(mpi.comm(), sim.last_good_state());
      if (root) {
        write_state(path("last_good_state.csv"), good, sim.last_good_box(),
                    "last state that passed the stability checks, step " + std::to_string(sim.last_good_step()));
        io::write_stress_csv(path("stress.csv"), sim.samples());
      }
    }
    throw;
  }
  const double wall = std::chrono::duration<double>(Clock::now() - start).count();

  const auto output_start = Clock::now();
  io::RunReport report;
  report.n_particles = n_total;
  report.phi = phi;
  report.box_lengths = sim.box().lengths();
  report.box_tilt = sim.box().tilt();
  report.strain = sim.box().total_strain();
  report.steps = sim.step_count();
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
    report.steady = analysis::steady_state(sim.samples(), params.shear_rate, params.fluid.eta, n_total,
                                           scene.discard_strain, scene.discard_steps);
  } catch (const std::runtime_error& e) {
    report.steady_error = e.what();
  }

  run_file.write_observables(sim.samples());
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
  report.run_file_seconds = frame_seconds;
  if (root) io::write_summary_json(path("summary.json"), scene, report);

  if (root) {
    std::cout << "rheodem: done, " << report.steps << " steps in " << format_duration(wall) << " ("
              << static_cast<double>(report.n_particles) * static_cast<double>(report.steps) / wall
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
    std::cout << "rheodem: wrote " << path("summary.json") << ", stress.csv, final_state.csv, run.h5 ("
              << run_file.frames() << " frames)" << std::endl;
  }
  return 0;
}

}  // namespace rheodem::app
