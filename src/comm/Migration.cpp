#include "comm/Migration.hpp"

#include <stdexcept>
#include <unordered_map>

#include "core/FieldPack.hpp"

namespace rheodem::comm {

namespace {
constexpr core::FieldSet kMigrateFields = core::fields_of(core::kMigrate);
}  // namespace

Migration::Migration(MPI_Comm comm, DomainDecomposition& decomposition) : comm_(comm), decomposition_(decomposition) {}

void Migration::migrate(core::ParticleStore& store, const core::Box& box, core::ContactHistoryMap& history,
                        std::span<const std::int64_t> work) {
  const std::size_t n = store.n_owned();
  if (!work.empty() && work.size() != n) throw std::invalid_argument("migrate: one work value per owned particle");
  for (std::size_t i = 0; i < n; ++i) store.image[i] = store.image[i] + box.wrap(store.x[i], store.v[i]);
  if (decomposition_.size() == 1) return;
  decomposition_.rebalance(store, box, work);
  std::vector<std::size_t> keep;
  const auto outgoing = pack_leaving(store, box, history, keep);
  const Blocks incoming = exchange_blocks(comm_, outgoing);
  store.keep_owned(keep);
  unpack_arrivals(store, history, incoming);
}

std::vector<std::vector<std::byte>> Migration::pack_leaving(const core::ParticleStore& store, const core::Box& box,
                                                            core::ContactHistoryMap& history,
                                                            std::vector<std::size_t>& keep) const {
  // Per destination rank: [n_particles, n_history (int64 each)], the particles' block of the migrated fields, then
  // the history entries (id_i, id_j, u^t) of the pairs whose smaller id they carry.
  const std::size_t n = store.n_owned();
  std::vector<std::vector<std::uint32_t>> leaving(static_cast<std::size_t>(decomposition_.size()));
  std::unordered_map<std::int64_t, int> new_owner;
  keep.clear();
  keep.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const int r = decomposition_.current().owner(box.to_fractional(store.x[i]));
    if (r == decomposition_.rank()) {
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
      append_bytes(entries[r], it->first.first);
      append_bytes(entries[r], it->first.second);
      append_bytes(entries[r], it->second);
      ++entry_count[r];
      it = history.erase(it);
    }
  }
  std::vector<std::vector<std::byte>> blocks(leaving.size());
  for (std::size_t r = 0; r < leaving.size(); ++r) {
    auto& b = blocks[r];
    append_bytes(b, static_cast<std::int64_t>(leaving[r].size()));
    append_bytes(b, entry_count[r]);
    const std::size_t at = b.size();
    b.resize(at + leaving[r].size() * core::bytes_per_particle(kMigrateFields));
    core::pack_fields(
        store, kMigrateFields, leaving[r].size(), [&](std::size_t m) { return leaving[r][m]; }, b.data() + at);
    b.insert(b.end(), entries[r].begin(), entries[r].end());
  }
  return blocks;
}

void Migration::unpack_arrivals(core::ParticleStore& store, core::ContactHistoryMap& history,
                                const Blocks& incoming) const {
  for (std::size_t r = 0; r + 1 < incoming.begin.size(); ++r) {
    if (incoming.begin[r] == incoming.begin[r + 1]) continue;
    const std::byte* p = incoming.bytes.data() + incoming.begin[r];
    const auto n_particles = static_cast<std::size_t>(read_bytes<std::int64_t>(p));
    const auto n_entries = static_cast<std::size_t>(read_bytes<std::int64_t>(p));
    const std::size_t first = store.n_owned();
    store.append_owned(n_particles);
    p = core::unpack_fields(store, kMigrateFields, first, n_particles, p);
    for (std::size_t k = 0; k < n_entries; ++k) {
      const auto id_i = read_bytes<std::int64_t>(p);
      const auto id_j = read_bytes<std::int64_t>(p);
      history[core::pair_key(id_i, id_j)] = read_bytes<core::Vec3>(p);
    }
  }
}

}  // namespace rheodem::comm
