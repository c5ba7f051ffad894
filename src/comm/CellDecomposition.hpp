// A decomposition that assigns cells of fractional space to ranks by a table (built by METIS, partition_metis.cpp).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "comm/Decomposition.hpp"

namespace rheodem::comm {

class CellDecomposition final : public Decomposition {
 public:
  /// `cells` per axis (≥ 1 each), `rank_of_cell` of size cells[0] cells[1] cells[2], x fastest.
  CellDecomposition(std::array<int, 3> cells, std::vector<int> rank_of_cell)
      : cells_(cells), rank_of_cell_(std::move(rank_of_cell)) {}

  const std::array<int, 3>& cells() const { return cells_; }
  const std::vector<int>& rank_of_cell() const { return rank_of_cell_; }

  int owner(const core::Vec3& s) const override { return rank_of_cell_[core::CellGrid{cells_}.cell_of(s)]; }

  void for_each_rank_near(const core::Vec3& s, const core::Vec3& w,
                          const std::function<void(int)>& visit) const override {
    // Only cells of the primary cell count: an image outside it reaches a rank through the exporter's image loop.
    int lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::max(0, static_cast<int>(std::floor((s[a] - w[a]) * cells_[a])));
      hi[a] = std::min(cells_[a] - 1, static_cast<int>(std::floor((s[a] + w[a]) * cells_[a])));
      if (lo[a] > hi[a]) return;
    }
    seen_.clear();
    for (int cz = lo[2]; cz <= hi[2]; ++cz)
      for (int cy = lo[1]; cy <= hi[1]; ++cy)
        for (int cx = lo[0]; cx <= hi[0]; ++cx)
          seen_.push_back(rank_of_cell_[core::CellGrid{cells_}.index(cx, cy, cz)]);
    std::sort(seen_.begin(), seen_.end());
    seen_.erase(std::unique(seen_.begin(), seen_.end()), seen_.end());
    for (const int r : seen_) visit(r);
  }

  std::vector<int> neighbour_ranks(int rank, const core::Vec3& w) const override {
    return ranks_within_reach(
        core::CellGrid{cells_}, [&](std::size_t cell) { return rank_of_cell_[cell]; }, rank, w);
  }

 private:
  std::array<int, 3> cells_;
  std::vector<int> rank_of_cell_;
  mutable std::vector<int> seen_;
};

/// Partitions a periodic cells[0] × cells[1] × cells[2] grid into `parts` with METIS_PartGraphKway: vertices
/// weighted by `weight` (work per cell), edges between face neighbours weighted by the sum of their weights (the
/// halo they would exchange). Deterministic for a given input (fixed seed), so every rank computes the same table.
std::vector<int> partition_cells_metis(const std::array<int, 3>& cells, const std::vector<std::int64_t>& weight,
                                       int parts);

}  // namespace rheodem::comm
