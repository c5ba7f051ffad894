// The one cell index of the code: a grid of n[0] × n[1] × n[2] cells, x fastest.
//
// Used wherever space is binned: the neighbour list (bins of fractional coordinates over owned + ghost particles),
// the spatial sort, the Cartesian and METIS decompositions (ranks and cells of fractional space) and the packing's
// cell list. A coordinate is given already in cell units (t = s n for a fractional s ∈ [0, 1) cut into n cells, or
// (s − lo) / width for a bin grid starting at lo); truncation towards zero then clamping into [0, n − 1] keeps points
// rounded onto the upper face, or a hair outside the range, in the edge cells.
#pragma once

#include <algorithm>
#include <array>
#include <cstddef>

#include "core/Vec3.hpp"

namespace rheodem::core {

struct CellGrid {
  std::array<int, 3> n{1, 1, 1};  ///< cells per axis, ≥ 1 each

  std::size_t count() const { return static_cast<std::size_t>(n[0]) * n[1] * n[2]; }
  /// Cell along `axis` holding the coordinate t in cell units: ⌊t⌋ (t ≥ 0) clamped into [0, n[axis] − 1].
  int coordinate(double t, int axis) const {
    return std::clamp(static_cast<int>(t), 0, n[static_cast<std::size_t>(axis)] - 1);
  }
  /// Linear index of cell (cx, cy, cz), x fastest.
  std::size_t index(int cx, int cy, int cz) const {
    return (static_cast<std::size_t>(cz) * static_cast<std::size_t>(n[1]) + static_cast<std::size_t>(cy)) *
               static_cast<std::size_t>(n[0]) +
           static_cast<std::size_t>(cx);
  }
  /// Index of the cell holding the fractional point s ∈ [0, 1)³ (the grid spanning the unit cube).
  std::size_t cell_of(const Vec3& s) const {
    return index(coordinate(s.x * n[0], 0), coordinate(s.y * n[1], 1), coordinate(s.z * n[2], 2));
  }
};

}  // namespace rheodem::core
