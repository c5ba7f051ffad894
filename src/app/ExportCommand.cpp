#include "app/ExportCommand.hpp"

#include <algorithm>
#include <charconv>
#include <cstdint>
#include <filesystem>
#include <iostream>
#include <optional>
#include <system_error>

#include "io/AtomicFile.hpp"
#include "io/Hdf5.hpp"

namespace rheodem::app {

namespace {

namespace h5 = io::h5;

std::optional<long long> parse_index(const std::string& s) {
  long long v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || end != s.data() + s.size()) return std::nullopt;
  return v;
}

/// The run file's trajectory, opened read-only on this rank alone; the layout is checked on opening.
class RunReader {
 public:
  explicit RunReader(const std::string& path) : path_(path) {
    try {
      file_ = h5::open_file(path, MPI_COMM_SELF, false);
    } catch (const h5::Error& e) {
      throw ExportError(e.what());
    }
    if (!h5::exists(file_, "particles/all/position"))
      throw ExportError(path + ": not a rheodem run file (no /particles/all/position)");
    for (const char* name :
         {"particles/all/position/value", "particles/all/position/step", "particles/all/velocity/value",
          "particles/all/angular_velocity/value", "particles/all/box/edges/value", "particles/all/id",
          "particles/all/diameter", "particles/all/species"})
      if (!h5::exists(file_, name)) throw ExportError(path + ": not a complete rheodem run file (no /" + name + ")");

    const std::vector<hsize_t> ids = dims("particles/all/id");
    if (ids.size() != 1) throw ExportError(path + ": /particles/all/id is not one-dimensional");
    n_ = ids[0];
    for (const char* name : {"particles/all/diameter", "particles/all/species"})
      expect(name, dims(name) == std::vector<hsize_t>{n_}, "[N] with N = " + std::to_string(n_));
    // Frames complete in every dataset: a run stopped while writing a frame may have extended one and not the next.
    frames_ = dims("particles/all/position/step").at(0);
    for (const char* name :
         {"particles/all/position/value", "particles/all/velocity/value", "particles/all/angular_velocity/value"}) {
      const std::vector<hsize_t> d = dims(name);
      expect(name, d.size() == 3 && d[1] == n_ && d[2] == 3, "F×N×3 with N = " + std::to_string(n_));
      frames_ = std::min<std::size_t>(frames_, d[0]);
    }
    const std::vector<hsize_t> edges = dims("particles/all/box/edges/value");
    expect("particles/all/box/edges/value", edges.size() == 3 && edges[1] == 3 && edges[2] == 3, "F×3×3");
    frames_ = std::min<std::size_t>(frames_, edges[0]);
    if (frames_ == 0) throw ExportError(path + ": no trajectory frames (was output.trajectory_every = 0?)");

    id_.resize(n_);
    diameter_.resize(n_);
    species_.resize(n_);
    step_.resize(dims("particles/all/position/step").at(0));
    read_whole("particles/all/id", H5T_NATIVE_INT64, id_.data());
    read_whole("particles/all/diameter", H5T_NATIVE_DOUBLE, diameter_.data());
    read_whole("particles/all/species", H5T_NATIVE_INT32, species_.data());
    read_whole("particles/all/position/step", H5T_NATIVE_INT64, step_.data());
  }

  std::size_t frames() const { return frames_; }
  std::size_t particles() const { return n_; }
  const std::vector<std::int64_t>& id() const { return id_; }
  const std::vector<double>& diameter() const { return diameter_; }
  const std::vector<std::int32_t>& species() const { return species_; }
  std::int64_t step(std::size_t frame) const { return step_[frame]; }

  /// Record `frame` of the F × rows × 3 dataset `name`, as doubles.
  void read_record(const std::string& name, std::size_t frame, std::vector<double>& out) const {
    const h5::Handle set = open(name);
    const h5::Handle space(H5Dget_space(set), H5Sclose, "getting the space of " + name);
    std::vector<hsize_t> count = dims(name);
    const std::vector<hsize_t> start{frame, 0, 0};
    count[0] = 1;
    const hsize_t elements = count[1] * count[2];
    out.resize(elements);
    const h5::Handle memory(H5Screate_simple(1, &elements, nullptr), H5Sclose, "creating a memory space");
    check(H5Sselect_hyperslab(space, H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr),
          "selecting frame " + std::to_string(frame) + " of /" + name);
    check(H5Dread(set, H5T_NATIVE_DOUBLE, memory, space, H5P_DEFAULT, out.data()),
          "reading frame " + std::to_string(frame) + " of /" + name);
  }

 private:
  void check(long long status, const std::string& what) const {
    if (status < 0) throw ExportError(path_ + ": " + what + " failed (truncated or damaged file?)");
  }
  h5::Handle open(const std::string& name) const {
    const hid_t id = H5Dopen2(file_, name.c_str(), H5P_DEFAULT);
    check(id, "opening /" + name);
    return h5::Handle(id, H5Dclose, "opening /" + name);
  }
  std::vector<hsize_t> dims(const std::string& name) const {
    const h5::Handle set = open(name);
    const h5::Handle space(H5Dget_space(set), H5Sclose, "getting the space of " + name);
    const int rank = H5Sget_simple_extent_ndims(space);
    check(rank, "reading the shape of /" + name);
    std::vector<hsize_t> d(static_cast<std::size_t>(rank));
    check(H5Sget_simple_extent_dims(space, d.data(), nullptr), "reading the shape of /" + name);
    return d;
  }
  void expect(const std::string& name, bool ok, const std::string& shape) const {
    if (!ok) throw ExportError(path_ + ": /" + name + " does not have the run-file shape " + shape);
  }
  void read_whole(const std::string& name, hid_t memory_type, void* out) const {
    const h5::Handle set = open(name);
    check(H5Dread(set, memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out), "reading /" + name);
  }

  std::string path_;
  h5::Handle file_;
  std::size_t n_ = 0, frames_ = 0;
  std::vector<std::int64_t> id_, step_;
  std::vector<double> diameter_;
  std::vector<std::int32_t> species_;
};

/// Appends numbers and words to a line buffer; doubles in the shortest form that reads back exactly.
class Line {
 public:
  Line& operator<<(double v) { return put(v); }
  Line& operator<<(std::int64_t v) { return put(v); }
  Line& operator<<(const char* s) {
    text_ += s;
    return *this;
  }
  Line& space() {
    text_ += ' ';
    return *this;
  }
  Line& end() {
    text_ += '\n';
    return *this;
  }
  std::string& text() { return text_; }

 private:
  template <class T>
  Line& put(T v) {
    char buffer[32];
    const auto [end, ec] = std::to_chars(buffer, buffer + sizeof buffer, v);
    text_.append(buffer, ec == std::errc() ? end : buffer);
    return *this;
  }
  std::string text_;
};

}  // namespace

std::vector<std::size_t> select_frames(const std::string& spec, std::size_t frames) {
  const auto f = static_cast<long long>(frames);
  const std::string what = "--frames " + spec + ": ";
  std::vector<std::string> parts(1);
  for (const char c : spec) {
    if (c == ':')
      parts.emplace_back();
    else
      parts.back() += c;
  }
  if (parts.size() > 3) throw ExportError(what + "expected k, a:b or a:b:c");
  std::vector<std::optional<long long>> values;
  for (const std::string& p : parts) {
    if (p.empty()) {
      values.push_back(std::nullopt);
      continue;
    }
    const auto v = parse_index(p);
    if (!v) throw ExportError(what + "'" + p + "' is not an integer");
    values.push_back(v);
  }
  const std::string range = "the run file has " + std::to_string(frames) + " frames, 0 to " + std::to_string(f - 1) +
                            " (negative: from the end)";
  long long start = 0, stop = f, stride = 1;
  if (parts.size() == 1) {  // "k": one frame
    if (!values[0]) return select_frames(":", frames);
    start = *values[0] < 0 ? *values[0] + f : *values[0];
    if (start < 0 || start >= f) throw ExportError(what + "frame " + spec + " does not exist: " + range);
    return {static_cast<std::size_t>(start)};
  }
  if (values[0]) {
    start = *values[0] < 0 ? *values[0] + f : *values[0];
    if (start < 0 || start >= f) throw ExportError(what + "start " + parts[0] + " is outside the frames: " + range);
  }
  if (values[1]) {
    stop = *values[1] < 0 ? *values[1] + f : *values[1];
    if (stop < 0 || stop > f) throw ExportError(what + "stop " + parts[1] + " is outside the frames: " + range);
  }
  if (parts.size() == 3 && values[2]) {
    stride = *values[2];
    if (stride < 1) throw ExportError(what + "the step " + parts[2] + " must be at least 1");
  }
  std::vector<std::size_t> selected;
  for (long long k = start; k < stop; k += stride) selected.push_back(static_cast<std::size_t>(k));
  if (selected.empty()) throw ExportError(what + "selects no frame: " + range);
  return selected;
}

std::size_t write_lammps_dump(const ExportOptions& options) {
  const std::string& out_path = options.lammps_dump;
  std::error_code ec;
  if (std::filesystem::equivalent(options.run_file, out_path, ec))
    throw ExportError(out_path + ": is the run file itself; choose another output name");
  const RunReader run(options.run_file);
  const std::vector<std::size_t> selected = select_frames(options.frames, run.frames());
  const std::size_t n = run.particles();

  io::AtomicFile file(out_path);
  std::ostream& out = file.stream();
  std::vector<double> x, v, w, edges;
  Line line;
  for (const std::size_t k : selected) {
    run.read_record("particles/all/position/value", k, x);
    run.read_record("particles/all/velocity/value", k, v);
    run.read_record("particles/all/angular_velocity/value", k, w);
    run.read_record("particles/all/box/edges/value", k, edges);
    // edges rows: (Lx, 0, 0), (xy, Ly, 0), (0, 0, Lz). LAMMPS' origin sits at −xy/2 (see the header comment).
    const double lx = edges[0], xy = edges[3], ly = edges[4], lz = edges[8];
    const double xlo = -0.5 * xy, xhi = xlo + lx;
    const std::int64_t id_shift = run.id().front() <= 0 ? 1 - run.id().front() : 0;
    line.text().clear();
    line << "ITEM: TIMESTEP\n" << run.step(k) << "\nITEM: NUMBER OF ATOMS\n" << static_cast<std::int64_t>(n);
    line << "\nITEM: BOX BOUNDS xy xz yz pp pp pp\n";
    line << xlo + std::min(0.0, xy) << " " << xhi + std::max(0.0, xy) << " " << xy << "\n";
    line << 0.0 << " " << ly << " " << 0.0 << "\n" << 0.0 << " " << lz << " " << 0.0 << "\n";
    line << "ITEM: ATOMS id type diameter x y z vx vy vz wx wy wz\n";
    for (std::size_t i = 0; i < n; ++i) {
      // LAMMPS atom ids are positive: a run of rheodem's own packing (ids from 0) is shifted by one; one started from
      // a LAMMPS data file (ids from 1) keeps its ids.
      line << run.id()[i] + id_shift;
      line.space() << static_cast<std::int64_t>(run.species()[i]) + 1;
      line.space() << run.diameter()[i];
      for (const std::vector<double>* field : {&x, &v, &w})
        for (std::size_t a = 0; a < 3; ++a) line.space() << (*field)[3 * i + a];
      line.end();
    }
    out.write(line.text().data(), static_cast<std::streamsize>(line.text().size()));
  }
  file.commit();
  return selected.size();
}

int export_command(const ExportOptions& options, comm::MpiContext& mpi) {
  int code = 0;
  if (mpi.rank() == 0) {
    try {
      const std::size_t frames = write_lammps_dump(options);
      std::cout << "rheodem: wrote " << options.lammps_dump << " (" << frames << " snapshot" << (frames == 1 ? "" : "s")
                << ", LAMMPS dump)" << std::endl;
    } catch (const ExportError& e) {
      std::cerr << "rheodem: error: " << e.what() << std::endl;
      code = 2;
    } catch (const std::exception& e) {
      std::cerr << "rheodem: error: " << e.what() << std::endl;
      code = 1;
    }
  }
  MPI_Bcast(&code, 1, MPI_INT, 0, mpi.comm());
  return code;
}

}  // namespace rheodem::app
