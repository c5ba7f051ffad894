// rheodem command line: `rheodem run SCENE.toml [--set section.key=value]... [--out DIR]`,
// `rheodem run --restart DIR/checkpoint.h5 [--set ...]`, `rheodem keys`,
// `rheodem export RUN.h5 --lammps-dump OUT.dump [--frames a:b:c]`, `rheodem analyze RUN.h5 [--from-strain S] [--out
// DIR]`, `rheodem model --phi LIST --gammadot-hat LIST [--eta-hat LIST] | --table FILE.csv [--params FILE] [--out
// CSV]`, `rheodem sweep SWEEP.toml|DIR ...` (campaigns: app/SweepCommand.hpp), `rheodem collect DIR`,
// `rheodem --version`.
#include <CLI/CLI.hpp>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <optional>
#include <string>
#include <string_view>

#include "app/AnalyzeCommand.hpp"
#include "app/BuildInfo.hpp"
#include "app/CollectCommand.hpp"
#include "app/ExportCommand.hpp"
#include "app/ModelCommand.hpp"
#include "app/RunCommand.hpp"
#include "app/SweepCommand.hpp"
#include "comm/MpiContext.hpp"
#include "core/Simulation.hpp"
#include "io/Scene.hpp"

namespace {

/// What ends the process when an exception escapes a destructor or a noexcept function: the message, then every
/// rank stopped (a rank that died alone would leave the others waiting in a collective call).
[[noreturn]] void terminate_all_ranks() {
  std::string what = "an unknown error";
  if (const std::exception_ptr current = std::current_exception()) {
    try {
      std::rethrow_exception(current);
    } catch (const std::exception& e) {
      what = e.what();
    } catch (...) {
    }
  }
  std::cerr << "rheodem: fatal error: " << what << std::endl;
  int initialised = 0, finalised = 0;
  MPI_Initialized(&initialised);
  MPI_Finalized(&finalised);
  if (initialised && !finalised) MPI_Abort(MPI_COMM_WORLD, 1);
  std::abort();
}

/// "run, keys, export, analyze".
std::string subcommand_names(const CLI::App& cli) {
  std::string names;
  for (const auto* sub : cli.get_subcommands([](const CLI::App*) { return true; }))
    names += (names.empty() ? "" : ", ") + sub->get_name();
  return names;
}

/// Why the command line names no subcommand that exists (empty when it does, or starts with an option such as
/// --help, which CLI11 handles). CLI11 says only "A subcommand is required" for a mistyped one.
std::string subcommand_problem(const CLI::App& cli, int argc, char** argv) {
  if (argc < 2) return "a subcommand is required: " + subcommand_names(cli) + " (rheodem --help)";
  const std::string first = argv[1];
  if (first.empty() || first[0] == '-') return "";
  for (const auto* sub : cli.get_subcommands([](const CLI::App*) { return true; }))
    if (sub->get_name() == first) return "";
  return "unknown subcommand '" + first + "'; the subcommands are " + subcommand_names(cli) + " (rheodem --help)";
}

/// `rheodem sweep` options (app/SweepCommand.hpp).
CLI::App* add_sweep_command(CLI::App& cli, rheodem::app::SweepOptions& o, std::size_t& task) {
  auto* cmd = cli.add_subcommand("sweep", "expand a sweep file into a campaign of runs; run, submit or follow it");
  cmd->add_option("input", o.input, "sweep file (TOML) or campaign directory")->required();
  cmd->add_option("--out", o.out, "campaign directory for a sweep file (default sweeps/<sweep name>)");
  cmd->add_flag("--run", o.run, "run the campaign here, resuming where it stopped");
  cmd->add_option("--workers", o.workers, "runs at a time with --run (1)");
  cmd->add_option("--ranks", o.ranks, "MPI ranks of each run (1: the binary itself, no launcher)");
  cmd->add_option("--launcher", o.launcher,
                  "command before `rheodem run` for --ranks > 1, {ranks} replaced (default \"mpiexec --bind-to none "
                  "-n {ranks}\", under Slurm \"mpirun -n {ranks}\")");
  cmd->add_flag("--retry-failed", o.retry_failed, "with --run: run failed runs again");
  cmd->add_flag("--status", o.status, "done / running / failed / pending runs, wall time, ETA");
  cmd->add_flag("--all", o.status_all, "with --status: a line per run");
  cmd->add_option("--run-task", task, "run one manifest row (what each Slurm array task does)");
  cmd->add_flag("--slurm", o.slurm, "write DIR/array.sbatch, a Slurm job array of the runs not done");
  cmd->add_flag("--submit", o.slurm_options.submit, "with --slurm: submit it with sbatch");
  cmd->add_option("--throttle", o.slurm_options.throttle, "with --slurm: at most this many tasks at a time (%K)");
  cmd->add_option("--partition", o.slurm_options.partition, "with --slurm: #SBATCH --partition");
  cmd->add_option("--account", o.slurm_options.account, "with --slurm: #SBATCH --account");
  cmd->add_option("--time", o.slurm_options.time, "with --slurm: #SBATCH --time, e.g. 04:00:00");
  cmd->add_option("--signal-seconds", o.slurm_options.signal_seconds,
                  "with --slurm: USR1 (checkpoint, requeue) this many seconds before the time limit (120)");
  cmd->add_option("--sbatch", o.slurm_options.sbatch_options,
                  "with --slurm: a further #SBATCH option, e.g. --sbatch=--mem-per-cpu=2G (repeatable)")
      ->expected(1)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  return cmd;
}

/// Campaign commands start (or read) runs and never join MPI themselves: a runner that called MPI_Init would pass
/// its MPI environment to the mpiexec and one-rank runs it starts.
bool is_campaign_command(int argc, char** argv) {
  if (argc < 2) return false;
  const std::string_view command = argv[1];
  return command == "sweep" || command == "collect";
}

/// The options of every subcommand, filled by CLI11.
struct CommandLine {
  rheodem::app::RunOptions run;
  rheodem::app::ExportOptions exported;
  rheodem::app::AnalyzeOptions analyze;
  double from_strain = 0.0;
  CLI::Option* from_option = nullptr;  ///< analyze --from-strain (given or not)
  rheodem::app::ModelOptions model;
  rheodem::app::SweepOptions sweep;
  std::size_t sweep_task = 0;
  CLI::App* sweep_cmd = nullptr;
  rheodem::app::CollectOptions collect;
};

void add_run_command(CLI::App& cli, rheodem::app::RunOptions& run) {
  auto* run_cmd = cli.add_subcommand("run", "run a scene and write summary.json, stress.csv, final_state.csv");
  run_cmd->add_option("scene", run.scene, "scene file (TOML)");
  run_cmd->add_option("--restart", run.restart,
                      "continue the run saved in this checkpoint (DIR/checkpoint.h5) on any number of ranks");
  run_cmd->add_option("--set", run.overrides, "override a scene key: section.key=value (repeatable)");
  run_cmd->add_option("--out", run.out_dir, "output directory (default runs/<scene name>)");
  run_cmd->add_flag("--overwrite", run.overwrite,
                    "replace the results of an earlier run in the output directory (without it such a directory is "
                    "refused; a run continued with --restart in its own directory needs no flag)");
}

void add_export_command(CLI::App& cli, rheodem::app::ExportOptions& exported) {
  auto* export_cmd = cli.add_subcommand("export", "convert the trajectory of a run file (run.h5) for other programs");
  export_cmd->add_option("run_file", exported.run_file, "run file written by rheodem run (DIR/run.h5)")->required();
  export_cmd->add_option("--lammps-dump", exported.lammps_dump, "write a LAMMPS text dump (OVITO, LAMMPS read_dump)")
      ->required();
  export_cmd->add_option("--frames", exported.frames,
                         "frames to export: k, a:b or a:b:c (Python slice of the frame indices; default: all)");
}

void add_analyze_command(CLI::App& cli, CommandLine& c) {
  rheodem::app::AnalyzeOptions& analyze = c.analyze;
  auto* analyze_cmd = cli.add_subcommand(
      "analyze", "microstructure of a run's steady state: fabric, radial distributions, velocity correlation, regime");
  analyze_cmd->add_option("run_file", analyze.input, "run file written by rheodem run (DIR/run.h5)")->required();
  c.from_option = analyze_cmd->add_option("--from-strain", c.from_strain,
                                          "first strain of the steady state (default: the run's run.discard_strain)");
  analyze_cmd->add_option("--out", analyze.out_dir, "output directory (default: the directory of the run file)");
  analyze_cmd->add_option("--angular-bins", analyze.angular_bins, "bins of the radial distributions (72)");
  analyze_cmd->add_option("--cell", analyze.cell, "cell of the velocity-correlation grid, in d (0.5)");
  analyze_cmd->add_option("--bin", analyze.bin, "bin width of c(r), in d (0.5)");
  analyze_cmd->add_flag("!--no-plots", analyze.plots, "do not run scripts/plot_analysis.py");
}

void add_commands(CLI::App& cli, CommandLine& c) {
  add_run_command(cli, c.run);
  cli.add_subcommand("keys", "list every scene key with its default and meaning");
  add_export_command(cli, c.exported);
  add_analyze_command(cli, c);
  rheodem::app::add_model_subcommand(cli, c.model);
  c.sweep_cmd = add_sweep_command(cli, c.sweep, c.sweep_task);
  auto* collect_cmd =
      cli.add_subcommand("collect", "the ensemble flow curve of a campaign: flow_curve.csv/.json, runs.csv");
  collect_cmd->add_option("dir", c.collect.dir, "campaign directory (written by rheodem sweep)")->required();
  collect_cmd->add_flag("--steady-only", c.collect.steady_only, "leave out runs that did not reach a steady state");
}

/// Parses the command line and runs the subcommand it names; returns its exit code.
int run_subcommand(CLI::App& cli, CommandLine& c, int argc, char** argv,
                   std::optional<rheodem::comm::MpiContext>& mpi_context, int rank) {
  if (const std::string problem = subcommand_problem(cli, argc, argv); !problem.empty())
    throw rheodem::io::SceneError(problem);
  cli.parse(argc, argv);
  if (cli.got_subcommand("sweep")) {
    if (c.sweep_cmd->get_option("--run-task")->count() > 0) c.sweep.run_task = c.sweep_task;
    return rheodem::app::sweep_command(c.sweep);
  }
  if (cli.got_subcommand("collect")) return rheodem::app::collect_command(c.collect);
  if (cli.got_subcommand("keys")) {
    if (rank == 0) std::cout << rheodem::io::describe_keys();
    return 0;
  }
  if (cli.got_subcommand("analyze")) {
    if (c.from_option->count() > 0) c.analyze.from_strain = c.from_strain;
    return rheodem::app::analyze_command(c.analyze, *mpi_context);
  }
  if (cli.got_subcommand("model")) return rheodem::app::model_command(c.model, rank == 0);
  if (cli.got_subcommand("export")) return rheodem::app::export_command(c.exported, *mpi_context);
  return rheodem::app::run_command(c.run, *mpi_context);
}

}  // namespace

int main(int argc, char** argv) {
  std::set_terminate(terminate_all_ranks);
  std::optional<rheodem::comm::MpiContext> mpi_context;
  if (!is_campaign_command(argc, argv)) mpi_context.emplace(argc, argv);
  const int rank = mpi_context ? mpi_context->rank() : 0;
  CLI::App cli{"rheodem: discrete element rheology of dense non-Brownian suspensions"};
  cli.require_subcommand(1);
  cli.set_version_flag("--version", rheodem::app::version_line(), "print the version and git commit, then exit");
  CommandLine commands;
  add_commands(cli, commands);

  int code = 0;
  try {
    code = run_subcommand(cli, commands, argc, argv, mpi_context, rank);
  } catch (const CLI::ParseError& e) {
    code = rank == 0 ? cli.exit(e) : e.get_exit_code();
  } catch (const rheodem::io::SceneError& e) {
    if (rank == 0) std::cerr << "rheodem: error: " << e.what() << std::endl;
    code = 2;
  } catch (const rheodem::core::InstabilityError& e) {
    if (e.reporter())
      std::cerr << "rheodem: error: " << e.what() << "\nrheodem: the last good state was written to last_good_state.csv"
                << std::endl;
    code = 3;
  } catch (const std::exception& e) {
    // An error that only some ranks see must not leave the others waiting in a collective: it ends them all
    // (io/Hdf5.hpp: no collective close is attempted while such an error unwinds).
    if (mpi_context && mpi_context->size() > 1) {
      std::cerr << "rheodem: error on rank " << mpi_context->rank() << " of " << mpi_context->size() << ": " << e.what()
                << "\nrheodem: stopping every rank" << std::endl;
      MPI_Abort(mpi_context->comm(), 1);
    }
    std::cerr << "rheodem: error: " << e.what() << std::endl;
    code = 1;
  }
  return code;
}
