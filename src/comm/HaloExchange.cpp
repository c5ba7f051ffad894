#include "comm/HaloExchange.hpp"

#include <sstream>
#include <stdexcept>

namespace rheodem::comm {

using core::Int3;
using core::Vec3;

HaloExchange::HaloExchange(MPI_Comm comm) : comm_(comm) {
  MPI_Comm_rank(comm_, &rank_);
  MPI_Comm_size(comm_, &size_);
  if (size_ != 1) {
    throw std::runtime_error(
        "the halo exchange of this version runs on a single MPI rank; start rheodem with one rank");
  }
}

void HaloExchange::migrate(core::ParticleStore& store, const core::Box& box) {
  for (std::size_t i = 0; i < store.n_owned(); ++i) store.image[i] = store.image[i] + box.wrap(store.x[i], store.v[i]);
}

void HaloExchange::build_halo(core::ParticleStore& store, const core::Box& box, double margin) {
  const std::size_t n_owned = store.n_owned();
  store.clear_ghosts();
  ghost_source_.clear();
  ghost_image_.clear();

  // The margin in fractional units along each axis: a perpendicular distance `margin` from a face of the cell.
  const Vec3 spacing = box.face_spacing();
  Vec3 w;
  for (int a = 0; a < 3; ++a) {
    w[a] = margin / spacing[a];
    if (w[a] >= 0.5) {
      std::ostringstream msg;
      msg << "box too small: the neighbour-list cut-off " << margin << " is at least half the face spacing "
          << spacing[a] << " along axis "
          << "xyz"[a] << "; make the box larger or the skin smaller";
      throw std::invalid_argument(msg.str());
    }
  }
  for (std::size_t i = 0; i < n_owned; ++i) {
    const Vec3 s = box.to_fractional(store.x[i]);
    for (int nz = -1; nz <= 1; ++nz) {
      if (s.z + nz < -w.z || s.z + nz >= 1.0 + w.z) continue;
      for (int ny = -1; ny <= 1; ++ny) {
        if (s.y + ny < -w.y || s.y + ny >= 1.0 + w.y) continue;
        for (int nx = -1; nx <= 1; ++nx) {
          if (nx == 0 && ny == 0 && nz == 0) continue;
          if (s.x + nx < -w.x || s.x + nx >= 1.0 + w.x) continue;
          ghost_source_.push_back(static_cast<std::uint32_t>(i));
          ghost_image_.push_back({nx, ny, nz});
        }
      }
    }
  }
  store.resize_ghosts(ghost_source_.size());
  for (std::size_t k = 0; k < ghost_source_.size(); ++k) {
    const std::size_t g = n_owned + k, src = ghost_source_[k];
    store.radius[g] = store.radius[src];
    store.inv_mass[g] = store.inv_mass[src];
    store.inv_inertia[g] = store.inv_inertia[src];
    store.id[g] = store.id[src];
    store.image[g] = ghost_image_[k];
  }
  forward(store, box);
}

void HaloExchange::forward(core::ParticleStore& store, const core::Box& box) {
  const std::size_t n_owned = store.n_owned();
  for (std::size_t k = 0; k < ghost_source_.size(); ++k) {
    const std::size_t g = n_owned + k, src = ghost_source_[k];
    store.x[g] = store.x[src] + box.image_shift(ghost_image_[k]);
    store.v[g] = store.v[src] + box.image_velocity_shift(ghost_image_[k]);
    store.omega[g] = store.omega[src];
  }
}

void HaloExchange::reverse(core::ParticleStore& store) {
  const std::size_t n_owned = store.n_owned();
  for (std::size_t k = 0; k < ghost_source_.size(); ++k) {
    const std::size_t g = n_owned + k, src = ghost_source_[k];
    store.force[src] += store.force[g];
    store.torque[src] += store.torque[g];
  }
}

double HaloExchange::max_all(double value) {
  double out = value;
  MPI_Allreduce(&value, &out, 1, MPI_DOUBLE, MPI_MAX, comm_);
  return out;
}

void HaloExchange::sum_all(std::span<double> values) {
  MPI_Allreduce(MPI_IN_PLACE, values.data(), static_cast<int>(values.size()), MPI_DOUBLE, MPI_SUM, comm_);
}

std::int64_t HaloExchange::sum_all(std::int64_t value) {
  std::int64_t out = value;
  MPI_Allreduce(&value, &out, 1, MPI_INT64_T, MPI_SUM, comm_);
  return out;
}

}  // namespace rheodem::comm
