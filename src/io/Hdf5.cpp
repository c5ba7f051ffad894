#include "io/Hdf5.hpp"

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <numeric>

namespace rheodem::io::h5 {

void silence_errors() {
  static const bool done = [] {
    if (!std::getenv("RHEODEM_HDF5_ERRORS")) H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    return true;
  }();
  (void)done;
}

Handle::Handle(hid_t id, Closer close, const std::string& what) : id_(id), close_(close) {
  if (id_ < 0) throw Error("HDF5: " + what + " failed");
}

Handle& Handle::operator=(Handle&& o) noexcept {
  if (this != &o) {
    reset();
    id_ = o.id_;
    close_ = o.close_;
    o.id_ = -1;
  }
  return *this;
}

void Handle::reset() {
  if (id_ >= 0 && close_) close_(id_);
  id_ = -1;
}

namespace {
std::atomic<bool> g_shares_files{false};
}  // namespace

bool shares_files_between_ranks() {
  return g_shares_files.load(std::memory_order_relaxed);
}

Handle parallel_access(MPI_Comm comm) {
  silence_errors();
  int ranks = 1;
  MPI_Comm_size(comm, &ranks);
  if (ranks > 1) g_shares_files.store(true, std::memory_order_relaxed);
  Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "creating a file-access property list");
  check(H5Pset_fapl_mpio(fapl, comm, MPI_INFO_NULL), "selecting the MPI-IO driver");
  // Metadata written collectively by all ranks (one writer, no independent metadata traffic).
  check(H5Pset_coll_metadata_write(fapl, true), "selecting collective metadata writes");
  return fapl;
}

Handle create_file(const std::string& path, MPI_Comm comm) {
  const Handle fapl = parallel_access(comm);
  return Handle(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl), H5Fclose, "creating " + path);
}

Handle open_file(const std::string& path, MPI_Comm comm, bool writable) {
  silence_errors();
  if (!std::filesystem::exists(path)) throw Error(path + ": no such file");
  // H5Fis_accessible reads the superblock: a truncated or foreign file is told apart from an unreadable one.
  if (H5Fis_hdf5(path.c_str()) <= 0) throw Error(path + ": not an HDF5 file (or its superblock is damaged)");
  const Handle fapl = parallel_access(comm);
  const hid_t id = H5Fopen(path.c_str(), writable ? H5F_ACC_RDWR : H5F_ACC_RDONLY, fapl);
  if (id < 0) throw Error(path + ": cannot be opened as HDF5 (truncated or damaged?)");
  return Handle(id, H5Fclose, "opening " + path);
}

Handle create_group(hid_t parent, const std::string& name) {
  return Handle(H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
                "creating group " + name);
}

Handle open_group(hid_t parent, const std::string& name) {
  return Handle(H5Gopen2(parent, name.c_str(), H5P_DEFAULT), H5Gclose, "opening group " + name);
}

Handle open_dataset(hid_t parent, const std::string& name) {
  return Handle(H5Dopen2(parent, name.c_str(), H5P_DEFAULT), H5Dclose, "opening dataset " + name);
}

bool exists(hid_t parent, const std::string& path) {
  // H5Lexists on each component, so that a missing intermediate group is "no" rather than an error.
  std::string prefix;
  std::size_t start = 0;
  while (start <= path.size()) {
    const std::size_t slash = path.find('/', start);
    const std::string part = path.substr(start, slash == std::string::npos ? std::string::npos : slash - start);
    if (!part.empty()) {
      prefix += (prefix.empty() ? "" : "/") + part;
      if (H5Lexists(parent, prefix.c_str(), H5P_DEFAULT) <= 0) return false;
    }
    if (slash == std::string::npos) break;
    start = slash + 1;
  }
  return true;
}

namespace {

Handle string_type(std::size_t length) {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose, "copying the string type");
  check(H5Tset_size(type, std::max<std::size_t>(length, 1)), "sizing a string type");
  check(H5Tset_strpad(type, H5T_STR_NULLPAD), "setting string padding");
  check(H5Tset_cset(type, H5T_CSET_UTF8), "setting UTF-8");
  return type;
}

void attribute(hid_t object, const std::string& name, hid_t type, hid_t space, const void* data) {
  if (H5Aexists(object, name.c_str()) > 0) check(H5Adelete(object, name.c_str()), "replacing attribute " + name);
  const Handle a(H5Acreate2(object, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
                 "creating attribute " + name);
  check(H5Awrite(a, type, data), "writing attribute " + name);
}

}  // namespace

void write_attribute(hid_t object, const std::string& name, const std::string& value) {
  const Handle type = string_type(value.size());
  const Handle space(H5Screate(H5S_SCALAR), H5Sclose, "creating a scalar space");
  attribute(object, name, type, space, value.data());
}

void write_attribute(hid_t object, const std::string& name, std::span<const std::string> values) {
  std::size_t width = 1;
  for (const auto& v : values) width = std::max(width, v.size());
  std::vector<char> packed(width * values.size(), '\0');
  for (std::size_t k = 0; k < values.size(); ++k) std::copy(values[k].begin(), values[k].end(), &packed[k * width]);
  const Handle type = string_type(width);
  const hsize_t n = values.size();
  const Handle space(H5Screate_simple(1, &n, nullptr), H5Sclose, "creating an attribute space");
  attribute(object, name, type, space, packed.data());
}

void write_attribute(hid_t object, const std::string& name, std::int64_t value) {
  const Handle space(H5Screate(H5S_SCALAR), H5Sclose, "creating a scalar space");
  attribute(object, name, H5T_NATIVE_INT64, space, &value);
}

void write_attribute(hid_t object, const std::string& name, double value) {
  const Handle space(H5Screate(H5S_SCALAR), H5Sclose, "creating a scalar space");
  attribute(object, name, H5T_NATIVE_DOUBLE, space, &value);
}

void write_attribute(hid_t object, const std::string& name, std::span<const int> values) {
  const hsize_t n = values.size();
  const Handle space(H5Screate_simple(1, &n, nullptr), H5Sclose, "creating an attribute space");
  attribute(object, name, H5T_NATIVE_INT, space, values.data());
}

std::string read_string_attribute(hid_t object, const std::string& name) {
  const Handle a(H5Aopen(object, name.c_str(), H5P_DEFAULT), H5Aclose, "opening attribute " + name);
  const Handle type(H5Aget_type(a), H5Tclose, "reading the type of attribute " + name);
  if (H5Tget_class(type) != H5T_STRING || H5Tis_variable_str(type) > 0)
    throw Error("HDF5: attribute " + name + " is not a fixed-length string");
  const std::size_t size = H5Tget_size(type);
  std::string out(size, '\0');
  check(H5Aread(a, type, out.data()), "reading attribute " + name);
  out.resize(std::strlen(out.c_str()));
  return out;
}

Handle collective_transfer() {
  Handle dxpl(H5Pcreate(H5P_DATASET_XFER), H5Pclose, "creating a transfer property list");
  check(H5Pset_dxpl_mpio(dxpl, H5FD_MPIO_COLLECTIVE), "selecting collective transfers");
  return dxpl;
}

void write_string_dataset(hid_t parent, const std::string& name, const std::string& text, bool writer) {
  // Fixed-length: parallel HDF5 cannot write variable-length data. Rank 0 writes, the others select nothing.
  const Handle type = string_type(text.size());
  const Handle space(H5Screate(H5S_SCALAR), H5Sclose, "creating a scalar space");
  const Handle set(H5Dcreate2(parent, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose,
                   "creating dataset " + name);
  const Handle file_space(H5Dget_space(set), H5Sclose, "getting the space of " + name);
  const Handle memory_space(H5Screate(H5S_SCALAR), H5Sclose, "creating a scalar space");
  if (!writer) {
    check(H5Sselect_none(file_space), "selecting nothing");
    check(H5Sselect_none(memory_space), "selecting nothing");
  }
  const Handle dxpl = collective_transfer();
  check(H5Dwrite(set, type, memory_space, file_space, dxpl, text.data()), "writing dataset " + name);
}

std::string read_string_dataset(hid_t parent, const std::string& name) {
  const Handle set = open_dataset(parent, name);
  const Handle type(H5Dget_type(set), H5Tclose, "reading the type of " + name);
  if (H5Tget_class(type) != H5T_STRING || H5Tis_variable_str(type) > 0)
    throw Error("HDF5: dataset " + name + " is not a fixed-length string");
  std::string out(H5Tget_size(type), '\0');
  check(H5Dread(set, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()), "reading dataset " + name);
  out.resize(std::strlen(out.c_str()));
  return out;
}

namespace {

/// Collective: writes the hyperslab (start, count) of `set` from `data` (its elements in order); a rank whose
/// hyperslab is empty selects nothing but still takes part.
void write_selection(hid_t set, const std::vector<hsize_t>& start, const std::vector<hsize_t>& count, const void* data,
                     hid_t memory_type, const std::string& name) {
  const Handle file_space(H5Dget_space(set), H5Sclose, "getting the space of " + name);
  const hsize_t elements = std::accumulate(count.begin(), count.end(), hsize_t{1}, std::multiplies<>());
  const hsize_t memory_elements = std::max<hsize_t>(elements, 1);
  const Handle memory(H5Screate_simple(1, &memory_elements, nullptr), H5Sclose, "creating a memory space");
  if (elements == 0) {
    check(H5Sselect_none(file_space), "selecting nothing");
    check(H5Sselect_none(memory), "selecting nothing");
  } else {
    check(H5Sselect_hyperslab(file_space, H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr),
          "selecting rows of " + name);
  }
  const Handle dxpl = collective_transfer();
  check(H5Dwrite(set, memory_type, memory, file_space, dxpl, data), "writing " + name);
}

}  // namespace

void write_rows(hid_t parent, const std::string& name, hid_t file_type, const std::vector<hsize_t>& dims,
                hsize_t row_begin, hsize_t rows, const void* data, hid_t memory_type, bool checksum) {
  const Handle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose,
                     "creating the space of " + name);
  const Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, "creating a dataset-creation property list");
  const hsize_t row_elements = std::accumulate(dims.begin() + 1, dims.end(), hsize_t{1}, std::multiplies<>());
  if (checksum && !dims.empty() && dims[0] > 0 && row_elements > 0) {
    std::vector<hsize_t> chunk(dims);
    const hsize_t element = H5Tget_size(file_type);
    chunk[0] = std::clamp<hsize_t>((hsize_t{1} << 20) / (element * row_elements), 1, dims[0]);
    check(H5Pset_chunk(dcpl, static_cast<int>(chunk.size()), chunk.data()), "chunking " + name);
    check(H5Pset_fletcher32(dcpl), "adding a checksum to " + name);
  }
  const Handle set(H5Dcreate2(parent, name.c_str(), file_type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT), H5Dclose,
                   "creating dataset " + name);
  if (dims.empty() || dims[0] == 0 || row_elements == 0) return;  // nothing to write (and no storage to write to)
  std::vector<hsize_t> start(dims.size(), 0), count(dims);
  start[0] = row_begin;
  count[0] = rows;
  write_selection(set, start, count, data, memory_type, name);
}

namespace {

/// The extent of a dataspace.
std::vector<hsize_t> extent_of(hid_t space, const std::string& name) {
  const int rank = H5Sget_simple_extent_ndims(space);
  check(rank, "reading the rank of " + name);
  std::vector<hsize_t> dims(static_cast<std::size_t>(rank));
  check(H5Sget_simple_extent_dims(space, dims.data(), nullptr), "reading the shape of " + name);
  return dims;
}

}  // namespace

std::vector<hsize_t> shape(hid_t parent, const std::string& name) {
  const Handle set = open_dataset(parent, name);
  const Handle space(H5Dget_space(set), H5Sclose, "getting the space of " + name);
  return extent_of(space, name);
}

void read_rows(hid_t parent, const std::string& name, hsize_t row_begin, hsize_t rows, void* out, hid_t memory_type) {
  const Handle set = open_dataset(parent, name);
  const Handle file_space(H5Dget_space(set), H5Sclose, "getting the space of " + name);
  const std::vector<hsize_t> dims = extent_of(file_space, name);
  if (dims.empty() || row_begin + rows > dims[0]) throw Error("HDF5: " + name + " has fewer rows than expected");
  const hsize_t elements = rows * std::accumulate(dims.begin() + 1, dims.end(), hsize_t{1}, std::multiplies<>());
  if (elements == 0) return;
  std::vector<hsize_t> start(dims.size(), 0), count(dims);
  start[0] = row_begin;
  count[0] = rows;
  check(H5Sselect_hyperslab(file_space, H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr),
        "selecting rows of " + name);
  const Handle memory(H5Screate_simple(1, &elements, nullptr), H5Sclose, "creating a memory space");
  check(H5Dread(set, memory_type, memory, file_space, H5P_DEFAULT, out), "reading " + name);
}

std::int64_t read_int_attribute(hid_t object, const std::string& name) {
  const Handle a(H5Aopen(object, name.c_str(), H5P_DEFAULT), H5Aclose, "opening attribute " + name);
  std::int64_t value = 0;
  check(H5Aread(a, H5T_NATIVE_INT64, &value), "reading attribute " + name);
  return value;
}

double read_double_attribute(hid_t object, const std::string& name) {
  const Handle a(H5Aopen(object, name.c_str(), H5P_DEFAULT), H5Aclose, "opening attribute " + name);
  double value = 0;
  check(H5Aread(a, H5T_NATIVE_DOUBLE, &value), "reading attribute " + name);
  return value;
}

GrowingDataset GrowingDataset::create(hid_t parent, const std::string& name, hid_t type, std::vector<hsize_t> tail,
                                      const std::vector<hsize_t>& chunk) {
  std::vector<hsize_t> dims{0}, max_dims{H5S_UNLIMITED};
  dims.insert(dims.end(), tail.begin(), tail.end());
  max_dims.insert(max_dims.end(), tail.begin(), tail.end());
  const Handle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), max_dims.data()), H5Sclose,
                     "creating the space of " + name);
  const Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, "creating a dataset-creation property list");
  check(H5Pset_chunk(dcpl, static_cast<int>(chunk.size()), chunk.data()), "chunking " + name);
  check(H5Pset_fill_time(dcpl, H5D_FILL_TIME_NEVER), "setting the fill time of " + name);
  Handle set(H5Dcreate2(parent, name.c_str(), type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT), H5Dclose,
             "creating dataset " + name);
  return {std::move(set), std::move(tail), 0, name};
}

GrowingDataset GrowingDataset::open(hid_t parent, const std::string& name, hsize_t keep) {
  Handle set = open_dataset(parent, name);
  std::vector<hsize_t> dims = h5::shape(parent, name);
  if (dims.empty() || keep > dims[0]) throw Error("HDF5: " + name + " holds fewer records than expected");
  std::vector<hsize_t> tail(dims.begin() + 1, dims.end());
  dims[0] = keep;
  check(H5Dset_extent(set, dims.data()), "shrinking " + name);
  return {std::move(set), std::move(tail), keep, name};
}

void GrowingDataset::grow_and_write(hsize_t more, const std::vector<hsize_t>& start, const std::vector<hsize_t>& count,
                                    const void* data, hid_t memory_type) {
  std::vector<hsize_t> dims{length + more};
  dims.insert(dims.end(), tail.begin(), tail.end());
  check(H5Dset_extent(dataset, dims.data()), "extending " + name);
  std::vector<hsize_t> block_start(dims.size(), 0), block_count(dims);
  std::copy(start.begin(), start.end(), block_start.begin());
  std::copy(count.begin(), count.end(), block_count.begin());
  write_selection(dataset, block_start, block_count, data, memory_type, name);
  length += more;
}

AppendableDataset::AppendableDataset(hid_t parent, const std::string& name, hid_t type, std::vector<hsize_t> record) {
  // One record per chunk, its first axis cut so that a chunk stays near 1 MiB.
  std::vector<hsize_t> chunk{1};
  for (const hsize_t d : record) chunk.push_back(std::max<hsize_t>(d, 1));
  const hsize_t element = H5Tget_size(type);
  if (chunk.size() > 1) {
    const hsize_t rest = std::accumulate(chunk.begin() + 2, chunk.end(), hsize_t{1}, std::multiplies<>());
    const hsize_t max_rows = std::max<hsize_t>(1, (hsize_t{1} << 20) / (element * rest));
    chunk[1] = std::min(chunk[1], max_rows);
  } else {
    chunk[0] = std::max<hsize_t>(1, 4096 / element);  // scalar series: a few thousand records per chunk
  }
  set_ = GrowingDataset::create(parent, name, type, std::move(record), chunk);
}

AppendableDataset AppendableDataset::open(hid_t parent, const std::string& name, hsize_t keep) {
  return AppendableDataset(GrowingDataset::open(parent, name, keep));
}

void AppendableDataset::append(const void* data, hsize_t row_begin, hsize_t rows, hid_t memory_type) {
  if (set_.tail.empty())  // a scalar record: written by the rank that has it
    set_.grow_and_write(1, {set_.length}, {rows}, data, memory_type);
  else
    set_.grow_and_write(1, {set_.length, row_begin}, {1, rows}, data, memory_type);
}

GrowingRows::GrowingRows(hid_t parent, const std::string& name, hid_t type, std::vector<hsize_t> row) {
  const hsize_t row_bytes =
      H5Tget_size(type) * std::accumulate(row.begin(), row.end(), hsize_t{1}, std::multiplies<>());
  std::vector<hsize_t> chunk{std::max<hsize_t>(1, (hsize_t{1} << 20) / row_bytes)};
  chunk.insert(chunk.end(), row.begin(), row.end());
  set_ = GrowingDataset::create(parent, name, type, std::move(row), chunk);
}

GrowingRows GrowingRows::open(hid_t parent, const std::string& name, hsize_t keep) {
  return GrowingRows(GrowingDataset::open(parent, name, keep));
}

void GrowingRows::append(const void* data, hsize_t offset, hsize_t rows, hsize_t total, hid_t memory_type) {
  if (total == 0) return;  // every rank knows the total: all skip together
  set_.grow_and_write(total, {set_.length + offset}, {rows}, data, memory_type);
}

}  // namespace rheodem::io::h5
