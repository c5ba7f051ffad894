// Variable-width blocks of bytes between ranks: one block to each rank (all-to-all) or from each rank to a root
// (gather). Sizes first (MPI_Alltoall / MPI_Gather), then the bytes (MPI_Alltoallv / MPI_Gatherv). Used by the
// migration (particle blocks with their history entries) and by the gather of particle states.
#pragma once

#include <mpi.h>

#include <cstddef>
#include <cstring>
#include <limits>
#include <numeric>
#include <span>
#include <stdexcept>
#include <type_traits>
#include <vector>

namespace rheodem::comm {

/// Appends the bytes of `value` to `bytes` (a record of a message).
template <class T>
void append_bytes(std::vector<std::byte>& bytes, const T& value) {
  static_assert(std::is_trivially_copyable_v<T>);
  const std::size_t at = bytes.size();
  bytes.resize(at + sizeof(T));
  std::memcpy(bytes.data() + at, &value, sizeof(T));
}

/// The value whose bytes start at `p`; advances p past them.
template <class T>
T read_bytes(const std::byte*& p) {
  T value;
  std::memcpy(static_cast<void*>(&value), p, sizeof(T));
  p += sizeof(T);
  return value;
}

/// Received bytes, source after source: rank r's block is bytes[begin[r] .. begin[r + 1]).
struct Blocks {
  std::vector<std::byte> bytes;
  std::vector<std::size_t> begin;
};

namespace detail {
inline int message_size(std::size_t bytes) {
  if (bytes > static_cast<std::size_t>(std::numeric_limits<int>::max()))
    throw std::length_error("a message of more than 2 GiB between ranks");
  return static_cast<int>(bytes);
}
inline Blocks received(const std::vector<int>& counts) {
  Blocks out;
  out.begin.assign(counts.size() + 1, 0);
  for (std::size_t r = 0; r < counts.size(); ++r) out.begin[r + 1] = out.begin[r] + static_cast<std::size_t>(counts[r]);
  out.bytes.resize(out.begin.back());
  return out;
}
}  // namespace detail

/// Sends blocks[r] to rank r (one block per rank, empty ones included) and returns what every rank sent here.
/// Collective.
inline Blocks exchange_blocks(MPI_Comm comm, const std::vector<std::vector<std::byte>>& blocks) {
  const std::size_t size = blocks.size();
  std::vector<int> send_counts(size), send_displ(size), recv_counts(size), recv_displ(size);
  std::vector<std::byte> send;
  for (std::size_t r = 0; r < size; ++r) {
    send_displ[r] = detail::message_size(send.size());
    send_counts[r] = detail::message_size(blocks[r].size());
    send.insert(send.end(), blocks[r].begin(), blocks[r].end());
  }
  detail::message_size(send.size());
  MPI_Alltoall(send_counts.data(), 1, MPI_INT, recv_counts.data(), 1, MPI_INT, comm);
  Blocks out = detail::received(recv_counts);
  for (std::size_t r = 0; r < size; ++r) recv_displ[r] = detail::message_size(out.begin[r]);
  detail::message_size(out.bytes.size());
  MPI_Alltoallv(send.data(), send_counts.data(), send_displ.data(), MPI_BYTE, out.bytes.data(), recv_counts.data(),
                recv_displ.data(), MPI_BYTE, comm);
  return out;
}

/// Gathers every rank's block on `root` in rank order (the others get nothing). Collective.
inline Blocks gather_blocks(MPI_Comm comm, std::span<const std::byte> block, int root) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  const int count = detail::message_size(block.size());
  std::vector<int> counts(static_cast<std::size_t>(size), 0), displ(static_cast<std::size_t>(size), 0);
  MPI_Gather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, root, comm);
  Blocks out = rank == root ? detail::received(counts) : Blocks{};
  if (rank == root) {
    detail::message_size(out.bytes.size());
    for (std::size_t r = 0; r < counts.size(); ++r) displ[r] = static_cast<int>(out.begin[r]);
  }
  MPI_Gatherv(block.data(), count, MPI_BYTE, out.bytes.data(), counts.data(), displ.data(), MPI_BYTE, root, comm);
  return out;
}

}  // namespace rheodem::comm
