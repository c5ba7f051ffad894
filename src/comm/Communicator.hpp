// Everything the engine uses to talk to other ranks, made for one communicator: the decomposition and the plans and
// reductions built on it. core::Simulation takes it as a core::Communication (the interfaces alone); the run also
// asks it for the decomposition's state (checkpoints) and the halo's traffic (summary.json).
#pragma once

#include <mpi.h>

#include "comm/DomainDecomposition.hpp"
#include "comm/HaloExchange.hpp"
#include "comm/Migration.hpp"
#include "comm/MpiReductions.hpp"
#include "comm/PairResultExchange.hpp"
#include "core/Communication.hpp"

namespace rheodem::comm {

class Communicator {
 public:
  explicit Communicator(MPI_Comm comm, DecompositionOptions options = {})
      : decomposition_(comm, options),
        halo_(comm, decomposition_),
        migration_(comm, decomposition_),
        reductions_(comm),
        pair_results_(halo_) {}
  Communicator(const Communicator&) = delete;
  Communicator& operator=(const Communicator&) = delete;

  /// What the engine is given (core::Simulation's constructors take it).
  operator core::Communication() { return {halo_, migration_, reductions_, pair_results_}; }  // NOLINT: implicit

  DomainDecomposition& decomposition() { return decomposition_; }
  HaloExchange& halo() { return halo_; }
  Migration& migration() { return migration_; }
  MpiReductions& reductions() { return reductions_; }
  int rank() const { return reductions_.rank(); }
  int size() const { return reductions_.size(); }

 private:
  DomainDecomposition decomposition_;
  HaloExchange halo_;
  Migration migration_;
  MpiReductions reductions_;
  PairResultExchange pair_results_;
};

}  // namespace rheodem::comm
