#include "comm/HaloExchange.hpp"

#include <algorithm>
#include <cstring>
#include <sstream>
#include <stdexcept>

#include "comm/VariableExchange.hpp"
#include "core/FieldPack.hpp"

namespace rheodem::comm {

using core::Int3;
using core::Vec3;

namespace {
constexpr int kTagForward = 101, kTagReverse = 102, kTagCounts = 105;  // 103, 104: comm/PairResultExchange.cpp
// The blocks each transfer packs, generated from the field table (core/ParticleStore.hpp).
constexpr core::FieldSet kHaloBuildFields = core::fields_of(core::kHaloBuild);
constexpr core::FieldSet kReverseFields = core::fields_of(core::kReverse);
constexpr core::FieldSet kPositionBit = core::field_bit("x"), kVelocityBit = core::field_bit("v");
static_assert((kHaloBuildFields & core::field_bit("image")) == 0, "a ghost's image is the plan's, not its source's");

// Posts the receive into recv[q], resized to bytes(q), from every link to another rank (a rank's own images need no
// message); appends the requests.
template <class Bytes>
void post_receives(MPI_Comm comm, int rank, const std::vector<HaloLink>& links,
                   std::vector<std::vector<std::byte>>& recv, Bytes bytes, int tag,
                   std::vector<MPI_Request>& requests) {
  for (std::size_t q = 0; q < links.size(); ++q) {
    if (links[q].rank == rank) continue;
    recv[q].resize(bytes(q));
    requests.emplace_back();
    MPI_Irecv(recv[q].data(), static_cast<int>(recv[q].size()), MPI_BYTE, links[q].rank, tag, comm, &requests.back());
  }
}

// Posts the send of `buffer` to the link's rank; appends the request.
void post_send(MPI_Comm comm, const HaloLink& link, const std::vector<std::byte>& buffer, int tag,
               std::vector<MPI_Request>& requests) {
  requests.emplace_back();
  MPI_Isend(buffer.data(), static_cast<int>(buffer.size()), MPI_BYTE, link.rank, tag, comm, &requests.back());
}
}  // namespace

HaloExchange::HaloExchange(MPI_Comm comm, const DomainDecomposition& decomposition)
    : comm_(comm), decomposition_(decomposition), rank_(decomposition.rank()) {}

void HaloExchange::build(core::ParticleStore& store, const core::Box& box, double margin) {
  store.clear_ghosts();
  const Vec3 w = halo_width(box, margin);
  const std::size_t n_ghost =
      make_links(find_exports(store, box, w), decomposition_.current().neighbour_ranks(rank_, w));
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
  Exports exports(static_cast<std::size_t>(decomposition_.size()));
  const Decomposition& decomposition = decomposition_.current();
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
          decomposition.for_each_rank_near(image, w, [&](int r) {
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
    HaloLink link;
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
    const HaloLink& link = links_[q];
    incoming[q] = link.import_count * per_ghost;
    if (link.rank == rank_) continue;
    auto& b = send_buffer_[q];
    b.resize(link.export_index.size() * per_ghost);
    std::byte* end = core::pack_fields(
        store, kHaloBuildFields, link.export_index.size(), [&](std::size_t m) { return link.export_index[m]; },
        b.data());
    if (!link.export_image.empty()) std::memcpy(end, link.export_image.data(), link.export_image.size() * sizeof(Int3));
  }
  exchange_on_links(comm_, rank_, links_, send_buffer_, recv_buffer_, incoming, kTagForward);

  const std::size_t n_owned = store.n_owned();
  store.resize_ghosts(n_ghost);
  ghost_source_.resize(n_ghost);
  ghost_image_.resize(n_ghost);
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const HaloLink& link = links_[q];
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
                                    const HaloLink& link) const {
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
  post_receives(
      comm_, rank_, links_, recv_buffer_, [&](std::size_t q) { return links_[q].import_count * per_ghost; },
      kTagForward, pending_);
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const HaloLink& link = links_[q];
    if (link.rank == rank_) {  // periodic self-images: direct copies, no buffers
      copy_self_images(store, box, fields, link);
      continue;
    }
    auto& b = send_buffer_[q];
    b.resize(link.export_index.size() * per_ghost);
    core::pack_fields(
        store, fields, link.export_index.size(), [&](std::size_t m) { return link.export_index[m]; }, b.data());
    post_send(comm_, link, b, kTagForward, pending_);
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
    const HaloLink& link = links_[q];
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
  post_receives(
      comm_, rank_, links_, recv_buffer_, [&](std::size_t q) { return links_[q].export_index.size() * per_ghost; },
      kTagReverse, pending_);
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const HaloLink& link = links_[q];
    if (link.rank == rank_) continue;
    auto& b = send_buffer_[q];
    b.resize(link.import_count * per_ghost);
    const std::size_t first = store.n_owned() + link.import_begin;
    core::pack_fields(
        store, kReverseFields, link.import_count, [&](std::size_t m) { return first + m; }, b.data());
    post_send(comm_, link, b, kTagReverse, pending_);
  }
}

void HaloExchange::end_reverse(core::ParticleStore& store) {
  // Periodic self-images first (no message): their sources are owned here.
  for (const HaloLink& link : links_) {
    if (link.rank != rank_) continue;
    core::add_local_fields(store, kReverseFields, store.n_owned() + link.import_begin, link.import_count,
                           [&](std::size_t m) { return link.export_index[m]; });
  }
  MPI_Waitall(static_cast<int>(pending_.size()), pending_.data(), MPI_STATUSES_IGNORE);
  pending_.clear();
  for (std::size_t q = 0; q < links_.size(); ++q) {
    const HaloLink& link = links_[q];
    if (link.rank == rank_) continue;
    core::add_fields(
        store, kReverseFields, link.export_index.size(), [&](std::size_t m) { return link.export_index[m]; },
        recv_buffer_[q].data());
  }
}

void exchange_on_links(MPI_Comm comm, int rank, const std::vector<HaloLink>& links,
                       const std::vector<std::vector<std::byte>>& send, std::vector<std::vector<std::byte>>& recv,
                       const std::vector<std::size_t>& incoming, int tag) {
  std::vector<MPI_Request> requests;
  requests.reserve(2 * links.size());
  post_receives(
      comm, rank, links, recv, [&](std::size_t q) { return incoming[q]; }, tag, requests);
  for (std::size_t q = 0; q < links.size(); ++q)
    if (links[q].rank != rank) post_send(comm, links[q], send[q], tag, requests);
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

std::size_t HaloExchange::forward_bytes() const {
  std::size_t n = 0;
  for (const auto& link : links_)
    if (link.rank != rank_) n += link.export_index.size() * core::bytes_per_particle(forward_fields_);
  return n;
}

std::size_t HaloExchange::forward_messages() const {
  return static_cast<std::size_t>(
      std::count_if(links_.begin(), links_.end(), [&](const HaloLink& l) { return l.rank != rank_; }));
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
