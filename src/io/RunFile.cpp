#include "io/RunFile.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <numeric>
#include <set>

#include "io/StoredField.hpp"

namespace rheodem::io {

namespace {

#ifndef RHEODEM_VERSION
#define RHEODEM_VERSION "unknown"
#endif

/// The name of the first field of the frames: its series' steps and times are the frames'.
constexpr const char* first_frame_field() {
  const char* name = nullptr;
  core::for_each_particle_field([&](const auto& field, std::size_t) {
    if (!name && (field.transfers & core::kFrames)) name = field.stored_name;
  });
  return name;
}

/// Column `offset` .. offset + width − 1 of `rows` records of `record` numbers, as numbers of type N, into `out`.
template <class N>
const N* column_of(const std::vector<double>& rows, std::size_t n, std::size_t record, std::size_t offset,
                   std::size_t width, std::vector<N>& out) {
  out.resize(width * n);
  for (std::size_t r = 0; r < n; ++r)
    for (std::size_t a = 0; a < width; ++a) out[width * r + a] = static_cast<N>(rows[r * record + offset + a]);
  return out.data();
}

std::vector<double> allgather(MPI_Comm comm, const std::vector<double>& mine) {
  int size = 1;
  MPI_Comm_size(comm, &size);
  int n = static_cast<int>(mine.size());
  std::vector<int> counts(static_cast<std::size_t>(size)), offsets(static_cast<std::size_t>(size), 0);
  MPI_Allgather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, comm);
  std::partial_sum(counts.begin(), counts.end() - 1, offsets.begin() + 1);
  std::vector<double> all(static_cast<std::size_t>(offsets.back() + counts.back()));
  MPI_Allgatherv(mine.data(), n, MPI_DOUBLE, all.data(), counts.data(), offsets.data(), MPI_DOUBLE, comm);
  return all;
}

}  // namespace

RunFile::Series RunFile::make_series(hid_t parent, const std::string& name, hid_t type, std::vector<hsize_t> record) {
  const h5::Handle group = h5::create_group(parent, name);
  Series s;
  s.step = h5::AppendableDataset(group, "step", H5T_STD_I64LE, {});
  s.time = h5::AppendableDataset(group, "time", H5T_IEEE_F64LE, {});
  s.value = h5::AppendableDataset(group, "value", type, std::move(record));
  return s;
}

void RunFile::append_time(Series& s, std::int64_t step, double time) {
  const hsize_t mine = rank_ == 0 ? 1 : 0;
  s.step.append(&step, 0, mine, H5T_NATIVE_INT64);
  s.time.append(&time, 0, mine, H5T_NATIVE_DOUBLE);
}

void RunFile::set_rows(const core::ParticleStore& store) {
  // The id table: every id once, ascending. Exchanged as doubles (exact up to 2^53).
  std::vector<double> mine;
  for (std::size_t i = 0; i < store.n_owned(); ++i) mine.push_back(static_cast<double>(store.id[i]));
  for (const double id : allgather(comm_, mine)) ids_.push_back(static_cast<std::int64_t>(id));
  std::sort(ids_.begin(), ids_.end());
  if (std::adjacent_find(ids_.begin(), ids_.end()) != ids_.end())
    throw h5::Error(path_ + ": particle ids are not unique");
  const std::size_t n = ids_.size();
  row_begin_ = n * static_cast<std::size_t>(rank_) / static_cast<std::size_t>(size_);
  row_end_ = n * static_cast<std::size_t>(rank_ + 1) / static_cast<std::size_t>(size_);
}

std::string RunFile::reopen_problem(const std::string& path, const std::string& run_id, std::size_t particles) {
  try {
    const h5::Handle file = h5::open_file(path, MPI_COMM_SELF, false);
    for (const char* needed :
         {"parameters", "particles/all/id", "particles/all/position/step", "observables/stress_total"})
      if (!h5::exists(file, needed)) return path + " is not a rheodem run file (no " + needed + ")";
    const h5::Handle parameters = h5::open_group(file, "parameters");
    const std::string id =
        H5Aexists(parameters, "run_id") > 0 ? h5::read_string_attribute(parameters, "run_id") : std::string();
    if (id != run_id) return path + " belongs to another run (run_id " + id + ", the checkpoint's is " + run_id + ")";
    if (h5::shape(file, "particles/all/id") != std::vector<hsize_t>{particles})
      return path + " holds another number of particles than the checkpoint";
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

RunFile::RunFile(MPI_Comm comm, const std::string& path, const core::ParticleStore& store,
                 std::int64_t observables_every)
    : comm_(comm),
      path_(path),
      observables_every_(std::max<std::int64_t>(1, observables_every)),
      frame_exchange_(comm),
      pair_exchange_(comm) {
  MPI_Comm_rank(comm_, &rank_);
  MPI_Comm_size(comm_, &size_);
  set_rows(store);
}

RunFile::Series RunFile::open_series(hid_t parent, const std::string& name, std::int64_t resume_step) {
  const h5::Handle group = h5::open_group(parent, name);
  const hsize_t records = h5::shape(group, "step").at(0);
  std::vector<std::int64_t> steps(records);
  h5::read_rows(group, "step", 0, records, steps.data(), H5T_NATIVE_INT64);
  // Steps ascend: keep those up to the checkpoint, and no more than every part of the series holds (a run killed
  // between extending its step and its value leaves them one record apart).
  const hsize_t complete = std::min({records, h5::shape(group, "time").at(0), h5::shape(group, "value").at(0)});
  const auto keep = std::min(
      complete, static_cast<hsize_t>(std::upper_bound(steps.begin(), steps.end(), resume_step) - steps.begin()));
  Series s;
  s.step = h5::AppendableDataset::open(group, "step", keep);
  s.time = h5::AppendableDataset::open(group, "time", keep);
  s.value = h5::AppendableDataset::open(group, "value", keep);
  return s;
}

RunFile::RunFile(MPI_Comm comm, const std::string& path, const core::ParticleStore& store, const RunFileInfo& info,
                 std::int64_t resume_step)
    : RunFile(comm, path, store, info.observables_every) {
  file_ = h5::open_file(path, comm_, true);
  if (!h5::exists(file_, "particles/all/id") || !h5::exists(file_, "observables/stress_total"))
    throw h5::Error(path + ": not a rheodem run file");
  std::vector<std::int64_t> ids(ids_.size());
  if (h5::shape(file_, "particles/all/id") != std::vector<hsize_t>{ids_.size()})
    throw h5::Error(path + ": holds another number of particles than the checkpoint");
  h5::read_rows(file_, "particles/all/id", 0, ids.size(), ids.data(), H5T_NATIVE_INT64);
  if (ids != ids_) throw h5::Error(path + ": holds other particle ids than the checkpoint");
  {  // parameters/ describe the run as it goes on from here
    const h5::Handle parameters = h5::open_group(file_, "parameters");
    h5::write_attribute(parameters, "ranks", static_cast<std::int64_t>(size_));
    h5::write_attribute(parameters, "trajectory_every", info.trajectory_every);
    h5::write_attribute(parameters, "observables_every", observables_every_);
    h5::write_attribute(parameters, "restarted_at_step", resume_step);
  }
  const h5::Handle all = h5::open_group(file_, "particles/all");
  const h5::Handle box = h5::open_group(all, "box");
  box_ = open_series(box, "edges", resume_step);
  core::for_each_particle_field([&](const auto& field, std::size_t) {
    if (field.transfers & core::kFrames) frame_series_.push_back(open_series(all, field.stored_name, resume_step));
  });
  const Series& first = frame_series_.front();
  frames_ = static_cast<std::int64_t>(first.step.records());
  frame_times_.resize(static_cast<std::size_t>(frames_));
  h5::read_rows(all, std::string(first_frame_field()) + "/time", 0, first.time.records(), frame_times_.data(),
                H5T_NATIVE_DOUBLE);
  const h5::Handle observables = h5::open_group(file_, "observables");
  stress_contact_ = open_series(observables, "stress_contact", resume_step);
  stress_fluid_ = open_series(observables, "stress_fluid", resume_step);
  stress_kinetic_ = open_series(observables, "stress_kinetic", resume_step);
  stress_total_ = open_series(observables, "stress_total", resume_step);
  strain_ = open_series(observables, "strain", resume_step);
  contacts_ = open_series(observables, "contacts", resume_step);
  lubricated_ = open_series(observables, "lubricated_pairs", resume_step);
  energy_ = open_series(observables, "energy", resume_step);
  if (h5::exists(file_, "pairs")) {
    const h5::Handle group = h5::open_group(file_, "pairs");
    hsize_t frames = h5::shape(group, "step").at(0);
    for (const char* part : {"time", "offset", "count"}) frames = std::min(frames, h5::shape(group, part).at(0));
    std::vector<std::int64_t> steps(frames), offsets(frames), counts(frames);
    h5::read_rows(group, "step", 0, frames, steps.data(), H5T_NATIVE_INT64);
    h5::read_rows(group, "offset", 0, frames, offsets.data(), H5T_NATIVE_INT64);
    h5::read_rows(group, "count", 0, frames, counts.data(), H5T_NATIVE_INT64);
    auto keep = static_cast<hsize_t>(std::upper_bound(steps.begin(), steps.end(), resume_step) - steps.begin());
    // A frame counts only when every row dataset holds all its rows.
    hsize_t stored = h5::shape(group, "id").at(0);
    for (const char* part :
         {"normal", "gap", "contact_force", "lubrication_force", "relative_velocity", "tangential_displacement"})
      stored = std::min(stored, h5::shape(group, part).at(0));
    while (keep > 0 && static_cast<hsize_t>(offsets[keep - 1] + counts[keep - 1]) > stored) --keep;
    const auto rows = static_cast<hsize_t>(keep > 0 ? offsets[keep - 1] + counts[keep - 1] : 0);
    pairs_.step = h5::AppendableDataset::open(group, "step", keep);
    pairs_.time = h5::AppendableDataset::open(group, "time", keep);
    pairs_.offset = h5::AppendableDataset::open(group, "offset", keep);
    pairs_.count = h5::AppendableDataset::open(group, "count", keep);
    pairs_.id = h5::GrowingRows::open(group, "id", rows);
    pairs_.normal = h5::GrowingRows::open(group, "normal", rows);
    pairs_.gap = h5::GrowingRows::open(group, "gap", rows);
    pairs_.contact_force = h5::GrowingRows::open(group, "contact_force", rows);
    pairs_.lubrication_force = h5::GrowingRows::open(group, "lubrication_force", rows);
    pairs_.relative_velocity = h5::GrowingRows::open(group, "relative_velocity", rows);
    pairs_.tangential_displacement = h5::GrowingRows::open(group, "tangential_displacement", rows);
    has_pairs_ = true;
    pair_frames_ = static_cast<std::int64_t>(keep);
  } else if (info.pairs_every > 0) {
    create_pairs(info.pairs_every);
  }
  last_observable_step_ = -1;
  const hsize_t kept = stress_total_.step.records();
  if (kept > 0) {
    h5::read_rows(observables, "stress_total/step", kept - 1, 1, &last_observable_step_, H5T_NATIVE_INT64);
  }
  flush();
}

RunFile::RunFile(MPI_Comm comm, const std::string& path, const core::ParticleStore& store, const RunFileInfo& info)
    : RunFile(comm, path, store, info.observables_every) {
  const std::size_t n = ids_.size();
  const hsize_t rows = row_end_ - row_begin_;

  file_ = h5::create_file(path, comm_);

  {  // h5md/: the H5MD version, author and creating program
    const h5::Handle h5md = h5::create_group(file_, "h5md");
    const int version[2] = {1, 1};
    h5::write_attribute(h5md, "version", std::span<const int>(version));
    const h5::Handle author = h5::create_group(h5md, "author");
    const char* user = std::getenv("USER");
    h5::write_attribute(author, "name", std::string(user && *user ? user : "unknown"));
    const h5::Handle creator = h5::create_group(h5md, "creator");
    h5::write_attribute(creator, "name", std::string("rheodem"));
    h5::write_attribute(creator, "version", std::string(RHEODEM_VERSION));
  }
  {  // parameters/: the scene as given and as resolved, and how the run was made
    const h5::Handle parameters = h5::create_group(file_, "parameters");
    h5::write_string_dataset(parameters, "scene", info.scene_text, rank_ == 0);
    h5::write_string_dataset(parameters, "scene_resolved", info.scene_resolved, rank_ == 0);
    h5::write_attribute(parameters, "scene_file", info.scene_file);
    h5::write_attribute(parameters, "rheodem_version", std::string(RHEODEM_VERSION));
    h5::write_attribute(parameters, "ranks", static_cast<std::int64_t>(size_));
    h5::write_attribute(parameters, "run_id", info.run_id);
    h5::write_attribute(parameters, "dt", info.dt);
    h5::write_attribute(parameters, "trajectory_every", info.trajectory_every);
    h5::write_attribute(parameters, "observables_every", observables_every_);
  }

  const h5::Handle particles = h5::create_group(file_, "particles");
  const h5::Handle all = h5::create_group(particles, "all");
  {
    const h5::Handle box = h5::create_group(all, "box");
    h5::write_attribute(box, "dimension", std::int64_t{3});
    const std::string periodic[3] = {"periodic", "periodic", "periodic"};
    h5::write_attribute(box, "boundary", std::span<const std::string>(periodic));
    box_ = make_series(box, "edges", H5T_IEEE_F64LE, {3, 3});
  }
  core::for_each_particle_field([&](const auto& field, std::size_t) {
    using T = typename std::remove_cvref_t<decltype(field)>::value_type;
    using S = StoredElement<T>;
    if (field.transfers & core::kFrames)
      frame_series_.push_back(make_series(all, field.stored_name, S::file_type(), stored_shape<T>(n)));
  });

  // Time-independent (H5MD time-independent data, plain [N] datasets, each rank its rows): the kRunFileConstant
  // fields (id, diameter) and species (index of the diameter among the distinct diameters, ascending).
  constexpr std::size_t kConstantWidth = stored_width(core::kRunFileConstant);
  const std::vector<double> constant =
      to_writers(store, kConstantWidth, [](const core::ParticleStore& s, std::size_t i, double* out) {
        stored_record(s, core::kRunFileConstant, i, out);
      });
  std::size_t offset = 0;
  core::for_each_particle_field([&](const auto& field, std::size_t) {
    using T = typename std::remove_cvref_t<decltype(field)>::value_type;
    using S = StoredElement<T>;
    if (!(field.transfers & core::kRunFileConstant)) return;
    std::vector<typename S::Number> column;
    h5::write_rows(all, field.stored_name, S::file_type(), stored_shape<T>(n), row_begin_, rows,
                   column_of(constant, rows, kConstantWidth, offset, S::kWidth, column), S::memory_type());
    offset += S::kWidth;
  });
  std::vector<double> diameter;
  column_of(constant, rows, kConstantWidth, stored_offset(core::kRunFileConstant, core::field_bit("radius")), 1,
            diameter);
  const std::vector<double> every_diameter = allgather(comm_, diameter);
  std::set<double> distinct(every_diameter.begin(), every_diameter.end());
  const std::vector<double> sizes(distinct.begin(), distinct.end());
  std::vector<std::int32_t> species(rows);
  for (std::size_t k = 0; k < rows; ++k)
    species[k] = static_cast<std::int32_t>(std::lower_bound(sizes.begin(), sizes.end(), diameter[k]) - sizes.begin());
  h5::write_rows(all, "species", H5T_STD_I32LE, {n}, row_begin_, rows, species.data(), H5T_NATIVE_INT32);

  const h5::Handle observables = h5::create_group(file_, "observables");
  stress_contact_ = make_series(observables, "stress_contact", H5T_IEEE_F64LE, {3, 3});
  stress_fluid_ = make_series(observables, "stress_fluid", H5T_IEEE_F64LE, {3, 3});
  stress_kinetic_ = make_series(observables, "stress_kinetic", H5T_IEEE_F64LE, {3, 3});
  stress_total_ = make_series(observables, "stress_total", H5T_IEEE_F64LE, {3, 3});
  strain_ = make_series(observables, "strain", H5T_IEEE_F64LE, {});
  contacts_ = make_series(observables, "contacts", H5T_STD_I64LE, {});
  lubricated_ = make_series(observables, "lubricated_pairs", H5T_STD_I64LE, {});
  energy_ = make_series(observables, "energy", H5T_IEEE_F64LE, {8});
  if (info.pairs_every > 0) create_pairs(info.pairs_every);
  flush();
}

void RunFile::create_pairs(std::int64_t every) {
  const h5::Handle group = h5::create_group(file_, "pairs");
  h5::write_attribute(group, "every", every);
  pairs_.step = h5::AppendableDataset(group, "step", H5T_STD_I64LE, {});
  pairs_.time = h5::AppendableDataset(group, "time", H5T_IEEE_F64LE, {});
  pairs_.offset = h5::AppendableDataset(group, "offset", H5T_STD_I64LE, {});
  pairs_.count = h5::AppendableDataset(group, "count", H5T_STD_I64LE, {});
  pairs_.id = h5::GrowingRows(group, "id", H5T_STD_I64LE, {2});
  pairs_.normal = h5::GrowingRows(group, "normal", H5T_IEEE_F64LE, {3});
  pairs_.gap = h5::GrowingRows(group, "gap", H5T_IEEE_F64LE, {});
  pairs_.contact_force = h5::GrowingRows(group, "contact_force", H5T_IEEE_F64LE, {3});
  pairs_.lubrication_force = h5::GrowingRows(group, "lubrication_force", H5T_IEEE_F64LE, {3});
  pairs_.relative_velocity = h5::GrowingRows(group, "relative_velocity", H5T_IEEE_F64LE, {3});
  pairs_.tangential_displacement = h5::GrowingRows(group, "tangential_displacement", H5T_IEEE_F64LE, {3});
  has_pairs_ = true;
}

void RunFile::write_pairs(std::int64_t step, double time, std::span<const core::PairRecord> local) {
  if (!has_pairs_) throw h5::Error(path_ + ": pair records were not enabled when the file was made");
  // To the writer of id_i's particle row (contiguous id ranges), then sorted: the frame is in (id_i, id_j) order.
  constexpr std::size_t kWidth = 18;
  std::vector<int> dest(local.size());
  for (std::size_t k = 0; k < local.size(); ++k) {
    const auto row = static_cast<std::size_t>(std::lower_bound(ids_.begin(), ids_.end(), local[k].id_i) - ids_.begin());
    dest[k] = writer_of(std::min(row, ids_.size() - 1));
  }
  pair_exchange_.plan(dest, kWidth);
  for (std::size_t k = 0; k < local.size(); ++k) {
    const core::PairRecord& r = local[k];
    double* p = pair_exchange_.slot(k);
    *p++ = static_cast<double>(r.id_i), *p++ = static_cast<double>(r.id_j);
    for (const core::Vec3* v :
         {&r.normal, &r.contact_force, &r.lubrication_force, &r.relative_velocity, &r.tangential_displacement})
      *p++ = v->x, *p++ = v->y, *p++ = v->z;
    *p = r.gap;
  }
  const std::vector<double>& received = pair_exchange_.exchange();
  const std::size_t n = received.size() / kWidth;
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  auto key = [&](std::size_t k) { return std::pair<double, double>{received[k * kWidth], received[k * kWidth + 1]}; };
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return key(a) < key(b); });

  std::int64_t mine = static_cast<std::int64_t>(n), before = 0, total = 0;
  MPI_Exscan(&mine, &before, 1, MPI_INT64_T, MPI_SUM, comm_);
  if (rank_ == 0) before = 0;
  MPI_Allreduce(&mine, &total, 1, MPI_INT64_T, MPI_SUM, comm_);
  std::vector<std::int64_t> ids(2 * n);
  std::vector<double> gap(n), column(3 * n);
  for (std::size_t q = 0; q < n; ++q) {
    const double* p = &received[order[q] * kWidth];
    ids[2 * q] = static_cast<std::int64_t>(p[0]), ids[2 * q + 1] = static_cast<std::int64_t>(p[1]);
    gap[q] = p[17];
  }
  const auto offset = static_cast<hsize_t>(before), rows = static_cast<hsize_t>(n), all = static_cast<hsize_t>(total);
  const std::int64_t first_row = static_cast<std::int64_t>(pairs_.id.rows());
  pairs_.id.append(ids.data(), offset, rows, all, H5T_NATIVE_INT64);
  pairs_.gap.append(gap.data(), offset, rows, all, H5T_NATIVE_DOUBLE);
  h5::GrowingRows* vectors[5] = {&pairs_.normal, &pairs_.contact_force, &pairs_.lubrication_force,
                                 &pairs_.relative_velocity, &pairs_.tangential_displacement};
  for (std::size_t f = 0; f < 5; ++f) {
    for (std::size_t q = 0; q < n; ++q)
      for (std::size_t a = 0; a < 3; ++a) column[3 * q + a] = received[order[q] * kWidth + 2 + 3 * f + a];
    vectors[f]->append(column.data(), offset, rows, all, H5T_NATIVE_DOUBLE);
  }
  const hsize_t one = rank_ == 0 ? 1 : 0;
  pairs_.step.append(&step, 0, one, H5T_NATIVE_INT64);
  pairs_.time.append(&time, 0, one, H5T_NATIVE_DOUBLE);
  pairs_.offset.append(&first_row, 0, one, H5T_NATIVE_INT64);
  pairs_.count.append(&total, 0, one, H5T_NATIVE_INT64);
  ++pair_frames_;
}

int RunFile::writer_of(std::size_t row) const {
  // rank r writes [N r / P, N (r+1) / P): the r with N r / P <= row < N (r+1) / P
  const std::size_t n = ids_.size(), p = static_cast<std::size_t>(size_);
  return static_cast<int>(((row + 1) * p - 1) / n);
}

template <class Pack>
const std::vector<double>& RunFile::to_writers(const core::ParticleStore& store, std::size_t width, Pack pack) {
  const std::size_t record = width + 1;
  std::vector<std::size_t>& row_of = row_of_;
  std::vector<int>& dest = dest_;
  row_of.resize(store.n_owned());
  dest.resize(store.n_owned());
  for (std::size_t i = 0; i < store.n_owned(); ++i) {
    row_of[i] = static_cast<std::size_t>(std::lower_bound(ids_.begin(), ids_.end(), store.id[i]) - ids_.begin());
    if (row_of[i] >= ids_.size() || ids_[row_of[i]] != store.id[i])
      throw h5::Error(path_ + ": particle " + std::to_string(store.id[i]) + " was not there when the file was made");
    dest[i] = writer_of(row_of[i]);
  }
  frame_exchange_.plan(dest, record);
  for (std::size_t i = 0; i < store.n_owned(); ++i) {
    double* p = frame_exchange_.slot(i);
    p[0] = static_cast<double>(row_of[i]);
    pack(store, i, p + 1);
  }
  const std::vector<double>& received = frame_exchange_.exchange();
  const std::size_t rows = row_end_ - row_begin_;
  if (received.size() != rows * record)
    throw h5::Error(path_ + ": " + std::to_string(received.size() / record) + " particles arrived for " +
                    std::to_string(rows) + " rows (particles lost or duplicated?)");
  rows_.resize(rows * width);
  for (std::size_t r = 0; r < rows; ++r) {
    const double* p = &received[r * record];
    const auto row = static_cast<std::size_t>(p[0]) - row_begin_;
    std::copy(p + 1, p + record, &rows_[row * width]);
  }
  return rows_;
}

void throw_injected_write_failure(int rank, std::int64_t frame) {
  static const char* const spec = std::getenv("RHEODEM_INJECT_WRITE_FAILURE");
  if (spec == nullptr) return;
  int failing_rank = -1;
  long long failing_frame = -1;
  if (std::sscanf(spec, "%d:%lld", &failing_rank, &failing_frame) != 2) return;
  if (rank == failing_rank && frame == failing_frame)
    throw h5::Error("HDF5: writing trajectory frame " + std::to_string(frame) +
                    " failed (injected by RHEODEM_INJECT_WRITE_FAILURE)");
}

template <class N>
std::vector<N>& RunFile::column_buffer() {
  if constexpr (std::is_same_v<N, double>)
    return double_column_;
  else if constexpr (std::is_same_v<N, std::int32_t>)
    return int32_column_;
  else
    return int64_column_;
}

void RunFile::append_frame_fields(std::int64_t step, double time, const std::vector<double>& rows) {
  constexpr std::size_t kWidth = stored_width(core::kFrames);
  const std::size_t n = row_end_ - row_begin_;
  std::size_t offset = 0, series = 0;
  core::for_each_particle_field([&](const auto& field, std::size_t) {
    using S = StoredOf<decltype(field)>;
    if (!(field.transfers & core::kFrames)) return;
    Series& s = frame_series_[series++];
    append_time(s, step, time);
    s.value.append(column_of(rows, n, kWidth, offset, S::kWidth, column_buffer<typename S::Number>()), row_begin_, n,
                   S::memory_type());
    offset += S::kWidth;
  });
}

void RunFile::write_frame(std::int64_t step, double time, const core::Box& box, const core::ParticleStore& store) {
  constexpr std::size_t kWidth = stored_width(core::kFrames);
  const std::vector<double>& rows = to_writers(
      store, kWidth,
      [](const core::ParticleStore& s, std::size_t i, double* out) { stored_record(s, core::kFrames, i, out); });
  // Here, between the exchange and the collective writes, a rank that fails leaves the others inside a collective
  // call: the failure the error path must survive (tests/h5/test_failures.py injects it).
  throw_injected_write_failure(rank_, frames_);

  // Box vectors as rows: a = (Lx, 0, 0), b = (xy, Ly, 0), c = (0, 0, Lz) (H5MD "edges" as a D × D matrix).
  const core::Vec3 l = box.lengths();
  const double edges[9] = {l.x, 0.0, 0.0, box.tilt(), l.y, 0.0, 0.0, 0.0, l.z};
  append_time(box_, step, time);
  box_.value.append(edges, 0, rank_ == 0 ? 3 : 0, H5T_NATIVE_DOUBLE);
  append_frame_fields(step, time, rows);
  ++frames_;
  frame_times_.push_back(time);
}

void RunFile::write_observables(std::span<const core::StressSample> samples) {
  const hsize_t rows = rank_ == 0 ? 3 : 0, one = rank_ == 0 ? 1 : 0;
  for (; samples_written_ < samples.size(); ++samples_written_) {
    const core::StressSample& s = samples[samples_written_];
    if (s.step % observables_every_ != 0 || s.step <= last_observable_step_) continue;
    const core::Tensor3 total = s.total();
    const std::pair<Series*, const core::Tensor3*> tensors[4] = {{&stress_contact_, &s.contact},
                                                                 {&stress_fluid_, &s.fluid},
                                                                 {&stress_kinetic_, &s.kinetic},
                                                                 {&stress_total_, &total}};
    for (const auto& [series, tensor] : tensors) {
      append_time(*series, s.step, s.time);
      series->value.append(tensor->t.data(), 0, rows, H5T_NATIVE_DOUBLE);
    }
    for (Series* series : {&strain_, &contacts_, &lubricated_}) append_time(*series, s.step, s.time);
    strain_.value.append(&s.strain, 0, one, H5T_NATIVE_DOUBLE);
    contacts_.value.append(&s.contacts, 0, one, H5T_NATIVE_INT64);
    lubricated_.value.append(&s.lubricated, 0, one, H5T_NATIVE_INT64);
    const auto energy = s.energy.terms();
    append_time(energy_, s.step, s.time);
    energy_.value.append(energy.data(), 0, rank_ == 0 ? energy.size() : 0, H5T_NATIVE_DOUBLE);
  }
}

void RunFile::write_energy_residual(double residual) {
  const h5::Handle observables = h5::open_group(file_, "observables");
  h5::write_attribute(observables, "energy_residual", residual);
}

void RunFile::flush() {
  h5::check(H5Fflush(file_, H5F_SCOPE_GLOBAL), "flushing " + path_);
}

void RunFile::sync() {
  flush();
  MPI_Barrier(comm_);
  if (rank_ == 0) {
    const int fd = ::open(path_.c_str(), O_RDONLY);
    if (fd >= 0) {
      ::fsync(fd);
      ::close(fd);
    }
  }
}

}  // namespace rheodem::io
