// Running the real rheodem executable from tests, and reading back what it wrote.
#pragma once

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace rheodem::test {

struct RunResult {
  int exit_code = -1;
  std::string out, err;
};

inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

inline std::filesystem::path work_dir(const std::string& name) {
  const auto dir = std::filesystem::path(RHEODEM_TEST_WORKDIR) / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

/// Runs `rheodem <args>` (under `mpiexec -n ranks` when ranks > 0) with stdout and stderr captured under `dir`.
inline RunResult run_rheodem(const std::string& args, const std::filesystem::path& dir, int ranks = 0) {
  const auto out = dir / "stdout.txt", err = dir / "stderr.txt";
  std::string launcher;
  // Open MPI refuses root and more ranks than cores unless told; the tests run as root on 2 cores.
  if (ranks > 0)
    launcher = "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1 " +
               std::string(RHEODEM_MPIEXEC) + " -n " + std::to_string(ranks) + " ";
  const std::string cmd =
      launcher + "'" + RHEODEM_EXECUTABLE + "' " + args + " > '" + out.string() + "' 2> '" + err.string() + "'";
  const int status = std::system(cmd.c_str());
  RunResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

inline std::string scene_path(const std::string& name) {
  return std::string(RHEODEM_SOURCE_DIR) + "/scenes/" + name;
}

/// The number after `"key": ` (or after `"key": {"mean": `) in a summary.json written by rheodem.
inline double json_number(const std::string& json, const std::string& key, bool mean = true) {
  const auto at = json.find("\"" + key + "\":");
  if (at == std::string::npos) throw std::runtime_error("summary.json has no key " + key);
  std::size_t pos = at + key.size() + 3;
  if (mean) {
    const auto brace = json.find_first_not_of(" \n", pos);
    if (json[brace] == '{') pos = json.find("\"mean\":", brace) + 7;
  }
  return std::stod(json.substr(pos));
}

}  // namespace rheodem::test
