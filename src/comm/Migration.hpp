// The communication layer's migration plan (core::MigrationPlan): at a rebuild, owned particles are wrapped into
// the primary cell and those that left this rank's region go to their new owners, as a block of the table's
// migrated fields (kMigrate, generated packers) with the contact-history entries they carry.
#pragma once

#include <mpi.h>

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "comm/DomainDecomposition.hpp"
#include "comm/VariableExchange.hpp"
#include "core/MigrationPlan.hpp"

namespace rheodem::comm {

class Migration final : public core::MigrationPlan {
 public:
  /// Migrates by `decomposition`, which it lets re-balance first (at every migration, collectively).
  Migration(MPI_Comm comm, DomainDecomposition& decomposition);

  void migrate(core::ParticleStore& store, const core::Box& box, core::ContactHistoryMap& history,
               std::span<const std::int64_t> work = {}) override;

 private:
  /// Per rank, the block of the owned particles leaving for it and the history entries they carry (erased from
  /// `history`); `keep` gets the indices of those staying.
  std::vector<std::vector<std::byte>> pack_leaving(const core::ParticleStore& store, const core::Box& box,
                                                   core::ContactHistoryMap& history,
                                                   std::vector<std::size_t>& keep) const;
  void unpack_arrivals(core::ParticleStore& store, core::ContactHistoryMap& history, const Blocks& incoming) const;

  MPI_Comm comm_;
  DomainDecomposition& decomposition_;
};

}  // namespace rheodem::comm
