// Reading a finished run file (run.h5, docs/output.md) back for the analysis: what the run was (its resolved scene,
// particles, box), its trajectory and pair frames' indices and its stress records, then one pair frame or one
// trajectory frame at a time. Read-only, every rank by itself (MPI_COMM_SELF): no collective I/O.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "analysis/Microstructure.hpp"
#include "core/Simulation.hpp"
#include "io/Hdf5.hpp"
#include "io/Scene.hpp"

namespace rheodem::io {

/// What the run file says about the run.
struct RunInfo {
  Scene scene;
  std::vector<std::int64_t> ids;  ///< ascending
  std::vector<double> diameters;  ///< of ids
  core::Vec3 lengths;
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

  /// Diameter of particle `id`; throws std::runtime_error for an id the run does not have.
  double diameter_of(std::int64_t id) const;
};

/// Throws h5::Error naming `path` when the file is not a rheodem run file or holds no trajectory frames.
RunInfo read_run_info(hid_t file, const std::string& path);

/// Pair frame k (an index into info.pair_step).
analysis::PairFrame read_pair_frame(hid_t file, const RunInfo& info, std::size_t k);

/// One trajectory frame: rows of the F×N×3 datasets particles/all/{position,velocity}/value.
struct TrajectoryFrame {
  std::vector<core::Vec3> x, v;
};
class TrajectoryReader {
 public:
  TrajectoryReader(hid_t file, std::size_t particles);
  TrajectoryFrame frame(hsize_t k) const;

 private:
  h5::Handle positions_, velocities_;
  std::size_t particles_;
};

}  // namespace rheodem::io
