#include "io/AnalysisOutput.hpp"

#include <cmath>
#include <filesystem>
#include <initializer_list>
#include <limits>
#include <ostream>
#include <string>

#include "io/AtomicFile.hpp"
#include "io/Hdf5.hpp"
#include "io/Json.hpp"

namespace rheodem::io {

namespace {

using analysis::MeanError;

void write_fabric_csv(std::ostream& o, const AnalysisReport& r) {
  const auto& series = r.fabric.series;
  o.precision(17);
  o << "step,strain,contact_pairs,lubrication_pairs";
  for (const char* net : {"contact", "lubrication"})
    for (const char* c : {"xx", "xy", "xz", "yy", "yz", "zz"}) o << ',' << net << '_' << c;
  o << '\n';
  const int comps[6] = {0, 1, 2, 4, 5, 8};
  for (std::size_t q = 0; q < r.pair_steps.size(); ++q) {
    o << r.pair_steps[q] << ',' << r.pair_strains[q] << ',' << series[18][q] << ',' << series[19][q];
    for (int net = 0; net < 2; ++net)
      for (const int c : comps) {
        o << ',';
        if (series[static_cast<std::size_t>(18 + net)][q] > 0)  // empty network: no fabric
          o << series[static_cast<std::size_t>(9 * net + c)][q];
      }
    o << '\n';
  }
}

void write_radial_csv(std::ostream& o, const analysis::RadialProfiles& radial) {
  o.precision(17);
  o << "theta,contact_force,lubrication_force,relative_velocity\n";
  for (std::size_t b = 0; b < radial.theta.size(); ++b)
    o << radial.theta[b] << ',' << radial.contact_force[b] << ',' << radial.lubrication_force[b] << ','
      << radial.relative_velocity[b] << '\n';
}

void write_correlation_csv(std::ostream& o, const analysis::CorrelationResult& c) {
  o.precision(17);
  o << "r,c,pairs,fit\n";
  for (std::size_t b = 0; b < c.r.size(); ++b) {
    o << c.r[b] << ',';
    if (c.pairs[b] > 0) o << c.c[b];
    o << ',' << c.pairs[b] << ',';
    if (c.fit) o << c.fit->k * std::exp(-c.r[b] / c.fit->xi);
    o << '\n';
  }
}

void write_stress_csv(std::ostream& o, const analysis::StressContributions& s) {
  o.precision(17);
  o << "step,strain,sigma_xy,sigma_xy_contact,sigma_xy_fluid,sigma_xy_kinetic,contact_fraction,fluid_fraction\n";
  for (std::size_t k = 0; k < s.sigma_xy.size(); ++k)
    o << s.step[k] << ',' << s.strain[k] << ',' << s.sigma_xy[k] << ',' << s.contact[k] << ',' << s.fluid[k] << ','
      << s.kinetic[k] << ',' << s.contact_fraction[k] << ',' << s.fluid_fraction[k] << '\n';
}

void write_mean(JsonWriter& json, const std::string& key, const MeanError& m) {
  json.begin_object(key).value("mean", m.mean).value("stderr", m.error).end_object();
}

void json_frames(JsonWriter& json, const AnalysisReport& r) {
  json.begin_object("frames")
      .value("pair_frames", static_cast<std::int64_t>(r.pair_steps.size()))
      .value("first_pair_step", r.pair_steps.front())
      .value("last_pair_step", r.pair_steps.back())
      .value("velocity_frames", static_cast<std::int64_t>(r.velocity_steps.size()))
      .value("first_velocity_step", r.velocity_steps.front())
      .value("window_time", r.window_time)
      .value("frames_per_window", static_cast<std::int64_t>(r.frames_per_window))
      .value("windows", static_cast<std::int64_t>(r.windows))
      .end_object();
}

/// A 3×3 block of the fabric means (`error`: their standard errors) as an array of rows.
void json_tensor(JsonWriter& json, const std::string& key, const std::vector<MeanError>& m, std::size_t first,
                 bool error) {
  json.begin_array(key);
  for (std::size_t a = 0; a < 3; ++a) {
    json.begin_array();
    for (std::size_t b = 0; b < 3; ++b) json.value("", error ? m[first + 3 * a + b].error : m[first + 3 * a + b].mean);
    json.end_array();
  }
  json.end_array();
}

void json_fabric(JsonWriter& json, const analysis::FabricStatistics& fabric) {
  json.begin_object("fabric");
  for (std::size_t net = 0; net < 2; ++net) {
    json.begin_object(net == 0 ? "contact" : "lubrication");
    if (fabric.empty[net]) {
      json.value("empty", true).end_object();
      continue;
    }
    json_tensor(json, "A", fabric.mean, 9 * net, false);
    json_tensor(json, "A_stderr", fabric.mean, 9 * net, true);
    write_mean(json, "A12", fabric.mean[9 * net + 1]);
    json.end_object();
  }
  json.end_object();
}

void json_correlation(JsonWriter& json, const AnalysisReport& r) {
  const analysis::CorrelationResult& c = r.correlation;
  json.begin_object("correlation");
  if (c.fit) {
    json.begin_object("xi")
        .value("mean", c.fit->xi)
        .value("stderr", c.fit->xi_error)
        .value("stderr_method", c.xi_error_method)
        .value("fit_covariance_stderr", c.fit_covariance_xi_error)
        .end_object();
    json.value("k", c.fit->k).value("k_stderr", c.fit->k_error);
    json.begin_array("fit_range").value("", c.fit->r_min).value("", c.fit->r_max).end_array();
    json.value("fit_points", static_cast<std::int64_t>(c.fit->points));
  } else {
    json.value("fit_error", c.fit_error);
  }
  json.value("cell", r.cell).value("bin", r.bin);
  json.end_object();
}

void json_stress(JsonWriter& json, const AnalysisReport& r) {
  json.begin_object("stress");
  if (r.steady) {
    write_mean(json, "sigma_xy", r.steady->sigma_xy);
    write_mean(json, "pressure", r.steady->pressure);
    if (r.steady->mu) write_mean(json, "mu", *r.steady->mu);
    if (r.steady->i_v) write_mean(json, "I_V", *r.steady->i_v);
    if (r.steady->i_i) write_mean(json, "I_I", *r.steady->i_i);
  } else {
    json.value("error", r.steady_error);
  }
  if (r.stress.contact_share) write_mean(json, "contact_fraction", *r.stress.contact_share);
  if (r.stress.fluid_share) write_mean(json, "fluid_fraction", *r.stress.fluid_share);
  json.end_object();
}

void write_analysis_json(std::ostream& o, const AnalysisReport& r) {
  JsonWriter json(o);
  json.begin_object();
  json.value("input", r.input);
  json.value("from_strain", r.from_strain);
  json.value("phi", r.phi).value("gammadot_hat", r.gammadot).value("eta_hat", r.eta);
  json.value("St", r.eta > 0 ? r.gammadot / r.eta : std::numeric_limits<double>::infinity());
  json.value("N", r.particles);
  json.value("ranks", r.ranks).value("seconds", r.seconds);
  json_frames(json, r);
  json_fabric(json, r.fabric);
  json_correlation(json, r);
  json_stress(json, r);
  json.begin_object("regime").value("name", r.regime.name).value("rule", r.regime.rule);
  json.value("model_pressure", r.model_pressure).end_object();
  json.end_object();
}

void write_doubles(hid_t parent, const char* name, const std::vector<double>& v, std::vector<hsize_t> dims) {
  h5::write_rows(parent, name, H5T_IEEE_F64LE, dims, 0, dims[0], v.data(), H5T_NATIVE_DOUBLE);
}

void write_ints(hid_t parent, const char* name, const std::vector<std::int64_t>& v) {
  h5::write_rows(parent, name, H5T_STD_I64LE, {v.size()}, 0, v.size(), v.data(), H5T_NATIVE_INT64);
}

void h5_frames(hid_t out, const AnalysisReport& r) {
  const h5::Handle g = h5::create_group(out, "frames");
  write_ints(g, "pair_steps", r.pair_steps);
  write_ints(g, "velocity_steps", r.velocity_steps);
  h5::write_attribute(g, "window_time", r.window_time);
  h5::write_attribute(g, "frames_per_window", static_cast<std::int64_t>(r.frames_per_window));
}

void h5_fabric(hid_t out, const analysis::FabricStatistics& fabric) {
  const h5::Handle g = h5::create_group(out, "fabric");
  const std::size_t frames = fabric.frames();
  std::vector<double> contact(9 * frames), lubrication(9 * frames);
  for (std::size_t q = 0; q < frames; ++q)
    for (std::size_t c = 0; c < 9; ++c) {
      contact[9 * q + c] = fabric.series[c][q];
      lubrication[9 * q + c] = fabric.series[9 + c][q];
    }
  write_doubles(g, "contact", contact, {frames, 3, 3});
  write_doubles(g, "lubrication", lubrication, {frames, 3, 3});
  write_doubles(g, "contact_pairs", fabric.series[18], {frames});
  write_doubles(g, "lubrication_pairs", fabric.series[19], {frames});
  std::vector<double> means(18), errors(18);
  for (std::size_t c = 0; c < 18; ++c) means[c] = fabric.mean[c].mean, errors[c] = fabric.mean[c].error;
  write_doubles(g, "mean", means, {2, 3, 3});
  write_doubles(g, "stderr", errors, {2, 3, 3});
}

/// A named series of numbers, one dataset of its own length.
struct Series {
  const char* name;
  const std::vector<double>& values;
};

/// A group of 1-D datasets, one per series.
h5::Handle h5_series(hid_t out, const char* group, std::initializer_list<Series> series) {
  h5::Handle g = h5::create_group(out, group);
  for (const Series& s : series) write_doubles(g, s.name, s.values, {s.values.size()});
  return g;
}

void h5_radial(hid_t out, const analysis::RadialProfiles& radial) {
  h5_series(out, "radial",
            {{"theta", radial.theta},
             {"contact_force", radial.contact_force},
             {"lubrication_force", radial.lubrication_force},
             {"relative_velocity", radial.relative_velocity}});
}

void h5_correlation(hid_t out, const analysis::CorrelationResult& c) {
  const h5::Handle g = h5_series(out, "correlation", {{"r", c.r}, {"c", c.c}, {"pairs", c.pairs}});
  if (!c.fit) return;
  h5::write_attribute(g, "xi", c.fit->xi);
  h5::write_attribute(g, "xi_stderr", c.fit->xi_error);
  h5::write_attribute(g, "xi_stderr_method", c.xi_error_method);
  h5::write_attribute(g, "k", c.fit->k);
  h5::write_attribute(g, "fit_r_min", c.fit->r_min);
  h5::write_attribute(g, "fit_r_max", c.fit->r_max);
}

void h5_stress(hid_t out, const analysis::StressContributions& s) {
  h5_series(out, "stress",
            {{"strain", s.strain},
             {"sigma_xy", s.sigma_xy},
             {"contact_fraction", s.contact_fraction},
             {"fluid_fraction", s.fluid_fraction}});
}

/// analysis.h5 at `path`: every result with its provenance.
void write_analysis_h5(const std::string& path, const AnalysisReport& r) {
  const h5::Handle out = h5::create_file(path, MPI_COMM_SELF);
  h5::write_attribute(out, "input", r.input);
  h5::write_attribute(out, "from_strain", r.from_strain);
  h5::write_attribute(out, "regime", r.regime.name);
  h5::write_attribute(out, "regime_rule", r.regime.rule);
  h5_frames(out, r);
  h5_fabric(out, r.fabric);
  h5_radial(out, r.radial);
  h5_correlation(out, r.correlation);
  h5_stress(out, r.stress);
}

}  // namespace

void write_analysis(const std::string& out_dir, const AnalysisReport& report) {
  std::filesystem::create_directories(out_dir);
  auto path = [&](const char* name) { return (std::filesystem::path(out_dir) / name).string(); };
  AtomicFile fabric_csv(path("fabric.csv")), radial_csv(path("radial.csv")), correlation_csv(path("correlation.csv")),
      stress_csv(path("stress_contributions.csv")), json_file(path("analysis.json"));
  write_fabric_csv(fabric_csv.stream(), report);
  write_radial_csv(radial_csv.stream(), report.radial);
  write_correlation_csv(correlation_csv.stream(), report.correlation);
  write_stress_csv(stress_csv.stream(), report.stress);
  write_analysis_json(json_file.stream(), report);
  const std::string h5_tmp = path("analysis.h5") + ".tmp";
  try {
    write_analysis_h5(h5_tmp, report);
  } catch (...) {
    std::filesystem::remove(h5_tmp);
    throw;
  }
  for (auto* f : {&fabric_csv, &radial_csv, &correlation_csv, &stress_csv, &json_file}) f->commit();
  std::filesystem::rename(h5_tmp, path("analysis.h5"));
}

}  // namespace rheodem::io
