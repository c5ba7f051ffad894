// DIR/run.xdmf: an XDMF description of the trajectory in run.h5, so that ParaView (and VisIt) open the frames as
// points carrying their diameters, ids and velocities, with no copy of the data.
//
// XDMF 2 (Version="2.0"), the version ParaView's long-standing "XDMF Reader" reads and its Xdmf3 readers also
// accept. One Temporal collection holds one Uniform Grid per frame k:
//   Topology  Polyvertex, N elements of one node each (every particle its own vertex cell);
//   Geometry  XYZ, a HyperSlab DataItem selecting record k of run.h5:/particles/all/position/value
//             (start k 0 0, stride 1 1 1, count 1 N 3, of the F×N×3 dataset);
//   Attribute diameter and id (Scalar, Node: the time-independent [N] datasets), velocity, angular_velocity,
//             force and image (Vector, Node: hyperslabs of record k like the geometry);
//   Time      the frame time, t0 units.
// References are relative ("run.h5:/…"), so the directory can be moved or copied as a whole.
//
// The file is small (about 3 kB per frame) and rewritten whole, atomically, after every flushed frame, so that it
// always lists exactly the frames run.h5 holds; its light data is the only thing that grows with the frame count.
#pragma once

#include <cstddef>
#include <span>
#include <string>

namespace rheodem::io {

/// Writes `xdmf_path` (through "<xdmf_path>.tmp" and a rename) describing the `frame_times.size()` frames of
/// `particles` particles in the HDF5 file named `h5_name`, resolved relative to the XDMF file's directory.
void write_run_xdmf(const std::string& xdmf_path, const std::string& h5_name, std::size_t particles,
                    std::span<const double> frame_times);

}  // namespace rheodem::io
