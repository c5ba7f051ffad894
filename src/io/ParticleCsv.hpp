// Explicit particles as CSV: a header line `id,diameter,x,y,z,vx,vy,vz,wx,wy,wz`, then one particle a line.
// Lines starting with '#' are comments. Written at full double precision (17 significant digits), so a state
// read back is the state written.
#pragma once

#include <string>
#include <vector>

#include "core/ParticleStore.hpp"
#include "core/Vec3.hpp"

namespace rheodem::io {

inline constexpr const char* kParticleCsvHeader = "id,diameter,x,y,z,vx,vy,vz,wx,wy,wz";

/// True when `line` is the header kParticleCsvHeader (blanks around the commas and at the ends ignored).
bool is_particle_csv_header(const std::string& line);

/// True when `path` is a particle CSV: its first line that is neither blank nor a '#' comment is the header
/// kParticleCsvHeader (blanks around the commas ignored). This is how `initial.file` tells a CSV from a LAMMPS data
/// file, whose first line is a free title and which has no such header. False for a file that cannot be opened.
bool is_particle_csv(const std::string& path);

/// Reads particles for a box spanning [0, L) on each axis. Throws SceneError naming the file and line for a missing
/// or malformed file, a duplicate or negative id, a non-positive diameter, or a position outside the box.
std::vector<core::ParticleState> read_particle_csv(const std::string& path, const core::Vec3& box_lengths);

/// Writes particles (sorted by id) to `path` through a temporary file and a rename, so a reader never sees half a
/// file. `comment` lines (without '#') go before the header.
void write_particle_csv(const std::string& path, std::vector<core::ParticleState> particles,
                        const std::vector<std::string>& comment = {});

}  // namespace rheodem::io
