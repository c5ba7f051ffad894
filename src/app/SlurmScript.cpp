#include "app/SlurmScript.hpp"

#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <iostream>
#include <sstream>

#include "app/CampaignRunner.hpp"
#include "app/CampaignStatus.hpp"
#include "io/AtomicFile.hpp"
#include "io/Scene.hpp"

namespace rheodem::app {

namespace {

/// Single quotes for the shell.
std::string shell_quoted(const std::string& text) {
  std::string q = "'";
  for (const char c : text) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

void check_option(const std::string& value, const char* name) {
  for (const char c : value)
    if (c == '\n' || c == ' ' || c == '\'' || c == '"')
      throw io::SceneError(std::string("--") + name + " '" + value + "' must be one word without quotes");
}

}  // namespace

std::string array_ranges(const std::vector<std::size_t>& ids) {
  std::ostringstream out;
  for (std::size_t i = 0; i < ids.size();) {
    std::size_t j = i;
    while (j + 1 < ids.size() && ids[j + 1] == ids[j] + 1) ++j;
    out << (i ? "," : "") << ids[i];
    if (j > i) out << "-" << ids[j];
    i = j + 1;
  }
  return out.str();
}

std::string slurm_script(const io::Manifest& m, const SlurmOptions& o, const std::string& executable) {
  std::vector<std::size_t> ids;
  const CampaignStatus status = campaign_status(m);
  for (std::size_t i = 0; i < m.runs.size(); ++i)
    if (status.runs[i].state != RunState::Done) ids.push_back(i);
  if (ids.empty()) return "";
  const std::string dir = m.dir.string();
  std::ostringstream s;
  s << "#!/bin/bash\n"
    << "# Slurm job array of the rheodem campaign " << m.name << ": one task per run of manifest.tsv that was not\n"
    << "# done when this was written (task id = row). Written by `rheodem sweep --slurm`; submit: sbatch " << dir
    << "/array.sbatch\n"
    << "# A task runs `rheodem sweep DIR --run-task ID`: a done run is skipped, a stopped one continues from its\n"
    << "# checkpoint. Before the time limit Slurm sends USR1 to this shell (--signal=B:USR1@" << o.signal_seconds
    << "); the run writes\n# a checkpoint and stops, and the task requeues itself to continue. docs/campaigns.md.\n"
    << "#SBATCH --job-name=rheodem-" << m.name << "\n"
    << "#SBATCH --array=" << array_ranges(ids);
  if (o.throttle > 0) s << '%' << o.throttle;
  s << "\n"
    << "#SBATCH --ntasks=" << o.ranks << "\n"
    << "#SBATCH --requeue\n#SBATCH --open-mode=append\n"
    << "#SBATCH --output=" << dir << "/logs/slurm-%A_%a.out\n"
    << "#SBATCH --signal=B:USR1@" << o.signal_seconds << "\n";
  if (!o.partition.empty()) s << "#SBATCH --partition=" << o.partition << "\n";
  if (!o.account.empty()) s << "#SBATCH --account=" << o.account << "\n";
  if (!o.time.empty()) s << "#SBATCH --time=" << o.time << "\n";
  for (const auto& extra : o.sbatch_options) s << "#SBATCH " << extra << "\n";
  s << "set -u\n"
    << "echo \"rheodem sweep: array task ${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID} (job $SLURM_JOB_ID) on "
       "$(hostname), start $(( ${SLURM_RESTART_COUNT:-0} + 1 )), $(date '+%F %T')\"\n"
    << shell_quoted(executable) << " sweep " << shell_quoted(dir) << " --run-task \"$SLURM_ARRAY_TASK_ID\" --ranks "
    << o.ranks << " --launcher " << shell_quoted(o.launcher) << " &\n"
    << "task=$!\n"
    << "# USR1 (the warning above; scancel --batch --signal=USR1) and TERM (scancel --batch --signal=TERM, the time\n"
    << "# limit): the task asks its run to checkpoint and stop, unless the run has the signal already.\n"
    << "trap 'kill -USR1 $task 2>/dev/null' USR1 TERM\n"
    << "while kill -0 $task 2>/dev/null; do wait $task; done\n"
    << "wait $task\nstatus=$?\n"
    << "if [ $status -eq " << kExitStopped << " ]; then\n"
    << "  echo \"rheodem sweep: requeueing ${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID} to continue from its "
       "checkpoint\"\n"
    << "  scontrol requeue \"${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}\"\n"
    << "  exit 0\n"
    << "fi\n"
    << "exit $status\n";
  return s.str();
}

int write_slurm_array(const io::Manifest& m, const SlurmOptions& o) {
  check_option(o.partition, "partition");
  check_option(o.account, "account");
  check_option(o.time, "time");
  if (o.ranks < 1) throw io::SceneError("--ranks must be >= 1");
  if (o.throttle < 0) throw io::SceneError("--throttle must be >= 0");
  if (o.signal_seconds < 1) throw io::SceneError("--signal-seconds must be >= 1");
  const std::string script = slurm_script(m, o, self_executable());
  if (script.empty()) {
    std::cout << "rheodem sweep: every run of " << m.dir.string() << " is done; nothing to submit" << std::endl;
    return 0;
  }
  const std::string path = (m.dir / "array.sbatch").string();
  {
    io::AtomicFile file(path);
    file.stream() << script;
    file.commit();
  }
  std::filesystem::permissions(path, std::filesystem::perms::owner_exec, std::filesystem::perm_options::add);
  std::cout << "rheodem sweep: wrote " << path << std::endl;
  if (!o.submit) {
    std::cout << "rheodem sweep: submit with: sbatch " << path << std::endl;
    return 0;
  }
  const std::string command = "sbatch --parsable " + shell_quoted(path);
  FILE* pipe = ::popen(command.c_str(), "r");
  if (!pipe) throw std::runtime_error("cannot run sbatch");
  std::string out;
  char buffer[256];
  while (std::fgets(buffer, sizeof buffer, pipe)) out += buffer;
  const int status = ::pclose(pipe);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    std::cerr << "rheodem: error: sbatch " << path << " failed (" << describe_wait_status(status) << ")" << std::endl;
    return 1;
  }
  const std::string job = out.substr(0, out.find_first_of(";\n"));
  write_runner_json(m, "slurm", o.throttle > 0 ? o.throttle : static_cast<int>(m.runs.size()), o.ranks, job);
  std::cout << "rheodem sweep: submitted job array " << job << "; follow it with `rheodem sweep " << m.dir.string()
            << " --status` or squeue -j " << job << std::endl;
  return 0;
}

}  // namespace rheodem::app
