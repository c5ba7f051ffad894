#include "core/ImplicitLubrication.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <unordered_map>
#include <utility>

#include "core/ContactHistory.hpp"
#include "core/PairLaws.hpp"

namespace rheodem::core {

namespace {

// A hard cap on the sweeps of one solve, far above the a-priori count of M16.4 for η̂_f ≤ 1 at the contact step.
constexpr std::int64_t kSweepCap = 20000;

// Which parts of F^l act: the tangential force, and the torques with it when it acts on the surface velocity (§M6).
struct Parts {
  bool tangential, torques;
};
Parts parts_of(const LubricationParams& p) {
  const bool tangential = p.tangential_enabled();
  return {tangential, tangential && lubrication_torques(p)};
}

// The ghost fields a sweep reads: v always, ω when the tangential force acts on the surface velocity (§M6).
FieldSet velocity_fields(const LubricationParams& p) {
  FieldSet f = field_bit("v");
  if (parts_of(p).torques) f |= field_bit("omega");
  return f;
}

// The sweeps a solve may take: the a-priori count of M16.4 for a reduction 2κ/tol of the error with the Chebyshev
// rate ρ_c = (√κ − 1)/(√κ + 1), and a margin; never more than kSweepCap.
std::int64_t sweep_cap(double kappa, double tol) {
  const double rho_c = (std::sqrt(kappa) - 1.0) / (std::sqrt(kappa) + 1.0);
  if (!(rho_c > 0.0)) return kSweepCap;
  const double count = std::ceil(std::log(2.0 * kappa / tol) / -std::log(rho_c));
  return std::min<std::int64_t>(kSweepCap, static_cast<std::int64_t>(count) + 10);
}

void clear_forces(ParticleStore& store) {
  std::fill(store.force.begin(), store.force.end(), Vec3{});
  std::fill(store.torque.begin(), store.torque.end(), Vec3{});
}

}  // namespace

template <bool Tangential, bool Torques, bool Deterministic, bool Keep>
void ImplicitLubrication::sweep_pairs(ParticleStore& store) {
  const Vec3* __restrict v = store.v.data();
  const Vec3* __restrict w = store.omega.data();
  const double* __restrict radius = store.radius.data();
  Vec3* __restrict f = store.force.data();
  Vec3* __restrict t = store.torque.data();
  const Pair* __restrict pairs = pairs_.data();
  Vec3* __restrict keep_fn = pair_fn_.data();
  Vec3* __restrict keep_ft = pair_ft_.data();
  Vec3* __restrict out_f = results_.force.data();
  Vec3* __restrict out_arm = results_.arm.data();
  const std::size_t n_pairs = pairs_.size();
  for (std::size_t a = 0; a < n_pairs; ++a) {
    const Pair& p = pairs[a];
    const Vec3 v_ij = v[p.i] - v[p.j];
    const Vec3 fn = (-p.cn * dot(v_ij, p.n)) * p.n;
    Vec3 ft{}, arm{};
    if constexpr (Tangential) {
      const Vec3 vt = Torques ? v_ij - cross(radius[p.i] * w[p.i] + radius[p.j] * w[p.j], p.n) : v_ij;
      ft = -p.ct * tangential_part(vt, p.n);
      if constexpr (Torques) arm = cross(-p.n, ft);
    }
    if constexpr (Keep) {
      keep_fn[a] = fn;
      keep_ft[a] = ft;
    }
    const Vec3 fp = fn + ft;
    if constexpr (Deterministic) {
      out_f[p.k] = fp;
      out_arm[p.k] = arm;
    } else {
      f[p.i] += fp;
      f[p.j] -= fp;
      if constexpr (Torques) {
        t[p.i] += radius[p.i] * arm;
        t[p.j] += radius[p.j] * arm;
      }
    }
  }
}

void ImplicitLubrication::sweep(ParticleStore& store, const SimulationParams& params, HaloPlan& halo,
                                const Gather& gather, bool keep) {
  // F_L = −R(x) U + b pair by pair (Eq. 1 with the coefficients of this solve), the force on i and −F on j, the
  // torques r (−n) × F^t on both (§M4): the same law as the explicit kernel (core/PairForces.cpp). `keep` stores
  // each pair's force for the tally.
  const auto [tangential, torques] = parts_of(params.lubrication);
  const bool deterministic = static_cast<bool>(gather);
  if (!deterministic) clear_forces(store);
  // One compiled sweep per combination; the index 4 tangential + 8 torques (torques imply the tangential force),
  // 2 deterministic, 1 keep.
  using Fn = void (ImplicitLubrication::*)(ParticleStore&);
  static constexpr auto make_table = []<std::size_t... I>(std::index_sequence<I...>) {
    return std::array<Fn, sizeof...(I)>{
        &ImplicitLubrication::sweep_pairs<(I >= 4), (I >= 8), (I & 2u) != 0, (I & 1u) != 0>...};
  };
  static constexpr auto kTable = make_table(std::make_index_sequence<12>{});
  const std::size_t index = (torques ? 8u : tangential ? 4u : 0u) | (deterministic ? 2u : 0u) | (keep ? 1u : 0u);
  (this->*kTable[index])(store);
  sum_over_owners(store, halo, gather);
}

void ImplicitLubrication::sum_over_owners(ParticleStore& store, HaloPlan& halo, const Gather& gather) {
  if (gather)
    gather(results_);
  else
    halo.reverse(store);
}

void ImplicitLubrication::solve(ParticleStore& store, const NeighborList& list, const Box& box,
                                const SimulationParams& params, HaloPlan& halo, Reductions& reductions,
                                const Gather& gather, double h, PairTally* tally) {
  // Backward Euler in the lubrication (M16.1): the pairs and their coefficients, the preconditioner with its
  // spectrum bound, the Chebyshev iteration, then the applied forces at its last iterate.
  keep_start(store);
  predict(store, box, params, halo, h);
  find_pairs(store, list, params.lubrication, static_cast<bool>(gather));
  const double kappa = precondition(store, params.lubrication, halo, reductions, gather, h);
  const Iteration iteration = iterate(store, box, params, halo, reductions, gather, h, kappa, tally != nullptr);
  ++stats_.solves;
  stats_.sweeps += iteration.sweeps;
  stats_.max_sweeps = std::max(stats_.max_sweeps, iteration.sweeps);
  if (!iteration.converged) ++stats_.unconverged;
  finish(store, box, params, halo, h, tally);
}

void ImplicitLubrication::keep_start(const ParticleStore& store) {
  // U⁻ (owned and ghost) and the other forces.
  const auto n = static_cast<std::ptrdiff_t>(store.n_owned());
  v0_.assign(store.v.begin(), store.v.end());
  w0_.assign(store.omega.begin(), store.omega.end());
  fc_.assign(store.force.begin(), store.force.begin() + n);
  tc_.assign(store.torque.begin(), store.torque.begin() + n);
}

void ImplicitLubrication::keep_last_kick(const ParticleStore& store, bool valid) {
  last_kick_valid_ = valid;
  if (!valid) return;
  const auto n = static_cast<std::ptrdiff_t>(store.n_owned());
  f_last_.assign(store.force.begin(), store.force.begin() + n);
  t_last_.assign(store.torque.begin(), store.torque.begin() + n);
}

void ImplicitLubrication::predict(ParticleStore& store, const Box& box, const SimulationParams& params, HaloPlan& halo,
                                  double h) {
  // In a steady flow the velocity change of one step is close to that of the step before (the stiff modes follow
  // the contact forces, which vary over many contact steps), so x₀ = U⁻ + hM⁻¹F^n leaves the Chebyshev iteration a
  // second difference to remove instead of a first one. Per sphere, so the iterates stay the same bits on any
  // number of ranks, and F^n is the checkpoint's force, so restarts repeat it.
  if (!last_kick_valid_ || f_last_.size() != store.n_owned()) return;
  last_kick_valid_ = false;  // one solve per kick
  for (std::size_t p = 0; p < f_last_.size(); ++p) {
    store.v[p] += (h * store.inv_mass[p]) * f_last_[p];
    store.omega[p] += (h * store.inv_inertia[p]) * t_last_[p];
  }
  halo.forward(store, box, velocity_fields(params.lubrication));
}

void ImplicitLubrication::find_pairs(const ParticleStore& store, const NeighborList& list,
                                     const LubricationParams& lubrication, bool deterministic) {
  // The lubricated pairs and their coefficients at the current positions (the explicit kernel's range test and
  // Eq. 1 at the clamped gap, §M6).
  const bool tangential = lubrication.tangential_enabled();
  pairs_.clear();
  const double reach = 1.0 + 0.5 * lubrication.h_outer;
  for (std::size_t i = 0; i < list.rows(); ++i) {
    for (std::uint32_t k = list.begin(i); k < list.end(i); ++k) {
      const std::uint32_t j = list.neighbor(k);
      const Vec3 r_ij = store.x[i] - store.x[j];
      const double dist2 = norm2(r_ij);
      const double ri = store.radius[i], rj = store.radius[j];
      const double sum_r = ri + rj;
      if (dist2 >= reach * reach * sum_r * sum_r) continue;
      const double dist = std::sqrt(dist2);
      const double gap = dist - sum_r;
      const double d_ij = 2.0 * ri * rj / sum_r;
      if (gap >= lubrication.h_outer * d_ij) continue;
      const double h_eff = std::max(gap, lubrication.h_inner * d_ij);
      Pair p{k,   static_cast<std::uint32_t>(i),
             j,   (1.0 / dist) * r_ij,
             gap, 1.5 * std::numbers::pi * lubrication.eta * d_ij * d_ij / h_eff,
             0.0};
      if (tangential) {
        const double sum_d = 2.0 * sum_r;
        const double diff = 2.0 * (ri - rj) / sum_d;
        const double shape = 1.0 + d_ij / sum_d + diff * diff;
        p.ct = 0.8 * std::numbers::pi * lubrication.eta * d_ij * shape * std::log(d_ij / h_eff);
      }
      pairs_.push_back(p);
    }
  }
  pair_fn_.resize(pairs_.size());
  pair_ft_.resize(pairs_.size());
  if (deterministic) {
    results_.force.assign(list.size(), Vec3{});
    results_.arm.assign(list.size(), Vec3{});
  }
}

double ImplicitLubrication::precondition(ParticleStore& store, const LubricationParams& lubrication, HaloPlan& halo,
                                         Reductions& reductions, const Gather& gather, double h) {
  // The preconditioner (Eq. M16.2): per sphere k, P_k^v = m_k + h Σ_pairs s, P_k^ω = I_k + h r_k² Σ_pairs q, with
  // s = max(2c_n, 4c_t), q = 4c_t (surface velocity; s = max(2c_n, 2c_t), q = 0 for the translational form;
  // s = 2c_n without F^{l,t}). Each pair's Uᵀ R_p U is at most Σ_{k∈{i,j}} (s |v_k|² + q r_k² |ω_k|²) (by
  // |a − b|² ≤ 2|a|² + 2|b|², twice for the four terms of the surface velocity), so Uᵀ(M + hR)U ≤ UᵀPU and
  // M ≤ M + hR: the spectrum of P⁻¹(M + hR) lies in [min_k min(m_k/P_k^v, I_k/P_k^ω), 1] (M16.3). The sums
  // travel through the torque-arm slot (τ = r Σ arm), which the gather and the reverse exchange add unsigned.
  const auto [tangential, torques] = parts_of(lubrication);
  const bool deterministic = static_cast<bool>(gather);
  Vec3* __restrict t = store.torque.data();
  if (!deterministic) clear_forces(store);
  for (const Pair& p : pairs_) {
    const double s = tangential ? std::max(2.0 * p.cn, (torques ? 4.0 : 2.0) * p.ct) : 2.0 * p.cn;
    const Vec3 arm{s, torques ? 4.0 * p.ct : 0.0, 0.0};
    if (deterministic) {
      results_.arm[p.k] = arm;
    } else {
      t[p.i] += store.radius[p.i] * arm;
      t[p.j] += store.radius[p.j] * arm;
    }
  }
  sum_over_owners(store, halo, gather);
  // P⁻¹ and κ = 1/λ_min, the largest over the ranks.
  const std::size_t n = store.n_owned();
  pv_inv_.resize(n);
  pw_inv_.resize(n);
  double kappa = 1.0;
  for (std::size_t p = 0; p < n; ++p) {
    const double r = store.radius[p];
    const double pv = 1.0 / store.inv_mass[p] + h * (store.torque[p].x / r);
    const double pw = 1.0 / store.inv_inertia[p] + h * (r * store.torque[p].y);
    pv_inv_[p] = 1.0 / pv;
    pw_inv_[p] = 1.0 / pw;
    kappa = std::max({kappa, pv * store.inv_mass[p], pw * store.inv_inertia[p]});
  }
  kappa = reductions.max_all(kappa);
  stats_.max_condition = std::max(stats_.max_condition, kappa);
  return kappa;
}

ImplicitLubrication::Iteration ImplicitLubrication::iterate(ParticleStore& store, const Box& box,
                                                            const SimulationParams& params, HaloPlan& halo,
                                                            Reductions& reductions, const Gather& gather, double h,
                                                            double kappa, bool keep) {
  // The Chebyshev semi-iteration on [λ_min, 1] = [1/κ, 1] (Saad Alg. 12.1 with the preconditioner P):
  //   x₀ = U⁻ + hM⁻¹F^n (predict, M16.1a) or U⁻, r = M(U⁻ − x) + h(F_C + F_L(x)) (= M16.1's right side − (M + hR)x),
  //   θ = (1 + λ_min)/2, δ = (1 − λ_min)/2, σ = θ/δ, ρ₀ = 1/σ, d₀ = P⁻¹r₀/θ,
  //   x_{k+1} = x_k + d_k, ρ_{k+1} = 1/(2σ − ρ_k), d_{k+1} = ρ_{k+1}ρ_k d_k + (2ρ_{k+1}/δ) P⁻¹r_{k+1}.
  // The iterate lives in the owned v, ω; each residual costs a forward exchange (ghost U with the Lees–Edwards
  // shift) and a sweep. Stopping (M16.4): after the sweep at x_k the applied force gives the velocities
  // U⁻ + hM⁻¹(F_C + F_L(x_k)) = x_k + M⁻¹r_k, so max_k |M⁻¹r|_k (ω as the surface speed r|Δω|) is the correction
  // the kick makes to the iterate; the solve stops once it is below fluid.implicit_tolerance × the largest velocity
  // change max_k |x − U⁻|_k, both maxima reduced over the ranks (order-independent, so every rank stops at the same
  // sweep), or at sweep_cap.
  const double tol = params.lubrication.implicit_tolerance;
  const std::int64_t cap = sweep_cap(kappa, tol);
  const FieldSet fields = velocity_fields(params.lubrication);
  size_iteration(store);
  sweep(store, params, halo, gather, keep);
  Iteration it{1, residual_small(store, reductions, h, tol)};
  if (it.converged || !(kappa > 1.0)) {
    it.converged = true;  // (κ = 1: no lubricated pair anywhere, F_L = 0, nothing to solve)
    return it;
  }
  const double lambda_min = 1.0 / kappa;
  const double theta = 0.5 * (1.0 + lambda_min), delta = 0.5 * (1.0 - lambda_min);
  const double sigma = theta / delta;
  double rho = 1.0 / sigma;
  first_direction(theta);
  while (it.sweeps < cap) {
    advance_iterate(store);
    halo.forward(store, box, fields);
    sweep(store, params, halo, gather, keep);
    ++it.sweeps;
    it.converged = residual_small(store, reductions, h, tol);
    if (it.converged) break;
    const double rho_next = 1.0 / (2.0 * sigma - rho);
    update_direction(rho_next * rho, 2.0 * rho_next / delta);
    rho = rho_next;
  }
  return it;
}

void ImplicitLubrication::size_iteration(const ParticleStore& store) {
  const std::size_t n = store.n_owned();
  dv_.resize(n);
  dw_.resize(n);
  rv_.resize(n);
  rw_.resize(n);
  mass_.resize(n);
  inertia_.resize(n);
  for (std::size_t p = 0; p < n; ++p) {
    mass_[p] = 1.0 / store.inv_mass[p];
    inertia_[p] = 1.0 / store.inv_inertia[p];
  }
}

bool ImplicitLubrication::residual_small(const ParticleStore& store, Reductions& reductions, double h, double tol) {
  // r and the two maxima of the stop test, squared (the same order, no square roots).
  const std::size_t n = store.n_owned();
  const Vec3* __restrict v = store.v.data();
  const Vec3* __restrict w = store.omega.data();
  const Vec3* __restrict f = store.force.data();
  const Vec3* __restrict t = store.torque.data();
  const Vec3* __restrict v0 = v0_.data();
  const Vec3* __restrict w0 = w0_.data();
  const Vec3* __restrict fc = fc_.data();
  const Vec3* __restrict tc = tc_.data();
  const double* __restrict mass = mass_.data();
  const double* __restrict inertia = inertia_.data();
  const double* __restrict inv_mass = store.inv_mass.data();
  const double* __restrict inv_inertia = store.inv_inertia.data();
  const double* __restrict radius = store.radius.data();
  Vec3* __restrict rv = rv_.data();
  Vec3* __restrict rw = rw_.data();
  double m0 = 0.0, m1 = 0.0;  // max |M⁻¹r|², max |x − U⁻|²
  for (std::size_t p = 0; p < n; ++p) {
    const double r2 = radius[p] * radius[p];
    const Vec3 dv = v[p] - v0[p], dw = w[p] - w0[p];
    rv[p] = h * (fc[p] + f[p]) - mass[p] * dv;
    rw[p] = h * (tc[p] + t[p]) - inertia[p] * dw;
    const double im = inv_mass[p], ii = inv_inertia[p];
    m0 = std::max(m0, std::max(im * im * norm2(rv[p]), r2 * ii * ii * norm2(rw[p])));
    m1 = std::max(m1, std::max(norm2(dv), r2 * norm2(dw)));
  }
  double m[2] = {m0, m1};
  reductions.max_all(m);
  return m[0] <= tol * tol * m[1];
}

void ImplicitLubrication::advance_iterate(ParticleStore& store) {
  // x_{k+1} = x_k + d_k in the owned v, ω.
  Vec3* __restrict v = store.v.data();
  Vec3* __restrict w = store.omega.data();
  const Vec3* __restrict dv = dv_.data();
  const Vec3* __restrict dw = dw_.data();
  const std::size_t n = dv_.size();
  for (std::size_t p = 0; p < n; ++p) {
    v[p] += dv[p];
    w[p] += dw[p];
  }
}

void ImplicitLubrication::first_direction(double theta) {
  // d₀ = P⁻¹r₀/θ.
  for (std::size_t p = 0; p < dv_.size(); ++p) {
    dv_[p] = (pv_inv_[p] / theta) * rv_[p];
    dw_[p] = (pw_inv_[p] / theta) * rw_[p];
  }
}

void ImplicitLubrication::update_direction(double a, double b) {
  // d_{k+1} = a d_k + b P⁻¹r_{k+1}.
  Vec3* __restrict dv = dv_.data();
  Vec3* __restrict dw = dw_.data();
  const Vec3* __restrict rv = rv_.data();
  const Vec3* __restrict rw = rw_.data();
  const double* __restrict pv_inv = pv_inv_.data();
  const double* __restrict pw_inv = pw_inv_.data();
  const std::size_t n = dv_.size();
  for (std::size_t p = 0; p < n; ++p) {
    dv[p] = a * dv[p] + (b * pv_inv[p]) * rv[p];
    dw[p] = a * dw[p] + (b * pw_inv[p]) * rw[p];
  }
}

void ImplicitLubrication::finish(ParticleStore& store, const Box& box, const SimulationParams& params, HaloPlan& halo,
                                 double h, PairTally* tally) {
  // The applied forces: the other ones plus the pairwise lubrication at the last iterate; the owned v, ω back to U⁻.
  const std::size_t n = store.n_owned();
  for (std::size_t p = 0; p < n; ++p) {
    store.force[p] = fc_[p] + store.force[p];
    store.torque[p] = tc_[p] + store.torque[p];
  }
  if (tally) tally_update(store, box, params, halo, h, *tally);
  std::copy(v0_.begin(), v0_.begin() + static_cast<std::ptrdiff_t>(n), store.v.begin());
  std::copy(w0_.begin(), w0_.begin() + static_cast<std::ptrdiff_t>(n), store.omega.begin());
}

void ImplicitLubrication::tally_update(ParticleStore& store, const Box& box, const SimulationParams& params,
                                       HaloPlan& halo, double h, PairTally& tally) {
  // The fluid stress Σ r_ij ⊗ F_L (Eq. 3) and the dissipation the update does (M16.5): the kick changes the kinetic
  // energy by exactly h F·Ū, Ū = (U⁻ + U⁺)/2 the mean of the velocities before and after it (U⁺ = U⁻ + hM⁻¹F, the
  // end-of-step velocities of velocity Verlet being this mean), so the lubrication dissipation rate is
  // D^l = −Σ_pairs F_L·Ū_ij (normal and tangential parts, Ū_ij the relative (surface) velocity from Ū).
  const std::size_t n = store.n_owned();
  const double half_h = 0.5 * h;
  for (std::size_t p = 0; p < n; ++p) {
    store.v[p] = v0_[p] + (half_h * store.inv_mass[p]) * store.force[p];
    store.omega[p] = w0_[p] + (half_h * store.inv_inertia[p]) * store.torque[p];
  }
  halo.forward(store, box, velocity_fields(params.lubrication));
  const auto [tangential, torques] = parts_of(params.lubrication);
  std::unordered_map<PairKey, std::size_t, PairKeyHash> record_of;
  if (tally.records) {
    for (std::size_t r = 0; r < tally.records->size(); ++r)
      record_of.emplace(pair_key((*tally.records)[r].id_i, (*tally.records)[r].id_j), r);
  }
  Tensor3 fluid_stress;
  double d_normal = 0.0, d_tangential = 0.0;
  std::int64_t lubricated = 0;
  for (std::size_t a = 0; a < pairs_.size(); ++a) {
    const Pair& p = pairs_[a];
    const Vec3 r_ij = store.x[p.i] - store.x[p.j];
    const Vec3 f = pair_fn_[a] + pair_ft_[a];
    fluid_stress.add_outer(r_ij, f);
    if (p.gap >= 0.0) ++lubricated;
    const Vec3 u_ij = store.v[p.i] - store.v[p.j];
    d_normal -= dot(pair_fn_[a], u_ij);
    if (tangential) {
      const Vec3 ut =
          torques ? u_ij - cross(store.radius[p.i] * store.omega[p.i] + store.radius[p.j] * store.omega[p.j], p.n)
                  : u_ij;
      d_tangential -= dot(pair_ft_[a], ut);
    }
    if (tally.records) {
      const auto it = record_of.find(pair_key(store.id[p.i], store.id[p.j]));
      if (it != record_of.end()) {
        (*tally.records)[it->second].lubrication_force = f;
      } else {
        tally.records->push_back({store.id[p.i], store.id[p.j], p.n, p.gap, Vec3{}, f, v0_[p.i] - v0_[p.j], Vec3{}});
      }
    }
  }
  tally.fluid += fluid_stress;
  tally.lubricated += lubricated;
  tally.energy.lubrication_normal += d_normal;
  tally.energy.lubrication_tangential += d_tangential;
}

}  // namespace rheodem::core
