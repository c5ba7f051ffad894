// Explicit initial particles (initial.file): which format a file holds, reading it, and the checks that its particles
// can start a run, made before anything is written.
//
// The format is decided by content, the name only hinting: a particle CSV has the header line kParticleCsvHeader
// (io/ParticleCsv.hpp) as its first line that is neither blank nor a '#' comment; a LAMMPS data file has an
// `N atoms` line in its header (the lines after its title up to the first section keyword, io/LammpsData.hpp). A file
// with neither is an error that says what was tried and why, so that a CSV with a mistyped header is reported as a
// CSV, not read as a LAMMPS file whose box keys then look wrong.
#pragma once

#include <string>
#include <vector>

#include "core/ParticleStore.hpp"
#include "core/Vec3.hpp"
#include "io/Scene.hpp"

namespace rheodem::io {

enum class InitialFormat { ParticleCsv, LammpsData };

struct InitialFormatChoice {
  InitialFormat format = InitialFormat::ParticleCsv;
  std::string reason;  ///< what in the file decided, for messages ("its first line is the CSV header")
};

/// "particle CSV" or "LAMMPS data file".
const char* format_name(InitialFormat format);

/// The format of the file at `path`. Throws SceneError (the message starts "initial.file '<path>'") for a path that
/// is missing, not a regular file or unreadable, for a file with no line that is neither blank nor a '#' comment,
/// for a file meant as a CSV (a name ending in .csv, or commas in its first line) without the header, and for a
/// file that is neither format.
InitialFormatChoice detect_initial_format(const std::string& path);

/// The particles of scene.initial_file with their box.
struct InitialParticles {
  std::vector<core::ParticleState> particles;
  core::Vec3 lengths;
  double strain = 0.0;  ///< box.strain, or the tilt / Ly of a LAMMPS data file
};

/// Reads scene.initial_file in the format parse_scene chose. A reader's error is prefixed with that format and why
/// it was chosen. Throws SceneError.
InitialParticles read_initial_particles(const Scene& scene);

/// The largest overlap δ / d_ij (d_ij = d_i d_j / (d_i + d_j)) between two particles over all periodic images, with
/// the ids of that pair (−1 when nothing overlaps).
struct WorstOverlap {
  double fraction = 0.0;
  std::int64_t id_i = -1, id_j = -1;
  std::size_t pairs_beyond = 0;  ///< pairs overlapping by more than the limit asked for
};
WorstOverlap largest_overlap(const InitialParticles& initial, double limit);

/// Throws SceneError, naming the particles, when the run could not take its first step from them or would silently
/// differ from the scene: a box edge beyond kMaxBoxEdge, an overlap beyond run.max_overlap (the engine would stop
/// at once and blame the time step), a particle whose velocity relative to the streaming flow carries it further
/// than run.skin in one step (it would outrun the neighbour list), and particles.count or packing.phi given with
/// the file (Scene::count_must_match_file, phi_must_match_file) that disagree with it.
void check_initial_particles(const InitialParticles& initial, const Scene& scene);

}  // namespace rheodem::io
