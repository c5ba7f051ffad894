// The communication layer's halo plan (core::HaloPlan): ghosts from the decomposition's neighbour ranks.
//
// A halo plan is built at every neighbour-list rebuild and executed every step. It holds only local indices of
// sources, ranks and integer image offsets; the position shift H n and the Lees–Edwards velocity shift ny γ̇ Ly are
// applied by the importing rank from the current box when the plan is executed, so they never go stale as the tilt
// grows, and a ghost's position is its source's bits plus the same shift whatever the rank count.
//
// Vocabulary: a ghost is *exported* by the rank owning its source and *imported* by the rank that stores it. A
// rank exports an image n of an owned particle to every rank whose region, widened by the list cut-off, contains
// it — itself included for n ≠ 0 (periodic images), which is the whole halo on one rank. Self-exports are local
// copies; the rest are point-to-point messages to the ranks found that way (not a fixed six-face swap), so thin
// regions and any rank grid work. Who owns what comes from the DomainDecomposition, which alone re-partitions.
#pragma once

#include <mpi.h>

#include <cstddef>
#include <cstdint>
#include <vector>

#include "comm/DomainDecomposition.hpp"
#include "core/HaloPlan.hpp"

namespace rheodem::comm {

/// One neighbouring rank of a halo plan (or this rank, for periodic self-images).
struct HaloLink {
  int rank = 0;
  std::vector<std::uint32_t> export_index;  ///< local sources sent to it
  std::vector<core::Int3> export_image;
  std::size_t import_begin = 0, import_count = 0;  ///< its ghosts in our ghost range
};

/// One message each way per remote link (tag `tag`): send[q] out, recv[q] (resized to incoming[q] bytes) in.
/// Collective over the links.
void exchange_on_links(MPI_Comm comm, int rank, const std::vector<HaloLink>& links,
                       const std::vector<std::vector<std::byte>>& send, std::vector<std::vector<std::byte>>& recv,
                       const std::vector<std::size_t>& incoming, int tag);

class HaloExchange final : public core::HaloPlan {
 public:
  HaloExchange(MPI_Comm comm, const DomainDecomposition& decomposition);

  void build(core::ParticleStore& store, const core::Box& box, double margin) override;
  void forward(core::ParticleStore& store, const core::Box& box, core::FieldSet fields) override;
  void begin_forward(core::ParticleStore& store, const core::Box& box, core::FieldSet fields) override;
  void end_forward(core::ParticleStore& store, const core::Box& box) override;
  void progress() override;
  void reverse(core::ParticleStore& store) override;
  void begin_reverse(core::ParticleStore& store) override;
  void end_reverse(core::ParticleStore& store) override;

  std::size_t ghost_count() const override { return ghost_source_.size(); }
  std::int64_t ghost_source(std::size_t k) const override { return ghost_source_[k]; }

  /// Bytes (of the fields the last forward exchange carried) and messages sent per forward exchange (for the
  /// scaling benchmarks).
  std::size_t forward_bytes() const;
  std::size_t forward_messages() const;

  /// The links of the last build, with contiguous, ascending import ranges (what pair results are routed along).
  const std::vector<HaloLink>& links() const { return links_; }
  /// The link whose import range holds ghost `k`.
  std::size_t link_of_ghost(std::size_t k) const;
  MPI_Comm comm() const { return comm_; }
  int rank() const { return rank_; }

 private:
  using Exports = std::vector<std::vector<std::pair<std::uint32_t, core::Int3>>>;  // per rank: (source, image)

  /// The halo width in fractional units per axis; throws when the box is too small for it.
  static core::Vec3 halo_width(const core::Box& box, double margin);
  /// Every (owned source, image) within the widened region of each rank.
  Exports find_exports(const core::ParticleStore& store, const core::Box& box, const core::Vec3& w) const;
  /// The links (the decomposition's neighbour ranks with exports either way) and their import ranges; returns the
  /// ghost count.
  std::size_t make_links(const Exports& exports, const std::vector<int>& neighbours);
  /// Sends the halo-build fields and images, fills the ghost range and the ghost plan.
  void fill_ghosts(core::ParticleStore& store, const core::Box& box, std::size_t n_ghost);
  /// Adds each ghost's image shift (H n to x, the Lees–Edwards n_y γ̇ L_y to v) for ghost indices [begin, end),
  /// to whichever of x and v `fields` holds.
  void shift_ghosts(core::ParticleStore& store, const core::Box& box, core::FieldSet fields, std::size_t begin,
                    std::size_t end) const;
  /// The forward exchange of the periodic self-images of `link` (this rank's own): copies, shifted.
  void copy_self_images(core::ParticleStore& store, const core::Box& box, core::FieldSet fields,
                        const HaloLink& link) const;

  MPI_Comm comm_;
  const DomainDecomposition& decomposition_;
  int rank_ = 0;
  std::vector<HaloLink> links_;
  std::vector<std::int64_t> ghost_source_;  // local source index, or −1 when the source is on another rank
  std::vector<core::Int3> ghost_image_;
  std::vector<MPI_Request> pending_;   // a forward exchange in flight
  core::FieldSet forward_fields_ = 0;  // what the forward exchange in flight (or the last one) carries
  // message buffers, reused: per link, outgoing and incoming
  std::vector<std::vector<std::byte>> send_buffer_, recv_buffer_;
};

/// Gathers every rank's particles on rank 0 (others get an empty vector). Collective.
std::vector<core::ParticleState> gather_particles(MPI_Comm comm, const std::vector<core::ParticleState>& local);

}  // namespace rheodem::comm
