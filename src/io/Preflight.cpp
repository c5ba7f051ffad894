#include "io/Preflight.hpp"

#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <numbers>
#include <sstream>

#include "comm/MpiContext.hpp"
#include "core/NeighborList.hpp"
#include "core/Packing.hpp"
#include "io/InitialFile.hpp"

namespace rheodem::io {

namespace {

// Memory model, bytes per sphere (64-bit; vectors filled by push_back may hold up to twice their size).
//   Every rank makes the whole initial state and then keeps its share (RunCommand, make_initial_state): the packing
//   generator's x, v, f, list reference and scratch velocities (5 × 24 B), species, ids and cell sort (~30 B), its
//   half Verlet list (~8 pairs of 6 B, grown: ~100 B), the packing (32 B) and the initial state and share as
//   ParticleState (88 B each, grown: ~350 B): kInitialStateBytes.
//   Per particle a rank holds, owned or ghost: the ParticleStore (5 Vec3, 3 doubles, id, image: 164 B), the list
//   references and last-good/pending state copies (~200 B), cell lists, halo and gather plans (~40 B), and the
//   checkpoint and frame copies made when writing (~100 B): kLocalParticleBytes.
//   Per half-list pair: the neighbour index (4 B), the hot tangential history (24 B), gather and remote-force entries
//   (~12 B) and, for pairs in contact, a node of the cold history map (~40 B): kPairBytes.
// Pairs per particle are taken as ½ n (4π/3) r_c³ with the largest cut-off r_c for every pair, which overestimates
// them (4.9 against the 3.0 measured at φ = 0.5, ratio 1.4). Ghosts: as many as owned on several ranks, a quarter of
// them on one (periodic images of a box at least a few cut-offs wide).
// Measured (default scene, φ = 0.5, N = 2000 … 300 000, GNU time's maximum resident size): 1.15 kB per sphere on one
// rank, 0.69 kB on rank 0 of two (0.44 kB on rank 1); the model gives 1.7 kB and 1.5 kB.
constexpr double kInitialStateBytes = 600.0;
constexpr double kLocalParticleBytes = 500.0;
constexpr double kPairBytes = 80.0;

/// The measured reach of the random packing (core/Packing.cpp) above jamming: the largest overlap δ / d_ij it left,
/// least and most over N = 500, 2000, 8000 with seeds 1 – 3 and N = 30 000 with seeds 1 – 2 (at 0.65, 0.70, 0.739),
/// size ratio 1.4. The maximum grows slowly with N (the tail of the overlap distribution: 0.176 – 0.180 at N = 8000,
/// 0.186 – 0.196 at 30 000, φ = 0.70). Size ratios 1.0, 1.2 and 2.0 gave the same within ~20% at φ = 0.66 – 0.70.
struct PackingReach {
  double phi, least, most;
};
constexpr std::array<PackingReach, 7> kMeasuredReach{{{0.64, 0.0, 0.0014},
                                                      {0.65, 0.021, 0.027},
                                                      {0.66, 0.050, 0.065},
                                                      {0.68, 0.090, 0.134},
                                                      {0.70, 0.142, 0.196},
                                                      {0.72, 0.190, 0.265},
                                                      {0.739, 0.257, 0.329}}};
/// Below this φ the packing has no overlap at all (the jamming density of the protocol, φ_J ≈ 0.64).
constexpr double kJammingPhi = 0.64;

/// The measured reach interpolated at phi (> kJammingPhi).
PackingReach reach_at(double phi) {
  for (std::size_t k = 1; k < kMeasuredReach.size(); ++k) {
    const auto &a = kMeasuredReach[k - 1], &b = kMeasuredReach[k];
    if (phi <= b.phi) {
      const double w = (phi - a.phi) / (b.phi - a.phi);
      return {phi, a.least + w * (b.least - a.least), a.most + w * (b.most - a.most)};
    }
  }
  return kMeasuredReach.back();
}

/// The largest φ whose most measured overlap stays within `limit`.
double densest_within(double limit) {
  for (std::size_t k = 1; k < kMeasuredReach.size(); ++k) {
    const auto &a = kMeasuredReach[k - 1], &b = kMeasuredReach[k];
    if (b.most > limit) return a.phi + (limit - a.most) / (b.most - a.most) * (b.phi - a.phi);
  }
  return kMeasuredReach.back().phi;
}

/// The table is for size ratio 1.4, and 1.2 measured alike; a refusal from it is made only near those.
bool reach_applies(const Scene& scene) {
  return scene.size_ratio >= 1.2 && scene.size_ratio <= 1.6;
}

std::string number_text(double v, int digits = 4) {
  std::ostringstream out;
  out.precision(digits);
  out << v;
  return out.str();
}

double list_cutoff(const Scene& scene) {
  const double r_max = 0.5 * std::max(1.0, scene.size_ratio);  // d_s = 1, d_l = size_ratio
  return core::NeighborList::max_cutoff(r_max, scene.eta_hat > 0.0 ? scene.h_outer : 0.0, scene.skin);
}

double pairs_per_particle(const Scene& scene, double phi) {
  const double r3 = scene.size_ratio * scene.size_ratio * scene.size_ratio;
  const double mean_volume = std::numbers::pi / 6.0 * 2.0 * r3 / (1.0 + r3);  // equal volume of both species
  const double cut = list_cutoff(scene);
  return 0.5 * (phi / mean_volume) * (4.0 / 3.0) * std::numbers::pi * cut * cut * cut;
}

/// The box's smallest face spacing over the run, as Simulation::check_box_size takes it: at |tilt| = Lx / 2 when
/// sheared (just after a flip), at the initial tilt otherwise.
double smallest_spacing(const core::Vec3& L, const Scene& scene) {
  const double tilt = scene.gammadot_hat != 0.0 ? 0.5 * L.x : std::abs(scene.box_strain * L.y);
  return std::min({L.x / std::sqrt(1.0 + (tilt / L.y) * (tilt / L.y)), L.y, L.z});
}

core::PackingSpec packing_spec(const Scene& scene, std::size_t count) {
  core::PackingSpec spec;
  spec.count = count;
  spec.phi = scene.phi;
  spec.size_ratio = scene.size_ratio;
  spec.seed = scene.seed;
  if (scene.box_lengths) spec.aspect = *scene.box_lengths;
  return spec;
}

/// The number of ranks on this node (collective).
int ranks_on_node(MPI_Comm comm) {
  MPI_Comm node;
  MPI_Comm_split_type(comm, MPI_COMM_TYPE_SHARED, 0, MPI_INFO_NULL, &node);
  int size = 1;
  MPI_Comm_size(node, &size);
  MPI_Comm_free(&node);
  return size;
}

std::optional<std::uint64_t> cgroup_memory_limit() {
  for (const char* file : {"/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"}) {
    std::ifstream in(file);
    std::uint64_t bytes = 0;
    if (in >> bytes) return bytes;  // "max" (no limit) fails to parse
  }
  return std::nullopt;
}

/// Creates and removes a directory in `dir`: the one test of writability that holds for root, read-only mounts and
/// ACLs alike. Empty when it worked, else why not.
std::string probe_writable(const std::filesystem::path& dir) {
  const auto probe = dir / (".rheodem-probe-" + std::to_string(::getpid()));
  if (::mkdir(probe.c_str(), 0700) != 0) return std::strerror(errno);
  ::rmdir(probe.c_str());
  return "";
}

const char* kind_of(const std::filesystem::file_status& status) {
  return std::filesystem::is_regular_file(status) ? "a regular file" : "not a directory (a device, pipe or socket)";
}

}  // namespace

std::uint64_t estimated_bytes_per_process(std::uint64_t particles, const Scene& scene, int ranks) {
  const double n = static_cast<double>(particles);
  const double local = ranks > 1 ? 2.0 * n / ranks : 1.25 * n;
  const double pairs = pairs_per_particle(scene, std::min(scene.phi, 0.74));
  const double bytes = n * kInitialStateBytes + local * (kLocalParticleBytes + kPairBytes * pairs);
  return static_cast<std::uint64_t>(std::min(bytes, 1e19));  // a count of 2^63 must not overflow the conversion
}

std::optional<MemoryBudget> memory_budget(int ranks_on_node) {
  std::optional<MemoryBudget> budget;
  auto offer = [&](double bytes, const std::string& what) {
    if (bytes > 0.0 && (!budget || bytes < static_cast<double>(budget->bytes)))
      budget = MemoryBudget{static_cast<std::uint64_t>(bytes), what};
  };
  const std::string shared = ranks_on_node > 1 ? " / " + std::to_string(ranks_on_node) + " ranks on this node" : "";
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGESIZE);
  if (pages > 0 && page > 0)
    offer(static_cast<double>(pages) * static_cast<double>(page) / ranks_on_node, "physical memory" + shared);
  if (const auto limit = cgroup_memory_limit())
    offer(static_cast<double>(*limit) / ranks_on_node, "the container's memory limit (cgroup)" + shared);
  rlimit as{};
  if (::getrlimit(RLIMIT_AS, &as) == 0 && as.rlim_cur != RLIM_INFINITY) {
    // Less what the process maps already (MPI and HDF5 libraries): RLIMIT_AS counts address space.
    std::ifstream statm("/proc/self/statm");
    double mapped_pages = 0.0;
    statm >> mapped_pages;
    offer(static_cast<double>(as.rlim_cur) - mapped_pages * static_cast<double>(page),
          "the address-space limit RLIMIT_AS (ulimit -v)");
  }
  return budget;
}

std::string format_bytes(double bytes) {
  const char* units[] = {"B", "kB", "MB", "GB", "TB", "PB"};
  std::size_t u = 0;
  while (bytes >= 1000.0 && u + 1 < std::size(units)) {
    bytes /= 1000.0;
    ++u;
  }
  return number_text(bytes, 3) + " " + units[u];
}

std::string memory_problem(std::uint64_t particles, const Scene& scene, int ranks, const MemoryBudget& budget) {
  const std::uint64_t need = estimated_bytes_per_process(particles, scene, ranks);
  if (need <= budget.bytes) return "";
  return std::to_string(particles) + " particles need about " + format_bytes(static_cast<double>(need)) +
         " of memory per process on " + std::to_string(ranks) +
         " rank(s) (estimate: " + format_bytes(static_cast<double>(need) / static_cast<double>(particles)) +
         " per particle for the packing, particle store, neighbour list, halo and contact history), more than the " +
         format_bytes(static_cast<double>(budget.bytes)) + " available (" + budget.limited_by +
         "): use fewer particles or more nodes";
}

std::string output_directory_problem(const std::string& dir) {
  namespace fs = std::filesystem;
  const fs::path path = dir.empty() ? fs::path(".") : fs::path(dir);
  const std::string what = "output directory '" + path.string() + "' (--out)";
  std::error_code error;
  const auto status = fs::status(path, error);
  if (fs::exists(status)) {
    if (!fs::is_directory(status)) return what + " is " + kind_of(status) + ", not a directory";
    const std::string why = probe_writable(path);
    return why.empty() ? "" : what + " cannot be written: " + why;
  }
  // Not there yet: the run creates it under its nearest existing ancestor, which must be a writable directory.
  fs::path ancestor = path;
  for (;;) {
    fs::path up = ancestor.parent_path();
    if (up.empty()) up = ".";
    if (up == ancestor) break;
    ancestor = up;
    if (fs::exists(fs::status(ancestor, error))) break;
  }
  const auto above = fs::status(ancestor, error);
  if (!fs::exists(above)) return what + " cannot be created: no part of the path exists";
  if (!fs::is_directory(above))
    return what + " cannot be created: '" + ancestor.string() + "' on its path is " + kind_of(above) +
           ", not a directory";
  const std::string why = probe_writable(ancestor);
  return why.empty() ? "" : what + " cannot be created in '" + ancestor.string() + "': " + why;
}

std::string packing_size_problem(const Scene& scene) {
  const double cutoff = list_cutoff(scene);
  auto fits = [&](std::size_t count) {
    return 2.0 * cutoff < smallest_spacing(core::packing_box(packing_spec(scene, count)), scene);
  };
  if (fits(scene.count)) return "";
  // The box grows as N^(1/3): double N until it fits, then bisect.
  std::size_t too_few = scene.count, enough = scene.count;
  while (!fits(enough) && enough <= static_cast<std::size_t>(kMaxParticles)) {
    too_few = enough;
    enough *= 2;
  }
  const bool any_fits = fits(enough);
  while (any_fits && enough - too_few > 1) {
    const std::size_t mid = too_few + (enough - too_few) / 2;
    (fits(mid) ? enough : too_few) = mid;
  }
  const core::Vec3 L = core::packing_box(packing_spec(scene, scene.count));
  std::ostringstream msg;
  msg << scene.source << ": particles.count = " << scene.count << " is too small for the box and its cut-offs: at "
      << "packing.phi = " << scene.phi << " the random packing's box is " << number_text(L.x) << " x "
      << number_text(L.y) << " x " << number_text(L.z) << " d_s, and its smallest face spacing over the run ("
      << number_text(smallest_spacing(L, scene)) << (scene.gammadot_hat != 0.0 ? ", at the largest tilt" : "")
      << ") must exceed twice the neighbour-list cut-off " << number_text(cutoff)
      << " d_s (2 r_max + h_outer r_max + run.skin); ";
  if (any_fits)
    msg << "the smallest particles.count that fits is " << enough << " (or lower packing.phi or run.skin)";
  else
    msg << "no particles.count up to 1e8 fits this box.lengths shape: make its edges less unequal";
  return msg.str();
}

std::string packing_overlap_warning(const Scene& scene) {
  if (!(scene.phi > kJammingPhi)) return "";
  const PackingReach reach = reach_at(scene.phi);
  return "packing.phi = " + number_text(scene.phi) + " is above the jamming density of the random packing (about " +
         number_text(kJammingPhi) + "): it starts with overlaps, measured at this phi as " +
         number_text(reach.least, 2) + " - " + number_text(reach.most, 2) +
         " d_ij at most (size ratio 1.4, N = 500 - 30000; run.max_overlap = " + number_text(scene.max_overlap) + ")";
}

namespace {

/// The packing measured at this φ leaves more overlap than run.max_overlap for every N and seed tried: the engine
/// would stop at its first step, so say so before making it.
std::string packing_reach_problem(const Scene& scene) {
  if (!(scene.phi > kJammingPhi) || !reach_applies(scene)) return "";
  const PackingReach reach = reach_at(scene.phi);
  if (!(reach.least > scene.max_overlap)) return "";
  return scene.source + ": packing.phi = " + number_text(scene.phi) + ": the random packing leaves overlaps of " +
         number_text(reach.least, 2) + " - " + number_text(reach.most, 2) +
         " d_ij at this phi (measured, size ratio 1.4), more than run.max_overlap = " + number_text(scene.max_overlap) +
         ", at which the run stops; it packs within that limit up to phi = " +
         number_text(densest_within(scene.max_overlap), 3) + " (lower packing.phi or raise run.max_overlap)";
}

/// The checks of a new run; `warning` gets what rank 0 prints.
std::string new_run_problem(const Scene& scene, int ranks, int node_ranks, std::string& warning) {
  const std::optional<MemoryBudget> budget = memory_budget(node_ranks);
  if (scene.initial_file.empty()) {
    std::string problem = packing_size_problem(scene);
    if (problem.empty()) problem = packing_reach_problem(scene);
    if (problem.empty() && budget) problem = memory_problem(scene.count, scene, ranks, *budget);
    if (!problem.empty()) return problem.rfind(scene.source, 0) == 0 ? problem : scene.source + ": " + problem;
    warning = packing_overlap_warning(scene);
    return "";
  }
  const InitialParticles initial = read_initial_particles(scene);
  if (budget) {
    const std::string problem = memory_problem(initial.particles.size(), scene, ranks, *budget);
    if (!problem.empty()) return "initial.file '" + scene.initial_file + "': " + problem;
  }
  check_initial_particles(initial, scene);
  return "";
}

}  // namespace

void check_before_run(const Scene& scene, const std::string& out_dir, bool resuming, MPI_Comm comm) {
  int rank = 0, ranks = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &ranks);
  const int node_ranks = ranks_on_node(comm);
  std::string problem, warning;
  try {
    problem = output_directory_problem(out_dir);
    if (problem.empty() && !resuming) problem = new_run_problem(scene, ranks, node_ranks, warning);
  } catch (const std::exception& e) {  // a reader's SceneError, or memory for reading the file
    problem = e.what();
  }
  const std::string agreed = comm::first_error(comm, problem);
  if (!agreed.empty()) throw SceneError(agreed);
  if (rank == 0 && !warning.empty()) std::cerr << "rheodem: warning: " << warning << std::endl;
}

}  // namespace rheodem::io
