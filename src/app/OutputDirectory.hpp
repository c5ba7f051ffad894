// The output directory of a run, and the rules that keep results safe in it:
// - a run never starts in a directory that holds another run's results unless told to replace them
//   (`--overwrite`); a run continued in its own directory (`--restart DIR/checkpoint.h5`) is the one exception;
// - a run never writes over or deletes one of its own inputs (the scene, initial.file, the checkpoint it continues),
//   even with --overwrite;
// - the checks are made, and the directory cleared, only once the input is known to be valid, before anything is
//   written; the files of the end of a run (summary.json, stress.csv, final_state.csv) are replaced atomically.
#pragma once

#include <string>
#include <vector>

namespace rheodem::app {

/// The names a run (and `rheodem analyze` of it) writes in its directory; any of them present means the directory
/// holds a run's results.
const std::vector<std::string>& run_output_names();

struct OutputPlan {
  std::string dir;
  bool overwrite = false;            ///< --overwrite: replace the results of an earlier run
  std::string continued_checkpoint;  ///< --restart CHECKPOINT ("" for a new run)
  std::vector<std::string> inputs;   ///< files the run reads (scene, initial.file, checkpoint)

  /// Continuing a run in the directory its checkpoint is in: its run.h5 and checkpoint.h5 are kept and extended.
  bool continues_in_place() const;
};

/// Why the run may not use `plan.dir` (another run's results, one of its inputs among the outputs), with what to do
/// instead; "" when it may. Touches nothing. (That the directory can be written at all is io::check_before_run's.)
std::string output_directory_conflict(const OutputPlan& plan);

/// Creates the directory and removes what the run replaces: every earlier result (--overwrite), or for a run
/// continued in place only the files a killed run may have left half-written. Throws std::runtime_error naming the
/// path on failure.
void prepare_output_directory(const OutputPlan& plan);

/// Removes the files of an earlier, failed stretch of a run that its successful end makes stale
/// (last_good_state.csv of a continued run).
void remove_stale_outputs(const std::string& dir);

}  // namespace rheodem::app
