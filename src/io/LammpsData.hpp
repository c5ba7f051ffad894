// LAMMPS data files (the `read_data` / `write_data` format) for atom_style sphere, so that packings made with
// LAMMPS can be run as `initial.file`.
//
// What is read: the header counts `N atoms` and the box `xlo xhi`, `ylo yhi`, `zlo zhi` and optionally
// `xy xz yz`; the `Atoms` section (`atom-ID atom-type diameter density x y z [ix iy iz]`) and the `Velocities`
// section (`atom-ID vx vy vz wx wy wz`). Every other header line and section (Masses, Pair Coeffs, fix sections…)
// is skipped: a section ends at the next line that starts with a letter. Text after '#' is a comment, except that
// a style comment on the Atoms line (`Atoms # sphere`, as write_data writes it) must name sphere.
//
// The box. LAMMPS' cell is x = xlo + Lx s_x + xy s_y, y = ylo + Ly s_y, z = zlo + Lz s_z; rheodem's (core/Box.hpp)
// is x = Lx s_x + xy (s_y − 1/2), y = Ly s_y, z = Lz s_z, sheared about its mid-plane. Both have the lattice vectors
// a1 = (Lx, 0, 0), a2 = (xy, Ly, 0), a3 = (0, 0, Lz), so the periodic lattice, and every distance between particles
// and their images, is the same. A particle keeps its fractional coordinates s: its position becomes
//     r = x_lammps − (xlo + xy/2, ylo, zlo),
// a rigid translation of the whole packing (which changes nothing physical). A tilt beyond ±Lx/2 (LAMMPS' `box
// tilt large`) is reduced by a multiple of a1, the same lattice; positions are then wrapped into the reduced cell.
// Only shear in xy exists in rheodem: xz or yz ≠ 0 is an error.
//
// Velocities are taken as given; a file without a Velocities section starts at rest (v = ω = 0), not in the
// streaming flow that rheodem gives its own packings. Densities are read and ignored: rheodem's masses are those
// of spheres of density ρ = 1 (docs/model.md §M1), so only the diameters matter. Atom types and image flags are
// ignored too (the physical state is the wrapped position; images only count past crossings).
#pragma once

#include <string>
#include <vector>

#include "core/ParticleStore.hpp"
#include "core/Vec3.hpp"

namespace rheodem::io {

/// A LAMMPS data file as rheodem runs it.
struct LammpsData {
  std::vector<core::ParticleState> particles;  ///< in file order; positions in rheodem's primary cell
  core::Vec3 lengths;                          ///< (xhi − xlo, yhi − ylo, zhi − zlo)
  double strain = 0.0;                         ///< tilt / Ly, the tilt reduced into [−Lx/2, Lx/2]
  double file_tilt = 0.0;                      ///< xy as the file gives it
  core::Vec3 origin;                           ///< (xlo, ylo, zlo)
  bool has_velocities = false;                 ///< false: the file had no Velocities section (all at rest)
};

/// Largest distance, in fractional coordinates of the file's cell, that a position may lie outside it and still be
/// taken (and wrapped) as round-off: a position printed with 6 significant digits is within 5e-6.
inline constexpr double kLammpsBoxTolerance = 1e-5;

/// Reads an atom_style sphere data file. Throws SceneError naming the file and line for a file that cannot be read,
/// a missing `atoms` header or Atoms section, a line with the wrong number of columns or a non-number, a duplicate
/// or non-positive id, a non-positive diameter, an Atoms or Velocities section whose length differs from the atom
/// count (a truncated file), xz or yz ≠ 0, or a position outside the box.
LammpsData read_lammps_data(const std::string& path);

}  // namespace rheodem::io
