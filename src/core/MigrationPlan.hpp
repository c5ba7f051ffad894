// Ownership changes at a rebuild: particles that left this rank's region go to their new owners. An interface, so
// that src/core never sees MPI (comm/Migration.hpp implements it).
#pragma once

#include <cstdint>
#include <span>

#include "core/Box.hpp"
#include "core/ContactHistory.hpp"
#include "core/ParticleStore.hpp"

namespace rheodem::core {

class MigrationPlan {
 public:
  virtual ~MigrationPlan() = default;

  /// \pre no ghosts. \post every owned particle lies in this rank's region of the primary cell (fractional
  /// coordinates in [0, 1)), its image counter updated and its velocity shifted by any Lees–Edwards offset crossed;
  /// particles that left the region were sent to their new owners with the history entries of the pairs whose
  /// smaller id they carry. `work` (empty, or one value per owned particle) is the measured cost of each particle
  /// — its share of the pair evaluations of the last list — which a load-balancing decomposition weighs.
  /// Collective.
  virtual void migrate(ParticleStore& store, const Box& box, ContactHistoryMap& history,
                       std::span<const std::int64_t> work = {}) = 0;
};

}  // namespace rheodem::core
