#include "app/AnalyzeCommand.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <numbers>
#include <numeric>
#include <sstream>

#include "analysis/BlockAverage.hpp"
#include "analysis/Microstructure.hpp"
#include "analysis/Regime.hpp"
#include "analysis/Rheology.hpp"
#include "app/BuildInfo.hpp"
#include "comm/MpiContext.hpp"
#include "io/AtomicFile.hpp"
#include "io/Hdf5.hpp"
#include "io/Json.hpp"
#include "io/Scene.hpp"

namespace rheodem::app {

namespace {

using analysis::MeanError;
using core::Tensor3;
using core::Vec3;
namespace h5 = io::h5;
using Clock = std::chrono::steady_clock;

/// Every rank throws the first failing rank's message together (comm::first_error).
void agree(MPI_Comm comm, const std::string& error) {
  const std::string message = comm::first_error(comm, error);
  if (!message.empty()) throw io::SceneError(message);
}

std::vector<double> read_doubles(hid_t file, const std::string& name, hsize_t begin, hsize_t rows) {
  const auto shape = h5::shape(file, name);
  hsize_t width = 1;
  for (std::size_t a = 1; a < shape.size(); ++a) width *= shape[a];
  std::vector<double> out(rows * width);
  h5::read_rows(file, name, begin, rows, out.data(), H5T_NATIVE_DOUBLE);
  return out;
}

std::vector<std::int64_t> read_ints(hid_t file, const std::string& name) {
  const auto shape = h5::shape(file, name);
  hsize_t n = 1;
  for (const auto d : shape) n *= d;
  std::vector<std::int64_t> out(n);
  h5::read_rows(file, name, 0, shape.empty() ? 0 : shape[0], out.data(), H5T_NATIVE_INT64);
  return out;
}

std::vector<Vec3> as_vectors(const std::vector<double>& flat) {
  std::vector<Vec3> out(flat.size() / 3);
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = {flat[3 * i], flat[3 * i + 1], flat[3 * i + 2]};
  return out;
}

/// What the run file says about the run, read on every rank.
struct RunInfo {
  io::Scene scene;
  std::vector<std::int64_t> ids;
  std::vector<double> diameters;
  Vec3 lengths;
  double phi = 0.0;
  double dt = 0.0;
  // trajectory frames
  std::vector<std::int64_t> frame_step;
  std::vector<double> frame_time, frame_tilt;
  // pair frames
  std::vector<std::int64_t> pair_step, pair_offset, pair_count;
  std::vector<double> pair_time;
  // stress records
  std::vector<core::StressSample> samples;
};

RunInfo read_run_info(hid_t file, const std::string& path) {
  for (const char* needed :
       {"parameters/scene_resolved", "particles/all/id", "particles/all/diameter", "particles/all/position/value",
        "particles/all/velocity/value", "particles/all/box/edges/value", "observables/stress_total/value"})
    if (!h5::exists(file, needed)) throw h5::Error(path + " is not a rheodem run file (no " + needed + ")");
  RunInfo info;
  info.scene = io::parse_scene(h5::read_string_dataset(file, "parameters/scene_resolved"),
                               path + " (parameters/scene_resolved)", {"initial.file=\"\""});
  info.dt = h5::read_double_attribute(h5::open_group(file, "parameters"), "dt");
  info.ids = read_ints(file, "particles/all/id");
  info.diameters = read_doubles(file, "particles/all/diameter", 0, info.ids.size());
  if (info.ids.empty() || !std::is_sorted(info.ids.begin(), info.ids.end()))
    throw h5::Error(path + ": particles/all/id is empty or not ascending");
  info.frame_step = read_ints(file, "particles/all/position/step");
  const hsize_t frames = info.frame_step.size();
  info.frame_time = read_doubles(file, "particles/all/position/time", 0, frames);
  const std::vector<double> edges = read_doubles(file, "particles/all/box/edges/value", 0, frames);
  if (frames == 0) throw h5::Error(path + " holds no trajectory frames (output.trajectory_every = 0?)");
  info.lengths = {edges[0], edges[4], edges[8]};
  for (hsize_t k = 0; k < frames; ++k) info.frame_tilt.push_back(edges[9 * k + 3]);
  double solid = 0.0;
  for (const double d : info.diameters) solid += std::numbers::pi * d * d * d / 6.0;
  info.phi = solid / (info.lengths.x * info.lengths.y * info.lengths.z);
  if (h5::exists(file, "pairs/step")) {
    info.pair_step = read_ints(file, "pairs/step");
    info.pair_offset = read_ints(file, "pairs/offset");
    info.pair_count = read_ints(file, "pairs/count");
    info.pair_time = read_doubles(file, "pairs/time", 0, info.pair_step.size());
  }
  const std::vector<std::int64_t> steps = read_ints(file, "observables/stress_total/step");
  const hsize_t s = steps.size();
  const auto contact = read_doubles(file, "observables/stress_contact/value", 0, s);
  const auto fluid = read_doubles(file, "observables/stress_fluid/value", 0, s);
  const auto kinetic = read_doubles(file, "observables/stress_kinetic/value", 0, s);
  const auto strain = read_doubles(file, "observables/strain/value", 0, s);
  const auto time = read_doubles(file, "observables/stress_total/time", 0, s);
  const auto contacts = read_ints(file, "observables/contacts/value");
  const auto lubricated = read_ints(file, "observables/lubricated_pairs/value");
  for (hsize_t k = 0; k < s; ++k) {
    core::StressSample x;
    x.step = steps[k];
    x.time = time[k];
    x.strain = strain[k];
    std::copy(contact.begin() + 9 * k, contact.begin() + 9 * k + 9, x.contact.t.begin());
    std::copy(fluid.begin() + 9 * k, fluid.begin() + 9 * k + 9, x.fluid.t.begin());
    std::copy(kinetic.begin() + 9 * k, kinetic.begin() + 9 * k + 9, x.kinetic.t.begin());
    x.contacts = contacts[k];
    x.lubricated = lubricated[k];
    info.samples.push_back(x);
  }
  return info;
}

analysis::PairFrame read_pair_frame(hid_t file, const RunInfo& info, std::size_t k) {
  analysis::PairFrame f;
  f.step = info.pair_step[k];
  f.strain = info.scene.gammadot_hat * info.pair_time[k];
  const auto begin = static_cast<hsize_t>(info.pair_offset[k]), rows = static_cast<hsize_t>(info.pair_count[k]);
  std::vector<std::int64_t> ids(2 * rows);
  h5::read_rows(file, "pairs/id", begin, rows, ids.data(), H5T_NATIVE_INT64);
  for (hsize_t p = 0; p < rows; ++p) f.id_i.push_back(ids[2 * p]), f.id_j.push_back(ids[2 * p + 1]);
  f.gap = read_doubles(file, "pairs/gap", begin, rows);
  f.normal = as_vectors(read_doubles(file, "pairs/normal", begin, rows));
  f.contact_force = as_vectors(read_doubles(file, "pairs/contact_force", begin, rows));
  f.lubrication_force = as_vectors(read_doubles(file, "pairs/lubrication_force", begin, rows));
  f.relative_velocity = as_vectors(read_doubles(file, "pairs/relative_velocity", begin, rows));
  return f;
}

/// Sums rows that exactly one rank filled (the others hold zeros): exact, so the totals do not depend on the
/// rank count; then every rank adds the rows in order.
void combine(MPI_Comm comm, std::vector<double>& rows) {
  MPI_Allreduce(MPI_IN_PLACE, rows.data(), static_cast<int>(rows.size()), MPI_DOUBLE, MPI_SUM, comm);
}

void write_mean(io::JsonWriter& json, const std::string& key, const MeanError& m) {
  json.begin_object(key).value("mean", m.mean).value("stderr", m.error).end_object();
}

}  // namespace

int analyze_command(const AnalyzeOptions& options, comm::MpiContext& mpi) {
  const auto start = Clock::now();
  const bool root = mpi.rank() == 0;
  const int ranks = mpi.size(), rank = mpi.rank();
  const std::string out_dir = !options.out_dir.empty() ? options.out_dir
                              : std::filesystem::path(options.input).parent_path().empty()
                                  ? std::string(".")
                                  : std::filesystem::path(options.input).parent_path().string();
  if (options.angular_bins < 4 || options.angular_bins > 3600)
    throw io::SceneError("--angular-bins must lie in [4, 3600]");
  if (!(options.cell > 0.0 && std::isfinite(options.cell)) || !(options.bin > 0.0 && std::isfinite(options.bin)))
    throw io::SceneError("--cell and --bin must be positive (finite lengths in d)");
  if (options.from_strain && !(*options.from_strain >= 0.0 && *options.from_strain <= io::kMaxStrain))
    throw io::SceneError("--from-strain must be a finite number >= 0 (a strain in [0, 1e6])");

  // Each rank reads the file by itself (read-only, no collective I/O needed).
  h5::Handle file;
  RunInfo info;
  std::string error;
  try {
    file = h5::open_file(options.input, MPI_COMM_SELF, false);
    info = read_run_info(file, options.input);
  } catch (const std::exception& e) {
    error = std::string("cannot analyze ") + options.input + ": " + e.what();
  }
  agree(mpi.comm(), error);

  const double gammadot = info.scene.gammadot_hat, eta = info.scene.eta_hat;
  if (!(gammadot > 0.0))
    throw io::SceneError(options.input +
                         ": an unsheared run (shear.gammadot_hat = 0) has no steady shear flow to "
                         "analyze");
  const double from_strain = options.from_strain ? *options.from_strain : info.scene.discard_strain;
  auto diameter_of = [&](std::int64_t id) {
    const auto it = std::lower_bound(info.ids.begin(), info.ids.end(), id);
    if (it == info.ids.end() || *it != id)
      throw std::runtime_error("pair record of unknown particle " + std::to_string(id));
    return info.diameters[static_cast<std::size_t>(it - info.ids.begin())];
  };

  // Steady-state pair frames.
  if (info.pair_step.empty())
    throw io::SceneError(options.input +
                         " has no pair records: run with output.pairs_every = K (a multiple of "
                         "run.sample_every, e.g. " +
                         std::to_string(10 * info.scene.sample_every) +
                         ") to get the fabric and the radial distributions");
  std::vector<std::size_t> pair_frames;
  for (std::size_t k = 0; k < info.pair_step.size(); ++k)
    if (gammadot * info.pair_time[k] >= from_strain - 1e-12) pair_frames.push_back(k);
  if (pair_frames.empty())
    throw io::SceneError(options.input + ": no pair frames at strain >= " + std::to_string(from_strain) +
                         " (the last is at strain " + std::to_string(gammadot * info.pair_time.back()) +
                         "): run longer or lower --from-strain");

  // Steady-state velocity frames and the averaging window T = 2 d / (γ̇ L_y) (docs/model.md §M11).
  std::vector<std::size_t> velocity_frames;
  for (std::size_t k = 0; k < info.frame_step.size(); ++k)
    if (gammadot * info.frame_time[k] >= from_strain - 1e-12) velocity_frames.push_back(k);
  const double window_time = 2.0 / (gammadot * info.lengths.y);
  if (velocity_frames.size() < 2)
    throw io::SceneError(options.input + ": " + std::to_string(velocity_frames.size()) +
                         " trajectory frame(s) at strain >= " + std::to_string(from_strain) +
                         "; the velocity correlation needs frames over at least one window T = 2 d / (gammadot Ly) "
                         "= " +
                         std::to_string(window_time) + " t0: run longer or write frames more often");
  const double spacing = (info.frame_time[velocity_frames.back()] - info.frame_time[velocity_frames.front()]) /
                         static_cast<double>(velocity_frames.size() - 1);
  const auto per_window = static_cast<std::size_t>(std::floor(window_time / spacing + 1e-9));
  if (per_window < 1) {
    const double dt = info.dt;
    throw io::SceneError(options.input + ": trajectory frames are " + std::to_string(spacing) +
                         " t0 apart, more than the averaging window T = 2 d / (gammadot Ly) = " +
                         std::to_string(window_time) + " t0: write frames at least every " +
                         std::to_string(static_cast<long long>(window_time / dt)) + " steps (output.trajectory_every)");
  }
  const std::size_t windows = velocity_frames.size() / per_window;
  if (windows == 0)
    throw io::SceneError(
        options.input + ": the " + std::to_string(velocity_frames.size()) +
        " trajectory frames at strain >= " + std::to_string(from_strain) +
        " span less than one averaging window T = 2 d / (gammadot Ly) = " + std::to_string(window_time) + " t0 (" +
        std::to_string(per_window) + " frames): run longer or lower --from-strain");

  // Pair frames: round robin over ranks; per frame 20 fabric values and the radial sums.
  const std::size_t bins = static_cast<std::size_t>(options.angular_bins);
  constexpr std::size_t kFabricWidth = 20;
  const std::size_t radial_width = 5 * bins;
  std::vector<double> fabric_rows(pair_frames.size() * kFabricWidth, 0.0),
      radial_rows(pair_frames.size() * radial_width, 0.0);
  const analysis::DiameterOf diameter = diameter_of;
  try {
    for (std::size_t q = static_cast<std::size_t>(rank); q < pair_frames.size(); q += static_cast<std::size_t>(ranks)) {
      const analysis::PairFrame frame = read_pair_frame(file, info, pair_frames[q]);
      const analysis::FabricSample a = analysis::fabric(frame, diameter, info.scene.h_outer);
      double* f = &fabric_rows[q * kFabricWidth];
      std::copy(a.contact.t.begin(), a.contact.t.end(), f);
      std::copy(a.lubrication.t.begin(), a.lubrication.t.end(), f + 9);
      f[18] = static_cast<double>(a.contacts);
      f[19] = static_cast<double>(a.lubricated);
      analysis::RadialSums sums(bins);
      analysis::add_radial(sums, frame, diameter, gammadot, info.scene.h_outer);
      double* r = &radial_rows[q * radial_width];
      for (const auto* v : {&sums.contact_force, &sums.contact_pairs, &sums.lubrication_force, &sums.lubrication_pairs,
                            &sums.velocity_pairs})
        r = std::copy(v->begin(), v->end(), r);
    }
    error.clear();
  } catch (const std::exception& e) {
    error = std::string("cannot analyze ") + options.input + ": " + e.what();
  }
  agree(mpi.comm(), error);
  combine(mpi.comm(), fabric_rows);
  combine(mpi.comm(), radial_rows);

  // Velocity windows: round robin over ranks; per window the correlation sums.
  const double r_max = 0.5 * std::min({info.lengths.x, info.lengths.y, info.lengths.z});
  const analysis::VelocityCorrelation correlation(info.lengths, options.cell, options.bin, r_max);
  const std::size_t r_bins = correlation.bins();
  std::vector<double> correlation_rows(windows * 2 * r_bins, 0.0);
  const std::size_t n = info.ids.size();
  try {
    const h5::Handle x_set = h5::open_dataset(file, "particles/all/position/value");
    const h5::Handle v_set = h5::open_dataset(file, "particles/all/velocity/value");
    for (std::size_t w = static_cast<std::size_t>(rank); w < windows; w += static_cast<std::size_t>(ranks)) {
      std::vector<Vec3> mean(n), x0;
      for (std::size_t f = 0; f < per_window; ++f) {
        const auto k = static_cast<hsize_t>(velocity_frames[w * per_window + f]);
        // One frame at a time: positions and velocities of frame k (rows of the F×N×3 datasets).
        std::vector<double> xs(3 * n), vs(3 * n);
        {
          for (const auto& [set, out] : {std::pair<hid_t, double*>{x_set, xs.data()}, {v_set, vs.data()}}) {
            const h5::Handle space(H5Dget_space(set), H5Sclose, "getting a dataset space");
            const hsize_t first[3] = {k, 0, 0}, count[3] = {1, n, 3};
            h5::check(H5Sselect_hyperslab(space, H5S_SELECT_SET, first, nullptr, count, nullptr), "selecting a frame");
            const hsize_t elements = 3 * n;
            const h5::Handle memory(H5Screate_simple(1, &elements, nullptr), H5Sclose, "creating a memory space");
            h5::check(H5Dread(set, H5T_NATIVE_DOUBLE, memory, space, H5P_DEFAULT, out), "reading a frame");
          }
        }
        const std::vector<Vec3> x = as_vectors(xs), v = as_vectors(vs);
        if (f == 0) x0 = x;
        for (std::size_t i = 0; i < n; ++i) {
          // v' = v − u(y), invariant under the Lees–Edwards image shift (v + γ̇ L_y at y + L_y).
          Vec3 vp = v[i];
          vp.x -= gammadot * (x[i].y - 0.5 * info.lengths.y);
          mean[i] += (1.0 / static_cast<double>(per_window)) * vp;
        }
      }
      const auto sums = correlation.window(x0, mean, info.frame_tilt[velocity_frames[w * per_window]]);
      std::copy(sums.product.begin(), sums.product.end(), &correlation_rows[w * 2 * r_bins]);
      std::copy(sums.pairs.begin(), sums.pairs.end(), &correlation_rows[w * 2 * r_bins + r_bins]);
    }
    error.clear();
  } catch (const std::exception& e) {
    error = std::string("cannot analyze ") + options.input + ": " + e.what();
  }
  agree(mpi.comm(), error);
  combine(mpi.comm(), correlation_rows);

  // Totals, in frame order on every rank.
  std::vector<std::vector<double>> fabric_series(kFabricWidth, std::vector<double>(pair_frames.size()));
  for (std::size_t q = 0; q < pair_frames.size(); ++q)
    for (std::size_t c = 0; c < kFabricWidth; ++c) fabric_series[c][q] = fabric_rows[q * kFabricWidth + c];
  // The fabric of an empty network is undefined: averaged over the frames where the network has pairs, and
  // reported as empty when it has none in any frame (a dry run's lubrication network).
  std::vector<MeanError> fabric_mean(18);
  bool network_empty[2] = {true, true};
  for (std::size_t net = 0; net < 2; ++net) {
    std::vector<std::size_t> present;
    for (std::size_t q = 0; q < pair_frames.size(); ++q)
      if (fabric_series[18 + net][q] > 0) present.push_back(q);
    network_empty[net] = present.empty();
    for (std::size_t c = 9 * net; c < 9 * net + 9; ++c) {
      if (present.empty()) {
        fabric_mean[c].mean = fabric_mean[c].error = std::numeric_limits<double>::quiet_NaN();
        continue;
      }
      std::vector<double> values;
      for (const std::size_t q : present) values.push_back(fabric_series[c][q]);
      fabric_mean[c] = analysis::block_average(values);
    }
  }

  std::vector<double> radial(radial_width, 0.0);
  for (std::size_t q = 0; q < pair_frames.size(); ++q)
    for (std::size_t c = 0; c < radial_width; ++c) radial[c] += radial_rows[q * radial_width + c];
  std::vector<double> contact_force(bins), lubrication_force(bins), velocity_share(bins);
  double velocity_total = 0.0;
  for (std::size_t b = 0; b < bins; ++b) velocity_total += radial[4 * bins + b];
  for (std::size_t b = 0; b < bins; ++b) {
    contact_force[b] = radial[bins + b] > 0 ? radial[b] / radial[bins + b] : 0.0;
    lubrication_force[b] = radial[3 * bins + b] > 0 ? radial[2 * bins + b] / radial[3 * bins + b] : 0.0;
    velocity_share[b] = velocity_total > 0 ? radial[4 * bins + b] / velocity_total : 0.0;
  }
  for (auto* v : {&contact_force, &lubrication_force}) {
    const double top = *std::max_element(v->begin(), v->end());
    if (top > 0.0)
      for (double& x : *v) x /= top;
  }

  std::vector<double> product(r_bins, 0.0), pairs(r_bins, 0.0), c_of_r(r_bins), r_of(r_bins);
  for (std::size_t w = 0; w < windows; ++w)
    for (std::size_t b = 0; b < r_bins; ++b) {
      product[b] += correlation_rows[w * 2 * r_bins + b];
      pairs[b] += correlation_rows[w * 2 * r_bins + r_bins + b];
    }
  for (std::size_t b = 0; b < r_bins; ++b) {
    r_of[b] = correlation.centre(b);
    c_of_r[b] = pairs[b] > 0 ? product[b] / pairs[b] : std::numeric_limits<double>::quiet_NaN();
  }
  // Fit range: from one diameter (closer pairs barely exist) to where c(r) first stops being positive.
  const double fit_from = 1.0;
  double fit_to = r_max;
  for (std::size_t b = 0; b < r_bins; ++b)
    if (r_of[b] >= fit_from && !(c_of_r[b] > 0.0)) {
      fit_to = r_of[b] - 0.5 * correlation.bin_width();
      break;
    }
  std::optional<analysis::ExponentialFit> fit;
  std::string fit_error;
  try {
    fit = analysis::fit_exponential(r_of, c_of_r, fit_from, fit_to);
  } catch (const std::exception& e) {
    fit_error = e.what();
  }
  // With several windows, ξ's error from their spread (jackknife: refit leaving one window out at a time) rather
  // than from the fit's residuals, which ignore that neighbouring bins share pairs and windows share particles.
  std::string xi_error_method = "fit covariance";
  double xi_covariance_error = fit ? fit->xi_error : 0.0;
  if (fit && windows >= 4) {
    std::vector<double> leave_one_out;
    for (std::size_t w = 0; w < windows; ++w) {
      std::vector<double> c(r_bins);
      for (std::size_t b = 0; b < r_bins; ++b) {
        const double p = pairs[b] - correlation_rows[w * 2 * r_bins + r_bins + b];
        c[b] =
            p > 0 ? (product[b] - correlation_rows[w * 2 * r_bins + b]) / p : std::numeric_limits<double>::quiet_NaN();
      }
      try {
        leave_one_out.push_back(analysis::fit_exponential(r_of, c, fit->r_min, fit->r_max).xi);
      } catch (const std::exception&) {
        break;
      }
    }
    if (leave_one_out.size() == windows) {
      const double mean =
          std::accumulate(leave_one_out.begin(), leave_one_out.end(), 0.0) / static_cast<double>(windows);
      double sum2 = 0.0;
      for (const double x : leave_one_out) sum2 += (x - mean) * (x - mean);
      fit->xi_error = std::sqrt(static_cast<double>(windows - 1) / static_cast<double>(windows) * sum2);
      xi_error_method = "jackknife over " + std::to_string(windows) + " windows";
    }
  }

  // Stresses over the same steady state.
  std::optional<analysis::SteadyState> steady;
  std::string steady_error;
  try {
    steady = analysis::steady_state(info.samples, gammadot, eta, n, from_strain, 0);
  } catch (const std::exception& e) {
    steady_error = e.what();
  }
  const analysis::Regime regime = analysis::classify_regime(info.phi, gammadot, eta);
  std::vector<double> contact_fraction, fluid_fraction, sxy, sxy_c, sxy_f, sxy_k, strain_s;
  std::vector<std::int64_t> step_s;
  for (const auto& s : info.samples) {
    if (s.strain < from_strain - 1e-12) continue;
    const double total = s.total()(0, 1);
    step_s.push_back(s.step);
    strain_s.push_back(s.strain);
    sxy.push_back(total);
    sxy_c.push_back(s.contact(0, 1));
    sxy_f.push_back(s.fluid(0, 1));
    sxy_k.push_back(s.kinetic(0, 1));
    contact_fraction.push_back(s.contact(0, 1) / total);
    fluid_fraction.push_back(s.fluid(0, 1) / total);
  }
  std::optional<MeanError> contact_share, fluid_share;
  if (sxy.size() >= 2) {
    const std::size_t block = steady ? steady->block : 1;
    contact_share =
        analysis::derived_average({sxy_c, sxy}, block, [](const std::vector<double>& m) { return m[0] / m[1]; });
    fluid_share =
        analysis::derived_average({sxy_f, sxy}, block, [](const std::vector<double>& m) { return m[0] / m[1]; });
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();

  if (root) {
    std::filesystem::create_directories(out_dir);
    auto path = [&](const char* name) { return (std::filesystem::path(out_dir) / name).string(); };
    // Everything to temporary files first, renamed at the end: a failure leaves the earlier results as they were.
    io::AtomicFile fabric_csv(path("fabric.csv")), radial_csv(path("radial.csv")),
        correlation_csv(path("correlation.csv")), stress_csv(path("stress_contributions.csv")),
        json_file(path("analysis.json"));
    {
      auto& o = fabric_csv.stream();
      o.precision(17);
      o << "step,strain,contact_pairs,lubrication_pairs";
      for (const char* net : {"contact", "lubrication"})
        for (const char* c : {"xx", "xy", "xz", "yy", "yz", "zz"}) o << ',' << net << '_' << c;
      o << '\n';
      const int comps[6] = {0, 1, 2, 4, 5, 8};
      for (std::size_t q = 0; q < pair_frames.size(); ++q) {
        o << info.pair_step[pair_frames[q]] << ',' << gammadot * info.pair_time[pair_frames[q]] << ','
          << fabric_series[18][q] << ',' << fabric_series[19][q];
        for (int net = 0; net < 2; ++net)
          for (const int c : comps) {
            o << ',';
            if (fabric_series[static_cast<std::size_t>(18 + net)][q] > 0)  // empty network: no fabric
              o << fabric_series[static_cast<std::size_t>(9 * net + c)][q];
          }
        o << '\n';
      }
    }
    {
      auto& o = radial_csv.stream();
      o.precision(17);
      o << "theta,contact_force,lubrication_force,relative_velocity\n";
      const analysis::RadialSums layout(bins);
      for (std::size_t b = 0; b < bins; ++b)
        o << layout.centre(b) << ',' << contact_force[b] << ',' << lubrication_force[b] << ',' << velocity_share[b]
          << '\n';
    }
    {
      auto& o = correlation_csv.stream();
      o.precision(17);
      o << "r,c,pairs,fit\n";
      for (std::size_t b = 0; b < r_bins; ++b) {
        o << r_of[b] << ',';
        if (pairs[b] > 0) o << c_of_r[b];
        o << ',' << pairs[b] << ',';
        if (fit) o << fit->k * std::exp(-r_of[b] / fit->xi);
        o << '\n';
      }
    }
    {
      auto& o = stress_csv.stream();
      o.precision(17);
      o << "step,strain,sigma_xy,sigma_xy_contact,sigma_xy_fluid,sigma_xy_kinetic,contact_fraction,fluid_fraction\n";
      for (std::size_t k = 0; k < sxy.size(); ++k)
        o << step_s[k] << ',' << strain_s[k] << ',' << sxy[k] << ',' << sxy_c[k] << ',' << sxy_f[k] << ',' << sxy_k[k]
          << ',' << contact_fraction[k] << ',' << fluid_fraction[k] << '\n';
    }
    {
      io::JsonWriter json(json_file.stream());
      json.begin_object();
      json.value("input", std::filesystem::absolute(options.input).string());
      json.value("from_strain", from_strain);
      json.value("phi", info.phi).value("gammadot_hat", gammadot).value("eta_hat", eta);
      json.value("St", eta > 0 ? gammadot / eta : std::numeric_limits<double>::infinity());
      json.value("N", static_cast<std::int64_t>(n));
      json.value("ranks", static_cast<std::int64_t>(ranks)).value("seconds", seconds);
      json.begin_object("frames")
          .value("pair_frames", static_cast<std::int64_t>(pair_frames.size()))
          .value("first_pair_step", info.pair_step[pair_frames.front()])
          .value("last_pair_step", info.pair_step[pair_frames.back()])
          .value("velocity_frames", static_cast<std::int64_t>(windows * per_window))
          .value("first_velocity_step", info.frame_step[velocity_frames.front()])
          .value("window_time", window_time)
          .value("frames_per_window", static_cast<std::int64_t>(per_window))
          .value("windows", static_cast<std::int64_t>(windows))
          .end_object();
      json.begin_object("fabric");
      for (int net = 0; net < 2; ++net) {
        json.begin_object(net == 0 ? "contact" : "lubrication");
        if (network_empty[net]) {
          json.value("empty", true).end_object();
          continue;
        }
        json.begin_array("A");
        for (int a = 0; a < 3; ++a) {
          json.begin_array();
          for (int b = 0; b < 3; ++b) json.value("", fabric_mean[static_cast<std::size_t>(9 * net + 3 * a + b)].mean);
          json.end_array();
        }
        json.end_array();
        json.begin_array("A_stderr");
        for (int a = 0; a < 3; ++a) {
          json.begin_array();
          for (int b = 0; b < 3; ++b) json.value("", fabric_mean[static_cast<std::size_t>(9 * net + 3 * a + b)].error);
          json.end_array();
        }
        json.end_array();
        write_mean(json, "A12", fabric_mean[static_cast<std::size_t>(9 * net + 1)]);
        json.end_object();
      }
      json.end_object();
      json.begin_object("correlation");
      if (fit) {
        json.begin_object("xi")
            .value("mean", fit->xi)
            .value("stderr", fit->xi_error)
            .value("stderr_method", xi_error_method)
            .value("fit_covariance_stderr", xi_covariance_error)
            .end_object();
        json.value("k", fit->k).value("k_stderr", fit->k_error);
        json.begin_array("fit_range").value("", fit->r_min).value("", fit->r_max).end_array();
        json.value("fit_points", static_cast<std::int64_t>(fit->points));
      } else {
        json.value("fit_error", fit_error);
      }
      json.value("cell", options.cell).value("bin", options.bin);
      json.end_object();
      json.begin_object("stress");
      if (steady) {
        write_mean(json, "sigma_xy", steady->sigma_xy);
        write_mean(json, "pressure", steady->pressure);
        if (steady->mu) write_mean(json, "mu", *steady->mu);
        if (steady->i_v) write_mean(json, "I_V", *steady->i_v);
        if (steady->i_i) write_mean(json, "I_I", *steady->i_i);
      } else {
        json.value("error", steady_error);
      }
      if (contact_share) write_mean(json, "contact_fraction", *contact_share);
      if (fluid_share) write_mean(json, "fluid_fraction", *fluid_share);
      json.end_object();
      const analysis::ModelPressure model = analysis::model_pressure({info.phi, gammadot, eta}, {});
      json.begin_object("regime").value("name", regime.name).value("rule", regime.rule);
      json.value("model_pressure", model.total).end_object();
      json.end_object();
    }

    // analysis.h5: every result with its provenance.
    const std::string h5_tmp = path("analysis.h5") + ".tmp";
    try {
      const h5::Handle out = h5::create_file(h5_tmp, MPI_COMM_SELF);
      h5::write_attribute(out, "input", std::filesystem::absolute(options.input).string());
      h5::write_attribute(out, "from_strain", from_strain);
      h5::write_attribute(out, "regime", regime.name);
      h5::write_attribute(out, "regime_rule", regime.rule);
      auto write = [&](hid_t parent, const char* name, const std::vector<double>& v, std::vector<hsize_t> dims) {
        h5::write_rows(parent, name, H5T_IEEE_F64LE, dims, 0, dims[0], v.data(), H5T_NATIVE_DOUBLE);
      };
      auto write_ints = [&](hid_t parent, const char* name, const std::vector<std::int64_t>& v) {
        h5::write_rows(parent, name, H5T_STD_I64LE, {v.size()}, 0, v.size(), v.data(), H5T_NATIVE_INT64);
      };
      {
        const h5::Handle g = h5::create_group(out, "frames");
        std::vector<std::int64_t> pair_steps, velocity_steps;
        for (const auto k : pair_frames) pair_steps.push_back(info.pair_step[k]);
        for (std::size_t k = 0; k < windows * per_window; ++k)
          velocity_steps.push_back(info.frame_step[velocity_frames[k]]);
        write_ints(g, "pair_steps", pair_steps);
        write_ints(g, "velocity_steps", velocity_steps);
        h5::write_attribute(g, "window_time", window_time);
        h5::write_attribute(g, "frames_per_window", static_cast<std::int64_t>(per_window));
      }
      {
        const h5::Handle g = h5::create_group(out, "fabric");
        std::vector<double> contact(9 * pair_frames.size()), lubrication(9 * pair_frames.size());
        for (std::size_t q = 0; q < pair_frames.size(); ++q)
          for (std::size_t c = 0; c < 9; ++c) {
            contact[9 * q + c] = fabric_series[c][q];
            lubrication[9 * q + c] = fabric_series[9 + c][q];
          }
        write(g, "contact", contact, {pair_frames.size(), 3, 3});
        write(g, "lubrication", lubrication, {pair_frames.size(), 3, 3});
        write(g, "contact_pairs", fabric_series[18], {pair_frames.size()});
        write(g, "lubrication_pairs", fabric_series[19], {pair_frames.size()});
        std::vector<double> means(18), errors(18);
        for (std::size_t c = 0; c < 18; ++c) means[c] = fabric_mean[c].mean, errors[c] = fabric_mean[c].error;
        write(g, "mean", means, {2, 3, 3});
        write(g, "stderr", errors, {2, 3, 3});
      }
      {
        const h5::Handle g = h5::create_group(out, "radial");
        std::vector<double> theta(bins);
        const analysis::RadialSums layout(bins);
        for (std::size_t b = 0; b < bins; ++b) theta[b] = layout.centre(b);
        write(g, "theta", theta, {bins});
        write(g, "contact_force", contact_force, {bins});
        write(g, "lubrication_force", lubrication_force, {bins});
        write(g, "relative_velocity", velocity_share, {bins});
      }
      {
        const h5::Handle g = h5::create_group(out, "correlation");
        write(g, "r", r_of, {r_bins});
        write(g, "c", c_of_r, {r_bins});
        write(g, "pairs", pairs, {r_bins});
        if (fit) {
          h5::write_attribute(g, "xi", fit->xi);
          h5::write_attribute(g, "xi_stderr", fit->xi_error);
          h5::write_attribute(g, "xi_stderr_method", xi_error_method);
          h5::write_attribute(g, "k", fit->k);
          h5::write_attribute(g, "fit_r_min", fit->r_min);
          h5::write_attribute(g, "fit_r_max", fit->r_max);
        }
      }
      {
        const h5::Handle g = h5::create_group(out, "stress");
        write(g, "strain", strain_s, {strain_s.size()});
        write(g, "sigma_xy", sxy, {sxy.size()});
        write(g, "contact_fraction", contact_fraction, {contact_fraction.size()});
        write(g, "fluid_fraction", fluid_fraction, {fluid_fraction.size()});
      }
    } catch (...) {
      std::filesystem::remove(h5_tmp);
      throw;
    }
    for (auto* f : {&fabric_csv, &radial_csv, &correlation_csv, &stress_csv, &json_file}) f->commit();
    std::filesystem::rename(h5_tmp, path("analysis.h5"));

    std::printf("rheodem analyze: %s, strain >= %.3g: %zu pair frames, %zu velocity frames (%zu windows of %zu)\n",
                options.input.c_str(), from_strain, pair_frames.size(), windows * per_window, windows, per_window);
    std::printf("  contact fabric A_12      %.4g +- %.2g (%.0f contacts per frame)\n", fabric_mean[1].mean,
                fabric_mean[1].error,
                std::accumulate(fabric_series[18].begin(), fabric_series[18].end(), 0.0) /
                    static_cast<double>(pair_frames.size()));
    if (network_empty[1])
      std::printf("  lubrication fabric       empty network (no pairs with 0 < h <= %g d_ij)\n", info.scene.h_outer);
    else
      std::printf("  lubrication fabric A_12  %.4g +- %.2g\n", fabric_mean[10].mean, fabric_mean[10].error);
    if (fit)
      std::printf("  correlation length xi    %.4g +- %.2g d (fit over r in [%.2g, %.2g]; error: %s)\n", fit->xi,
                  fit->xi_error, fit->r_min, fit->r_max, xi_error_method.c_str());
    else
      std::printf("  correlation length: %s\n", fit_error.c_str());
    if (contact_share && fluid_share)
      std::printf("  sigma^C_xy/sigma_xy      %.4g +- %.2g\n  sigma^F_xy/sigma_xy      %.4g +- %.2g\n",
                  contact_share->mean, contact_share->error, fluid_share->mean, fluid_share->error);
    std::printf("  regime                   %s (%s)\n", regime.name.c_str(), regime.rule.c_str());
    std::printf(
        "rheodem analyze: wrote %s/analysis.h5, analysis.json, fabric.csv, radial.csv, correlation.csv, "
        "stress_contributions.csv in %.1f s\n",
        out_dir.c_str(), seconds);
    std::fflush(stdout);

    if (options.plots) {
      // The installed copy next to the executable, else the source tree's (app/BuildInfo.hpp).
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
  }
  MPI_Barrier(mpi.comm());
  return 0;
}

}  // namespace rheodem::app
