// `rheodem export RUN.h5 --lammps-dump OUT.dump [--frames a:b:c]`: the trajectory of a run file as a LAMMPS text
// dump (what OVITO and LAMMPS' read_dump/rerun read), one snapshot per selected frame.
//
// The run file is read serially by rank 0 (the HDF5 C API, read-only, through io/Hdf5.hpp); under mpiexec the other
// ranks only wait for the exit code. Every snapshot has the triclinic header, also for untilted frames, so that all
// snapshots of a file share one form (LAMMPS and OVITO accept a zero tilt). Columns: id = rheodem id + 1 (LAMMPS
// requires positive atom ids), type = species + 1 (LAMMPS types start at 1), diameter, x y z (as in run.h5, in or
// up to a skin outside the primary cell), vx vy vz (laboratory frame), wx wy wz. Numbers are written in the shortest
// form that reads back to the same double (std::to_chars), so the dump is exact and no longer than needed.
//
// Rheodem's cell is sheared about its mid-plane, x = Lx s_x + xy (s_y − 1/2) (core/Box.hpp), while LAMMPS' is
// x = xlo + Lx s_x + xy s_y: the dump's box therefore has xlo = −xy/2, ylo = zlo = 0, and the bounding box of
// LAMMPS' dump doc, xlo_bound = xlo + min(0, xy), xhi_bound = xlo + Lx + max(0, xy) (xz = yz = 0).
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

#include "comm/MpiContext.hpp"

namespace rheodem::app {

struct ExportOptions {
  std::string run_file;     ///< RUN.h5
  std::string lammps_dump;  ///< OUT.dump
  std::string frames;       ///< "a:b:c" (Python slice of the frame indices), "k", or empty for all
};

/// Bad input to `rheodem export`: the message names the file or option and what is wrong with it.
class ExportError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The frame indices `spec` selects among `frames` frames: "k" (one frame), "a:b" or "a:b:c" with Python's slice
/// meaning (negative a, b count from the end; any part may be empty; c >= 1). Throws ExportError when the spec
/// does not parse, an index is outside the frames, c < 1, or nothing is selected.
std::vector<std::size_t> select_frames(const std::string& spec, std::size_t frames);

/// Writes the dump (atomically: "<OUT>.tmp", renamed when complete). Throws ExportError for bad input (missing
/// file, not HDF5, not a rheodem run file, no frames, bad --frames), other exceptions for I/O failures; nothing is
/// left at OUT unless it succeeded. Returns the number of snapshots written.
std::size_t write_lammps_dump(const ExportOptions& options);

/// Rank 0 exports, reporting errors on stderr; returns the exit code (0, 2 bad input, 1 other failure) on every
/// rank.
int export_command(const ExportOptions& options, comm::MpiContext& mpi);

}  // namespace rheodem::app
