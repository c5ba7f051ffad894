#include "comm/HaloExchange.hpp"

#include "comm/CellDecomposition.hpp"

#include <algorithm>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <unordered_map>

namespace rheodem::comm {

using core::Int3;
using core::Vec3;

namespace {
constexpr int kTagForward = 101, kTagReverse = 102, kTagPlan = 103, kTagResults = 104;
constexpr std::size_t kStaticDoubles = 16;    // id, radius, 1/m, 1/I, image(3), x(3), v(3), ω(3)
constexpr std::size_t kForwardDoubles = 9;    // x, v, ω
constexpr std::size_t kReverseDoubles = 6;    // f, τ
constexpr std::size_t kParticleDoubles = 16;  // x, v, ω, radius, 1/m, 1/I, id, image
constexpr std::size_t kHistoryDoubles = 5;    // id_i, id_j, u^t (ids as doubles: exact below 2^53)

void put(std::vector<double>& b, const Vec3& v) {
  b.insert(b.end(), {v.x, v.y, v.z});
}
Vec3 get(const double* p) {
  return {p[0], p[1], p[2]};
}
}  // namespace

HaloExchange::HaloExchange(MPI_Comm comm, DecompositionOptions options) : comm_(comm), options_(options) {
  MPI_Comm_rank(comm_, &rank_);
  MPI_Comm_size(comm_, &size_);
  int dims[3] = {0, 0, 0};
  MPI_Dims_create(size_, 3, dims);
  decomposition_ = std::make_unique<CartesianDecomposition>(std::array<int, 3>{dims[0], dims[1], dims[2]});
}

void HaloExchange::repartition(const core::ParticleStore& store, const core::Box& box,
                               std::span<const std::int64_t> work) {
  // Cells of fractional space weighted by the measured work of the particles they hold now (summed over ranks;
  // particle counts before the first list exists); every rank computes the same METIS partition from the same
  // weights.
  const Vec3 spacing = box.face_spacing();
  std::array<int, 3> cells{};
  for (int a = 0; a < 3; ++a)
    cells[static_cast<std::size_t>(a)] = std::max(1, static_cast<int>(spacing[a] / options_.cell_width));
  const CellDecomposition grid(cells, std::vector<int>(static_cast<std::size_t>(cells[0]) * cells[1] * cells[2], 0));
  std::vector<std::int64_t> weight(grid.rank_of_cell().size(), 0);
  for (std::size_t i = 0; i < store.n_owned(); ++i) {
    const Vec3 s = box.to_fractional(store.x[i]);
    int c[3];
    for (int a = 0; a < 3; ++a)
      c[a] = std::clamp(static_cast<int>(s[a] * cells[static_cast<std::size_t>(a)]), 0,
                        cells[static_cast<std::size_t>(a)] - 1);
    weight[static_cast<std::size_t>((c[2] * cells[1] + c[1]) * cells[0] + c[0])] += work.empty() ? 1 : work[i];
  }
  MPI_Allreduce(MPI_IN_PLACE, weight.data(), static_cast<int>(weight.size()), MPI_INT64_T, MPI_SUM, comm_);
  decomposition_ = std::make_unique<CellDecomposition>(cells, partition_cells_metis(cells, weight, size_));
  ++repartitions_;
}

DecompositionState HaloExchange::decomposition_state() const {
  DecompositionState state;
  state.rebuilds_since_check = rebuilds_since_check_;
  state.repartitions = repartitions_;
  if (const auto* cells = dynamic_cast<const CellDecomposition*>(decomposition_.get())) {
    state.cells = cells->cells();
    state.rank_of_cell = cells->rank_of_cell();
  }
  return state;
}

void HaloExchange::restore_decomposition_state(const DecompositionState& state) {
  rebuilds_since_check_ = state.rebuilds_since_check;
  repartitions_ = state.repartitions;
  if (state.rank_of_cell.empty()) return;
  const std::size_t expected = static_cast<std::size_t>(state.cells[0]) * state.cells[1] * state.cells[2];
  if (state.rank_of_cell.size() != expected ||
      std::any_of(state.rank_of_cell.begin(), state.rank_of_cell.end(), [&](int r) { return r < 0 || r >= size_; }))
    throw std::invalid_argument("decomposition state: the cell table does not fit " + std::to_string(size_) + " ranks");
  decomposition_ = std::make_unique<CellDecomposition>(state.cells, state.rank_of_cell);
}

bool HaloExchange::owns(const Vec3& x, const core::Box& box) const {
  Vec3 y = x;
  box.wrap(y);
  return decomposition_->owner(box.to_fractional(y)) == rank_;
}

void HaloExchange::migrate(core::ParticleStore& store, const core::Box& box, core::ContactHistoryMap& history,
                           std::span<const std::int64_t> work) {
  const std::size_t n = store.n_owned();
  if (!work.empty() && work.size() != n) throw std::invalid_argument("migrate: one work value per owned particle");
  for (std::size_t i = 0; i < n; ++i) store.image[i] = store.image[i] + box.wrap(store.x[i], store.v[i]);
  if (size_ == 1) return;
  if (options_.kind == DecompositionOptions::Kind::Metis) {
    if (repartitions_ == 0) {
      repartition(store, box, work);
    } else if (++rebuilds_since_check_ >= options_.rebalance_every) {
      rebuilds_since_check_ = 0;
      const double mine =
          work.empty() ? static_cast<double>(n) : static_cast<double>(std::accumulate(work.begin(), work.end(), 0LL));
      double load[2] = {mine, mine};
      MPI_Allreduce(MPI_IN_PLACE, &load[0], 1, MPI_DOUBLE, MPI_MAX, comm_);
      MPI_Allreduce(MPI_IN_PLACE, &load[1], 1, MPI_DOUBLE, MPI_SUM, comm_);
      if (load[0] > options_.rebalance_threshold * load[1] / size_) repartition(store, box, work);
    }
  }

  std::vector<int> destination(n);
  std::unordered_map<std::int64_t, int> leaving;  // id -> new owner
  for (std::size_t i = 0; i < n; ++i) {
    destination[i] = decomposition_->owner(box.to_fractional(store.x[i]));
    if (destination[i] != rank_) leaving.emplace(store.id[i], destination[i]);
  }
  // Pack: per destination rank, [n_particles, n_history, particle records..., history records...].
  std::vector<std::vector<double>> particles(static_cast<std::size_t>(size_)), entries(particles.size());
  std::vector<std::size_t> keep;
  keep.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (destination[i] == rank_) {
      keep.push_back(i);
      continue;
    }
    auto& b = particles[static_cast<std::size_t>(destination[i])];
    put(b, store.x[i]);
    put(b, store.v[i]);
    put(b, store.omega[i]);
    b.insert(b.end(), {store.radius[i], store.inv_mass[i], store.inv_inertia[i], static_cast<double>(store.id[i]),
                       static_cast<double>(store.image[i].x), static_cast<double>(store.image[i].y),
                       static_cast<double>(store.image[i].z)});
  }
  if (!leaving.empty()) {
    for (auto it = history.begin(); it != history.end();) {
      const auto found = leaving.find(it->first.first);
      if (found == leaving.end()) {
        ++it;
        continue;
      }
      auto& b = entries[static_cast<std::size_t>(found->second)];
      b.insert(b.end(), {static_cast<double>(it->first.first), static_cast<double>(it->first.second)});
      put(b, it->second);
      it = history.erase(it);
    }
  }
  std::vector<int> send_counts(particles.size()), recv_counts(particles.size()), send_displ(particles.size()),
      recv_displ(particles.size());
  std::vector<double> send;
  for (std::size_t r = 0; r < particles.size(); ++r) {
    send_displ[r] = static_cast<int>(send.size());
    send.push_back(static_cast<double>(particles[r].size() / kParticleDoubles));
    send.push_back(static_cast<double>(entries[r].size() / kHistoryDoubles));
    send.insert(send.end(), particles[r].begin(), particles[r].end());
    send.insert(send.end(), entries[r].begin(), entries[r].end());
    send_counts[r] = static_cast<int>(send.size()) - send_displ[r];
  }
  MPI_Alltoall(send_counts.data(), 1, MPI_INT, recv_counts.data(), 1, MPI_INT, comm_);
  int total = 0;
  for (std::size_t r = 0; r < particles.size(); ++r) {
    recv_displ[r] = total;
    total += recv_counts[r];
  }
  std::vector<double> recv(static_cast<std::size_t>(total));
  MPI_Alltoallv(send.data(), send_counts.data(), send_displ.data(), MPI_DOUBLE, recv.data(), recv_counts.data(),
                recv_displ.data(), MPI_DOUBLE, comm_);

  store.keep_owned(keep);
  for (std::size_t r = 0; r < particles.size(); ++r) {
    const double* p = recv.data() + recv_displ[r];
    const auto n_particles = static_cast<std::size_t>(p[0]);
    const auto n_entries = static_cast<std::size_t>(p[1]);
    p += 2;
    for (std::size_t k = 0; k < n_particles; ++k, p += kParticleDoubles) {
      store.add_owned_raw(
          get(p), get(p + 3), get(p + 6), p[9], p[10], p[11], static_cast<std::int64_t>(p[12]),
          {static_cast<std::int32_t>(p[13]), static_cast<std::int32_t>(p[14]), static_cast<std::int32_t>(p[15])});
    }
    for (std::size_t k = 0; k < n_entries; ++k, p += kHistoryDoubles) {
      history[core::pair_key(static_cast<std::int64_t>(p[0]), static_cast<std::int64_t>(p[1]))] = get(p + 2);
    }
  }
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
  std::vector<std::vector<std::pair<std::uint32_t, Int3>>> exports(static_cast<std::size_t>(size_));
  for (std::size_t i = 0; i < n_owned; ++i) {
    const Vec3 s = box.to_fractional(store.x[i]);
    for (int nz = -1; nz <= 1; ++nz) {
      if (s.z + nz < -w.z || s.z + nz >= 1.0 + w.z) continue;
      for (int ny = -1; ny <= 1; ++ny) {
        if (s.y + ny < -w.y || s.y + ny >= 1.0 + w.y) continue;
        for (int nx = -1; nx <= 1; ++nx) {
          if (s.x + nx < -w.x || s.x + nx >= 1.0 + w.x) continue;
          const bool self_image = nx == 0 && ny == 0 && nz == 0;
          const Vec3 image{s.x + nx, s.y + ny, s.z + nz};
          decomposition_->for_each_rank_near(image, w, [&](int r) {
            if (self_image && r == rank_) return;
            exports[static_cast<std::size_t>(r)].push_back({static_cast<std::uint32_t>(i), Int3{nx, ny, nz}});
          });
        }
      }
    }
  }
  std::vector<int> send_counts(exports.size()), recv_counts(exports.size());
  for (std::size_t r = 0; r < exports.size(); ++r) send_counts[r] = static_cast<int>(exports[r].size());
  MPI_Alltoall(send_counts.data(), 1, MPI_INT, recv_counts.data(), 1, MPI_INT, comm_);

  links_.clear();
  std::size_t n_ghost = 0;
  for (std::size_t r = 0; r < exports.size(); ++r) {
    if (send_counts[r] == 0 && recv_counts[r] == 0) continue;
    Link link;
    link.rank = static_cast<int>(r);
    for (const auto& [index, image] : exports[r]) {
      link.export_index.push_back(index);
      link.export_image.push_back(image);
    }
    link.import_begin = n_ghost;
    link.import_count = static_cast<std::size_t>(recv_counts[r]);
    n_ghost += link.import_count;
    links_.push_back(std::move(link));
  }
  send_buffer_.assign(links_.size(), {});
  recv_buffer_.assign(links_.size(), {});
  for (std::size_t q = 0; q < links_.size(); ++q) {
    auto& b = send_buffer_[q];
    b.clear();
    for (std::size_t k = 0; k < links_[q].export_index.size(); ++k) {
      const std::uint32_t i = links_[q].export_index[k];
      const Int3 n = links_[q].export_image[k];
      b.insert(b.end(), {static_cast<double>(store.id[i]), store.radius[i], store.inv_mass[i], store.inv_inertia[i],
                         static_cast<double>(n.x), static_cast<double>(n.y), static_cast<double>(n.z)});
      put(b, store.x[i]);
      put(b, store.v[i]);
      put(b, store.omega[i]);
    }
  }
  exchange_buffers(kStaticDoubles, kStaticDoubles, false);

  store.resize_ghosts(n_ghost);
  ghost_source_.resize(n_ghost);
  ghost_image_.resize(n_ghost);
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const Link& link = links_[q];
    // Self-images read the records this rank packed for itself.
    const std::vector<double>& records = link.rank == rank_ ? send_buffer_[q] : recv_buffer_[q];
    for (std::size_t k = 0; k < link.import_count; ++k) {
      const double* p = records.data() + k * kStaticDoubles;
      const std::size_t gk = link.import_begin + k, g = n_owned + gk;
      const Int3 n{static_cast<std::int32_t>(p[4]), static_cast<std::int32_t>(p[5]), static_cast<std::int32_t>(p[6])};
      store.id[g] = static_cast<std::int64_t>(p[0]);
      store.radius[g] = p[1];
      store.inv_mass[g] = p[2];
      store.inv_inertia[g] = p[3];
      store.image[g] = n;
      store.x[g] = get(p + 7) + box.image_shift(n);
      store.v[g] = get(p + 10) + box.image_velocity_shift(n);
      store.omega[g] = get(p + 13);
      ghost_image_[gk] = n;
      ghost_source_[gk] = link.rank == rank_ ? static_cast<std::int64_t>(link.export_index[k]) : -1;
    }
  }
  for (std::size_t q = 0; q < links_.size(); ++q)
    if (links_[q].rank == rank_) send_buffer_[q].clear();
}

void HaloExchange::exchange_buffers(std::size_t per_export, std::size_t per_import, bool reverse_direction) {
  // Forward: we send per_export doubles for each export and receive per_import for each import; reverse swaps
  // the roles. One message each way per link (possibly empty), so both sides always agree on what to expect.
  std::vector<std::size_t> incoming(links_.size());
  for (std::size_t q = 0; q < links_.size(); ++q)
    incoming[q] = reverse_direction ? links_[q].export_index.size() * per_export : links_[q].import_count * per_import;
  exchange_sized(incoming, reverse_direction ? kTagReverse : kTagForward);
}

void HaloExchange::forward(core::ParticleStore& store, const core::Box& box) {
  begin_forward(store, box);
  end_forward(store, box);
}

void HaloExchange::begin_forward(core::ParticleStore& store, const core::Box& box) {
  const std::size_t n_owned = store.n_owned();
  pending_.clear();
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const Link& link = links_[q];
    if (link.rank == rank_) {  // periodic self-images: direct copies, no buffers
      for (std::size_t k = 0; k < link.import_count; ++k) {
        const std::size_t gk = link.import_begin + k, g = n_owned + gk, src = link.export_index[k];
        store.x[g] = store.x[src] + box.image_shift(ghost_image_[gk]);
        store.v[g] = store.v[src] + box.image_velocity_shift(ghost_image_[gk]);
        store.omega[g] = store.omega[src];
      }
      continue;
    }
    recv_buffer_[q].resize(link.import_count * kForwardDoubles);
    pending_.emplace_back();
    MPI_Irecv(recv_buffer_[q].data(), static_cast<int>(recv_buffer_[q].size()), MPI_DOUBLE, link.rank, kTagForward,
              comm_, &pending_.back());
  }
  for (std::size_t q = 0; q < links_.size(); ++q) {
    if (links_[q].rank == rank_) continue;
    auto& b = send_buffer_[q];
    b.resize(links_[q].export_index.size() * kForwardDoubles);
    double* p = b.data();
    for (const std::uint32_t i : links_[q].export_index) {
      const Vec3 fields[3] = {store.x[i], store.v[i], store.omega[i]};
      for (const Vec3& f : fields) *p++ = f.x, *p++ = f.y, *p++ = f.z;
    }
    pending_.emplace_back();
    MPI_Isend(b.data(), static_cast<int>(b.size()), MPI_DOUBLE, links_[q].rank, kTagForward, comm_, &pending_.back());
  }
}

void HaloExchange::progress() {
  if (pending_.empty()) return;
  int done = 0;
  MPI_Testall(static_cast<int>(pending_.size()), pending_.data(), &done, MPI_STATUSES_IGNORE);
}

void HaloExchange::end_forward(core::ParticleStore& store, const core::Box& box) {
  MPI_Waitall(static_cast<int>(pending_.size()), pending_.data(), MPI_STATUSES_IGNORE);
  pending_.clear();
  const std::size_t n_owned = store.n_owned();
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const Link& link = links_[q];
    if (link.rank == rank_) continue;
    for (std::size_t k = 0; k < link.import_count; ++k) {
      const double* p = recv_buffer_[q].data() + k * kForwardDoubles;
      const std::size_t gk = link.import_begin + k, g = n_owned + gk;
      store.x[g] = get(p) + box.image_shift(ghost_image_[gk]);
      store.v[g] = get(p + 3) + box.image_velocity_shift(ghost_image_[gk]);
      store.omega[g] = get(p + 6);
    }
  }
}

void HaloExchange::reverse(core::ParticleStore& store) {
  begin_reverse(store);
  end_reverse(store);
}

void HaloExchange::begin_reverse(core::ParticleStore& store) {
  const std::size_t n_owned = store.n_owned();
  pending_.clear();
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const Link& link = links_[q];
    if (link.rank == rank_) continue;
    recv_buffer_[q].resize(link.export_index.size() * kReverseDoubles);
    pending_.emplace_back();
    MPI_Irecv(recv_buffer_[q].data(), static_cast<int>(recv_buffer_[q].size()), MPI_DOUBLE, link.rank, kTagReverse,
              comm_, &pending_.back());
  }
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const Link& link = links_[q];
    if (link.rank == rank_) continue;
    auto& b = send_buffer_[q];
    b.resize(link.import_count * kReverseDoubles);
    double* p = b.data();
    for (std::size_t k = 0; k < link.import_count; ++k) {
      const std::size_t g = n_owned + link.import_begin + k;
      const Vec3 fields[2] = {store.force[g], store.torque[g]};
      for (const Vec3& f : fields) *p++ = f.x, *p++ = f.y, *p++ = f.z;
    }
    pending_.emplace_back();
    MPI_Isend(b.data(), static_cast<int>(b.size()), MPI_DOUBLE, link.rank, kTagReverse, comm_, &pending_.back());
  }
}

void HaloExchange::end_reverse(core::ParticleStore& store) {
  const std::size_t n_owned = store.n_owned();
  // Periodic self-images first (no message): their sources are owned here.
  for (const Link& link : links_) {
    if (link.rank != rank_) continue;
    for (std::size_t k = 0; k < link.import_count; ++k) {
      const std::size_t g = n_owned + link.import_begin + k, src = link.export_index[k];
      store.force[src] += store.force[g];
      store.torque[src] += store.torque[g];
    }
  }
  MPI_Waitall(static_cast<int>(pending_.size()), pending_.data(), MPI_STATUSES_IGNORE);
  pending_.clear();
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const Link& link = links_[q];
    if (link.rank == rank_) continue;
    for (std::size_t k = 0; k < link.export_index.size(); ++k) {
      const double* p = recv_buffer_[q].data() + k * kReverseDoubles;
      store.force[link.export_index[k]] += get(p);
      store.torque[link.export_index[k]] += get(p + 3);
    }
  }
}

void HaloExchange::exchange_sized(const std::vector<std::size_t>& incoming, int tag) {
  std::vector<MPI_Request> requests;
  requests.reserve(2 * links_.size());
  for (std::size_t q = 0; q < links_.size(); ++q) {
    if (links_[q].rank == rank_) continue;  // nothing of this kind goes to a rank's own images
    recv_buffer_[q].resize(incoming[q]);
    requests.emplace_back();
    MPI_Irecv(recv_buffer_[q].data(), static_cast<int>(incoming[q]), MPI_DOUBLE, links_[q].rank, tag, comm_,
              &requests.back());
  }
  for (std::size_t q = 0; q < links_.size(); ++q) {
    if (links_[q].rank == rank_) continue;
    requests.emplace_back();
    MPI_Isend(send_buffer_[q].data(), static_cast<int>(send_buffer_[q].size()), MPI_DOUBLE, links_[q].rank, tag, comm_,
              &requests.back());
  }
  MPI_Waitall(static_cast<int>(requests.size()), requests.data(), MPI_STATUSES_IGNORE);
}

std::size_t HaloExchange::link_of_ghost(std::size_t k) const {
  // links_ hold contiguous, ascending import ranges
  std::size_t lo = 0, hi = links_.size();
  while (hi - lo > 1) {
    const std::size_t mid = (lo + hi) / 2;
    if (links_[mid].import_begin <= k)
      lo = mid;
    else
      hi = mid;
  }
  return lo;
}

std::vector<core::Exchange::IncomingShare> HaloExchange::plan_pair_results(
    const std::vector<std::pair<std::uint32_t, std::int64_t>>& outgoing) {
  // Tell each exporting rank, for every result we will send it, which of its exports it acts on (the position in
  // its export list) and the partner id; it answers nothing, it just learns what to expect.
  std::vector<std::size_t> counts(links_.size(), 0);
  for (auto& link : links_) link.results_out.clear();
  for (std::uint32_t e = 0; e < outgoing.size(); ++e) {
    const std::size_t q = link_of_ghost(outgoing[e].first);
    if (links_[q].rank == rank_) throw std::logic_error("pair result for a local ghost sent as remote");
    links_[q].results_out.push_back(e);
  }
  // First the counts (one double per link), then the records.
  for (std::size_t q = 0; q < links_.size(); ++q)
    send_buffer_[q].assign(1, static_cast<double>(links_[q].results_out.size()));
  exchange_sized(std::vector<std::size_t>(links_.size(), 1), kTagPlan);
  std::vector<std::size_t> incoming(links_.size());
  for (std::size_t q = 0; q < links_.size(); ++q) {
    links_[q].results_in = links_[q].rank == rank_ ? 0 : static_cast<std::size_t>(recv_buffer_[q][0]);
    incoming[q] = 2 * links_[q].results_in;
    send_buffer_[q].clear();
    for (const std::uint32_t e : links_[q].results_out) {
      send_buffer_[q].push_back(static_cast<double>(outgoing[e].first - links_[q].import_begin));
      send_buffer_[q].push_back(static_cast<double>(outgoing[e].second));
    }
    if (links_[q].rank == rank_) send_buffer_[q].clear();
  }
  exchange_sized(incoming, kTagPlan);
  std::vector<IncomingShare> shares;
  for (std::size_t q = 0; q < links_.size(); ++q) {
    if (links_[q].rank == rank_) continue;
    for (std::size_t m = 0; m < links_[q].results_in; ++m) {
      const auto export_position = static_cast<std::size_t>(recv_buffer_[q][2 * m]);
      shares.push_back(
          {links_[q].export_index.at(export_position), static_cast<std::int64_t>(recv_buffer_[q][2 * m + 1])});
    }
  }
  return shares;
}

void HaloExchange::exchange_pair_results(const std::vector<Vec3>& out_force, const std::vector<Vec3>& out_arm,
                                         Vec3* in_force, Vec3* in_arm) {
  std::vector<std::size_t> incoming(links_.size());
  for (std::size_t q = 0; q < links_.size(); ++q) {
    auto& b = send_buffer_[q];
    b.clear();
    for (const std::uint32_t e : links_[q].results_out) {
      put(b, out_force[e]);
      put(b, out_arm[e]);
    }
    incoming[q] = 6 * links_[q].results_in;
  }
  exchange_sized(incoming, kTagResults);
  std::size_t m = 0;
  for (std::size_t q = 0; q < links_.size(); ++q) {
    if (links_[q].rank == rank_) continue;
    for (std::size_t k = 0; k < links_[q].results_in; ++k, ++m) {
      in_force[m] = get(recv_buffer_[q].data() + 6 * k);
      in_arm[m] = get(recv_buffer_[q].data() + 6 * k + 3);
    }
  }
}

std::size_t HaloExchange::forward_bytes() const {
  std::size_t n = 0;
  for (const auto& link : links_)
    if (link.rank != rank_) n += link.export_index.size() * kForwardDoubles * sizeof(double);
  return n;
}

std::size_t HaloExchange::forward_messages() const {
  return static_cast<std::size_t>(
      std::count_if(links_.begin(), links_.end(), [&](const Link& l) { return l.rank != rank_; }));
}

double HaloExchange::max_all(double value) {
  double out = value;
  MPI_Allreduce(&value, &out, 1, MPI_DOUBLE, MPI_MAX, comm_);
  return out;
}

void HaloExchange::max_all(std::span<double> values) {
  MPI_Allreduce(MPI_IN_PLACE, values.data(), static_cast<int>(values.size()), MPI_DOUBLE, MPI_MAX, comm_);
}

void HaloExchange::sum_all(std::span<double> values) {
  MPI_Allreduce(MPI_IN_PLACE, values.data(), static_cast<int>(values.size()), MPI_DOUBLE, MPI_SUM, comm_);
}

std::int64_t HaloExchange::sum_all(std::int64_t value) {
  std::int64_t out = value;
  MPI_Allreduce(&value, &out, 1, MPI_INT64_T, MPI_SUM, comm_);
  return out;
}

std::vector<core::ParticleState> gather_particles(MPI_Comm comm, const std::vector<core::ParticleState>& local) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  std::vector<double> send;
  send.reserve(local.size() * 11);
  for (const auto& p : local) {
    send.insert(send.end(), {static_cast<double>(p.id), p.diameter});
    put(send, p.position);
    put(send, p.velocity);
    put(send, p.omega);
  }
  const int count = static_cast<int>(send.size());
  std::vector<int> counts(static_cast<std::size_t>(size)), displ(static_cast<std::size_t>(size));
  MPI_Gather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, comm);
  int total = 0;
  for (std::size_t r = 0; r < counts.size(); ++r) {
    displ[r] = total;
    total += counts[r];
  }
  std::vector<double> all(rank == 0 ? static_cast<std::size_t>(total) : 0);
  MPI_Gatherv(send.data(), count, MPI_DOUBLE, all.data(), counts.data(), displ.data(), MPI_DOUBLE, 0, comm);
  std::vector<core::ParticleState> out;
  for (std::size_t k = 0; k + 11 <= all.size(); k += 11) {
    out.push_back(
        {static_cast<std::int64_t>(all[k]), all[k + 1], get(&all[k + 2]), get(&all[k + 5]), get(&all[k + 8])});
  }
  return out;
}

}  // namespace rheodem::comm
