// The communication layer's routing of pair results (core::PairResultRouting, parallel.deterministic): along the
// links of the current halo plan, each remote result goes back to the rank that exported its ghost partner.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "comm/HaloExchange.hpp"
#include "core/PairResultRouting.hpp"

namespace rheodem::comm {

class PairResultExchange final : public core::PairResultRouting {
 public:
  explicit PairResultExchange(const HaloExchange& halo) : halo_(halo) {}

  std::vector<IncomingShare> plan(const std::vector<std::pair<std::uint32_t, std::int64_t>>& outgoing) override;
  void exchange(const std::vector<core::Vec3>& out_force, const std::vector<core::Vec3>& out_arm, core::Vec3* in_force,
                core::Vec3* in_arm) override;

 private:
  /// exchange_on_links over the halo's links with this plan's buffers.
  void exchange_sized(const std::vector<std::size_t>& incoming, int tag);

  const HaloExchange& halo_;
  std::vector<std::vector<std::uint32_t>> results_out_;  // per link: outgoing results to it (indices into outgoing)
  std::vector<std::size_t> results_in_;                  // per link: results it sends us each step
  std::vector<std::vector<std::byte>> send_buffer_, recv_buffer_;
};

}  // namespace rheodem::comm
