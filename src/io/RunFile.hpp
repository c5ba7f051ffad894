// The run's HDF5 file, DIR/run.h5, laid out after H5MD 1.1 and written collectively by all ranks (MPI-IO, each
// rank its own hyperslab, no gather to one rank). The schema is in docs/output.md.
//
// Frames are stored in global-id order whatever the rank count: at every frame the particles are redistributed
// (one MPI_Alltoallv) so that rank r holds the contiguous id-ordered rows [N r / P, N (r+1) / P) and writes them as
// one hyperslab. Files written on different rank counts therefore compare row by row.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "comm/RecordExchange.hpp"
#include "core/Box.hpp"
#include "core/ParticleStore.hpp"
#include "core/Simulation.hpp"
#include "io/Hdf5.hpp"

namespace rheodem::io {

struct RunFileInfo {
  std::string scene_text;      ///< the scene as given (with its --set overrides)
  std::string scene_resolved;  ///< every key as used (resolved_scene_toml)
  std::string scene_file;
  double dt = 0.0;
  std::int64_t trajectory_every = 0;
  std::int64_t observables_every = 0;
  std::int64_t pairs_every = 0;  ///< 0: no pairs/ group
  std::string run_id;            ///< the run's identity (parameters/run_id), checked by a restart
};

/// Test hook for the error path of a multi-rank run: with RHEODEM_INJECT_WRITE_FAILURE="RANK:FRAME" in the
/// environment, rank RANK fails (throws h5::Error) as a full disk would when it writes trajectory frame FRAME
/// (0 = the initial frame), while the other ranks go on into the collective write.
void throw_injected_write_failure(int rank, std::int64_t frame);

class RunFile {
 public:
  /// Collective: creates `path` (replacing any earlier file) with the H5MD layout for the owned particles of
  /// `store` on every rank; their ids fix the row order for the whole run.
  RunFile(MPI_Comm comm, const std::string& path, const core::ParticleStore& store, const RunFileInfo& info);

  /// Collective: reopens the run file of a run continued from a checkpoint at `resume_step`, dropping any record
  /// written after that step (the continued run writes them again). Throws h5::Error when the file is missing,
  /// damaged or holds other particles.
  RunFile(MPI_Comm comm, const std::string& path, const core::ParticleStore& store, const RunFileInfo& info,
          std::int64_t resume_step);
  /// Why `path` cannot be continued by the run `run_id` of `particles` particles (another run's file, damaged,
  /// not a run file), or "" when it can. Reads it alone, read-only.
  static std::string reopen_problem(const std::string& path, const std::string& run_id, std::size_t particles);

  /// Collective: one trajectory frame (positions, images, velocities, angular velocities, forces, box).
  void write_frame(std::int64_t step, double time, const core::Box& box, const core::ParticleStore& store);
  /// Collective: appends the stress samples (identical on every rank) not yet written whose step is a multiple of
  /// the observables interval.
  void write_observables(std::span<const core::StressSample> samples);
  /// Collective (the same value on every rank): the run's energy-balance residual (docs/model.md §M15) as the
  /// attribute observables/energy_residual; NaN where it is undefined.
  void write_energy_residual(double residual);
  /// Collective: one frame of pair records (each rank its own pairs), stored in (id_i, id_j) order whatever the
  /// rank count.
  void write_pairs(std::int64_t step, double time, std::span<const core::PairRecord> local);
  /// Collective: pushes everything written so far to the file.
  void flush();
  /// Collective: flush(), then rank 0 makes the file durable (fsync), as a checkpoint is before it is renamed.
  void sync();

  std::int64_t frames() const { return frames_; }
  std::int64_t pair_frames() const { return pair_frames_; }
  /// Time of each frame in the file (one entry per frame, in order; after a restart those kept from before too).
  const std::vector<double>& frame_times() const { return frame_times_; }
  /// Number of particle rows (N).
  std::size_t particles() const { return ids_.size(); }
  const std::string& path() const { return path_; }

 private:
  struct Series {  // one H5MD time-dependent element: step, time, value
    h5::AppendableDataset step, time, value;
  };
  Series make_series(hid_t parent, const std::string& name, hid_t type, std::vector<hsize_t> record);
  /// What both public constructors share: the communicator, cadence and the id table of the rows.
  RunFile(MPI_Comm comm, const std::string& path, const core::ParticleStore& store, std::int64_t observables_every);
  void append_time(Series& s, std::int64_t step, double time);
  /// The id table and this rank's rows, from the owned particles of every rank.
  void set_rows(const core::ParticleStore& store);
  /// An existing series, keeping its records up to `resume_step`.
  Series open_series(hid_t parent, const std::string& name, std::int64_t resume_step);

  MPI_Comm comm_;
  int rank_ = 0, size_ = 1;
  std::string path_;
  h5::Handle file_;
  std::vector<std::int64_t> ids_;  ///< all particle ids, ascending: row k holds ids_[k]
  std::size_t row_begin_ = 0, row_end_ = 0;
  std::int64_t observables_every_ = 1;
  comm::RecordExchange frame_exchange_, pair_exchange_;  // buffers kept from frame to frame
  std::int64_t frames_ = 0;
  std::vector<double> frame_times_;
  std::size_t samples_written_ = 0;
  std::int64_t last_observable_step_ = -1;  ///< records up to this step were in the file when it was reopened

  struct PairSeries {  // pairs/: per frame step, time, first row and row count; then the rows of every frame
    h5::AppendableDataset step, time, offset, count;
    h5::GrowingRows id, normal, gap, contact_force, lubrication_force, relative_velocity, tangential_displacement;
  };
  void create_pairs(std::int64_t every);
  bool has_pairs_ = false;
  PairSeries pairs_;
  std::int64_t pair_frames_ = 0;

  Series box_;
  std::vector<Series> frame_series_;  ///< one per field of kParticleFields with kFrames, in table order
  Series stress_contact_, stress_fluid_, stress_kinetic_, stress_total_, strain_, contacts_, lubricated_;
  Series energy_;  ///< the energy terms of §M15 per sample (docs/output.md)

  /// Rank that writes row `row`.
  int writer_of(std::size_t row) const;
  /// Sends each owned particle's record (row, then `width` values from pack) to the writer of its row; returns
  /// this rank's rows in order, `width` values each (a buffer reused from frame to frame).
  template <class Pack>
  const std::vector<double>& to_writers(const core::ParticleStore& store, std::size_t width, Pack pack);

  /// Appends one frame of each kFrames field from `rows` (their records, as to_writers returns them).
  void append_frame_fields(std::int64_t step, double time, const std::vector<double>& rows);
  /// The reused column buffer for numbers of type N.
  template <class N>
  std::vector<N>& column_buffer();

  // Per-frame buffers, kept: fresh multi-MB allocations per frame cost more in page faults than the write itself.
  std::vector<double> rows_, double_column_;
  std::vector<std::int32_t> int32_column_;
  std::vector<std::int64_t> int64_column_;
  std::vector<std::size_t> row_of_;
  std::vector<int> dest_;
};

}  // namespace rheodem::io
