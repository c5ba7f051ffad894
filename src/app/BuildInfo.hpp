// What the executable knows about its own build and installation: the version, the git commit it was configured
// from, and where the scripts it runs at run time are.
//
// The version is CMake's PROJECT_VERSION; the commit is `git describe --always --dirty` of the source tree when CMake
// last configured it (a commit in the tree makes the next build reconfigure; uncommitted edits alone do not), or
// "unknown" when the sources are not a git checkout. Both come from a header CMake generates for BuildInfo.cpp
// alone, so a new commit recompiles this one file.
//
// Scripts are looked up first in the installed layout, relative to the executable (bin/rheodem →
// share/rheodem/scripts, the layout `cmake --install` makes), then in the source tree the executable was built from,
// so a build tree runs its own sources' scripts and an installed copy needs no source tree.
#pragma once

#include <optional>
#include <string>

namespace rheodem::app {

/// PROJECT_VERSION, e.g. "0.1.0".
std::string version();
/// `git describe --always --dirty` at configure time, e.g. "565b14b" or "565b14b-dirty"; "unknown" outside git.
std::string git_commit();
/// The line `rheodem --version` prints: "rheodem 0.1.0 (git 565b14b)".
std::string version_line();

/// The run-time script `name` (e.g. "plot_analysis.py"): the installed copy next to the executable, else the source
/// tree's scripts/ directory; nullopt when neither exists. `tried` (if given) receives the paths looked at.
std::optional<std::string> find_script(const std::string& name, std::string* tried = nullptr);

}  // namespace rheodem::app
