#include "comm/HaloExchange.hpp"

#include "comm/CellDecomposition.hpp"
#include "comm/VariableExchange.hpp"
#include "core/FieldPack.hpp"

#include <algorithm>
#include <cstring>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <unordered_map>

namespace rheodem::comm {

using core::Int3;
using core::Vec3;

namespace {
constexpr int kTagForward = 101, kTagReverse = 102, kTagPlan = 103, kTagResults = 104, kTagCounts = 105;
// The blocks each transfer packs, generated from the field table (core/ParticleStore.hpp).
constexpr core::FieldSet kHaloBuildFields = core::fields_of(core::kHaloBuild);
constexpr core::FieldSet kReverseFields = core::fields_of(core::kReverse);
constexpr core::FieldSet kMigrateFields = core::fields_of(core::kMigrate);
constexpr core::FieldSet kPositionBit = core::field_bit("x"), kVelocityBit = core::field_bit("v");
static_assert((kHaloBuildFields & core::field_bit("image")) == 0, "a ghost's image is the plan's, not its source's");

template <class T>
void put(std::vector<std::byte>& b, const T& value) {
  const std::size_t at = b.size();
  b.resize(at + sizeof(T));
  std::memcpy(b.data() + at, &value, sizeof(T));
}
template <class T>
T get(const std::byte*& p) {
  T value;
  std::memcpy(static_cast<void*>(&value), p, sizeof(T));
  p += sizeof(T);
  return value;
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
  const core::CellGrid grid{cells};
  std::vector<std::int64_t> weight(grid.count(), 0);
  for (std::size_t i = 0; i < store.n_owned(); ++i)
    weight[grid.cell_of(box.to_fractional(store.x[i]))] += work.empty() ? 1 : work[i];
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
  check_balance(store, box, work);
  std::vector<std::size_t> keep;
  const auto outgoing = pack_leaving(store, box, history, keep);
  const Blocks incoming = exchange_blocks(comm_, outgoing);
  store.keep_owned(keep);
  unpack_arrivals(store, history, incoming);
}

void HaloExchange::check_balance(const core::ParticleStore& store, const core::Box& box,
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

std::vector<std::vector<std::byte>> HaloExchange::pack_leaving(const core::ParticleStore& store, const core::Box& box,
                                                               core::ContactHistoryMap& history,
                                                               std::vector<std::size_t>& keep) const {
  // Per destination rank: [n_particles, n_history (int64 each)], the particles' block of the migrated fields, then
  // the history entries (id_i, id_j, u^t) of the pairs whose smaller id they carry.
  const std::size_t n = store.n_owned();
  std::vector<std::vector<std::uint32_t>> leaving(static_cast<std::size_t>(size_));
  std::unordered_map<std::int64_t, int> new_owner;
  keep.clear();
  keep.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const int r = decomposition_->owner(box.to_fractional(store.x[i]));
    if (r == rank_) {
      keep.push_back(i);
    } else {
      leaving[static_cast<std::size_t>(r)].push_back(static_cast<std::uint32_t>(i));
      new_owner.emplace(store.id[i], r);
    }
  }
  std::vector<std::vector<std::byte>> entries(leaving.size());
  std::vector<std::int64_t> entry_count(leaving.size(), 0);
  if (!new_owner.empty()) {
    for (auto it = history.begin(); it != history.end();) {
      const auto found = new_owner.find(it->first.first);
      if (found == new_owner.end()) {
        ++it;
        continue;
      }
      const auto r = static_cast<std::size_t>(found->second);
      put(entries[r], it->first.first);
      put(entries[r], it->first.second);
      put(entries[r], it->second);
      ++entry_count[r];
      it = history.erase(it);
    }
  }
  std::vector<std::vector<std::byte>> blocks(leaving.size());
  for (std::size_t r = 0; r < leaving.size(); ++r) {
    auto& b = blocks[r];
    put(b, static_cast<std::int64_t>(leaving[r].size()));
    put(b, entry_count[r]);
    const std::size_t at = b.size();
    b.resize(at + leaving[r].size() * core::bytes_per_particle(kMigrateFields));
    core::pack_fields(
        store, kMigrateFields, leaving[r].size(), [&](std::size_t m) { return leaving[r][m]; }, b.data() + at);
    b.insert(b.end(), entries[r].begin(), entries[r].end());
  }
  return blocks;
}

void HaloExchange::unpack_arrivals(core::ParticleStore& store, core::ContactHistoryMap& history,
                                   const Blocks& incoming) const {
  for (std::size_t r = 0; r + 1 < incoming.begin.size(); ++r) {
    if (incoming.begin[r] == incoming.begin[r + 1]) continue;
    const std::byte* p = incoming.bytes.data() + incoming.begin[r];
    const auto n_particles = static_cast<std::size_t>(get<std::int64_t>(p));
    const auto n_entries = static_cast<std::size_t>(get<std::int64_t>(p));
    const std::size_t first = store.n_owned();
    store.append_owned(n_particles);
    p = core::unpack_fields(store, kMigrateFields, first, n_particles, p);
    for (std::size_t k = 0; k < n_entries; ++k) {
      const auto id_i = get<std::int64_t>(p);
      const auto id_j = get<std::int64_t>(p);
      history[core::pair_key(id_i, id_j)] = get<Vec3>(p);
    }
  }
}

void HaloExchange::build_halo(core::ParticleStore& store, const core::Box& box, double margin) {
  store.clear_ghosts();
  const Vec3 w = halo_width(box, margin);
  const std::size_t n_ghost = make_links(find_exports(store, box, w), decomposition_->neighbour_ranks(rank_, w));
  fill_ghosts(store, box, n_ghost);
}

Vec3 HaloExchange::halo_width(const core::Box& box, double margin) {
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
  return w;
}

HaloExchange::Exports HaloExchange::find_exports(const core::ParticleStore& store, const core::Box& box,
                                                 const Vec3& w) const {
  Exports exports(static_cast<std::size_t>(size_));
  for (std::size_t i = 0; i < store.n_owned(); ++i) {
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
  return exports;
}

std::size_t HaloExchange::make_links(const Exports& exports, const std::vector<int>& neighbours) {
  // Export counts go to the decomposition's neighbour ranks only (each side lists the other), one message each way.
  std::vector<std::uint64_t> send_counts(exports.size(), 0), recv_counts(exports.size(), 0);
  for (std::size_t r = 0; r < exports.size(); ++r) {
    send_counts[r] = exports[r].size();
    if (send_counts[r] > 0 && !std::binary_search(neighbours.begin(), neighbours.end(), static_cast<int>(r)))
      throw std::logic_error("halo: an export to rank " + std::to_string(r) + ", not a neighbour of rank " +
                             std::to_string(rank_) + " in the decomposition");
  }
  std::vector<MPI_Request> requests;
  requests.reserve(2 * neighbours.size());
  for (const int r : neighbours) {
    if (r == rank_) continue;
    requests.emplace_back();
    MPI_Irecv(&recv_counts[static_cast<std::size_t>(r)], 1, MPI_UINT64_T, r, kTagCounts, comm_, &requests.back());
  }
  for (const int r : neighbours) {
    if (r == rank_) continue;
    requests.emplace_back();
    MPI_Isend(&send_counts[static_cast<std::size_t>(r)], 1, MPI_UINT64_T, r, kTagCounts, comm_, &requests.back());
  }
  MPI_Waitall(static_cast<int>(requests.size()), requests.data(), MPI_STATUSES_IGNORE);
  recv_counts[static_cast<std::size_t>(rank_)] = send_counts[static_cast<std::size_t>(rank_)];
  links_.clear();
  std::size_t n_ghost = 0;
  for (const int rank : neighbours) {
    const auto r = static_cast<std::size_t>(rank);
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
  return n_ghost;
}

void HaloExchange::fill_ghosts(core::ParticleStore& store, const core::Box& box, std::size_t n_ghost) {
  // Remote links: the halo-build block of the exported sources, then their image offsets; periodic self-images
  // are copied within the store.
  constexpr std::size_t per_ghost = core::bytes_per_particle(kHaloBuildFields) + sizeof(Int3);
  send_buffer_.assign(links_.size(), {});
  recv_buffer_.assign(links_.size(), {});
  std::vector<std::size_t> incoming(links_.size());
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const Link& link = links_[q];
    incoming[q] = link.import_count * per_ghost;
    if (link.rank == rank_) continue;
    auto& b = send_buffer_[q];
    b.resize(link.export_index.size() * per_ghost);
    std::byte* end = core::pack_fields(
        store, kHaloBuildFields, link.export_index.size(), [&](std::size_t m) { return link.export_index[m]; },
        b.data());
    if (!link.export_image.empty()) std::memcpy(end, link.export_image.data(), link.export_image.size() * sizeof(Int3));
  }
  exchange_sized(incoming, kTagForward);

  const std::size_t n_owned = store.n_owned();
  store.resize_ghosts(n_ghost);
  ghost_source_.resize(n_ghost);
  ghost_image_.resize(n_ghost);
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const Link& link = links_[q];
    const std::size_t first = n_owned + link.import_begin;
    if (link.rank == rank_) {
      core::copy_fields(store, kHaloBuildFields, first, link.import_count,
                        [&](std::size_t m) { return link.export_index[m]; });
      std::copy(link.export_image.begin(), link.export_image.end(), ghost_image_.begin() + link.import_begin);
    } else {
      const std::byte* images =
          core::unpack_fields(store, kHaloBuildFields, first, link.import_count, recv_buffer_[q].data());
      if (link.import_count > 0)
        std::memcpy(ghost_image_.data() + link.import_begin, images, link.import_count * sizeof(Int3));
    }
    for (std::size_t k = 0; k < link.import_count; ++k)
      ghost_source_[link.import_begin + k] = link.rank == rank_ ? static_cast<std::int64_t>(link.export_index[k]) : -1;
  }
  std::copy(ghost_image_.begin(), ghost_image_.end(), store.image.begin() + static_cast<std::ptrdiff_t>(n_owned));
  shift_ghosts(store, box, kHaloBuildFields, 0, n_ghost);
}

void HaloExchange::shift_ghosts(core::ParticleStore& store, const core::Box& box, core::FieldSet fields,
                                std::size_t begin, std::size_t end) const {
  // A ghost is its source seen through its image n: x + H n, v + n_y γ̇ L_y e_x (docs/model.md §M7).
  const std::size_t n_owned = store.n_owned();
  if (fields & kPositionBit)
    for (std::size_t gk = begin; gk < end; ++gk)
      store.x[n_owned + gk] = store.x[n_owned + gk] + box.image_shift(ghost_image_[gk]);
  if (fields & kVelocityBit)
    for (std::size_t gk = begin; gk < end; ++gk)
      store.v[n_owned + gk] = store.v[n_owned + gk] + box.image_velocity_shift(ghost_image_[gk]);
}

void HaloExchange::copy_self_images(core::ParticleStore& store, const core::Box& box, core::FieldSet fields,
                                    const Link& link) const {
  // x and v copied with their image shifts in one pass each (the step's hottest copy on one rank), the rest as is.
  const std::size_t first = store.n_owned() + link.import_begin;
  core::copy_fields(store, fields & ~(kPositionBit | kVelocityBit), first, link.import_count,
                    [&](std::size_t m) { return link.export_index[m]; });
  const Int3* image = ghost_image_.data() + link.import_begin;
  if (fields & kPositionBit)
    for (std::size_t k = 0; k < link.import_count; ++k)
      store.x[first + k] = store.x[link.export_index[k]] + box.image_shift(image[k]);
  if (fields & kVelocityBit)
    for (std::size_t k = 0; k < link.import_count; ++k)
      store.v[first + k] = store.v[link.export_index[k]] + box.image_velocity_shift(image[k]);
}

void HaloExchange::forward(core::ParticleStore& store, const core::Box& box, core::FieldSet fields) {
  begin_forward(store, box, fields);
  end_forward(store, box);
}

void HaloExchange::begin_forward(core::ParticleStore& store, const core::Box& box, core::FieldSet fields) {
  forward_fields_ = fields;
  const std::size_t per_ghost = core::bytes_per_particle(fields);
  pending_.clear();
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const Link& link = links_[q];
    if (link.rank == rank_) {  // periodic self-images: direct copies, no buffers
      copy_self_images(store, box, fields, link);
      continue;
    }
    recv_buffer_[q].resize(link.import_count * per_ghost);
    pending_.emplace_back();
    MPI_Irecv(recv_buffer_[q].data(), static_cast<int>(recv_buffer_[q].size()), MPI_BYTE, link.rank, kTagForward, comm_,
              &pending_.back());
  }
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const Link& link = links_[q];
    if (link.rank == rank_) continue;
    auto& b = send_buffer_[q];
    b.resize(link.export_index.size() * per_ghost);
    core::pack_fields(
        store, fields, link.export_index.size(), [&](std::size_t m) { return link.export_index[m]; }, b.data());
    pending_.emplace_back();
    MPI_Isend(b.data(), static_cast<int>(b.size()), MPI_BYTE, link.rank, kTagForward, comm_, &pending_.back());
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
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const Link& link = links_[q];
    if (link.rank == rank_) continue;
    core::unpack_fields(store, forward_fields_, store.n_owned() + link.import_begin, link.import_count,
                        recv_buffer_[q].data());
    shift_ghosts(store, box, forward_fields_, link.import_begin, link.import_begin + link.import_count);
  }
}

void HaloExchange::reverse(core::ParticleStore& store) {
  begin_reverse(store);
  end_reverse(store);
}

void HaloExchange::begin_reverse(core::ParticleStore& store) {
  constexpr std::size_t per_ghost = core::bytes_per_particle(kReverseFields);
  pending_.clear();
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const Link& link = links_[q];
    if (link.rank == rank_) continue;
    recv_buffer_[q].resize(link.export_index.size() * per_ghost);
    pending_.emplace_back();
    MPI_Irecv(recv_buffer_[q].data(), static_cast<int>(recv_buffer_[q].size()), MPI_BYTE, link.rank, kTagReverse, comm_,
              &pending_.back());
  }
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const Link& link = links_[q];
    if (link.rank == rank_) continue;
    auto& b = send_buffer_[q];
    b.resize(link.import_count * per_ghost);
    const std::size_t first = store.n_owned() + link.import_begin;
    core::pack_fields(
        store, kReverseFields, link.import_count, [&](std::size_t m) { return first + m; }, b.data());
    pending_.emplace_back();
    MPI_Isend(b.data(), static_cast<int>(b.size()), MPI_BYTE, link.rank, kTagReverse, comm_, &pending_.back());
  }
}

void HaloExchange::end_reverse(core::ParticleStore& store) {
  // Periodic self-images first (no message): their sources are owned here.
  for (const Link& link : links_) {
    if (link.rank != rank_) continue;
    core::add_local_fields(store, kReverseFields, store.n_owned() + link.import_begin, link.import_count,
                           [&](std::size_t m) { return link.export_index[m]; });
  }
  MPI_Waitall(static_cast<int>(pending_.size()), pending_.data(), MPI_STATUSES_IGNORE);
  pending_.clear();
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const Link& link = links_[q];
    if (link.rank == rank_) continue;
    core::add_fields(
        store, kReverseFields, link.export_index.size(), [&](std::size_t m) { return link.export_index[m]; },
        recv_buffer_[q].data());
  }
}

void HaloExchange::exchange_sized(const std::vector<std::size_t>& incoming, int tag) {
  std::vector<MPI_Request> requests;
  requests.reserve(2 * links_.size());
  for (std::size_t q = 0; q < links_.size(); ++q) {
    if (links_[q].rank == rank_) continue;  // nothing of this kind goes to a rank's own images
    recv_buffer_[q].resize(incoming[q]);
    requests.emplace_back();
    MPI_Irecv(recv_buffer_[q].data(), static_cast<int>(incoming[q]), MPI_BYTE, links_[q].rank, tag, comm_,
              &requests.back());
  }
  for (std::size_t q = 0; q < links_.size(); ++q) {
    if (links_[q].rank == rank_) continue;
    requests.emplace_back();
    MPI_Isend(send_buffer_[q].data(), static_cast<int>(send_buffer_[q].size()), MPI_BYTE, links_[q].rank, tag, comm_,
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
  // First the counts (one integer per link), then the records (position in the export list, partner id).
  for (std::size_t q = 0; q < links_.size(); ++q) {
    send_buffer_[q].clear();
    put(send_buffer_[q], static_cast<std::uint64_t>(links_[q].results_out.size()));
  }
  exchange_sized(std::vector<std::size_t>(links_.size(), sizeof(std::uint64_t)), kTagPlan);
  constexpr std::size_t kRecord = sizeof(std::uint64_t) + sizeof(std::int64_t);
  std::vector<std::size_t> incoming(links_.size());
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const std::byte* count = recv_buffer_[q].data();
    links_[q].results_in = links_[q].rank == rank_ ? 0 : static_cast<std::size_t>(get<std::uint64_t>(count));
    incoming[q] = kRecord * links_[q].results_in;
    send_buffer_[q].clear();
    if (links_[q].rank == rank_) continue;
    for (const std::uint32_t e : links_[q].results_out) {
      put(send_buffer_[q], static_cast<std::uint64_t>(outgoing[e].first - links_[q].import_begin));
      put(send_buffer_[q], outgoing[e].second);
    }
  }
  exchange_sized(incoming, kTagPlan);
  std::vector<IncomingShare> shares;
  for (std::size_t q = 0; q < links_.size(); ++q) {
    if (links_[q].rank == rank_) continue;
    const std::byte* p = recv_buffer_[q].data();
    for (std::size_t m = 0; m < links_[q].results_in; ++m) {
      const auto export_position = static_cast<std::size_t>(get<std::uint64_t>(p));
      const auto partner_id = get<std::int64_t>(p);
      shares.push_back({links_[q].export_index.at(export_position), partner_id});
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
    incoming[q] = 2 * sizeof(Vec3) * links_[q].results_in;
  }
  exchange_sized(incoming, kTagResults);
  std::size_t m = 0;
  for (std::size_t q = 0; q < links_.size(); ++q) {
    if (links_[q].rank == rank_) continue;
    const std::byte* p = recv_buffer_[q].data();
    for (std::size_t k = 0; k < links_[q].results_in; ++k, ++m) {
      in_force[m] = get<Vec3>(p);
      in_arm[m] = get<Vec3>(p);
    }
  }
}

std::size_t HaloExchange::forward_bytes() const {
  std::size_t n = 0;
  for (const auto& link : links_)
    if (link.rank != rank_) n += link.export_index.size() * core::bytes_per_particle(forward_fields_);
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
  // ParticleState records as their own bytes (the id an integer), gathered in rank order.
  static_assert(std::is_trivially_copyable_v<core::ParticleState>);
  std::vector<std::byte> mine(local.size() * sizeof(core::ParticleState));
  if (!local.empty()) std::memcpy(mine.data(), local.data(), mine.size());
  const Blocks all = gather_blocks(comm, mine, 0);
  std::vector<core::ParticleState> out(all.bytes.size() / sizeof(core::ParticleState));
  if (!out.empty()) std::memcpy(static_cast<void*>(out.data()), all.bytes.data(), all.bytes.size());
  return out;
}

}  // namespace rheodem::comm
