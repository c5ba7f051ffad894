#include "comm/DomainDecomposition.hpp"

#include <algorithm>
#include <numeric>
#include <stdexcept>
#include <string>

#include "comm/CellDecomposition.hpp"

namespace rheodem::comm {

DomainDecomposition::DomainDecomposition(MPI_Comm comm, DecompositionOptions options) : comm_(comm), options_(options) {
  MPI_Comm_rank(comm_, &rank_);
  MPI_Comm_size(comm_, &size_);
  int dims[3] = {0, 0, 0};
  MPI_Dims_create(size_, 3, dims);
  decomposition_ = std::make_unique<CartesianDecomposition>(std::array<int, 3>{dims[0], dims[1], dims[2]});
}

bool DomainDecomposition::owns(const core::Vec3& x, const core::Box& box) const {
  core::Vec3 y = x;
  box.wrap(y);
  return decomposition_->owner(box.to_fractional(y)) == rank_;
}

void DomainDecomposition::rebalance(const core::ParticleStore& store, const core::Box& box,
                                    std::span<const std::int64_t> work) {
  if (options_.kind != DecompositionOptions::Kind::Metis) return;
  if (repartitions_ == 0) {
    repartition(store, box, work);
  } else if (++rebuilds_since_check_ >= options_.rebalance_every) {
    rebuilds_since_check_ = 0;
    const double mine = work.empty() ? static_cast<double>(store.n_owned())
                                     : static_cast<double>(std::accumulate(work.begin(), work.end(), 0LL));
    double load[2] = {mine, mine};
    MPI_Allreduce(MPI_IN_PLACE, &load[0], 1, MPI_DOUBLE, MPI_MAX, comm_);
    MPI_Allreduce(MPI_IN_PLACE, &load[1], 1, MPI_DOUBLE, MPI_SUM, comm_);
    if (load[0] > options_.rebalance_threshold * load[1] / size_) repartition(store, box, work);
  }
}

void DomainDecomposition::repartition(const core::ParticleStore& store, const core::Box& box,
                                      std::span<const std::int64_t> work) {
  // Cells of fractional space weighted by the measured work of the particles they hold now (summed over ranks;
  // particle counts before the first list exists); every rank computes the same METIS partition from the same
  // weights.
  const core::Vec3 spacing = box.face_spacing();
  std::array<int, 3> cells{};
  for (int a = 0; a < 3; ++a)
    cells[static_cast<std::size_t>(a)] = std::max(1, static_cast<int>(spacing[a] / options_.cell_width));
  const core::CellGrid grid{cells};
  std::vector<std::int64_t> weight(grid.count(), 0);
  for (std::size_t i = 0; i < store.n_owned(); ++i)
    weight[grid.cell_of(box.to_fractional(store.x[i]))] += work.empty() ? 1 : work[i];
  MPI_Allreduce(MPI_IN_PLACE, weight.data(), static_cast<int>(weight.size()), MPI_INT64_T, MPI_SUM, comm_);
  decomposition_ = std::make_unique<CellDecomposition>(cells, partition_cells_metis(cells, weight, size_));
  ++repartitions_;
}

DecompositionState DomainDecomposition::state() const {
  DecompositionState state;
  state.rebuilds_since_check = rebuilds_since_check_;
  state.repartitions = repartitions_;
  if (const auto* cells = dynamic_cast<const CellDecomposition*>(decomposition_.get())) {
    state.cells = cells->cells();
    state.rank_of_cell = cells->rank_of_cell();
  }
  return state;
}

void DomainDecomposition::restore(const DecompositionState& state) {
  rebuilds_since_check_ = state.rebuilds_since_check;
  repartitions_ = state.repartitions;
  if (state.rank_of_cell.empty()) return;
  const std::size_t expected = static_cast<std::size_t>(state.cells[0]) * state.cells[1] * state.cells[2];
  if (state.rank_of_cell.size() != expected ||
      std::any_of(state.rank_of_cell.begin(), state.rank_of_cell.end(), [&](int r) { return r < 0 || r >= size_; }))
    throw std::invalid_argument("decomposition state: the cell table does not fit " + std::to_string(size_) + " ranks");
  decomposition_ = std::make_unique<CellDecomposition>(state.cells, state.rank_of_cell);
}

}  // namespace rheodem::comm
