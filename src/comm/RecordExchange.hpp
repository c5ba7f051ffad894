// Fixed-width records of doubles sent to chosen ranks with one MPI_Alltoallv: say where each record goes (plan),
// write each into its slot, exchange. The buffers are kept from one exchange to the next, so a caller that sends
// every frame does not pay for fresh multi-megabyte allocations each time.
#pragma once

#include <mpi.h>

#include <numeric>
#include <vector>

namespace rheodem::comm {

class RecordExchange {
 public:
  explicit RecordExchange(MPI_Comm comm) : comm_(comm) {
    int size = 1;
    MPI_Comm_size(comm_, &size);
    size_ = static_cast<std::size_t>(size);
  }

  /// Record k (`width` doubles) goes to rank destination[k]; afterwards slot(k) is where to write it.
  void plan(const std::vector<int>& destination, std::size_t width) {
    width_ = width;
    send_counts_.assign(size_, 0);
    for (const int r : destination) send_counts_[static_cast<std::size_t>(r)] += static_cast<int>(width_);
    send_offsets_.assign(size_, 0);
    std::partial_sum(send_counts_.begin(), send_counts_.end() - 1, send_offsets_.begin() + 1);
    std::vector<int> fill(send_offsets_);
    slot_.resize(destination.size());
    for (std::size_t k = 0; k < destination.size(); ++k) {
      int& next = fill[static_cast<std::size_t>(destination[k])];
      slot_[k] = static_cast<std::size_t>(next);
      next += static_cast<int>(width_);
    }
    send_.resize(destination.size() * width_);
  }
  double* slot(std::size_t k) { return &send_[slot_[k]]; }

  /// Collective: sends the planned records; returns those sent here, `width` doubles each, in source-rank order.
  const std::vector<double>& exchange() {
    std::vector<int> recv_counts(size_), recv_offsets(size_, 0);
    MPI_Alltoall(send_counts_.data(), 1, MPI_INT, recv_counts.data(), 1, MPI_INT, comm_);
    std::partial_sum(recv_counts.begin(), recv_counts.end() - 1, recv_offsets.begin() + 1);
    received_.resize(static_cast<std::size_t>(recv_offsets.back() + recv_counts.back()));
    MPI_Alltoallv(send_.data(), send_counts_.data(), send_offsets_.data(), MPI_DOUBLE, received_.data(),
                  recv_counts.data(), recv_offsets.data(), MPI_DOUBLE, comm_);
    return received_;
  }

 private:
  MPI_Comm comm_;
  std::size_t width_ = 1;
  std::size_t size_ = 1;
  std::vector<int> send_counts_, send_offsets_;
  std::vector<std::size_t> slot_;
  std::vector<double> send_, received_;
};

}  // namespace rheodem::comm
