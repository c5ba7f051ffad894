// The engine's reductions over ranks (core::Reductions) as MPI_Allreduce calls.
#pragma once

#include <mpi.h>

#include "core/Reductions.hpp"

namespace rheodem::comm {

class MpiReductions final : public core::Reductions {
 public:
  explicit MpiReductions(MPI_Comm comm);

  int rank() const override { return rank_; }
  int size() const override { return size_; }
  double max_all(double value) override;
  void max_all(std::span<double> values) override;
  void sum_all(std::span<double> values) override;
  std::int64_t sum_all(std::int64_t value) override;

 private:
  MPI_Comm comm_;
  int rank_ = 0, size_ = 1;
};

}  // namespace rheodem::comm
