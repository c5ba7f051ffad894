#include "app/SweepCommand.hpp"

#include <cstdlib>
#include <filesystem>
#include <iostream>

#include "app/CampaignRunner.hpp"
#include "app/CampaignStatus.hpp"
#include "io/Manifest.hpp"
#include "io/Scene.hpp"
#include "io/Sweep.hpp"
#include "io/TextFile.hpp"

namespace rheodem::app {

namespace {

namespace fs = std::filesystem;

/// The runner starts its runs (and their ranks) itself: under mpirun there would be one runner per rank.
void refuse_mpi_launch() {
  for (const char* size : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"}) {
    const char* v = std::getenv(size);
    if (v && std::atoi(v) > 1)
      throw io::SceneError(
          "rheodem sweep starts its runs itself (--ranks R for MPI runs): run it as one process, "
          "not under mpirun or srun");
  }
}

/// Expands the sweep file into `dir` and says what changed.
void expand(const std::string& sweep_file, const fs::path& dir) {
  const io::SweepSpec spec = io::parse_sweep(sweep_file);
  const std::vector<io::SweepRun> runs = io::expand_sweep(spec);  // every check, before anything is written
  if (fs::exists(dir) && !fs::is_directory(dir))
    throw io::SceneError("--out " + dir.string() + " exists and is not a directory");
  const io::CampaignUpdate update = io::write_campaign(dir, spec, runs, io::read_text(sweep_file).value_or(""));
  const std::size_t points = runs.empty() ? 0 : runs.back().point + 1;
  std::cout << "rheodem sweep: " << runs.size() << " runs (" << points << " state points x "
            << std::max<std::size_t>(1, spec.seeds.size()) << " realisation(s)) in " << dir.string() << "; "
            << update.new_scenes << " new; manifest " << (dir / "manifest.tsv").string() << std::endl;
  if (!update.changed.empty())
    std::cout << "rheodem sweep: " << update.changed.size() << " run(s) have a new scene and will run afresh, e.g. "
              << update.changed.front() << std::endl;
  if (!update.left_over.empty())
    std::cout << "rheodem sweep: " << update.left_over.size() << " director(y/ies) under " << (dir / "runs").string()
              << " belong to no run of this sweep (left as they are), e.g. " << update.left_over.front() << std::endl;
}

int count_actions(const SweepOptions& o) {
  return static_cast<int>(o.run) + static_cast<int>(o.status) + static_cast<int>(o.slurm) +
         static_cast<int>(o.run_task.has_value());
}

fs::path campaign_dir(const SweepOptions& o) {
  if (fs::is_directory(o.input)) {
    if (!o.out.empty() && fs::absolute(o.out) != fs::absolute(o.input))
      throw io::SceneError("--out goes with a sweep file; " + o.input + " is a campaign directory already");
    if (!io::is_campaign(o.input))
      throw io::SceneError("'" + o.input +
                           "' is a directory without manifest.json: give a sweep file (TOML) or a "
                           "campaign directory written by rheodem sweep");
    return o.input;
  }
  const fs::path dir = o.out.empty() ? fs::path("sweeps") / fs::path(o.input).stem() : fs::path(o.out);
  // Following or running one row of a campaign reads it as it is: expanding again could change it under the runs.
  if (o.status || o.run_task) {
    if (!io::is_campaign(dir))
      throw io::SceneError(std::string(o.status ? "--status" : "--run-task") + ": no campaign in " + dir.string() +
                           " (expand it first: rheodem sweep " + o.input + " --out " + dir.string() + ")");
    return dir;
  }
  expand(o.input, dir);
  return dir;
}

}  // namespace

int sweep_command(const SweepOptions& o) {
  refuse_mpi_launch();
  if (count_actions(o) > 1) throw io::SceneError("give one of --run, --slurm, --status and --run-task");
  if (o.workers < 1) throw io::SceneError("--workers must be >= 1");
  if (o.ranks < 1) throw io::SceneError("--ranks must be >= 1");
  const fs::path dir = campaign_dir(o);
  const io::Manifest manifest = io::read_manifest(dir);
  LaunchOptions launch;
  launch.ranks = o.ranks;
  if (!o.launcher.empty()) launch.launcher = o.launcher;
  if (o.run) {
    LocalRunOptions local;
    local.launch = launch;
    local.workers = o.workers;
    local.retry_failed = o.retry_failed;
    return run_local(manifest, local);
  }
  if (o.run_task) {
    if (o.launcher.empty()) launch.launcher = "mpirun -n {ranks}";
    return run_task(manifest, *o.run_task, launch);
  }
  if (o.slurm) {
    SlurmOptions slurm = o.slurm_options;
    slurm.ranks = o.ranks;
    if (!o.launcher.empty()) slurm.launcher = o.launcher;
    return write_slurm_array(manifest, slurm);
  }
  if (o.status || fs::is_directory(o.input)) {
    print_status(std::cout, manifest, campaign_status(manifest), o.status_all);
    return 0;
  }
  std::cout << "rheodem sweep: run it here with `rheodem sweep " << dir.string()
            << " --run --workers N`, or on Slurm with `rheodem sweep " << dir.string() << " --slurm --submit`"
            << std::endl;
  return 0;
}

}  // namespace rheodem::app
