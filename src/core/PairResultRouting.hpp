// Deterministic summation across ranks (parallel.deterministic): a pair result computed here whose partner is a
// ghost of a remote particle is sent to that particle's owner, which adds it in partner-id order instead of
// receiving it summed by the reverse exchange. An interface, so that src/core never sees MPI
// (comm/PairResultExchange.hpp); it routes along the links of the current halo plan.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "core/Vec3.hpp"

namespace rheodem::core {

class PairResultRouting {
 public:
  virtual ~PairResultRouting() = default;

  /// A result this rank receives every step: the local owned index it acts on and the id of its partner.
  struct IncomingShare {
    std::uint32_t owned_index;
    std::int64_t partner_id;
  };

  /// `outgoing[e]` = (ghost index k, id of the row particle) for the e-th result to send. Returns, for every result
  /// this rank will receive each step (in receive order), where it acts. Called at every rebuild, after the halo
  /// plan is built. Collective.
  virtual std::vector<IncomingShare> plan(const std::vector<std::pair<std::uint32_t, std::int64_t>>& outgoing) = 0;

  /// Sends the results (force on the row particle, torque arm), in `outgoing` order, and receives the incoming ones
  /// in the order plan returned. Collective.
  virtual void exchange(const std::vector<Vec3>& out_force, const std::vector<Vec3>& out_arm, Vec3* in_force,
                        Vec3* in_arm) = 0;
};

}  // namespace rheodem::core
