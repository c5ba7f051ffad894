// Thin RAII layer over the HDF5 C API (parallel build, MPI-IO driver).
//
// Every identifier is owned by a Handle that closes it with the matching H5*close; every call that can fail is
// checked and throws h5::Error naming the operation and the object, so nothing is left open or half-written
// behind an exception. The HDF5 error stack is not printed (messages come from us).
#pragma once

#include <hdf5.h>
#include <mpi.h>

#include <array>
#include <cstdint>
#include <exception>
#include <span>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace rheodem::io::h5 {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Throws Error("what") when an HDF5 call returned a negative status or identifier.
inline void check(long long status, const std::string& what) {
  if (status < 0) throw Error("HDF5: " + what + " failed");
}

/// Stops HDF5 printing its error stack on failures (once per process).
void silence_errors();

/// Whether this process has opened a file through MPI-IO on more than one rank (parallel_access).
bool shares_files_between_ranks();

/// An owned HDF5 identifier.
class Handle {
 public:
  using Closer = herr_t (*)(hid_t);
  Handle() = default;
  /// Takes ownership of `id`; throws Error(what) if id < 0.
  Handle(hid_t id, Closer close, const std::string& what);
  /// Closes the identifier, except while an exception unwinds a process that shares files with other ranks: there
  /// H5Fclose (and the metadata flushes of other closes) is collective, and the ranks that did not fail may never
  /// join it, so closing would hang the failing rank before it reaches MPI_Abort (main). The abort ends the
  /// process; an error all ranks raise together leaves the identifiers to HDF5's own close at MPI_Finalize.
  ~Handle() {
    if (std::uncaught_exceptions() > 0 && shares_files_between_ranks()) return;
    reset();
  }
  Handle(Handle&& o) noexcept : id_(o.id_), close_(o.close_) { o.id_ = -1; }
  Handle& operator=(Handle&& o) noexcept;
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;

  hid_t get() const { return id_; }
  operator hid_t() const { return id_; }  // NOLINT: handles are passed to the C API everywhere
  bool valid() const { return id_ >= 0; }
  void reset();

 private:
  hid_t id_ = -1;
  Closer close_ = nullptr;
};

/// File access through MPI-IO on `comm` (collective metadata writes).
Handle parallel_access(MPI_Comm comm);
/// Creates (truncating) `path` collectively on `comm`.
Handle create_file(const std::string& path, MPI_Comm comm);
/// Opens an existing file collectively on `comm`, read-only or read-write. Throws Error naming the file when it
/// is missing or not an HDF5 file.
Handle open_file(const std::string& path, MPI_Comm comm, bool writable);

Handle create_group(hid_t parent, const std::string& name);
Handle open_group(hid_t parent, const std::string& name);
Handle open_dataset(hid_t parent, const std::string& name);
bool exists(hid_t parent, const std::string& path);

void write_attribute(hid_t object, const std::string& name, const std::string& value);
void write_attribute(hid_t object, const std::string& name, std::span<const std::string> values);
void write_attribute(hid_t object, const std::string& name, std::int64_t value);
void write_attribute(hid_t object, const std::string& name, double value);
void write_attribute(hid_t object, const std::string& name, std::span<const int> values);

std::string read_string_attribute(hid_t object, const std::string& name);

/// Collective: a scalar fixed-length string dataset, for texts such as the scene; `writer` is true on one rank.
void write_string_dataset(hid_t parent, const std::string& name, const std::string& text, bool writer);
/// Reads a scalar string dataset.
std::string read_string_dataset(hid_t parent, const std::string& name);

/// Collective transfer property list.
Handle collective_transfer();

/// Collective: creates dataset `name` of shape `dims` and writes this rank's rows [row_begin, row_begin + rows) of
/// its first axis from `data` (row-major). With `checksum` the data are chunked with a Fletcher-32 checksum, so that
/// damaged bytes make the read fail instead of returning wrong numbers.
void write_rows(hid_t parent, const std::string& name, hid_t file_type, const std::vector<hsize_t>& dims,
                hsize_t row_begin, hsize_t rows, const void* data, hid_t memory_type, bool checksum = false);
/// The shape of dataset `name`.
std::vector<hsize_t> shape(hid_t parent, const std::string& name);
/// Reads rows [row_begin, row_begin + rows) of the first axis of dataset `name` into `out` (this rank alone).
void read_rows(hid_t parent, const std::string& name, hsize_t row_begin, hsize_t rows, void* out, hid_t memory_type);
std::int64_t read_int_attribute(hid_t object, const std::string& name);
double read_double_attribute(hid_t object, const std::string& name);

/// What AppendableDataset and GrowingRows share: a chunked dataset growing along its first axis, the rest of its
/// shape (`tail`) fixed.
struct GrowingDataset {
  Handle dataset;
  std::vector<hsize_t> tail;
  hsize_t length = 0;  ///< along the first axis
  std::string name;

  /// Creates it empty, chunked `chunk`.
  static GrowingDataset create(hid_t parent, const std::string& name, hid_t type, std::vector<hsize_t> tail,
                               const std::vector<hsize_t>& chunk);
  /// Opens an existing one, keeping its first `keep` entries along the first axis (dropping later ones).
  static GrowingDataset open(hid_t parent, const std::string& name, hsize_t keep);
  /// Collective: grows it by `more` entries and writes the block of `count` entries at `start` along its leading
  /// axes (all of the axes after them) from `data`; a rank with an empty block only takes part.
  void grow_and_write(hsize_t more, const std::vector<hsize_t>& start, const std::vector<hsize_t>& count,
                      const void* data, hid_t memory_type);
};

/// A dataset growing along its first axis by whole records, each record of shape `record` (e.g. {N, 3} for one
/// frame of positions, {} for one scalar). Chunked one record (capped at ~1 MiB) at a time.
class AppendableDataset {
 public:
  AppendableDataset() = default;
  AppendableDataset(hid_t parent, const std::string& name, hid_t type, std::vector<hsize_t> record);

  /// Collective: appends one record. This rank writes rows [row_begin, row_begin + rows) of the record's first
  /// axis (all of it for records without axes: then only the rank with rows > 0 writes), from `data` (row-major,
  /// rows × the rest of the record).
  void append(const void* data, hsize_t row_begin, hsize_t rows, hid_t memory_type);
  hsize_t records() const { return set_.length; }
  /// Opens an existing dataset made by the constructor, keeping its first `keep` records (dropping later ones).
  static AppendableDataset open(hid_t parent, const std::string& name, hsize_t keep);

 private:
  explicit AppendableDataset(GrowingDataset set) : set_(std::move(set)) {}
  GrowingDataset set_;
};

/// A dataset of rows of shape `row` (e.g. {3}) growing along its first axis by any number of rows at a time,
/// for records whose count changes from frame to frame (pairs). Chunked ~1 MiB.
class GrowingRows {
 public:
  GrowingRows() = default;
  GrowingRows(hid_t parent, const std::string& name, hid_t type, std::vector<hsize_t> row);
  /// Opens an existing one, keeping its first `keep` rows.
  static GrowingRows open(hid_t parent, const std::string& name, hsize_t keep);

  /// Collective: grows by `total` rows, of which this rank writes `rows` at `offset` (relative to the start of
  /// this append) from `data`.
  void append(const void* data, hsize_t offset, hsize_t rows, hsize_t total, hid_t memory_type);
  hsize_t rows() const { return set_.length; }

 private:
  explicit GrowingRows(GrowingDataset set) : set_(std::move(set)) {}
  GrowingDataset set_;
};

}  // namespace rheodem::io::h5
