#include "io/Checkpoint.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <unordered_set>

#include "comm/MpiContext.hpp"
#include "io/Hdf5.hpp"
#include "io/StoredField.hpp"

namespace rheodem::io {

namespace {

#ifndef RHEODEM_VERSION
#define RHEODEM_VERSION "unknown"
#endif

// time, strain, σ^C (9), σ^F (9), σ^V (9), contacts, lubricated, the energy terms (8, in EnergySample order)
constexpr std::size_t kSampleWidth = 31 + core::EnergySample::kTerms;

std::vector<double> box_record(const core::BoxState& b) {
  return {
      b.lengths.x, b.lengths.y, b.lengths.z, b.tilt, b.shear_rate, b.total_strain, static_cast<double>(b.flip_count)};
}

core::BoxState box_from_record(const std::vector<double>& r) {
  core::BoxState b;
  b.lengths = {r[0], r[1], r[2]};
  b.tilt = r[3];
  b.shear_rate = r[4];
  b.total_strain = r[5];
  b.flip_count = std::isfinite(r[6]) && std::abs(r[6]) < 1e15 ? static_cast<long>(r[6]) : -1;
  return b;
}

/// The positions at the last rebuild: the one per-particle dataset besides the table's fields (the engine's own).
constexpr const char* kRebuildPositionName = "position_at_rebuild";

/// Every rank throws the first failing rank's message together (comm::first_error).
void agree(MPI_Comm comm, const std::string& error) {
  const std::string message = comm::first_error(comm, error);
  if (!message.empty()) throw CheckpointError(message);
}

std::string unusable(const std::string& path, const std::string& why) {
  return path + " is not a usable rheodem checkpoint: " + why;
}

/// Opens the file and checks that it is a checkpoint of a version this code reads.
h5::Handle open_checkpoint(MPI_Comm comm, const std::string& path) {
  std::string error;
  h5::Handle file;
  try {
    file = h5::open_file(path, comm, false);
    if (H5Aexists(file, "format") <= 0 || h5::read_string_attribute(file, "format") != kCheckpointFormat) {
      error = unusable(path, "an HDF5 file without the rheodem checkpoint layout (no format = \"" +
                                 std::string(kCheckpointFormat) + "\" attribute)");
    } else if (const std::int64_t version = h5::read_int_attribute(file, "format_version");
               version != kCheckpointVersion) {
      error = unusable(path, "format version " + std::to_string(version) + ", this rheodem reads version " +
                                 std::to_string(kCheckpointVersion));
    }
  } catch (const std::exception& e) {  // h5::Error, or a bad allocation from damaged sizes
    error = unusable(path, e.what());
  }
  agree(comm, error);
  return file;
}

CheckpointMeta read_meta(hid_t file) {
  CheckpointMeta meta;
  meta.scene_text = h5::read_string_dataset(file, "scene");
  meta.scene_resolved = h5::read_string_dataset(file, "scene_resolved");
  meta.scene_file = h5::read_string_attribute(file, "scene_file");
  meta.dt = h5::read_double_attribute(file, "dt");
  meta.step = h5::read_int_attribute(file, "step");
  meta.particles = h5::read_int_attribute(file, "particles");
  meta.ranks = h5::read_int_attribute(file, "ranks");
  meta.decomposition = h5::read_string_attribute(file, "decomposition");
  meta.run_id = h5::read_string_attribute(file, "run_id");
  if (meta.particles < 1 || meta.particles > (std::int64_t{1} << 40) || meta.ranks < 1 || meta.ranks > (1 << 24) ||
      meta.step < 0 || !(meta.dt > 0.0))
    throw h5::Error("implausible step, particle count, rank count or dt");
  return meta;
}

// ---- writing ----

/// A rank's block of rows in a dataset of all ranks' rows: rank r's block after those of ranks < r.
struct RankBlock {
  std::vector<std::int64_t> counts;  ///< rows of every rank
  hsize_t offset = 0, total = 0;
};
RankBlock rank_block(MPI_Comm comm, std::int64_t mine) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  RankBlock block;
  block.counts.assign(static_cast<std::size_t>(size), 0);
  MPI_Allgather(&mine, 1, MPI_INT64_T, block.counts.data(), 1, MPI_INT64_T, comm);
  std::int64_t offset = 0;
  for (int r = 0; r < rank; ++r) offset += block.counts[static_cast<std::size_t>(r)];
  std::int64_t total = 0;
  for (const auto k : block.counts) total += k;
  block.offset = static_cast<hsize_t>(offset), block.total = static_cast<hsize_t>(total);
  return block;
}

void write_rank_counts(hid_t group, const std::vector<std::int64_t>& counts, bool root) {
  h5::write_rows(group, "rank_counts", H5T_STD_I64LE, {counts.size()}, 0, root ? counts.size() : 0, counts.data(),
                 H5T_NATIVE_INT64, true);
}

void write_header(hid_t file, const core::SimulationCheckpoint& local, const CheckpointMeta& meta, int size,
                  bool root) {
  h5::write_attribute(file, "format", std::string(kCheckpointFormat));
  h5::write_attribute(file, "format_version", kCheckpointVersion);
  h5::write_attribute(file, "rheodem_version", std::string(RHEODEM_VERSION));
  h5::write_attribute(file, "scene_file", meta.scene_file);
  h5::write_attribute(file, "dt", meta.dt);
  h5::write_attribute(file, "step", local.step);
  h5::write_attribute(file, "rebuilds", local.rebuilds);
  h5::write_attribute(file, "ranks", static_cast<std::int64_t>(size));
  h5::write_attribute(file, "decomposition", meta.decomposition);
  h5::write_attribute(file, "run_id", meta.run_id);
  h5::write_attribute(file, "random_numbers",
                      std::string("none drawn after the initial packing (particles.seed): nothing to restore"));
  h5::write_string_dataset(file, "scene", meta.scene_text, root);
  h5::write_string_dataset(file, "scene_resolved", meta.scene_resolved, root);
}

void write_box(hid_t file, const core::SimulationCheckpoint& local, bool root) {
  const h5::Handle box = h5::create_group(file, "box");
  const std::vector<double> now = box_record(local.box), rebuild = box_record(local.rebuild_box);
  h5::write_rows(box, "now", H5T_IEEE_F64LE, {now.size()}, 0, root ? now.size() : 0, now.data(), H5T_NATIVE_DOUBLE,
                 true);
  h5::write_rows(box, "rebuild", H5T_IEEE_F64LE, {rebuild.size()}, 0, root ? rebuild.size() : 0, rebuild.data(),
                 H5T_NATIVE_DOUBLE, true);
}

/// The dataset `name` of all ranks' particles, this rank's rows [offset, offset + n) from values[0, n).
template <class T>
void write_particle_rows(hid_t particles, const char* name, const std::vector<T>& values, double scale,
                         const RankBlock& block, hsize_t n) {
  using S = StoredElement<T>;
  const auto numbers = to_stored(values, n, scale);
  h5::write_rows(particles, name, S::file_type(), stored_shape<T>(block.total), block.offset, n, numbers.data(),
                 S::memory_type(), true);
}

void write_particles(MPI_Comm comm, hid_t file, const core::SimulationCheckpoint& local, bool root) {
  const hsize_t n = local.particles.n_owned();
  const RankBlock block = rank_block(comm, static_cast<std::int64_t>(n));
  h5::write_attribute(file, "particles", static_cast<std::int64_t>(block.total));
  const h5::Handle particles = h5::create_group(file, "particles");
  write_rank_counts(particles, block.counts, root);
  core::for_each_particle_field([&](const auto& field, std::size_t) {
    if (field.transfers & core::kCheckpoint)
      write_particle_rows(particles, field.stored_name, local.particles.*field.data, field.stored_scale, block, n);
  });
  write_particle_rows(particles, kRebuildPositionName, local.x_rebuild, 1.0, block, n);
}

void write_contact_history(MPI_Comm comm, hid_t file, const core::SimulationCheckpoint& local, bool root) {
  const hsize_t m = local.history.size();
  const RankBlock block = rank_block(comm, static_cast<std::int64_t>(m));
  const h5::Handle history = h5::create_group(file, "contact_history");
  write_rank_counts(history, block.counts, root);
  std::vector<std::int64_t> pairs(2 * m);
  std::vector<double> values(3 * m);
  for (std::size_t k = 0; k < m; ++k) {
    const auto& [key, u] = local.history[k];
    pairs[2 * k] = key.first;
    pairs[2 * k + 1] = key.second;
    values[3 * k] = u.x, values[3 * k + 1] = u.y, values[3 * k + 2] = u.z;
  }
  h5::write_rows(history, "pair", H5T_STD_I64LE, {block.total, 2}, block.offset, m, pairs.data(), H5T_NATIVE_INT64,
                 true);
  h5::write_rows(history, "tangential_displacement", H5T_IEEE_F64LE, {block.total, 3}, block.offset, m, values.data(),
                 H5T_NATIVE_DOUBLE, true);
}

/// Per rank: the last force evaluation's largest overlap and its pair (checked at the next step).
void write_max_overlap(hid_t file, const core::SimulationCheckpoint& local, int rank, int size) {
  const double overlap[3] = {local.max_overlap, static_cast<double>(local.worst_i_id),
                             static_cast<double>(local.worst_j_id)};
  h5::write_rows(file, "max_overlap", H5T_IEEE_F64LE, {static_cast<hsize_t>(size), 3}, static_cast<hsize_t>(rank), 1,
                 overlap, H5T_NATIVE_DOUBLE, true);
}

void write_stress_samples(hid_t file, const std::vector<core::StressSample>& samples, bool root) {
  const hsize_t s = samples.size();
  std::vector<std::int64_t> sample_step(s);
  std::vector<double> sample_values(kSampleWidth * s);
  for (std::size_t k = 0; k < s; ++k) {
    const core::StressSample& x = samples[k];
    sample_step[k] = x.step;
    double* out = &sample_values[kSampleWidth * k];
    out[0] = x.time, out[1] = x.strain;
    std::copy(x.contact.t.begin(), x.contact.t.end(), out + 2);
    std::copy(x.fluid.t.begin(), x.fluid.t.end(), out + 11);
    std::copy(x.kinetic.t.begin(), x.kinetic.t.end(), out + 20);
    out[29] = static_cast<double>(x.contacts);
    out[30] = static_cast<double>(x.lubricated);
    const auto energy = x.energy.terms();
    std::copy(energy.begin(), energy.end(), out + 31);
  }
  const h5::Handle group = h5::create_group(file, "stress_samples");
  h5::write_rows(group, "step", H5T_STD_I64LE, {s}, 0, root ? s : 0, sample_step.data(), H5T_NATIVE_INT64, true);
  h5::write_rows(group, "value", H5T_IEEE_F64LE, {s, kSampleWidth}, 0, root ? s : 0, sample_values.data(),
                 H5T_NATIVE_DOUBLE, true);
}

void write_decomposition(hid_t file, const comm::DecompositionState& decomposition, bool root) {
  const h5::Handle dec = h5::create_group(file, "decomposition");
  h5::write_attribute(dec, "cells", std::span<const int>(decomposition.cells));
  h5::write_attribute(dec, "rebuilds_since_check", static_cast<std::int64_t>(decomposition.rebuilds_since_check));
  h5::write_attribute(dec, "repartitions", static_cast<std::int64_t>(decomposition.repartitions));
  const hsize_t cells = decomposition.rank_of_cell.size();
  h5::write_rows(dec, "rank_of_cell", H5T_STD_I32LE, {cells}, 0, root ? cells : 0, decomposition.rank_of_cell.data(),
                 H5T_NATIVE_INT, true);
}

/// Replaces `path` by the complete `tmp`, on disk first, so that not even a crash of the node loses both.
void replace_checkpoint(MPI_Comm comm, const std::string& tmp, const std::string& path, bool root) {
  MPI_Barrier(comm);
  if (root) {
    const int fd = ::open(tmp.c_str(), O_RDONLY);
    if (fd >= 0) {
      ::fsync(fd);
      ::close(fd);
    }
    std::filesystem::rename(tmp, path);
  }
  MPI_Barrier(comm);
}

// ---- reading ----

void require_shape(hid_t group, const std::string& name, const std::vector<hsize_t>& want) {
  if (h5::shape(group, name) != want) throw h5::Error(name + " does not have the shape this version writes");
}

/// The per-rank tables and the box records have the shapes of a file written on meta.ranks ranks.
void require_layout(hid_t file, const CheckpointMeta& meta) {
  const auto ranks_written = static_cast<hsize_t>(meta.ranks);
  require_shape(file, "max_overlap", {ranks_written, 3});
  require_shape(file, "particles/rank_counts", {ranks_written});
  require_shape(file, "contact_history/rank_counts", {ranks_written});
  require_shape(file, "box/now", {7});
  require_shape(file, "box/rebuild", {7});
}

bool is_valid_box(const core::BoxState& b) {
  return b.lengths.x > 0 && b.lengths.y > 0 && b.lengths.z > 0 && std::isfinite(b.lengths.x) &&
         std::isfinite(b.lengths.y) && std::isfinite(b.lengths.z) &&
         std::abs(b.tilt) <= 0.5 * b.lengths.x * (1.0 + 1e-9) + b.lengths.y && std::isfinite(b.shear_rate) &&
         std::isfinite(b.total_strain) && b.flip_count >= 0;
}

void read_boxes(hid_t file, core::SimulationCheckpoint& c) {
  const h5::Handle box = h5::open_group(file, "box");
  std::vector<double> record(7);
  h5::read_rows(box, "now", 0, 7, record.data(), H5T_NATIVE_DOUBLE);
  c.box = box_from_record(record);
  h5::read_rows(box, "rebuild", 0, 7, record.data(), H5T_NATIVE_DOUBLE);
  c.rebuild_box = box_from_record(record);
  for (const core::BoxState* b : {&c.box, &c.rebuild_box})
    if (!is_valid_box(*b)) throw h5::Error("the box it holds is not a valid sheared box");
}

/// The first row of `rank`'s block: the rows of the ranks before it.
hsize_t block_begin(const std::vector<std::int64_t>& counts, int rank) {
  hsize_t begin = 0;
  for (int r = 0; r < rank; ++r) begin += static_cast<hsize_t>(counts[static_cast<std::size_t>(r)]);
  return begin;
}

/// particles/rank_counts, checked against the particle count, and the shapes of the particle datasets.
std::vector<std::int64_t> read_particle_counts(hid_t particles, const CheckpointMeta& meta) {
  const auto n_total = static_cast<hsize_t>(meta.particles);
  std::vector<std::int64_t> counts(static_cast<std::size_t>(meta.ranks));
  h5::read_rows(particles, "rank_counts", 0, counts.size(), counts.data(), H5T_NATIVE_INT64);
  std::int64_t sum = 0;
  for (const auto k : counts) {
    if (k < 0 || k > meta.particles) throw h5::Error("particles/rank_counts holds " + std::to_string(k));
    sum += k;
  }
  if (sum != meta.particles)
    throw h5::Error("the rank blocks hold " + std::to_string(sum) + " particles, not " +
                    std::to_string(meta.particles));
  core::for_each_particle_field([&](const auto& field, std::size_t) {
    using T = typename std::remove_cvref_t<decltype(field)>::value_type;
    if (field.transfers & core::kCheckpoint) require_shape(particles, field.stored_name, stored_shape<T>(n_total));
  });
  require_shape(particles, kRebuildPositionName, stored_shape<core::Vec3>(n_total));
  return counts;
}

/// values[0, rows) from rows [begin, begin + rows) of the dataset `name`.
template <class T>
void read_particle_rows(hid_t particles, const char* name, hsize_t begin, hsize_t rows, double scale,
                        std::vector<T>& values) {
  using S = StoredElement<T>;
  std::vector<typename S::Number> numbers(rows * S::kWidth);
  h5::read_rows(particles, name, begin, rows, numbers.data(), S::memory_type());
  values.resize(rows);
  from_stored(values, 0, rows, std::move(numbers), scale);
}

/// Rows [begin, begin + rows) of the particle datasets.
struct ParticleRows {
  core::ParticleStore store;  ///< the fields the checkpoint keeps, and the masses derived from them
  std::vector<core::Vec3> x_rebuild;
};
ParticleRows read_particle_rows(hid_t particles, hsize_t begin, hsize_t rows) {
  ParticleRows p;
  p.store.append_owned(rows);
  core::for_each_particle_field([&](const auto& field, std::size_t) {
    if (field.transfers & core::kCheckpoint)
      read_particle_rows(particles, field.stored_name, begin, rows, field.stored_scale, p.store.*field.data);
  });
  read_particle_rows(particles, kRebuildPositionName, begin, rows, 1.0, p.x_rebuild);
  p.store.derive_masses();
  return p;
}

/// Throws unless every number particle i holds is finite and its diameter positive.
void check_particle(const ParticleRows& p, std::size_t i) {
  const core::ParticleStore& s = p.store;
  if (!(s.radius[i] > 0.0) || !std::isfinite(s.radius[i]))
    throw h5::Error("particle " + std::to_string(s.id[i]) + " has diameter " + std::to_string(2.0 * s.radius[i]));
  auto require_finite = [&](const core::Vec3& v, const char* name) {
    if (!std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z))
      throw h5::Error("particle " + std::to_string(s.id[i]) + " has a non-finite " + name);
  };
  core::for_each_particle_field([&](const auto& field, std::size_t) {
    using T = typename std::remove_cvref_t<decltype(field)>::value_type;
    if constexpr (std::is_same_v<T, core::Vec3>)
      if (field.transfers & core::kCheckpoint) require_finite((s.*field.data)[i], field.stored_name);
  });
  require_finite(p.x_rebuild[i], kRebuildPositionName);
}

/// Checks every row and keeps those of this rank (all of its block on the same layout, else those `owns` takes)
/// in `c`; returns the ids kept.
std::unordered_set<std::int64_t> keep_particles(ParticleRows p, bool same_layout,
                                                const std::function<bool(const core::Vec3&, const core::Box&)>& owns,
                                                core::SimulationCheckpoint& c) {
  const core::Box rebuild_box = core::Box::from_state(c.rebuild_box);
  std::unordered_set<std::int64_t> mine;
  std::vector<std::size_t> keep;
  for (std::size_t i = 0; i < p.store.n_owned(); ++i) {
    check_particle(p, i);
    if (!same_layout && !owns(p.x_rebuild[i], rebuild_box)) continue;
    const std::int64_t id = p.store.id[i];
    if (!mine.insert(id).second) throw h5::Error("particle id " + std::to_string(id) + " appears twice");
    keep.push_back(i);
  }
  p.store.keep_owned(keep);
  c.particles = std::move(p.store);
  for (const std::size_t i : keep) c.x_rebuild.push_back(p.x_rebuild[i]);
  return mine;
}

std::unordered_set<std::int64_t> read_particles(hid_t file, const CheckpointMeta& meta, int rank, bool same_layout,
                                                const std::function<bool(const core::Vec3&, const core::Box&)>& owns,
                                                core::SimulationCheckpoint& c) {
  const h5::Handle particles = h5::open_group(file, "particles");
  const std::vector<std::int64_t> counts = read_particle_counts(particles, meta);
  hsize_t begin = 0, rows = static_cast<hsize_t>(meta.particles);
  if (same_layout) {
    begin = block_begin(counts, rank);
    rows = static_cast<hsize_t>(counts[static_cast<std::size_t>(rank)]);
  }
  return keep_particles(read_particle_rows(particles, begin, rows), same_layout, owns, c);
}

/// The history entries of the particles kept (`mine`, the pair's smaller id).
void read_contact_history(hid_t file, const CheckpointMeta& meta, int rank, bool same_layout,
                          const std::unordered_set<std::int64_t>& mine, core::SimulationCheckpoint& c) {
  const h5::Handle history = h5::open_group(file, "contact_history");
  std::vector<std::int64_t> h_counts(static_cast<std::size_t>(meta.ranks));
  h5::read_rows(history, "rank_counts", 0, h_counts.size(), h_counts.data(), H5T_NATIVE_INT64);
  hsize_t h_begin = 0, h_rows = 0;
  for (const auto k : h_counts) {
    if (k < 0 || k > 64 * meta.particles) throw h5::Error("contact_history/rank_counts holds " + std::to_string(k));
    h_rows += static_cast<hsize_t>(k);
  }
  require_shape(history, "pair", {h_rows, 2});
  require_shape(history, "tangential_displacement", {h_rows, 3});
  if (same_layout) {
    h_begin = block_begin(h_counts, rank);
    h_rows = static_cast<hsize_t>(h_counts[static_cast<std::size_t>(rank)]);
  }
  std::vector<std::int64_t> pairs(2 * h_rows);
  std::vector<double> values(3 * h_rows);
  h5::read_rows(history, "pair", h_begin, h_rows, pairs.data(), H5T_NATIVE_INT64);
  h5::read_rows(history, "tangential_displacement", h_begin, h_rows, values.data(), H5T_NATIVE_DOUBLE);
  for (std::size_t k = 0; k < h_rows; ++k) {
    if (!mine.count(pairs[2 * k])) {
      if (same_layout) throw h5::Error("a contact-history entry of a particle the rank does not own");
      continue;
    }
    c.history.push_back({core::pair_key(pairs[2 * k], pairs[2 * k + 1]),
                         core::Vec3{values[3 * k], values[3 * k + 1], values[3 * k + 2]}});
  }
}

void read_max_overlap(hid_t file, const CheckpointMeta& meta, int rank, bool same_layout,
                      core::SimulationCheckpoint& c) {
  std::vector<double> overlap(3 * static_cast<std::size_t>(meta.ranks));
  h5::read_rows(file, "max_overlap", 0, static_cast<hsize_t>(meta.ranks), overlap.data(), H5T_NATIVE_DOUBLE);
  // On another layout every rank gets the largest; the one owning its pair keeps it (core::Simulation).
  std::size_t worst = same_layout ? static_cast<std::size_t>(rank) : 0;
  if (!same_layout)
    for (std::size_t r = 0; r < static_cast<std::size_t>(meta.ranks); ++r)
      if (overlap[3 * r] > overlap[3 * worst]) worst = r;
  c.max_overlap = overlap[3 * worst];
  c.worst_i_id = static_cast<std::int64_t>(overlap[3 * worst + 1]);
  c.worst_j_id = static_cast<std::int64_t>(overlap[3 * worst + 2]);
}

std::vector<core::StressSample> read_stress_samples(hid_t file) {
  const h5::Handle samples = h5::open_group(file, "stress_samples");
  const auto sample_shape = h5::shape(samples, "step");
  if (sample_shape.size() != 1) throw h5::Error("stress_samples/step is not a list");
  const hsize_t s = sample_shape[0];
  require_shape(samples, "value", {s, kSampleWidth});
  std::vector<std::int64_t> sample_step(s);
  std::vector<double> sample_values(kSampleWidth * s);
  h5::read_rows(samples, "step", 0, s, sample_step.data(), H5T_NATIVE_INT64);
  h5::read_rows(samples, "value", 0, s, sample_values.data(), H5T_NATIVE_DOUBLE);
  std::vector<core::StressSample> out;
  for (std::size_t k = 0; k < s; ++k) {
    core::StressSample x;
    const double* in = &sample_values[kSampleWidth * k];
    x.step = sample_step[k];
    x.time = in[0], x.strain = in[1];
    std::copy(in + 2, in + 11, x.contact.t.begin());
    std::copy(in + 11, in + 20, x.fluid.t.begin());
    std::copy(in + 20, in + 29, x.kinetic.t.begin());
    x.contacts = static_cast<std::int64_t>(in[29]);
    x.lubricated = static_cast<std::int64_t>(in[30]);
    x.energy = core::EnergySample::from_terms(in + 31);
    out.push_back(x);
  }
  return out;
}

comm::DecompositionState read_decomposition(hid_t file) {
  comm::DecompositionState d;
  const h5::Handle dec = h5::open_group(file, "decomposition");
  d.rebuilds_since_check = static_cast<int>(h5::read_int_attribute(dec, "rebuilds_since_check"));
  d.repartitions = static_cast<int>(h5::read_int_attribute(dec, "repartitions"));
  {
    const h5::Handle a(H5Aopen(dec, "cells", H5P_DEFAULT), H5Aclose, "opening attribute cells");
    const h5::Handle space(H5Aget_space(a), H5Sclose, "reading the shape of attribute cells");
    if (H5Sget_simple_extent_npoints(space) != 3) throw h5::Error("decomposition/cells is not 3 numbers");
    h5::check(H5Aread(a, H5T_NATIVE_INT, d.cells.data()), "reading attribute cells");
  }
  const auto cell_shape = h5::shape(dec, "rank_of_cell");
  if (cell_shape.size() != 1) throw h5::Error("decomposition/rank_of_cell is not a list");
  const hsize_t cells = cell_shape[0];
  d.rank_of_cell.resize(cells);
  h5::read_rows(dec, "rank_of_cell", 0, cells, d.rank_of_cell.data(), H5T_NATIVE_INT);
  return d;
}

/// This rank's share of the state in `file`, checked; throws h5::Error (or a bad allocation) naming what is wrong.
void read_state(hid_t file, const CheckpointMeta& meta, int rank, int size, bool keep_layout,
                const std::function<bool(const core::Vec3&, const core::Box&)>& owns, RestoredState& out) {
  require_layout(file, meta);
  core::SimulationCheckpoint& c = out.local;
  c.step = meta.step;
  c.rebuilds = h5::read_int_attribute(file, "rebuilds");
  read_boxes(file, c);
  out.same_layout = meta.ranks == size && keep_layout;
  const std::unordered_set<std::int64_t> mine = read_particles(file, meta, rank, out.same_layout, owns, c);
  read_contact_history(file, meta, rank, out.same_layout, mine, c);
  read_max_overlap(file, meta, rank, out.same_layout, c);
  c.samples = read_stress_samples(file);
  out.decomposition = read_decomposition(file);
}

}  // namespace

void write_checkpoint(MPI_Comm comm, const std::string& path, const core::SimulationCheckpoint& local,
                      const CheckpointMeta& meta, const comm::DecompositionState& decomposition) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  const bool root = rank == 0;
  const std::string tmp = path + ".tmp";
  {
    const h5::Handle file = h5::create_file(tmp, comm);
    write_header(file, local, meta, size, root);
    write_box(file, local, root);
    write_particles(comm, file, local, root);
    write_contact_history(comm, file, local, root);
    write_max_overlap(file, local, rank, size);
    write_stress_samples(file, local.samples, root);
    write_decomposition(file, decomposition, root);
  }  // closed (collectively) before it is renamed
  replace_checkpoint(comm, tmp, path, root);
}

CheckpointMeta read_checkpoint_meta(MPI_Comm comm, const std::string& path) {
  const h5::Handle file = open_checkpoint(comm, path);
  std::string error;
  CheckpointMeta meta;
  try {
    meta = read_meta(file);
  } catch (const std::exception& e) {  // h5::Error, or a bad allocation from damaged sizes
    error = unusable(path, e.what());
  }
  agree(comm, error);
  return meta;
}

RestoredState read_checkpoint(MPI_Comm comm, const std::string& path,
                              const std::function<bool(const core::Vec3&, const core::Box&)>& owns, bool keep_layout) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  const h5::Handle file = open_checkpoint(comm, path);
  RestoredState out;
  std::string error;
  std::int64_t expected = 0;
  try {
    const CheckpointMeta meta = read_meta(file);
    expected = meta.particles;
    read_state(file, meta, rank, size, keep_layout, owns, out);
  } catch (const std::exception& e) {  // h5::Error, or a bad allocation from damaged sizes
    error = unusable(path, e.what());
  }
  agree(comm, error);
  // Every particle must have found exactly one owner.
  std::int64_t kept = static_cast<std::int64_t>(out.local.particles.n_owned()), total = 0;
  MPI_Allreduce(&kept, &total, 1, MPI_INT64_T, MPI_SUM, comm);
  if (total != expected)
    throw CheckpointError(
        unusable(path, std::to_string(total) + " of its " + std::to_string(expected) + " particles found an owner"));
  return out;
}

}  // namespace rheodem::io
