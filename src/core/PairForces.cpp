// Explicit instantiation unit of the pair kernel: the 64 variants are compiled here once.
#include "core/PairForces.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>

#include "core/PairLaws.hpp"

#if defined(RHEODEM_HAVE_LIBMVEC) && (defined(__AVX512F__) || defined(__AVX2__))
#include <immintrin.h>
// glibc's vector logarithms (libmvec, the x86_64 vector function ABI names): 8 lanes (AVX-512), 4 lanes (AVX2).
extern "C" __m512d _ZGVeN8v_log(__m512d);
extern "C" __m256d _ZGVdN4v_log(__m256d);
#endif

namespace rheodem::core {

namespace {
// Rows between progress calls: ~256 rows × ~7 pairs × ~25 ns ≈ 45 µs between polls.
constexpr std::size_t kProgressMask = 255;
// Candidate pairs per batch: enough for the vectorised geometry loop, small enough to stay in L1 (~7 KiB).
constexpr std::size_t kBatch = 64;

/// The compile-time choice of terms (see PairForces.hpp), as one type for the stages.
template <bool Lubrication_, bool TangentialLubrication_, bool Friction_, bool Tally_, bool Deterministic_, bool Split_>
struct Terms {
  static constexpr bool lubrication = Lubrication_;
  static constexpr bool tangential_lubrication = TangentialLubrication_;
  static constexpr bool friction = Friction_;
  static constexpr bool tally = Tally_;
  static constexpr bool deterministic = Deterministic_;
  static constexpr bool split = Split_;
  static constexpr bool torques = Friction_ || TangentialLubrication_;
};

/// What every stage reads or writes: the particle fields, the list, the laws' parameters.
struct KernelState {
  const Vec3* __restrict x;
  const Vec3* __restrict v;
  const Vec3* __restrict w;
  const double* __restrict radius;
  Vec3* __restrict f;
  Vec3* __restrict t;
  const std::uint32_t* __restrict nbr;
  Vec3* __restrict ut;
  Vec3* __restrict pair_force;
  Vec3* __restrict pair_arm;
  const ParticleStore* store;
  PairTally* tally;
  ContactParams contact;
  LubricationParams fluid;
  double history_dt;  ///< the time over which the tangential history advances: dt, or 0 for HistoryUpdate::Hold
  double reach2;      ///< (outer cut-off / (r_i + r_j))², the cheap first rejection
};

/// Candidate pairs (inside the cheap first cut-off) of one batch, as structure of arrays: gathered by
/// select_candidates, completed by pair_geometry in one vectorised loop, consumed in list order by the law stage.
struct PairBatch {
  std::size_t count = 0;
  alignas(64) double rx[kBatch], ry[kBatch], rz[kBatch], dist2[kBatch], ri[kBatch], rj[kBatch];
  alignas(64) double inv_dist[kBatch], h[kBatch], d_ij[kBatch];
  alignas(64) double normal_coeff[kBatch], tangential_coeff[kBatch], log_arg[kBatch];
  // v_i − v_j and r_i ω_i + r_j ω_j (gathered), then the surface velocity and the lubrication forces.
  alignas(64) double vx[kBatch], vy[kBatch], vz[kBatch], wx[kBatch], wy[kBatch], wz[kBatch];
  alignas(64) double sx[kBatch], sy[kBatch], sz[kBatch];
  alignas(64) double lnx[kBatch], lny[kBatch], lnz[kBatch], ltx[kBatch], lty[kBatch], ltz[kBatch];
  std::uint32_t i[kBatch], j[kBatch], k[kBatch];
  Vec3 v_ij(std::size_t c) const { return {vx[c], vy[c], vz[c]}; }
  Vec3 v_surface(std::size_t c) const { return {sx[c], sy[c], sz[c]}; }
};

/// The running sums of the row being evaluated and of the whole sweep.
struct KernelSums {
  std::uint32_t row = static_cast<std::uint32_t>(-1);  ///< particle whose fi, ti accumulate
  Vec3 fi{}, ti{};
  double max_overlap = 0.0;
  std::uint32_t worst_i = 0, worst_j = 0;
  PairTally local;
};

/// Clears what the list keeps for an entry that does not interact: the history, the deterministic results.
template <class T>
inline void clear_entry(const KernelState& s, std::uint32_t k) {
  if constexpr (T::friction) s.ut[k] = Vec3{};
  if constexpr (T::deterministic) s.pair_force[k] = s.pair_arm[k] = Vec3{};
}

/// x[c] = ln x[c] for c < count (x holds kBatch values, 64-byte aligned). Native builds with glibc's vector maths
/// (libmvec, at most 4 ulp) take 8 (AVX-512) or 4 (AVX2) lanes at a time, padding the tail with 1; every lane computes
/// the same function of its own argument, so a pair's logarithm does not depend on where it falls in a batch and the
/// results stay the same bits on any number of ranks. Otherwise the scalar std::log, as the default build has it.
inline void log_in_place(double* __restrict x, std::size_t count) {
#if defined(RHEODEM_HAVE_LIBMVEC) && (defined(__AVX512F__) || defined(__AVX2__))
#if defined(__AVX512F__)
  constexpr std::size_t kLanes = 8;
#else
  constexpr std::size_t kLanes = 4;
#endif
  const std::size_t padded = (count + kLanes - 1) / kLanes * kLanes;
  for (std::size_t c = count; c < padded; ++c) x[c] = 1.0;
  for (std::size_t c = 0; c < padded; c += kLanes) {
#if defined(__AVX512F__)
    _mm512_store_pd(x + c, _ZGVeN8v_log(_mm512_load_pd(x + c)));
#else
    _mm256_store_pd(x + c, _ZGVdN4v_log(_mm256_load_pd(x + c)));
#endif
  }
#else
  for (std::size_t c = 0; c < count; ++c) x[c] = std::log(x[c]);
#endif
}

/// Stage 2: distance, gap, d_ij, 1/|r| and the lubrication coefficients of every candidate of the batch — the
/// square root and the divisions — in one loop the compiler vectorises (no branches, no calls).
template <class T>
void pair_geometry(PairBatch& b, const LubricationParams& fluid) {
  const std::size_t count = b.count;
#pragma omp simd
  for (std::size_t c = 0; c < count; ++c) {
    const double dist = std::sqrt(b.dist2[c]);
    const double ri = b.ri[c], rj = b.rj[c];
    const double sum_r = ri + rj;
    const double d_ij = 2.0 * ri * rj / sum_r;
    const double h = dist - sum_r;
    b.inv_dist[c] = 1.0 / dist;
    b.h[c] = h;
    b.d_ij[c] = d_ij;
    if constexpr (T::lubrication) {
      const double hc = lubrication_gap(h, d_ij, fluid);
      b.normal_coeff[c] = normal_lubrication_coefficient(d_ij, hc, fluid);
      if constexpr (T::tangential_lubrication) {
        b.tangential_coeff[c] = tangential_lubrication_prefactor(ri, rj, d_ij, fluid);
        b.log_arg[c] = d_ij / hc;
      }
    }
  }
  if constexpr (T::tangential_lubrication) {
    log_in_place(b.log_arg, count);
    for (std::size_t c = 0; c < count; ++c) b.tangential_coeff[c] *= b.log_arg[c];
  }
}

/// Stage 2b: the surface velocity v_ij − (r_i ω_i + r_j ω_j) × n and both lubrication forces (Eq. 1) of every
/// candidate, vectorised: the same expressions, component by component, as surface_velocity and
/// lubrication_force_from (PairLaws.hpp), so the bits are those of the per-pair form.
template <class T>
void pair_kinematics(PairBatch& b, const LubricationParams& fluid) {
  const std::size_t count = b.count;
  const bool need_surface = T::friction || (T::tangential_lubrication && fluid.surface_velocity);
  const bool surface_lubrication = fluid.surface_velocity;
#pragma omp simd
  for (std::size_t c = 0; c < count; ++c) {
    const double inv = b.inv_dist[c];
    const double nx = inv * b.rx[c], ny = inv * b.ry[c], nz = inv * b.rz[c];
    const double vx = b.vx[c], vy = b.vy[c], vz = b.vz[c];
    double sx = vx, sy = vy, sz = vz;
    if (need_surface) {
      const double wx = b.wx[c], wy = b.wy[c], wz = b.wz[c];
      sx = vx - (wy * nz - wz * ny);
      sy = vy - (wz * nx - wx * nz);
      sz = vz - (wx * ny - wy * nx);
    }
    b.sx[c] = sx;
    b.sy[c] = sy;
    b.sz[c] = sz;
    if constexpr (T::lubrication) {
      const double an = -b.normal_coeff[c] * (vx * nx + vy * ny + vz * nz);
      b.lnx[c] = an * nx;
      b.lny[c] = an * ny;
      b.lnz[c] = an * nz;
      if constexpr (T::tangential_lubrication) {
        const double tx = surface_lubrication ? sx : vx, ty = surface_lubrication ? sy : vy,
                     tz = surface_lubrication ? sz : vz;
        const double tn = tx * nx + ty * ny + tz * nz;
        const double at = -b.tangential_coeff[c];
        b.ltx[c] = at * (tx - tn * nx);
        b.lty[c] = at * (ty - tn * ny);
        b.ltz[c] = at * (tz - tn * nz);
      }
    }
  }
}

/// The forces of one interacting pair, on i.
struct PairOutcome {
  Vec3 f_contact, f_fluid, arm;  ///< arm = (−n) × F^t, so that τ_i = r_i arm, τ_j = r_j arm
};

/// Stage 3a: the contact law (Eq. 2) with its history, or the history's erasure out of contact; watchdog and tally.
template <class T>
inline Vec3 contact_stage(const KernelState& s, KernelSums& sums, const PairGeometry& g, const Vec3& v_surface,
                          std::uint32_t i, std::uint32_t j, std::uint32_t k, Vec3& f_contact) {
  Vec3 ft{};
  if (g.h < 0.0) {
    const ContactForce c = contact_force<T::friction>(g, v_surface, s.contact, s.history_dt, s.ut[k]);
    f_contact = c.normal + c.tangential;
    if constexpr (T::friction) ft = c.tangential;
    const double overlap = -g.h / g.d_ij;
    if (overlap > sums.max_overlap) {
      sums.max_overlap = overlap;
      sums.worst_i = i;
      sums.worst_j = j;
    }
    if constexpr (T::tally) {
      ++sums.local.contacts;
      sums.local.energy.elastic_normal += 0.5 * s.contact.kn * g.h * g.h;
      if constexpr (T::friction) {
        sums.local.energy.elastic_tangential += 0.5 * s.contact.kt * norm2(s.ut[k]);
        if (s.history_dt > 0.0) sums.local.energy.sliding += norm(c.tangential) * c.slip / s.history_dt;
      }
    }
  } else {
    if constexpr (T::friction) s.ut[k] = Vec3{};
    if constexpr (T::tally) ++sums.local.lubricated;
  }
  return ft;
}

/// Stage 3: both laws for candidate c of the batch (known to interact), in the fixed order contact, lubrication.
template <class T>
inline PairOutcome evaluate_pair(const KernelState& s, KernelSums& sums, const PairBatch& b, std::size_t c,
                                 const PairGeometry& g, const Vec3& v_ij) {
  const std::uint32_t i = b.i[c], j = b.j[c], k = b.k[c];
  const Vec3 v_surface = b.v_surface(c);
  PairOutcome o{};
  Vec3 ft_total = contact_stage<T>(s, sums, g, v_surface, i, j, k, o.f_contact);
  if constexpr (T::lubrication) {
    LubricationForce l;
    l.normal = {b.lnx[c], b.lny[c], b.lnz[c]};
    if constexpr (T::tangential_lubrication) l.tangential = {b.ltx[c], b.lty[c], b.ltz[c]};
    o.f_fluid = l.normal + l.tangential;
    if constexpr (T::tangential_lubrication) {
      if (lubrication_torques(s.fluid)) ft_total += l.tangential;
    }
    if constexpr (T::tally) {
      sums.local.energy.lubrication_normal -= dot(l.normal, v_ij);
      if constexpr (T::tangential_lubrication)
        sums.local.energy.lubrication_tangential -= dot(l.tangential, lubrication_torques(s.fluid) ? v_surface : v_ij);
    }
  }
  if constexpr (T::torques) o.arm = cross(-g.n, ft_total);  // τ = r (−n) × F^t
  return o;
}

/// Adds the row's sums into particle `sums.row` and starts the sums of row i (list order keeps every particle's
/// additions in the order of the plain row loop).
template <class T>
inline void switch_row(const KernelState& s, KernelSums& sums, std::uint32_t i) {
  if constexpr (!T::deterministic) {
    if (sums.row != static_cast<std::uint32_t>(-1)) {
      s.f[sums.row] += sums.fi;
      s.t[sums.row] += sums.ti;
    }
    sums.fi = Vec3{};
    sums.ti = Vec3{};
  }
  sums.row = i;
}

/// Stage 4: the pair's forces into the store (Newton's third law; ghost partners too) or the per-entry results, and
/// its stresses and record on tally steps.
template <class T>
inline void apply_pair(const KernelState& s, KernelSums& sums, const PairBatch& b, std::size_t c, const PairGeometry& g,
                       const Vec3& r_ij, const Vec3& v_ij, const PairOutcome& o) {
  const std::uint32_t i = b.i[c], j = b.j[c], k = b.k[c];
  const Vec3 f_pair = o.f_contact + o.f_fluid;
  if constexpr (T::deterministic) {
    s.pair_force[k] = f_pair;
    s.pair_arm[k] = o.arm;
  } else {
    sums.fi += f_pair;
    s.f[j] -= f_pair;
    if constexpr (T::torques) {
      sums.ti += g.ri * o.arm;
      s.t[j] += g.rj * o.arm;
    }
  }
  if constexpr (T::tally) {
    sums.local.contact.add_outer(r_ij, o.f_contact);
    if constexpr (T::lubrication) sums.local.fluid.add_outer(r_ij, o.f_fluid);
    if (s.tally->records) {
      s.tally->records->push_back(
          {s.store->id[i], s.store->id[j], g.n, g.h, o.f_contact, o.f_fluid, v_ij, T::friction ? s.ut[k] : Vec3{}});
    }
  }
}

/// Stages 2–4 for a full (or the last) batch: geometry, then each candidate in list order — the second cut-off
/// (h < h_out d_ij, or contact when dry), the laws, the accumulation.
template <class T>
void process_batch(const KernelState& s, KernelSums& sums, PairBatch& b) {
  pair_geometry<T>(b, s.fluid);
  pair_kinematics<T>(b, s.fluid);
  for (std::size_t c = 0; c < b.count; ++c) {
    const double h = b.h[c];
    if (T::lubrication ? h >= s.fluid.h_outer * b.d_ij[c] : h >= 0.0) {
      clear_entry<T>(s, b.k[c]);
      continue;
    }
    const std::uint32_t i = b.i[c];
    if (i != sums.row) switch_row<T>(s, sums, i);
    const Vec3 r_ij{b.rx[c], b.ry[c], b.rz[c]};
    const PairGeometry g{b.inv_dist[c] * r_ij, h, b.ri[c], b.rj[c], b.d_ij[c]};
    const Vec3 v_ij = b.v_ij(c);
    const PairOutcome o = evaluate_pair<T>(s, sums, b, c, g, v_ij);
    apply_pair<T>(s, sums, b, c, g, r_ij, v_ij, o);
  }
  b.count = 0;
}

/// Stage 1: the entries [k_begin, k_end) of row i — gathers x_j, r_j, rejects pairs beyond the cheap cut-off
/// |r|² ≥ reach² (r_i + r_j)² (before the square root and the division that d_ij costs), batches the others.
template <class T>
inline void select_candidates(const KernelState& s, KernelSums& sums, PairBatch& b, std::uint32_t i,
                              std::uint32_t k_begin, std::uint32_t k_end) {
  const Vec3 xi = s.x[i];
  const Vec3 vi = s.v[i];
  const double ri = s.radius[i];
  for (std::uint32_t k = k_begin; k < k_end; ++k) {
    const std::uint32_t j = s.nbr[k];
    const Vec3 r_ij = xi - s.x[j];
    const double dist2 = norm2(r_ij);
    const double rj = s.radius[j];
    const double sum_r = ri + rj;
    if (dist2 >= s.reach2 * sum_r * sum_r) {
      clear_entry<T>(s, k);
      continue;
    }
    const std::size_t c = b.count++;
    b.rx[c] = r_ij.x;
    b.ry[c] = r_ij.y;
    b.rz[c] = r_ij.z;
    b.dist2[c] = dist2;
    b.ri[c] = ri;
    b.rj[c] = rj;
    const Vec3 v_ij = vi - s.v[j];
    b.vx[c] = v_ij.x;
    b.vy[c] = v_ij.y;
    b.vz[c] = v_ij.z;
    if constexpr (T::friction || T::tangential_lubrication) {
      const Vec3 w_sum = ri * s.w[i] + rj * s.w[j];  // as surface_velocity forms it
      b.wx[c] = w_sum.x;
      b.wy[c] = w_sum.y;
      b.wz[c] = w_sum.z;
    }
    b.i[c] = i;
    b.j[c] = j;
    b.k[c] = k;
    if (b.count == kBatch) process_batch<T>(s, sums, b);
  }
}

template <bool Lubrication, bool TangentialLubrication, bool Friction, bool Tally, bool Deterministic, bool Split>
void pair_kernel(ParticleStore& store, const NeighborList& list, std::vector<Vec3>& history,
                 const SimulationParams& params, PairTally* tally, PairForceStats& stats, PairResults* results,
                 const PairSweep& sweep, HistoryUpdate history_update) {
  using T = Terms<Lubrication, TangentialLubrication, Friction, Tally, Deterministic, Split>;
  // The outer cut-off, relative to r_i + r_j, cannot exceed 1 + h_out/2 since d_ij ≤ (r_i + r_j)/2.
  const double reach = Lubrication ? 1.0 + 0.5 * params.lubrication.h_outer : 1.0;
  const KernelState s{store.x.data(),
                      store.v.data(),
                      store.omega.data(),
                      store.radius.data(),
                      store.force.data(),
                      store.torque.data(),
                      list.neighbors().data(),
                      history.data(),
                      Deterministic ? results->force.data() : nullptr,
                      Deterministic ? results->arm.data() : nullptr,
                      &store,
                      tally,
                      params.contact,
                      params.lubrication,
                      history_update == HistoryUpdate::Advance ? params.dt : 0.0,
                      reach * reach};
  KernelSums sums;
  PairBatch batch;

  // Rows to visit: every owned particle, or (boundary pass) only those with ghost partners.
  // (Split is the interior/boundary form; the whole-list form keeps the plain loop.)
  const PairRange range = sweep.range;
  const bool boundary = Split && range == PairRange::Boundary;
  const std::size_t row_end = boundary ? list.boundary_rows().size() : std::min(sweep.row_end, store.n_owned());
  const std::size_t row_begin = boundary ? 0 : std::min(sweep.row_begin, row_end);
  for (std::size_t row = row_begin; row < row_end; ++row) {
    const std::size_t i = boundary ? list.boundary_rows()[row] : row;
    if constexpr (Split) {
      if (sweep.progress && (row & kProgressMask) == 0) sweep.progress(sweep.progress_context);
    }
    const std::uint32_t k_begin = Split && range == PairRange::Boundary ? list.ghost_begin(i) : list.begin(i);
    const std::uint32_t k_end = Split && range == PairRange::Interior ? list.ghost_begin(i) : list.end(i);
    select_candidates<T>(s, sums, batch, static_cast<std::uint32_t>(i), k_begin, k_end);
  }
  process_batch<T>(s, sums, batch);
  switch_row<T>(s, sums, static_cast<std::uint32_t>(-1));
  stats = {sums.max_overlap, sums.worst_i, sums.worst_j};
  if constexpr (Tally) {
    tally->contact += sums.local.contact;
    tally->fluid += sums.local.fluid;
    tally->contacts += sums.local.contacts;
    tally->lubricated += sums.local.lubricated;
    tally->energy += sums.local.energy;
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
