// Helpers shared by the unit tests: small explicit scenes and brute-force references.
#pragma once

#include <mpi.h>

#include <map>
#include <utility>
#include <vector>

#include "comm/Communicator.hpp"
#include "core/Box.hpp"
#include "core/NeighborList.hpp"
#include "core/ParticleStore.hpp"
#include "core/Simulation.hpp"

namespace rheodem::test {

inline core::ParticleState particle(std::int64_t id, double diameter, core::Vec3 x, core::Vec3 v = {},
                                    core::Vec3 w = {}) {
  return {id, diameter, x, v, w};
}

/// Smallest centre distance between i and any periodic image of j in a sheared box (brute force over images).
inline core::Vec3 min_image(const core::Box& box, const core::Vec3& xi, const core::Vec3& xj) {
  core::Vec3 best = xi - xj;
  for (int nx = -2; nx <= 2; ++nx)
    for (int ny = -1; ny <= 1; ++ny)
      for (int nz = -1; nz <= 1; ++nz) {
        const core::Vec3 r = xi - (xj + box.image_shift({nx, ny, nz}));
        if (core::norm2(r) < core::norm2(best)) best = r;
      }
  return best;
}

/// Store with the given owned particles, wrapped, with ghosts and a neighbour list built as the engine does it.
struct BuiltStore {
  core::ParticleStore store;
  core::NeighborList list;
  comm::Communicator exchange{MPI_COMM_WORLD};

  BuiltStore(const std::vector<core::ParticleState>& particles, const core::Box& box, double h_out, double skin) {
    for (const auto& p : particles) store.add_owned(p);
    rebuild(box, h_out, skin);
  }
  void rebuild(const core::Box& box, double h_out, double skin) {
    store.clear_ghosts();
    core::ContactHistoryMap none;
    exchange.migration().migrate(store, box, none);
    double r_max = 0.0;
    for (std::size_t i = 0; i < store.n_owned(); ++i) r_max = std::max(r_max, store.radius[i]);
    exchange.halo().build(store, box, core::NeighborList::max_cutoff(r_max, h_out, skin));
    list.build(store, box, h_out, skin);
  }
  /// (smaller id, larger id) -> list entry's (r_ij, v_i - v_j).
  std::map<std::pair<std::int64_t, std::int64_t>, std::pair<core::Vec3, core::Vec3>> pairs() const {
    std::map<std::pair<std::int64_t, std::int64_t>, std::pair<core::Vec3, core::Vec3>> out;
    for (std::size_t i = 0; i < list.rows(); ++i)
      for (auto k = list.begin(i); k < list.end(i); ++k) {
        const auto j = list.neighbor(k);
        out[{store.id[i], store.id[j]}] = {store.x[i] - store.x[j], store.v[i] - store.v[j]};
      }
    return out;
  }
};

}  // namespace rheodem::test
