// The communication layer's implementation of core::Exchange: spatial decomposition, halo and migration.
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
// regions and any rank grid work.
#pragma once

#include <mpi.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "comm/Decomposition.hpp"
#include "comm/VariableExchange.hpp"
#include "core/Exchange.hpp"

namespace rheodem::comm {

struct DecompositionOptions {
  enum class Kind { Cartesian, Metis } kind = Kind::Cartesian;
  int rebalance_every = 50;          ///< METIS: rebuilds between load checks
  double rebalance_threshold = 1.1;  ///< METIS: re-partition when max/mean owned particles exceeds this
  double cell_width = 2.0;           ///< METIS: cells of the partitioned graph, in d (perpendicular width)
};

/// The load-balancing state a checkpoint keeps, so that a run continued on the same ranks partitions as the
/// uninterrupted one: the METIS cell table (empty while the Cartesian grid is in use) and the rebalance counters.
struct DecompositionState {
  std::array<int, 3> cells{0, 0, 0};
  std::vector<int> rank_of_cell;
  int rebuilds_since_check = 0;
  int repartitions = 0;
};

class HaloExchange final : public core::Exchange {
 public:
  /// Cartesian grid of ranks (MPI_Dims_create) by default; with Kind::Metis the cells of fractional space are
  /// partitioned by METIS at the first migration and again whenever the load check finds an imbalance.
  explicit HaloExchange(MPI_Comm comm, DecompositionOptions options = {});
  int repartitions() const { return repartitions_; }
  DecompositionState decomposition_state() const;
  /// \pre the state was taken on as many ranks as this exchange has.
  void restore_decomposition_state(const DecompositionState& state);

  int rank() const override { return rank_; }
  int size() const override { return size_; }
  const Decomposition& decomposition() const { return *decomposition_; }

  void migrate(core::ParticleStore& store, const core::Box& box, core::ContactHistoryMap& history,
               std::span<const std::int64_t> work = {}) override;
  bool owns(const core::Vec3& x, const core::Box& box) const override;
  void build_halo(core::ParticleStore& store, const core::Box& box, double margin) override;
  void forward(core::ParticleStore& store, const core::Box& box, core::FieldSet fields) override;
  void begin_forward(core::ParticleStore& store, const core::Box& box, core::FieldSet fields) override;
  void end_forward(core::ParticleStore& store, const core::Box& box) override;
  void progress() override;
  void reverse(core::ParticleStore& store) override;
  void begin_reverse(core::ParticleStore& store) override;
  void end_reverse(core::ParticleStore& store) override;

  double max_all(double value) override;
  void max_all(std::span<double> values) override;
  void sum_all(std::span<double> values) override;
  std::int64_t sum_all(std::int64_t value) override;

  std::size_t ghost_count() const override { return ghost_source_.size(); }
  std::int64_t ghost_source(std::size_t k) const override { return ghost_source_[k]; }

  std::vector<IncomingShare> plan_pair_results(
      const std::vector<std::pair<std::uint32_t, std::int64_t>>& outgoing) override;
  void exchange_pair_results(const std::vector<core::Vec3>& out_force, const std::vector<core::Vec3>& out_arm,
                             core::Vec3* in_force, core::Vec3* in_arm) override;

  /// Bytes (of the fields the last forward exchange carried) and messages sent per forward exchange (for the
  /// scaling benchmarks).
  std::size_t forward_bytes() const;
  std::size_t forward_messages() const;

 private:
  struct Link {  // one neighbouring rank (or this rank, for periodic self-images)
    int rank = 0;
    std::vector<std::uint32_t> export_index;  // local sources sent to it
    std::vector<core::Int3> export_image;
    std::size_t import_begin = 0, import_count = 0;  // its ghosts in our ghost range
    std::vector<std::uint32_t> results_out;          // outgoing pair results to it (indices into `outgoing`)
    std::size_t results_in = 0;                      // pair results it sends us each step
  };
  using Exports = std::vector<std::vector<std::pair<std::uint32_t, core::Int3>>>;  // per rank: (source, image)
  /// One message each way per remote link: send_buffer_[q] out, recv_buffer_[q] (resized to incoming[q] bytes) in.
  void exchange_sized(const std::vector<std::size_t>& incoming, int tag);

  // migrate, in stages
  /// METIS: the first partition, and every rebalance_every rebuilds a load check that may re-partition.
  void check_balance(const core::ParticleStore& store, const core::Box& box, std::span<const std::int64_t> work);
  /// Per rank, the block of the owned particles leaving for it and the history entries they carry (erased from
  /// `history`); `keep` gets the indices of those staying.
  std::vector<std::vector<std::byte>> pack_leaving(const core::ParticleStore& store, const core::Box& box,
                                                   core::ContactHistoryMap& history,
                                                   std::vector<std::size_t>& keep) const;
  void unpack_arrivals(core::ParticleStore& store, core::ContactHistoryMap& history, const Blocks& incoming) const;

  // build_halo, in stages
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
                        const Link& link) const;
  std::size_t link_of_ghost(std::size_t k) const;

  void repartition(const core::ParticleStore& store, const core::Box& box, std::span<const std::int64_t> work);

  MPI_Comm comm_;
  DecompositionOptions options_;
  int rebuilds_since_check_ = 0;
  int repartitions_ = 0;
  int rank_ = 0;
  int size_ = 1;
  std::unique_ptr<Decomposition> decomposition_;
  std::vector<Link> links_;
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
