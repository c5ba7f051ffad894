#include "comm/PairResultExchange.hpp"

#include <stdexcept>

#include "comm/VariableExchange.hpp"

namespace rheodem::comm {

namespace {
constexpr int kTagPlan = 103, kTagResults = 104;  // 101, 102, 105: comm/HaloExchange.cpp
}  // namespace

void PairResultExchange::exchange_sized(const std::vector<std::size_t>& incoming, int tag) {
  exchange_on_links(halo_.comm(), halo_.rank(), halo_.links(), send_buffer_, recv_buffer_, incoming, tag);
}

std::vector<core::PairResultRouting::IncomingShare> PairResultExchange::plan(
    const std::vector<std::pair<std::uint32_t, std::int64_t>>& outgoing) {
  // Tell each exporting rank, for every result we will send it, which of its exports it acts on (the position in
  // its export list) and the partner id; it answers nothing, it just learns what to expect.
  const std::vector<HaloLink>& links = halo_.links();
  const int rank = halo_.rank();
  results_out_.assign(links.size(), {});
  results_in_.assign(links.size(), 0);
  send_buffer_.assign(links.size(), {});
  recv_buffer_.assign(links.size(), {});
  for (std::uint32_t e = 0; e < outgoing.size(); ++e) {
    const std::size_t q = halo_.link_of_ghost(outgoing[e].first);
    if (links[q].rank == rank) throw std::logic_error("pair result for a local ghost sent as remote");
    results_out_[q].push_back(e);
  }
  // First the counts (one integer per link), then the records (position in the export list, partner id).
  for (std::size_t q = 0; q < links.size(); ++q) append_bytes(send_buffer_[q], std::uint64_t{results_out_[q].size()});
  exchange_sized(std::vector<std::size_t>(links.size(), sizeof(std::uint64_t)), kTagPlan);
  constexpr std::size_t kRecord = sizeof(std::uint64_t) + sizeof(std::int64_t);
  std::vector<std::size_t> incoming(links.size());
  for (std::size_t q = 0; q < links.size(); ++q) {
    const std::byte* count = recv_buffer_[q].data();
    results_in_[q] = links[q].rank == rank ? 0 : static_cast<std::size_t>(read_bytes<std::uint64_t>(count));
    incoming[q] = kRecord * results_in_[q];
    send_buffer_[q].clear();
    if (links[q].rank == rank) continue;
    for (const std::uint32_t e : results_out_[q]) {
      append_bytes(send_buffer_[q], static_cast<std::uint64_t>(outgoing[e].first - links[q].import_begin));
      append_bytes(send_buffer_[q], outgoing[e].second);
    }
  }
  exchange_sized(incoming, kTagPlan);
  std::vector<IncomingShare> shares;
  for (std::size_t q = 0; q < links.size(); ++q) {
    if (links[q].rank == rank) continue;
    const std::byte* p = recv_buffer_[q].data();
    for (std::size_t m = 0; m < results_in_[q]; ++m) {
      const auto export_position = static_cast<std::size_t>(read_bytes<std::uint64_t>(p));
      const auto partner_id = read_bytes<std::int64_t>(p);
      shares.push_back({links[q].export_index.at(export_position), partner_id});
    }
  }
  return shares;
}

void PairResultExchange::exchange(const std::vector<core::Vec3>& out_force, const std::vector<core::Vec3>& out_arm,
                                  core::Vec3* in_force, core::Vec3* in_arm) {
  const std::vector<HaloLink>& links = halo_.links();
  std::vector<std::size_t> incoming(links.size());
  for (std::size_t q = 0; q < links.size(); ++q) {
    auto& b = send_buffer_[q];
    b.clear();
    for (const std::uint32_t e : results_out_[q]) {
      append_bytes(b, out_force[e]);
      append_bytes(b, out_arm[e]);
    }
    incoming[q] = 2 * sizeof(core::Vec3) * results_in_[q];
  }
  exchange_sized(incoming, kTagResults);
  std::size_t m = 0;
  for (std::size_t q = 0; q < links.size(); ++q) {
    if (links[q].rank == halo_.rank()) continue;
    const std::byte* p = recv_buffer_[q].data();
    for (std::size_t k = 0; k < results_in_[q]; ++k, ++m) {
      in_force[m] = read_bytes<core::Vec3>(p);
      in_arm[m] = read_bytes<core::Vec3>(p);
    }
  }
}

}  // namespace rheodem::comm
