// Which rank owns which part of the primary cell, in fractional coordinates.
//
// Ownership is decided on fractional coordinates s ∈ [0, 1)³ of the sheared cell, so a particle that follows the
// affine shear flow keeps its owner while the box tilts and flips (a flip changes s_x, which is why it forces a
// rebuild with migration). The halo code only asks two questions, so other partitions (METIS over cells) can be
// added behind the same interface.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <vector>

#include "core/CellGrid.hpp"
#include "core/Vec3.hpp"

namespace rheodem::comm {

class Decomposition {
 public:
  virtual ~Decomposition() = default;
  /// Rank owning the fractional point s ∈ [0, 1)³.
  virtual int owner(const core::Vec3& s) const = 0;
  /// Calls visit(rank) once for every rank whose region, widened by w[a] on both sides of each axis a, contains s
  /// (s may lie outside [0, 1)³: it is then a periodic image).
  virtual void for_each_rank_near(const core::Vec3& s, const core::Vec3& w,
                                  const std::function<void(int)>& visit) const = 0;
  /// The ranks (`rank` itself included) a halo of width w can link `rank` to: those owning a cell within reach of
  /// one of its cells, periodically. Symmetric (r is in the list of q exactly when q is in the list of r), and a
  /// superset of the ranks for_each_rank_near finds for any image of a point `rank` owns. Ascending.
  virtual std::vector<int> neighbour_ranks(int rank, const core::Vec3& w) const = 0;

 protected:
  /// neighbour_ranks over a grid of cells owned by rank_of(cell index): a widened region reaches the cells at most
  /// ⌊w n⌋ + 1 away along each axis (for_each_rank_near's ⌊(s ± w) n⌋), counted periodically.
  static std::vector<int> ranks_within_reach(const core::CellGrid& grid, const std::function<int(std::size_t)>& rank_of,
                                             int rank, const core::Vec3& w) {
    std::array<int, 3> reach{};
    for (int a = 0; a < 3; ++a) {
      const auto n = static_cast<std::size_t>(a);
      reach[n] = std::min(static_cast<int>(std::floor(w[a] * grid.n[n])) + 1, grid.n[n]);
    }
    std::vector<int> ranks;
    for (int cz = 0; cz < grid.n[2]; ++cz)
      for (int cy = 0; cy < grid.n[1]; ++cy)
        for (int cx = 0; cx < grid.n[0]; ++cx) {
          if (rank_of(grid.index(cx, cy, cz)) != rank) continue;
          for (int oz = -reach[2]; oz <= reach[2]; ++oz)
            for (int oy = -reach[1]; oy <= reach[1]; ++oy)
              for (int ox = -reach[0]; ox <= reach[0]; ++ox)
                ranks.push_back(
                    rank_of(grid.index(wrap(cx + ox, grid.n[0]), wrap(cy + oy, grid.n[1]), wrap(cz + oz, grid.n[2]))));
        }
    std::sort(ranks.begin(), ranks.end());
    ranks.erase(std::unique(ranks.begin(), ranks.end()), ranks.end());
    return ranks;
  }

 private:
  static int wrap(int c, int n) { return ((c % n) + n) % n; }
};

/// A dims[0] × dims[1] × dims[2] grid of equal slabs of fractional space; rank = (cz dims[1] + cy) dims[0] + cx.
class CartesianDecomposition final : public Decomposition {
 public:
  explicit CartesianDecomposition(std::array<int, 3> dims) : dims_(dims) {}
  const std::array<int, 3>& dims() const { return dims_; }

  int owner(const core::Vec3& s) const override { return static_cast<int>(core::CellGrid{dims_}.cell_of(s)); }

  void for_each_rank_near(const core::Vec3& s, const core::Vec3& w,
                          const std::function<void(int)>& visit) const override {
    int lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
      // slab c covers [c/d, (c+1)/d); widened, it contains s when c/d − w ≤ s < (c+1)/d + w
      lo[a] = static_cast<int>(std::floor((s[a] - w[a]) * dims_[a]));
      hi[a] = static_cast<int>(std::floor((s[a] + w[a]) * dims_[a]));
      lo[a] = lo[a] < 0 ? 0 : lo[a];
      hi[a] = hi[a] >= dims_[a] ? dims_[a] - 1 : hi[a];
      if (lo[a] > hi[a]) return;
    }
    for (int cz = lo[2]; cz <= hi[2]; ++cz)
      for (int cy = lo[1]; cy <= hi[1]; ++cy)
        for (int cx = lo[0]; cx <= hi[0]; ++cx) visit((cz * dims_[1] + cy) * dims_[0] + cx);
  }

  std::vector<int> neighbour_ranks(int rank, const core::Vec3& w) const override {
    return ranks_within_reach(
        core::CellGrid{dims_}, [](std::size_t cell) { return static_cast<int>(cell); }, rank, w);
  }

 private:
  std::array<int, 3> dims_;
};

}  // namespace rheodem::comm
