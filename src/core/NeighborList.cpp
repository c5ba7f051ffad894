#include "core/NeighborList.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>

#include "core/CellGrid.hpp"

namespace rheodem::core {

void NeighborList::build(const ParticleStore& store, const Box& box, double h_out, double skin) {
  n_owned_ = store.n_owned();
  if (store.size() >= std::numeric_limits<std::uint32_t>::max()) throw std::length_error("too many particles per rank");
  double r_max = 0.0;
  for (std::size_t i = 0; i < store.size(); ++i) r_max = std::max(r_max, store.radius[i]);
  const CellGrid grid = bin_particles(store, box, max_cutoff(r_max, h_out, skin));
  find_pairs(store, grid, h_out, skin);
  split_ghost_partners();
}

CellGrid NeighborList::bin_particles(const ParticleStore& store, const Box& box, double cutoff_max) {
  // Bin in fractional coordinates over the bounding region of owned + ghost particles.
  const std::size_t n_total = store.size();
  std::vector<Vec3> s(n_total);
  Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (std::size_t i = 0; i < n_total; ++i) {
    s[i] = box.to_fractional(store.x[i]);
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], s[i][a]);
      hi[a] = std::max(hi[a], s[i][a]);
    }
  }
  const Vec3 spacing = box.face_spacing();
  CellGrid grid;
  Vec3 inv_width;
  for (int a = 0; a < 3; ++a) {
    const double extent = std::max(hi[a] - lo[a], 1e-12);
    // Bins at least cutoff_max wide in perpendicular distance; at most ~2 particles' worth per axis cap for memory.
    const double count = std::floor(extent * spacing[a] / cutoff_max);
    const int bins = static_cast<int>(std::clamp(count, 1.0, 1024.0));
    grid.n[static_cast<std::size_t>(a)] = bins;
    inv_width[a] = bins / extent * (1.0 - 1e-12);
  }

  cell_of_.resize(n_total);
  cell_start_.assign(grid.count() + 1, 0);
  for (std::size_t i = 0; i < n_total; ++i) {
    cell_of_[i] = static_cast<std::uint32_t>(grid.index(grid.coordinate((s[i].x - lo.x) * inv_width.x, 0),
                                                        grid.coordinate((s[i].y - lo.y) * inv_width.y, 1),
                                                        grid.coordinate((s[i].z - lo.z) * inv_width.z, 2)));
    ++cell_start_[cell_of_[i] + 1];
  }
  std::partial_sum(cell_start_.begin(), cell_start_.end(), cell_start_.begin());
  cell_items_.resize(n_total);
  std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  for (std::size_t i = 0; i < n_total; ++i) cell_items_[fill[cell_of_[i]]++] = static_cast<std::uint32_t>(i);
  return grid;
}

void NeighborList::find_pairs(const ParticleStore& store, const CellGrid& grid, double h_out, double skin) {
  const auto& nbin = grid.n;
  offsets_.assign(n_owned_ + 1, 0);
  neighbors_.clear();
  neighbors_.reserve(n_owned_ * 8);
  for (std::size_t i = 0; i < n_owned_; ++i) {
    offsets_[i] = static_cast<std::uint32_t>(neighbors_.size());
    const std::uint32_t c = cell_of_[i];
    const int cx = static_cast<int>(c % nbin[0]);
    const int cy = static_cast<int>((c / nbin[0]) % nbin[1]);
    const int cz = static_cast<int>(c / (static_cast<std::uint32_t>(nbin[0]) * nbin[1]));
    const Vec3 xi = store.x[i];
    const double ri = store.radius[i];
    const std::int64_t idi = store.id[i];
    for (int dz = std::max(cz - 1, 0); dz <= std::min(cz + 1, nbin[2] - 1); ++dz) {
      for (int dy = std::max(cy - 1, 0); dy <= std::min(cy + 1, nbin[1] - 1); ++dy) {
        for (int dx = std::max(cx - 1, 0); dx <= std::min(cx + 1, nbin[0] - 1); ++dx) {
          const std::size_t cell = grid.index(dx, dy, dz);
          for (std::uint32_t k = cell_start_[cell]; k < cell_start_[cell + 1]; ++k) {
            const std::uint32_t j = cell_items_[k];
            if (store.id[j] <= idi) continue;
            const double rj = store.radius[j];
            const double cut = ri + rj + h_out * (2.0 * ri * rj / (ri + rj)) + skin;
            if (norm2(xi - store.x[j]) < cut * cut) neighbors_.push_back(j);
          }
        }
      }
    }
    // Ascending partner index within a row: ghosts after owned, each in memory order.
    std::sort(neighbors_.begin() + offsets_[i], neighbors_.end());
  }
  offsets_[n_owned_] = static_cast<std::uint32_t>(neighbors_.size());
}

void NeighborList::split_ghost_partners() {
  ghost_begin_.resize(n_owned_);
  boundary_rows_.clear();
  for (std::size_t i = 0; i < n_owned_; ++i) {
    const auto first = std::lower_bound(neighbors_.begin() + offsets_[i], neighbors_.begin() + offsets_[i + 1],
                                        static_cast<std::uint32_t>(n_owned_));
    ghost_begin_[i] = static_cast<std::uint32_t>(first - neighbors_.begin());
    if (ghost_begin_[i] < offsets_[i + 1]) boundary_rows_.push_back(static_cast<std::uint32_t>(i));
  }
}

std::vector<std::size_t> NeighborList::spatial_order(const ParticleStore& store, const Box& box, double cell) {
  const Vec3 spacing = box.face_spacing();
  int nbin[3];
  for (int a = 0; a < 3; ++a) nbin[a] = std::max(1, static_cast<int>(spacing[a] / cell));
  const CellGrid grid{{nbin[0], nbin[1], nbin[2]}};
  const std::size_t n = store.n_owned();
  std::vector<std::size_t> key(n);
  for (std::size_t i = 0; i < n; ++i) key[i] = grid.cell_of(box.to_fractional(store.x[i]));
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return key[a] < key[b]; });
  return order;
}

}  // namespace rheodem::core
