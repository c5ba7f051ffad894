// The run's decomposition of the primary cell over ranks, as it changes: a Cartesian grid of ranks, or cells of
// fractional space partitioned by METIS (partition_metis.cpp) at the first migration and again whenever the load
// check at a rebuild finds an imbalance. The halo and the migration ask it who owns what; they never re-partition.
#pragma once

#include <mpi.h>

#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "comm/Decomposition.hpp"
#include "core/Box.hpp"
#include "core/ParticleStore.hpp"

namespace rheodem::comm {

struct DecompositionOptions {
  enum class Kind { Cartesian, Metis } kind = Kind::Cartesian;
  int rebalance_every = 50;          ///< METIS: rebuilds between load checks
  double rebalance_threshold = 1.1;  ///< METIS: re-partition when max/mean owned particles exceeds this
  double cell_width = 2.0;           ///< METIS: cells of the partitioned graph, in d (perpendicular width)
};

/// The load-balancing state a checkpoint keeps, so that a run continued on the same ranks partitions as the
/// uninterrupted one: the METIS cell table (empty while the Cartesian grid is in use) and the rebalance counters.
struct DecompositionState {
  std::array<int, 3> cells{0, 0, 0};
  std::vector<int> rank_of_cell;
  int rebuilds_since_check = 0;
  int repartitions = 0;
};

class DomainDecomposition {
 public:
  /// Cartesian grid of ranks (MPI_Dims_create) to begin with; with Kind::Metis cells partitioned by METIS from the
  /// first rebalance on.
  explicit DomainDecomposition(MPI_Comm comm, DecompositionOptions options = {});

  int rank() const { return rank_; }
  int size() const { return size_; }
  const Decomposition& current() const { return *decomposition_; }
  /// Whether this rank owns the point x (after wrapping into the primary cell).
  bool owns(const core::Vec3& x, const core::Box& box) const;

  /// At a migration, before particles move (METIS only; collective): the first partition, and every
  /// rebalance_every rebuilds a load check of `work` (one value per owned particle, or empty: particle counts)
  /// that re-partitions when the largest load exceeds rebalance_threshold × the mean.
  void rebalance(const core::ParticleStore& store, const core::Box& box, std::span<const std::int64_t> work);

  int repartitions() const { return repartitions_; }
  DecompositionState state() const;
  /// \pre the state was taken on as many ranks as this decomposition has.
  void restore(const DecompositionState& state);

 private:
  /// Cells of fractional space weighted by the work of the particles they hold now, partitioned by METIS.
  void repartition(const core::ParticleStore& store, const core::Box& box, std::span<const std::int64_t> work);

  MPI_Comm comm_;
  DecompositionOptions options_;
  int rank_ = 0, size_ = 1;
  int rebuilds_since_check_ = 0;
  int repartitions_ = 0;
  std::unique_ptr<Decomposition> decomposition_;
};

}  // namespace rheodem::comm
