// Explicit instantiation unit of the pair kernel: the 64 variants are compiled here once.
#include "core/PairForces.hpp"

#include <algorithm>
#include <array>
#include <stdexcept>

#include "core/PairLaws.hpp"

namespace rheodem::core {

namespace {
// Rows between progress calls: ~256 rows × ~7 pairs × ~25 ns ≈ 45 µs between polls.
constexpr std::size_t kProgressMask = 255;

template <bool Lubrication, bool TangentialLubrication, bool Friction, bool Tally, bool Deterministic, bool Split>
void pair_kernel(ParticleStore& store, const NeighborList& list, std::vector<Vec3>& history,
                 const SimulationParams& params, PairTally* tally, PairForceStats& stats, PairResults* results,
                 const PairSweep& sweep, HistoryUpdate history_update) {
  const std::size_t n_owned = store.n_owned();
  const Vec3* __restrict x = store.x.data();
  const Vec3* __restrict v = store.v.data();
  const Vec3* __restrict w = store.omega.data();
  const double* __restrict radius = store.radius.data();
  Vec3* __restrict f = store.force.data();
  Vec3* __restrict t = store.torque.data();
  const std::uint32_t* __restrict nbr = list.neighbors().data();
  Vec3* __restrict ut = history.data();
  Vec3* __restrict pair_force = Deterministic ? results->force.data() : nullptr;
  Vec3* __restrict pair_arm = Deterministic ? results->arm.data() : nullptr;
  const ContactParams contact = params.contact;
  const LubricationParams fluid = params.lubrication;
  // The time over which the tangential history advances: the step, or none for HistoryUpdate::Hold.
  const double history_dt = history_update == HistoryUpdate::Advance ? params.dt : 0.0;
  // The outer cut-off, relative to r_i + r_j, cannot exceed 1 + h_out/2 since d_ij ≤ (r_i + r_j)/2; pairs beyond it
  // are rejected before the division that d_ij costs.
  const double reach = Lubrication ? 1.0 + 0.5 * fluid.h_outer : 1.0;

  double max_overlap = 0.0;
  std::uint32_t worst_i = 0, worst_j = 0;
  PairTally local;

  // Rows to visit: every owned particle, or (boundary pass) only those with ghost partners.
  // (Split is the interior/boundary form; the whole-list form keeps the plain loop.)
  const PairRange range = sweep.range;
  const bool boundary = Split && range == PairRange::Boundary;
  const std::size_t row_end = boundary ? list.boundary_rows().size() : std::min(sweep.row_end, n_owned);
  const std::size_t row_begin = boundary ? 0 : std::min(sweep.row_begin, row_end);
  for (std::size_t row = row_begin; row < row_end; ++row) {
    const std::size_t i = boundary ? list.boundary_rows()[row] : row;
    if constexpr (Split) {
      if (sweep.progress && (row & kProgressMask) == 0) sweep.progress(sweep.progress_context);
    }
    const Vec3 xi = x[i];
    const double ri = radius[i];
    Vec3 fi{}, ti{};
    const std::uint32_t k_begin = Split && range == PairRange::Boundary ? list.ghost_begin(i) : list.begin(i);
    const std::uint32_t k_end = Split && range == PairRange::Interior ? list.ghost_begin(i) : list.end(i);
    for (std::uint32_t k = k_begin; k < k_end; ++k) {
      const std::uint32_t j = nbr[k];
      const Vec3 r_ij = xi - x[j];
      const double dist2 = norm2(r_ij);
      const double rj = radius[j];
      const double sum_r = ri + rj;
      if (dist2 >= reach * reach * sum_r * sum_r) {
        if constexpr (Friction) ut[k] = Vec3{};
        if constexpr (Deterministic) pair_force[k] = pair_arm[k] = Vec3{};
        continue;
      }
      const double dist = std::sqrt(dist2);
      const double h = dist - sum_r;
      const double d_ij = 2.0 * ri * rj / sum_r;
      if (Lubrication ? h >= fluid.h_outer * d_ij : h >= 0.0) {
        if constexpr (Friction) ut[k] = Vec3{};
        if constexpr (Deterministic) pair_force[k] = pair_arm[k] = Vec3{};
        continue;
      }
      const PairGeometry g{(1.0 / dist) * r_ij, h, ri, rj, d_ij};
      const Vec3 v_ij = v[i] - v[j];
      const bool need_surface = Friction || (TangentialLubrication && fluid.surface_velocity);
      const Vec3 v_surface = need_surface ? surface_velocity(g, v_ij, w[i], w[j]) : v_ij;

      Vec3 f_contact{}, ft_total{};
      if (h < 0.0) {
        const ContactForce c = contact_force<Friction>(g, v_surface, contact, history_dt, ut[k]);
        f_contact = c.normal + c.tangential;
        if constexpr (Friction) ft_total = c.tangential;
        const double overlap = -h / d_ij;
        if (overlap > max_overlap) {
          max_overlap = overlap;
          worst_i = static_cast<std::uint32_t>(i);
          worst_j = j;
        }
        if constexpr (Tally) {
          ++local.contacts;
          local.energy.elastic_normal += 0.5 * contact.kn * h * h;
          if constexpr (Friction) {
            local.energy.elastic_tangential += 0.5 * contact.kt * norm2(ut[k]);
            if (history_dt > 0.0) local.energy.sliding += norm(c.tangential) * c.slip / history_dt;
          }
        }
      } else {
        if constexpr (Friction) ut[k] = Vec3{};
        if constexpr (Tally) ++local.lubricated;
      }
      Vec3 f_fluid{};
      if constexpr (Lubrication) {
        const LubricationForce l = lubrication_force<TangentialLubrication>(g, v_ij, v_surface, fluid);
        f_fluid = l.normal + l.tangential;
        if constexpr (TangentialLubrication) {
          if (lubrication_torques(fluid)) ft_total += l.tangential;
        }
        if constexpr (Tally) {
          local.energy.lubrication_normal -= dot(l.normal, v_ij);
          if constexpr (TangentialLubrication)
            local.energy.lubrication_tangential -= dot(l.tangential, lubrication_torques(fluid) ? v_surface : v_ij);
        }
      }
      const Vec3 f_pair = f_contact + f_fluid;
      const Vec3 arm = (Friction || TangentialLubrication) ? cross(-g.n, ft_total) : Vec3{};  // τ = r (−n) × F^t
      if constexpr (Deterministic) {
        pair_force[k] = f_pair;
        pair_arm[k] = arm;
      } else {
        fi += f_pair;
        f[j] -= f_pair;
        if constexpr (Friction || TangentialLubrication) {
          ti += ri * arm;
          t[j] += rj * arm;
        }
      }
      if constexpr (Tally) {
        local.contact.add_outer(r_ij, f_contact);
        if constexpr (Lubrication) local.fluid.add_outer(r_ij, f_fluid);
        if (tally->records) {
          tally->records->push_back(
              {store.id[i], store.id[j], g.n, h, f_contact, f_fluid, v_ij, Friction ? ut[k] : Vec3{}});
        }
      }
    }
    if constexpr (!Deterministic) {
      f[i] += fi;
      t[i] += ti;
    }
  }
  stats = {max_overlap, worst_i, worst_j};
  if constexpr (Tally) {
    tally->contact += local.contact;
    tally->fluid += local.fluid;
    tally->contacts += local.contacts;
    tally->lubricated += local.lubricated;
    tally->energy += local.energy;
  }
}

using KernelFn = void (*)(ParticleStore&, const NeighborList&, std::vector<Vec3>&, const SimulationParams&, PairTally*,
                          PairForceStats&, PairResults*, const PairSweep&, HistoryUpdate);

template <std::size_t Index>
constexpr KernelFn kernel_at() {
  return &pair_kernel<(Index & 8) != 0, (Index & 4) != 0, (Index & 2) != 0, (Index & 1) != 0, (Index & 16) != 0,
                      (Index & 32) != 0>;
}

template <std::size_t... I>
constexpr std::array<KernelFn, sizeof...(I)> make_table(std::index_sequence<I...>) {
  return {kernel_at<I>()...};
}

constexpr auto kKernels = make_table(std::make_index_sequence<64>{});

}  // namespace

void compute_pair_forces(const KernelVariant& variant, ParticleStore& store, const NeighborList& list,
                         std::vector<Vec3>& history, const SimulationParams& params, PairTally* tally,
                         PairForceStats& stats, PairResults* results, const PairSweep& sweep,
                         HistoryUpdate history_update) {
  // Tangential lubrication only exists with lubrication; the table index collapses the impossible combination.
  const std::size_t index = (variant.lubrication ? 8u : 0u) |
                            (variant.lubrication && variant.tangential_lubrication ? 4u : 0u) |
                            (variant.friction ? 2u : 0u) | (variant.tally ? 1u : 0u) |
                            (variant.deterministic ? 16u : 0u) | (sweep.range != PairRange::All ? 32u : 0u);
  history.resize(list.size());
  if (variant.deterministic) {
    if (!results) throw std::invalid_argument("the deterministic pair kernel needs a PairResults buffer");
    if (results->force.size() < list.size()) results->force.resize(list.size());
    if (results->arm.size() < list.size()) results->arm.resize(list.size());
  }
  kKernels[index](store, list, history, params, tally, stats, results, sweep, history_update);
}

}  // namespace rheodem::core
