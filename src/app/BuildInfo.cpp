#include "app/BuildInfo.hpp"

#include <filesystem>
#include <system_error>
#include <vector>

// RHEODEM_VERSION, RHEODEM_GIT_COMMIT, RHEODEM_SOURCE_DIR and RHEODEM_SCRIPTS_FROM_BINDIR (the installed scripts
// directory relative to the installed executable's, from CMAKE_INSTALL_BINDIR and CMAKE_INSTALL_DATADIR), written
// by CMakeLists.txt at configure time into the build tree.
#include "app/BuildInfoValues.hpp"

namespace rheodem::app {

std::string version() {
  return RHEODEM_VERSION;
}

std::string git_commit() {
  const std::string commit = RHEODEM_GIT_COMMIT;
  return commit.empty() ? "unknown" : commit;
}

std::string version_line() {
  return "rheodem " + version() + " (git " + git_commit() + ")";
}

std::optional<std::string> find_script(const std::string& name, std::string* tried) {
  namespace fs = std::filesystem;
  std::vector<fs::path> candidates;
  std::error_code ec;
  // Linux: the executable's own path, whatever the working directory or the name it was started by.
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (!ec && !self.empty()) candidates.push_back(self.parent_path() / RHEODEM_SCRIPTS_FROM_BINDIR / name);
  candidates.push_back(fs::path(RHEODEM_SOURCE_DIR) / "scripts" / name);
  if (tried) tried->clear();
  for (const fs::path& candidate : candidates) {
    const fs::path path = candidate.lexically_normal();
    if (tried) *tried += (tried->empty() ? "" : ", ") + path.string();
    if (fs::is_regular_file(path, ec)) return path.string();
  }
  return std::nullopt;
}

}  // namespace rheodem::app
