// What the engine is given to talk to other ranks: the plans and reductions it calls, each a small interface of its
// own (src/core never sees MPI). comm::Communicator owns the MPI implementations and hands them out as this.
#pragma once

#include "core/HaloPlan.hpp"
#include "core/MigrationPlan.hpp"
#include "core/PairResultRouting.hpp"
#include "core/Reductions.hpp"

namespace rheodem::core {

struct Communication {
  HaloPlan& halo;                   ///< ghosts: built at every rebuild, forward and reverse every step
  MigrationPlan& migration;         ///< ownership changes at a rebuild
  Reductions& reductions;           ///< max and sum over ranks
  PairResultRouting& pair_results;  ///< remote pair results, with parallel.deterministic
};

}  // namespace rheodem::core
