#include "io/RunOutput.hpp"

#include <cmath>
#include <limits>

#include "io/AtomicFile.hpp"
#include "io/Json.hpp"

namespace rheodem::io {

namespace {
const char* kComponents[9] = {"xx", "xy", "xz", "yx", "yy", "yz", "zx", "zy", "zz"};

void put_mean_error(JsonWriter& json, const std::string& key, const analysis::MeanError& m) {
  json.begin_object(key).value("mean", m.mean).value("stderr", m.error).end_object();
}
void put_optional(JsonWriter& json, const std::string& key, const std::optional<analysis::MeanError>& m) {
  if (m)
    put_mean_error(json, key, *m);
  else
    json.null(key);
}
}  // namespace

void write_stress_csv(const std::string& path, const std::vector<core::StressSample>& samples) {
  AtomicFile file(path);
  std::ostream& out = file.stream();
  out << "step,time,strain,contacts,lubricated,sigma_xy,pressure";
  for (const char* source : {"contact", "fluid", "kinetic"}) {
    for (const char* c : kComponents) out << ',' << source << '_' << c;
  }
  out << '\n';
  for (const auto& s : samples) {
    const core::Tensor3 total = s.total();
    out << s.step << ',' << s.time << ',' << s.strain << ',' << s.contacts << ',' << s.lubricated << ',' << total(0, 1)
        << ',' << analysis::pressure_of(total);
    for (const core::Tensor3* t : {&s.contact, &s.fluid, &s.kinetic}) {
      for (double v : t->t) out << ',' << v;
    }
    out << '\n';
  }
  file.commit();
}

namespace {
/// "stopping": the steady-state test at the end of the run and what it decided.
void put_stopping(JsonWriter& json, const StoppingReport& s) {
  const analysis::SteadyVerdict& t = s.test;
  json.begin_object("stopping")
      .value("mode", s.mode)
      .value("steady", s.steady())
      .value("target_reached", s.target_reached())
      .value("errors_converged", t.errors_converged)
      .value("target_error", s.target_error)
      .value("transient_end_strain", s.transient_end_strain)
      .value("steady_samples", static_cast<std::int64_t>(t.steady_samples))
      .value("independent_blocks", static_cast<std::int64_t>(t.independent_blocks));
  json.begin_object("achieved_error").value("sigma_xy", t.error_sigma_xy).value("pressure", t.error_pressure);
  json.end_object();
  // Why the run is not steady, or (run.until = "steady") why it did not reach its target.
  json.value("reason", s.steady() && (s.mode != "steady" || s.target_reached()) ? std::string() : t.reason);
  if (!s.warning.empty()) json.value("warning", s.warning);
  json.value("method", "MSER-5 transient end (White 1997), block-averaged relative errors over the steady part");
  json.end_object();
}

/// The steady state's means with their errors, or why there is none.
void put_steady_state(JsonWriter& json, const RunReport& r) {
  if (!r.steady) {
    json.value("steady_state_error", r.steady_error);
    return;
  }
  const auto& s = *r.steady;
  put_mean_error(json, "sigma_xy", s.sigma_xy);
  put_mean_error(json, "pressure", s.pressure);
  put_mean_error(json, "sigma_xy_contact", s.sigma_xy_contact);
  put_mean_error(json, "sigma_xy_fluid", s.sigma_xy_fluid);
  put_mean_error(json, "sigma_xy_kinetic", s.sigma_xy_kinetic);
  put_mean_error(json, "pressure_contact", s.pressure_contact);
  put_mean_error(json, "pressure_fluid", s.pressure_fluid);
  put_mean_error(json, "pressure_kinetic", s.pressure_kinetic);
  put_optional(json, "eta_s", s.eta_s);
  put_optional(json, "mu", s.mu);
  put_optional(json, "I_V", s.i_v);
  put_optional(json, "I_I", s.i_i);
  put_mean_error(json, "N1", s.n1);
  put_mean_error(json, "N2", s.n2);
  put_mean_error(json, "contacts_per_particle", s.contacts_per_particle);
  put_mean_error(json, "lubricated_per_particle", s.lubricated_per_particle);
  json.begin_object("averaging")
      .value("samples", static_cast<std::int64_t>(s.samples))
      .value("from_strain", s.from_strain)
      .value("from_step", s.from_step)
      .value("block_samples", static_cast<std::int64_t>(s.block))
      .value("method", "block averaging (Flyvbjerg-Petersen), largest error with >= 16 blocks")
      .end_object();
}

/// The run's energy balance (docs/model.md §M15) and its verdict.
void put_energy_balance(JsonWriter& json, const RunReport& r) {
  json.begin_object("energy_balance")
      .value("residual", r.energy.residual)
      .value("verdict", r.energy_verdict)
      .value("power_in", r.energy.power_in)
      .value("dissipation", r.energy.dissipation)
      .value("dissipation_lubrication_normal", r.energy.dissipation_lubrication_normal)
      .value("dissipation_lubrication_tangential", r.energy.dissipation_lubrication_tangential)
      .value("dissipation_sliding", r.energy.dissipation_sliding)
      .value("energy_rate", r.energy.energy_rate)
      .value("warn_above", analysis::kEnergyResidualWarn)
      .value("stop_above", analysis::kEnergyResidualStop)
      .value("definition",
             "(power_in - dissipation - energy_rate) / |power_in| over the averaged samples, docs/model.md M15")
      .end_object();
}

/// The box, the time step and where the wall time went.
void put_box_and_costs(JsonWriter& json, const Scene& scene, const RunReport& r) {
  json.begin_object("box")
      .value("lx", r.box_lengths.x)
      .value("ly", r.box_lengths.y)
      .value("lz", r.box_lengths.z)
      .value("tilt", r.box_tilt)
      .end_object();
  json.begin_object("time_step")
      .value("dt", r.dt)
      .value("automatic", !scene.dt.has_value())
      .value("contact_limit", r.dt_limits.contact)
      .value("lubrication_limit", r.dt_limits.lubrication)
      .value("shear_limit", r.dt_limits.shear)
      .value("limited_by", scene.dt ? std::string("run.dt") : r.dt_limits.limited_by)
      .value("lubrication_damping_dt_max", r.lubrication_damping_dt)
      .value("lubrication_damping_lower_dt_max", r.lubrication_damping_lower_dt)
      .value("integration", r.integration)
      .value("implicit_sweeps_mean", r.implicit_sweeps_mean)
      .value("implicit_sweeps_max", r.implicit_sweeps_max)
      .value("implicit_condition_max", r.implicit_condition_max)
      .value("implicit_unconverged", r.implicit_unconverged)
      .end_object();
  json.begin_object("timers_seconds")
      .value("neighbor", r.timers.neighbor)
      .value("force", r.timers.force)
      .value("integrate", r.timers.integrate)
      .value("comm", r.timers.comm)
      .value("output", r.timers.output)
      .end_object();
  json.begin_object("run_file")
      .value("frames", r.run_file_frames)
      .value("pair_frames", r.run_file_pair_frames)
      .value("frame_seconds", r.run_file_seconds)
      .end_object();
  json.begin_object("checkpoint").value("written", r.checkpoints).value("seconds", r.checkpoint_seconds).end_object();
}

void put_parallel(JsonWriter& json, const RunReport& r) {
  json.value("neighbor_rebuilds", r.rebuilds);
  json.value("neighbor_pairs_per_particle", r.neighbor_pairs_per_particle);
  json.value("ranks", static_cast<std::int64_t>(r.ranks));
  json.begin_object("parallel")
      .value("owned_min", r.parallel.owned_min)
      .value("owned_max", r.parallel.owned_max)
      .value("owned_mean", r.parallel.owned_mean)
      .value("ghosts_mean", r.parallel.ghosts_mean)
      .value("halo_bytes_per_step", r.parallel.halo_bytes_per_step)
      .value("halo_messages_per_step", r.parallel.halo_messages_per_step)
      .value("load_imbalance", r.parallel.work_mean > 0 ? r.parallel.work_max / r.parallel.work_mean : 1.0)
      .end_object();
}

}  // namespace

void write_summary_json(const std::string& path, const Scene& scene, const RunReport& r) {
  AtomicFile file(path);
  JsonWriter json(file.stream());
  const double gammadot = scene.gammadot_hat, eta = scene.eta_hat;
  const double inf = std::numeric_limits<double>::infinity();
  json.begin_object();
  json.value("phi", r.phi).value("gammadot_hat", gammadot).value("eta_hat", eta);
  json.value("St", eta > 0.0 ? gammadot / eta : inf);  // written as null when there is no fluid
  json.value("N", static_cast<std::int64_t>(r.n_particles));
  json.value("steps", r.steps).value("strain", r.strain).value("dt", r.dt);
  json.value("steps_wanted", r.steps_wanted).value("completed", r.completed);
  if (!r.stopped_by.empty()) json.value("stopped_by", r.stopped_by);
  if (r.restarted_from_step >= 0) json.value("restarted_from_step", r.restarted_from_step);
  json.value("steps_this_run", r.steps_this_run);
  json.value("wall_seconds", r.wall_seconds);
  json.value("particle_steps_per_second",
             r.wall_seconds > 0
                 ? static_cast<double>(r.n_particles) * static_cast<double>(r.steps_this_run) / r.wall_seconds
                 : 0.0);
  put_steady_state(json, r);
  put_stopping(json, r.stopping);
  put_energy_balance(json, r);
  put_box_and_costs(json, scene, r);
  put_parallel(json, r);
  json.value("kernel", r.kernel);
  json.value("version", "rheodem " RHEODEM_VERSION);
  json.value("scene_file", scene.source);
  json.value("scene", scene.text);
  json.end_object();
  file.commit();
}

}  // namespace rheodem::io
