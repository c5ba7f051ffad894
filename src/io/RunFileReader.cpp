#include "io/RunFileReader.hpp"

#include <algorithm>
#include <numbers>
#include <stdexcept>
#include <string>

namespace rheodem::io {

namespace {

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

std::vector<core::Vec3> as_vectors(const std::vector<double>& flat) {
  std::vector<core::Vec3> out(flat.size() / 3);
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = {flat[3 * i], flat[3 * i + 1], flat[3 * i + 2]};
  return out;
}

void require_run_file(hid_t file, const std::string& path) {
  for (const char* needed :
       {"parameters/scene_resolved", "particles/all/id", "particles/all/diameter", "particles/all/position/value",
        "particles/all/velocity/value", "particles/all/box/edges/value", "observables/stress_total/value"})
    if (!h5::exists(file, needed)) throw h5::Error(path + " is not a rheodem run file (no " + needed + ")");
}

/// The particles, the box edges and tilt of every trajectory frame, and the volume fraction.
void read_particles_and_frames(hid_t file, const std::string& path, RunInfo& info) {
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
}

std::vector<core::StressSample> read_stress_samples(hid_t file) {
  const std::vector<std::int64_t> steps = read_ints(file, "observables/stress_total/step");
  const hsize_t s = steps.size();
  const auto contact = read_doubles(file, "observables/stress_contact/value", 0, s);
  const auto fluid = read_doubles(file, "observables/stress_fluid/value", 0, s);
  const auto kinetic = read_doubles(file, "observables/stress_kinetic/value", 0, s);
  const auto strain = read_doubles(file, "observables/strain/value", 0, s);
  const auto time = read_doubles(file, "observables/stress_total/time", 0, s);
  const auto contacts = read_ints(file, "observables/contacts/value");
  const auto lubricated = read_ints(file, "observables/lubricated_pairs/value");
  std::vector<core::StressSample> samples;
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
    samples.push_back(x);
  }
  return samples;
}

}  // namespace

double RunInfo::diameter_of(std::int64_t id) const {
  const auto it = std::lower_bound(ids.begin(), ids.end(), id);
  if (it == ids.end() || *it != id) throw std::runtime_error("pair record of unknown particle " + std::to_string(id));
  return diameters[static_cast<std::size_t>(it - ids.begin())];
}

RunInfo read_run_info(hid_t file, const std::string& path) {
  require_run_file(file, path);
  RunInfo info;
  info.scene = parse_scene(h5::read_string_dataset(file, "parameters/scene_resolved"),
                           path + " (parameters/scene_resolved)", {"initial.file=\"\""});
  info.dt = h5::read_double_attribute(h5::open_group(file, "parameters"), "dt");
  read_particles_and_frames(file, path, info);
  if (h5::exists(file, "pairs/step")) {
    info.pair_step = read_ints(file, "pairs/step");
    info.pair_offset = read_ints(file, "pairs/offset");
    info.pair_count = read_ints(file, "pairs/count");
    info.pair_time = read_doubles(file, "pairs/time", 0, info.pair_step.size());
  }
  info.samples = read_stress_samples(file);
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

TrajectoryReader::TrajectoryReader(hid_t file, std::size_t particles)
    : positions_(h5::open_dataset(file, "particles/all/position/value")),
      velocities_(h5::open_dataset(file, "particles/all/velocity/value")),
      particles_(particles) {}

TrajectoryFrame TrajectoryReader::frame(hsize_t k) const {
  const hsize_t n = particles_;
  std::vector<double> xs(3 * n), vs(3 * n);
  for (const auto& [set, out] : {std::pair<hid_t, double*>{positions_, xs.data()}, {velocities_, vs.data()}}) {
    const h5::Handle space(H5Dget_space(set), H5Sclose, "getting a dataset space");
    const hsize_t first[3] = {k, 0, 0}, count[3] = {1, n, 3};
    h5::check(H5Sselect_hyperslab(space, H5S_SELECT_SET, first, nullptr, count, nullptr), "selecting a frame");
    const hsize_t elements = 3 * n;
    const h5::Handle memory(H5Screate_simple(1, &elements, nullptr), H5Sclose, "creating a memory space");
    h5::check(H5Dread(set, H5T_NATIVE_DOUBLE, memory, space, H5P_DEFAULT, out), "reading a frame");
  }
  return {as_vectors(xs), as_vectors(vs)};
}

}  // namespace rheodem::io
