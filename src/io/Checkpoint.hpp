// DIR/checkpoint.h5: everything a run needs to continue — every rank's core::SimulationCheckpoint, the scene and
// the decomposition state.
//
// Written collectively (parallel HDF5, each rank its block of rows, with Fletcher-32 checksums) to
// checkpoint.h5.tmp, which replaces the previous checkpoint by a rename only once it is complete: a run killed at any
// moment leaves the last complete checkpoint in place. The layout is in docs/output.md.
//
// Continued on as many ranks as wrote it, every rank takes back its own block in the order it wrote it, so the run
// goes on bit for bit (same halo plans, same neighbour lists, same summation order). On another rank count every
// rank reads all rows and keeps those it owns.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <functional>
#include <string>

#include "comm/DomainDecomposition.hpp"
#include "core/Simulation.hpp"
#include "io/Scene.hpp"

namespace rheodem::io {

/// A checkpoint that cannot be used: missing, not HDF5, not a rheodem checkpoint, truncated or damaged. The message
/// names the file and what is wrong. Bad input, like a bad scene.
class CheckpointError : public SceneError {
 public:
  using SceneError::SceneError;
};

inline constexpr const char* kCheckpointFormat = "rheodem checkpoint";
inline constexpr std::int64_t kCheckpointVersion = 2;  ///< 2: stress samples carry the energy terms (§M15)

struct CheckpointMeta {
  std::string scene_text;      ///< the scene as first given (with its overrides)
  std::string scene_resolved;  ///< every key as the run uses it (resolved_scene_toml)
  std::string scene_file;
  double dt = 0.0;
  std::int64_t step = 0;
  std::int64_t particles = 0;
  std::int64_t ranks = 1;                   ///< ranks that wrote it
  std::string decomposition = "cartesian";  ///< parallel.decomposition of the run that wrote it
  std::string run_id;  ///< the run's identity, shared with its run.h5 (which a restart checks it continues)
};

/// Collective: writes `path` atomically (through path + ".tmp" and a rename).
void write_checkpoint(MPI_Comm comm, const std::string& path, const core::SimulationCheckpoint& local,
                      const CheckpointMeta& meta, const comm::DecompositionState& decomposition);

/// Collective: the metadata alone (to set up the run before its particles are read). Throws CheckpointError, on
/// every rank together.
CheckpointMeta read_checkpoint_meta(MPI_Comm comm, const std::string& path);

struct RestoredState {
  core::SimulationCheckpoint local;        ///< this rank's share
  bool same_layout = false;                ///< written on as many ranks: `local` is this rank's block, in its order
  comm::DecompositionState decomposition;  ///< as written (meaningful when same_layout)
};

/// Collective: this rank's share of the state. On another rank count, the particles for which
/// `owns(position at the last rebuild, box at the last rebuild)` holds, with the history entries whose smaller id
/// they carry. Throws CheckpointError, on every rank together.
/// `keep_layout` false treats it as written on another rank count (for a run that changes its decomposition).
RestoredState read_checkpoint(MPI_Comm comm, const std::string& path,
                              const std::function<bool(const core::Vec3&, const core::Box&)>& owns,
                              bool keep_layout = true);

}  // namespace rheodem::io
