// Checks a run makes before anything is written or allocated: that its output directory can be written, that its
// particles fit in memory, that a random packing fits the box and its cut-offs, and that explicit initial particles
// can take a first step. The checks that read only the scene are pure functions (for tests and messages);
// check_before_run makes them all on every rank and agrees on the outcome, so that a problem one rank sees (a
// node with less memory, a directory it cannot see) ends every rank together with exit 2 instead of leaving the
// others waiting in a collective call.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <optional>
#include <string>

#include "io/Scene.hpp"

namespace rheodem::io {

/// Bytes one process needs for a run of `particles` spheres of `scene` on `ranks` ranks (an upper estimate; the
/// model and the measurements behind it are in Preflight.cpp).
std::uint64_t estimated_bytes_per_process(std::uint64_t particles, const Scene& scene, int ranks);

/// Memory one process may use, and what limits it.
struct MemoryBudget {
  std::uint64_t bytes = 0;
  std::string limited_by;  ///< "physical memory / 2 ranks on this node", "RLIMIT_AS (ulimit -v)", …
};

/// The smallest of the physical memory and the container's memory limit (cgroup), each shared by the
/// `ranks_on_node` processes of this node, and the address-space limit RLIMIT_AS of this one; nullopt when none
/// can be read.
std::optional<MemoryBudget> memory_budget(int ranks_on_node);

/// "1.8 GB": bytes in SI units, three significant digits.
std::string format_bytes(double bytes);

/// Empty when a run of `particles` fits `budget`, else the message (estimate, budget, what limits it).
std::string memory_problem(std::uint64_t particles, const Scene& scene, int ranks, const MemoryBudget& budget);

/// Empty when `dir` can be the output directory: an existing writable directory, or a path whose nearest existing
/// ancestor is a writable directory (nothing is created here). Else the message, naming the path.
std::string output_directory_problem(const std::string& dir);

/// Empty when the random packing of `scene` fits the box and its cut-offs, else the message giving the smallest
/// particles.count that does. For a scene without initial.file.
std::string packing_size_problem(const Scene& scene);

/// Empty unless packing.phi is above the jamming density of the random packing, where it starts with overlaps:
/// then the warning, with the overlaps measured at that phi.
std::string packing_overlap_warning(const Scene& scene);

/// Collective over `comm`: every check above that applies (a continued run: only the output directory), then the
/// initial file read and checked (io/InitialFile.hpp). Throws SceneError on every rank when any rank found a
/// problem; rank 0 prints the warnings.
void check_before_run(const Scene& scene, const std::string& out_dir, bool resuming, MPI_Comm comm);

}  // namespace rheodem::io
