#include "core/ImplicitLubrication.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <unordered_map>

#include "core/ContactHistory.hpp"
#include "core/PairLaws.hpp"

namespace rheodem::core {

namespace {

// A hard cap on the sweeps of one solve, far above the a-priori count of M16.4 for η̂_f ≤ 1 at the contact step.
constexpr std::int64_t kSweepCap = 20000;

// The ghost fields a sweep reads: v always, ω when the tangential force acts on the surface velocity (§M6).
FieldSet velocity_fields(const LubricationParams& p) {
  FieldSet f = field_bit("v");
  if (p.tangential_enabled() && lubrication_torques(p)) f |= field_bit("omega");
  return f;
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
  const bool tangential = params.lubrication.tangential_enabled();
  const bool torques = tangential && lubrication_torques(params.lubrication);
  const bool deterministic = static_cast<bool>(gather);
  if (!deterministic) {
    std::fill(store.force.begin(), store.force.end(), Vec3{});
    std::fill(store.torque.begin(), store.torque.end(), Vec3{});
  }
  using Fn = void (ImplicitLubrication::*)(ParticleStore&);
  static constexpr Fn kTable[] = {
      &ImplicitLubrication::sweep_pairs<false, false, false, false>,
      &ImplicitLubrication::sweep_pairs<false, false, false, true>,
      &ImplicitLubrication::sweep_pairs<false, false, true, false>,
      &ImplicitLubrication::sweep_pairs<false, false, true, true>,
      &ImplicitLubrication::sweep_pairs<true, false, false, false>,
      &ImplicitLubrication::sweep_pairs<true, false, false, true>,
      &ImplicitLubrication::sweep_pairs<true, false, true, false>,
      &ImplicitLubrication::sweep_pairs<true, false, true, true>,
      &ImplicitLubrication::sweep_pairs<true, true, false, false>,
      &ImplicitLubrication::sweep_pairs<true, true, false, true>,
      &ImplicitLubrication::sweep_pairs<true, true, true, false>,
      &ImplicitLubrication::sweep_pairs<true, true, true, true>,
  };
  const std::size_t index = (torques ? 8u : tangential ? 4u : 0u) | (deterministic ? 2u : 0u) | (keep ? 1u : 0u);
  (this->*kTable[index])(store);
  if (deterministic)
    gather(results_);
  else
    halo.reverse(store);
}

void ImplicitLubrication::solve(ParticleStore& store, const NeighborList& list, const Box& box,
                                const SimulationParams& params, HaloPlan& halo, Reductions& reductions,
                                const Gather& gather, double h, PairTally* tally) {
  const LubricationParams& lubrication = params.lubrication;
  const bool tangential = lubrication.tangential_enabled();
  const bool torques = tangential && lubrication_torques(lubrication);
  const bool deterministic = static_cast<bool>(gather);
  const std::size_t n = store.n_owned();

  // U⁻ (owned and ghost) and the other forces.
  v0_.assign(store.v.begin(), store.v.end());
  w0_.assign(store.omega.begin(), store.omega.end());
  fc_.assign(store.force.begin(), store.force.begin() + static_cast<std::ptrdiff_t>(n));
  tc_.assign(store.torque.begin(), store.torque.begin() + static_cast<std::ptrdiff_t>(n));

  // The lubricated pairs and their coefficients at the current positions (the explicit kernel's range test and
  // Eq. 1 at the clamped gap, §M6).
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

  // The preconditioner (Eq. M16.2): per sphere k, P_k^v = m_k + h Σ_pairs s, P_k^ω = I_k + h r_k² Σ_pairs q, with
  // s = max(2c_n, 4c_t), q = 4c_t (surface velocity; s = max(2c_n, 2c_t), q = 0 for the translational form;
  // s = 2c_n without F^{l,t}). Each pair's Uᵀ R_p U is at most Σ_{k∈{i,j}} (s |v_k|² + q r_k² |ω_k|²) (by
  // |a − b|² ≤ 2|a|² + 2|b|², twice for the four terms of the surface velocity), so Uᵀ(M + hR)U ≤ UᵀPU and
  // M ≤ M + hR: the spectrum of P⁻¹(M + hR) lies in [min_k min(m_k/P_k^v, I_k/P_k^ω), 1] (M16.3). The sums
  // travel through the torque-arm slot (τ = r Σ arm), which the gather and the reverse exchange add unsigned.
  {
    Vec3* __restrict t = store.torque.data();
    if (!deterministic) {
      std::fill(store.force.begin(), store.force.end(), Vec3{});
      std::fill(store.torque.begin(), store.torque.end(), Vec3{});
    }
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
    if (deterministic)
      gather(results_);
    else
      halo.reverse(store);
  }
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

  // The Chebyshev semi-iteration on [λ_min, 1] = [1/κ, 1] (Saad Alg. 12.1 with the preconditioner P):
  //   x₀ = U⁻, r = M(U⁻ − x) + h(F_C + F_L(x)) (= the right-hand side of M16.1 minus (M + hR)x),
  //   θ = (1 + λ_min)/2, δ = (1 − λ_min)/2, σ = θ/δ, ρ₀ = 1/σ, d₀ = P⁻¹r₀/θ,
  //   x_{k+1} = x_k + d_k, ρ_{k+1} = 1/(2σ − ρ_k), d_{k+1} = ρ_{k+1}ρ_k d_k + (2ρ_{k+1}/δ) P⁻¹r_{k+1}.
  // The iterate lives in the owned v, ω; each residual costs a forward exchange (ghost U with the Lees–Edwards
  // shift) and a sweep. Stopping (M16.4): after the sweep at x_k the applied force gives the velocities
  // U⁻ + hM⁻¹(F_C + F_L(x_k)) = x_k + M⁻¹r_k, so max_k |M⁻¹r|_k (ω as the surface speed r|Δω|) is the correction
  // the kick makes to the iterate; the solve stops once it is below fluid.implicit_tolerance × the largest velocity
  // change max_k |x − U⁻|_k, both maxima reduced over the ranks (order-independent, so every rank stops at the same
  // sweep). The cap is the a-priori count for a reduction 2κ/tol of the error, ρ_c = (√κ − 1)/(√κ + 1).
  const double tol = lubrication.implicit_tolerance;
  const double rho_c = (std::sqrt(kappa) - 1.0) / (std::sqrt(kappa) + 1.0);
  std::int64_t cap = kSweepCap;
  if (rho_c > 0.0) {
    const double count = std::ceil(std::log(2.0 * kappa / tol) / -std::log(rho_c));
    cap = std::min<std::int64_t>(kSweepCap, static_cast<std::int64_t>(count) + 10);
  }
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
  const FieldSet fields = velocity_fields(lubrication);
  const bool keep = tally != nullptr;
  auto residual = [&]() {
    // r and the two maxima of the stop test, squared (the same order, no square roots).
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
  };
  sweep(store, params, halo, gather, keep);
  std::int64_t sweeps = 1;
  bool converged = residual();
  if (!converged && kappa > 1.0) {
    const double lambda_min = 1.0 / kappa;
    const double theta = 0.5 * (1.0 + lambda_min), delta = 0.5 * (1.0 - lambda_min);
    const double sigma = theta / delta;
    double rho = 1.0 / sigma;
    for (std::size_t p = 0; p < n; ++p) {
      dv_[p] = (pv_inv_[p] / theta) * rv_[p];
      dw_[p] = (pw_inv_[p] / theta) * rw_[p];
    }
    while (sweeps < cap) {
      {
        Vec3* __restrict v = store.v.data();
        Vec3* __restrict w = store.omega.data();
        const Vec3* __restrict dv = dv_.data();
        const Vec3* __restrict dw = dw_.data();
        for (std::size_t p = 0; p < n; ++p) {
          v[p] += dv[p];
          w[p] += dw[p];
        }
      }
      halo.forward(store, box, fields);
      sweep(store, params, halo, gather, keep);
      ++sweeps;
      converged = residual();
      if (converged) break;
      const double rho_next = 1.0 / (2.0 * sigma - rho);
      const double a = rho_next * rho, b = 2.0 * rho_next / delta;
      {
        Vec3* __restrict dv = dv_.data();
        Vec3* __restrict dw = dw_.data();
        const Vec3* __restrict rv = rv_.data();
        const Vec3* __restrict rw = rw_.data();
        const double* __restrict pv_inv = pv_inv_.data();
        const double* __restrict pw_inv = pw_inv_.data();
        for (std::size_t p = 0; p < n; ++p) {
          dv[p] = a * dv[p] + (b * pv_inv[p]) * rv[p];
          dw[p] = a * dw[p] + (b * pw_inv[p]) * rw[p];
        }
      }
      rho = rho_next;
    }
  } else if (!converged) {
    converged = true;  // no lubricated pair anywhere: F_L = 0, nothing to solve
  }
  ++stats_.solves;
  stats_.sweeps += sweeps;
  stats_.max_sweeps = std::max(stats_.max_sweeps, sweeps);
  if (!converged) ++stats_.unconverged;

  // The applied forces: the other ones plus the pairwise lubrication at the last iterate.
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
  const bool tangential = params.lubrication.tangential_enabled();
  const bool torques = tangential && lubrication_torques(params.lubrication);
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
