// The communication layer's implementation of core::Exchange.
//
// A halo plan is built at every neighbour-list rebuild and executed every step. It holds only ids of sources
// (local indices), ranks and integer image offsets; the position shift H n and the Lees–Edwards velocity shift
// ny γ̇ Ly are computed from the current box when the plan is executed, so they never go stale as the tilt grows.
//
// Vocabulary: a ghost is *exported* by the rank owning its source and *imported* by the rank that stores it. With
// one rank every ghost is a periodic image of an owned particle, exported to and imported by the same rank; the
// plan's entries are then executed as local copies. The same plan structure carries the neighbour-rank lists of a
// spatial decomposition.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <vector>

#include "core/Exchange.hpp"

namespace rheodem::comm {

class HaloExchange final : public core::Exchange {
 public:
  explicit HaloExchange(MPI_Comm comm);

  int rank() const override { return rank_; }
  int size() const override { return size_; }

  void migrate(core::ParticleStore& store, const core::Box& box) override;
  void build_halo(core::ParticleStore& store, const core::Box& box, double margin) override;
  void forward(core::ParticleStore& store, const core::Box& box) override;
  void reverse(core::ParticleStore& store) override;

  double max_all(double value) override;
  void sum_all(std::span<double> values) override;
  std::int64_t sum_all(std::int64_t value) override;

  std::size_t ghost_count() const override { return ghost_source_.size(); }
  std::int64_t ghost_source(std::size_t k) const override { return ghost_source_[k]; }

 private:
  MPI_Comm comm_;
  int rank_ = 0;
  int size_ = 1;
  // Local part of the plan: ghost k (store index n_owned + k) is source ghost_source_[k] shifted by ghost_image_[k].
  std::vector<std::uint32_t> ghost_source_;
  std::vector<core::Int3> ghost_image_;
};

}  // namespace rheodem::comm
