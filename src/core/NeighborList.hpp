// Half Verlet list in CSR form, built from a cell list in fractional coordinates.
//
// Rows are owned particles i; entries are particles j (owned or ghost) with id_i < id_j and
//     |x_i − x_j| < r_i + r_j + h_out d_ij + skin,
// h_out being the lubrication outer cut-off in units of d_ij (fluid.h_outer; 0 for a dry scene). Keeping only
// id_i < id_j lists each physical pair exactly once whatever the decomposition: a pair across a periodic or rank
// boundary appears as (i, image of j) and (j, image of i), and only the one whose owned particle has the smaller id
// survives. It also fixes each pair's orientation (i the smaller id), so a pair's force has the same bits wherever it
// is computed.
//
// Cells are bins of fractional coordinates over the region holding owned particles and ghosts, each at least the
// largest list cut-off wide in perpendicular distance, so every candidate pair lies in adjacent cells at any tilt.
#pragma once

#include <cstdint>
#include <vector>

#include "core/Box.hpp"
#include "core/CellGrid.hpp"
#include "core/ParticleStore.hpp"

namespace rheodem::core {

class NeighborList {
 public:
  /// Largest list cut-off for radii up to r_max: 2 r_max + h_out d_ij(r_max, r_max) + skin.
  static double max_cutoff(double r_max, double h_out, double skin) { return 2.0 * r_max + h_out * r_max + skin; }

  /// `h_out`: the outer cut-off of the interaction range in units of d_ij (fluid.h_outer, 0 for a dry scene).
  void build(const ParticleStore& store, const Box& box, double h_out, double skin);

  std::size_t rows() const { return offsets_.empty() ? 0 : offsets_.size() - 1; }
  std::size_t size() const { return neighbors_.size(); }
  std::uint32_t begin(std::size_t i) const { return offsets_[i]; }
  std::uint32_t end(std::size_t i) const { return offsets_[i + 1]; }
  std::uint32_t neighbor(std::size_t k) const { return neighbors_[k]; }
  /// First entry of row i whose partner is a ghost (rows are sorted: owned partners first).
  std::uint32_t ghost_begin(std::size_t i) const { return ghost_begin_[i]; }
  /// Rows with at least one ghost partner, ascending.
  const std::vector<std::uint32_t>& boundary_rows() const { return boundary_rows_; }
  const std::vector<std::uint32_t>& neighbors() const { return neighbors_; }

  /// Owned particles ordered by bins of about `cell` in perpendicular width (z, then y, then x), so that particles
  /// close in space are close in memory. Used to re-sort the store every few rebuilds.
  static std::vector<std::size_t> spatial_order(const ParticleStore& store, const Box& box, double cell);

 private:
  /// Bins owned + ghost particles into cells of fractional space at least `cutoff_max` wide (fills the cell list).
  CellGrid bin_particles(const ParticleStore& store, const Box& box, double cutoff_max);
  /// The half list: for each owned i, the partners j in the 27 cells around it with id_i < id_j within the cut-off.
  void find_pairs(const ParticleStore& store, const CellGrid& grid, double h_out, double skin);
  /// Where each row's ghost partners begin, and the rows that have any.
  void split_ghost_partners();

  std::vector<std::uint32_t> offsets_;
  std::vector<std::uint32_t> neighbors_;
  std::vector<std::uint32_t> ghost_begin_;
  std::vector<std::uint32_t> boundary_rows_;
  // cell list scratch, kept to avoid reallocation
  std::vector<std::uint32_t> cell_of_;
  std::vector<std::uint32_t> cell_start_;
  std::vector<std::uint32_t> cell_items_;
  std::size_t n_owned_ = 0;
};

}  // namespace rheodem::core
