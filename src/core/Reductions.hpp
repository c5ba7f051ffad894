// The reductions over ranks the engine needs (every rank gets the result): the step's agreement on its decisions,
// the stress sums, the global extremes. An interface, so that src/core never sees MPI (comm/MpiReductions.hpp).
#pragma once

#include <cstdint>
#include <span>

namespace rheodem::core {

class Reductions {
 public:
  virtual ~Reductions() = default;

  virtual int rank() const = 0;
  virtual int size() const = 0;

  /// The largest value over all ranks (of each element, in place). Collective.
  virtual double max_all(double value) = 0;
  virtual void max_all(std::span<double> values) = 0;
  /// The sum over all ranks (of each element, in place). Collective.
  virtual void sum_all(std::span<double> values) = 0;
  virtual std::int64_t sum_all(std::int64_t value) = 0;
};

}  // namespace rheodem::core
