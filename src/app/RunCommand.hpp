// `rheodem run SCENE.toml [--set k=v]... [--out DIR]` or `rheodem run --restart CHECKPOINT [--set k=v]...`: set up the
// initial state, run the engine with progress lines, and write stress.csv, summary.json and final_state.csv.
#pragma once

#include <string>
#include <vector>

#include "comm/MpiContext.hpp"

namespace rheodem::app {

struct RunOptions {
  std::string scene;    ///< empty when continuing from a checkpoint
  std::string restart;  ///< checkpoint to continue from (--restart)
  std::vector<std::string> overrides;
  std::string out_dir;     ///< empty: runs/<scene stem>
  bool overwrite = false;  ///< replace the results of an earlier run in out_dir (app/OutputDirectory.hpp)
};

/// Returns the process exit code. Bad input throws io::SceneError before anything is written; an unstable run
/// throws core::InstabilityError after writing last_good_state.csv.
int run_command(const RunOptions& options, comm::MpiContext& mpi);

}  // namespace rheodem::app
