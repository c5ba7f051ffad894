#include "app/OutputDirectory.hpp"

#include <filesystem>
#include <stdexcept>
#include <system_error>

namespace rheodem::app {

namespace fs = std::filesystem;

namespace {

// Left by a run killed while writing (AtomicFile, the checkpoint's collective write); never results.
const std::vector<std::string> kPartialNames = {"checkpoint.h5.tmp", "summary.json.tmp", "stress.csv.tmp",
                                                "final_state.csv.tmp", "last_good_state.csv.tmp"};

/// 'path', for messages.
std::string in_quotes(const fs::path& path) {
  std::string text(1, '\'');
  text += path.string();
  text += '\'';
  return text;
}

bool same_file(const fs::path& a, const fs::path& b) {
  std::error_code ec;
  return fs::exists(a, ec) && fs::exists(b, ec) && fs::equivalent(a, b, ec);
}

}  // namespace

const std::vector<std::string>& run_output_names() {
  static const std::vector<std::string> names = {"summary.json",    "stress.csv",
                                                 "final_state.csv", "last_good_state.csv",
                                                 "run.h5",          "run.xdmf",
                                                 "checkpoint.h5",   "run.h5.unreadable",
                                                 "analysis.h5",     "analysis.json",
                                                 "fabric.csv",      "radial.csv",
                                                 "correlation.csv", "stress_contributions.csv"};
  return names;
}

bool OutputPlan::continues_in_place() const {
  if (continued_checkpoint.empty()) return false;
  const fs::path checkpoint_dir = fs::path(continued_checkpoint).parent_path();
  std::error_code ec;
  return fs::equivalent(checkpoint_dir.empty() ? fs::path(".") : checkpoint_dir, dir.empty() ? "." : dir, ec);
}

std::string output_directory_conflict(const OutputPlan& plan) {
  const fs::path dir = plan.dir.empty() ? fs::path(".") : fs::path(plan.dir);
  const bool in_place = plan.continues_in_place();
  std::string held;
  for (const auto& name : run_output_names()) {
    const fs::path output = dir / name;
    for (const auto& input : plan.inputs) {
      // The checkpoint a run continues in place is read before it is replaced: that is how a run goes on.
      if (in_place && name == "checkpoint.h5") continue;
      if (same_file(input, output))
        return in_quotes(input) + " is an input of this run and would be overwritten by its output " + output.string() +
               "; copy it out of " + in_quotes(dir) + " or choose another --out";
    }
    std::error_code ec;
    if (fs::exists(output, ec)) held += (held.empty() ? "" : ", ") + name;
  }
  if (!held.empty() && !in_place && !plan.overwrite)
    return in_quotes(dir) + " holds the results of an earlier run (" + held +
           "); give --overwrite to replace them, or choose another --out";
  return {};
}

void prepare_output_directory(const OutputPlan& plan) {
  const fs::path dir = plan.dir.empty() ? fs::path(".") : fs::path(plan.dir);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw std::runtime_error("cannot create the output directory " + in_quotes(dir) + ": " + ec.message());
  std::vector<std::string> replaced = kPartialNames;
  if (!plan.continues_in_place() && plan.overwrite)
    replaced.insert(replaced.end(), run_output_names().begin(), run_output_names().end());
  for (const auto& name : replaced) {
    fs::remove(dir / name, ec);
    if (ec) throw std::runtime_error("cannot remove " + in_quotes(dir / name) + ": " + ec.message());
  }
}

void remove_stale_outputs(const std::string& dir) {
  std::error_code ec;
  fs::remove(fs::path(dir.empty() ? "." : dir) / "last_good_state.csv", ec);
}

}  // namespace rheodem::app
