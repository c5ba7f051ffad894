// The two pair laws, contact (Eq. 2) and lubrication (Eq. 1), as small pure evaluators.
//
// Convention (docs/model.md §M4): for a pair (i, j), r_ij = x_i − x_j, n = r_ij / |r_ij| points from j to i, the
// surface gap is h = |r_ij| − (r_i + r_j) and d_ij = d_i d_j / (d_i + d_j). Each evaluator returns the force on i; the
// force on j is its negative. A tangential force F^t on i acting at the contact point gives the torques
//     τ_i = r_i (−n) × F^t,   τ_j = r_j (−n) × F^t
// (the same vector scaled by each radius: the force on j is −F^t and acts at +r_j n from j's centre).
// The relative surface velocity at the gap is v_ij = v_i − v_j − (r_i ω_i + r_j ω_j) × n.
#pragma once

#include <cmath>
#include <numbers>

#include "core/Params.hpp"
#include "core/Vec3.hpp"

namespace rheodem::core {

struct PairGeometry {
  Vec3 n;         ///< unit vector from j to i
  double h;       ///< surface gap (negative when overlapping)
  double ri, rj;  ///< radii
  double d_ij;    ///< d_i d_j / (d_i + d_j) = 2 r_i r_j / (r_i + r_j)
};

inline PairGeometry make_geometry(const Vec3& r_ij, double ri, double rj) {
  const double dist = norm(r_ij);
  return {(1.0 / dist) * r_ij, dist - (ri + rj), ri, rj, 2.0 * ri * rj / (ri + rj)};
}

/// Relative velocity of i's surface against j's at the gap: v_i − v_j − (r_i ω_i + r_j ω_j) × n.
inline Vec3 surface_velocity(const PairGeometry& g, const Vec3& v_ij, const Vec3& wi, const Vec3& wj) {
  return v_ij - cross(g.ri * wi + g.rj * wj, g.n);
}

inline Vec3 tangential_part(const Vec3& a, const Vec3& n) {
  return a - dot(a, n) * n;
}

struct ContactForce {
  Vec3 normal;      ///< k_n δ n
  Vec3 tangential;  ///< −k_t u^t after the Coulomb cap
  bool sliding = false;
  double slip = 0.0;  ///< on sliding, |u^t| before the cap minus after: the step's slip (its work, §M15)
};

/// Eq. 2 (docs/model.md §M5) for an overlapping pair (g.h < 0). `ut` is the pair's elastic tangential displacement,
/// updated in place: turned into the current contact plane (keeping its length, so a rigidly rotating contact keeps its
/// history), incremented by the tangential surface velocity × dt, and rescaled to the Coulomb cap on sliding. With
/// `Friction` false the tangential part is zero and `ut` is untouched.
template <bool Friction>
inline ContactForce contact_force(const PairGeometry& g, const Vec3& v_surface, const ContactParams& p, double dt,
                                  Vec3& ut) {
  ContactForce c;
  const double fn_mag = p.kn * (-g.h);
  c.normal = fn_mag * g.n;
  if constexpr (Friction) {
    const double old_len2 = norm2(ut);
    if (old_len2 > 0.0) {
      ut = tangential_part(ut, g.n);
      const double new_len2 = norm2(ut);
      if (new_len2 > 0.0) ut *= std::sqrt(old_len2 / new_len2);
    }
    ut += dt * tangential_part(v_surface, g.n);
    c.tangential = -p.kt * ut;
    const double ft2 = norm2(c.tangential);
    const double cap = p.mu_p * fn_mag;
    if (ft2 > cap * cap) {
      const double ft = std::sqrt(ft2);
      c.slip = (ft - cap) / p.kt;
      c.tangential *= cap / ft;
      ut = (-1.0 / p.kt) * c.tangential;
      c.sliding = true;
    }
  }
  return c;
}

struct LubricationForce {
  Vec3 normal;
  Vec3 tangential;
};

/// Eq. 1 with the corrections of docs/model.md §M6, for a pair with g.h < h_outer d_ij and h clamped below at
/// h_inner d_ij:
///   F^{l,n} = −(3π η d_ij² / 2h) ((v_i − v_j)·n) n
///   F^{l,t} = −(4π η d_ij / 5) (1 + d_ij/(d_i+d_j) + ((d_i−d_j)/(d_i+d_j))²) ln(d_ij / h) (I − nn)·v_t
/// where v_t is the relative surface velocity (p.surface_velocity) or the translational v_i − v_j. Only the first
/// form carries torques (lubrication_torques): the second, with the torques, would do work −F^{l,t}·v_s that can be
/// positive (it injects energy, docs/model.md §M6, §M15), so it acts on the centres alone.
inline bool lubrication_torques(const LubricationParams& p) {
  return p.surface_velocity;
}

/// The pieces of Eq. 1 that depend on the geometry alone, split out so that the pair kernel can evaluate them for a
/// batch of pairs in one vectorised loop (the log apart): the clamped gap, the normal coefficient 3π η d_ij² / 2h and
/// the tangential prefactor (4π η d_ij / 5)(1 + d_ij/(d_i+d_j) + ((d_i−d_j)/(d_i+d_j))²), to be multiplied by
/// ln(d_ij / h).
inline double lubrication_gap(double h, double d_ij, const LubricationParams& p) {
  return std::max(h, p.h_inner * d_ij);
}
inline double normal_lubrication_coefficient(double d_ij, double h_clamped, const LubricationParams& p) {
  return 1.5 * std::numbers::pi * p.eta * d_ij * d_ij / h_clamped;
}
inline double tangential_lubrication_prefactor(double ri, double rj, double d_ij, const LubricationParams& p) {
  const double sum_d = 2.0 * (ri + rj);
  const double diff = 2.0 * (ri - rj) / sum_d;
  const double shape = 1.0 + d_ij / sum_d + diff * diff;
  return 0.8 * std::numbers::pi * p.eta * d_ij * shape;
}

/// Eq. 1 from its coefficients (normal, and tangential including the log).
template <bool Tangential>
inline LubricationForce lubrication_force_from(const PairGeometry& g, const Vec3& v_ij, const Vec3& v_surface,
                                               double normal_coeff, double tangential_coeff,
                                               const LubricationParams& p) {
  LubricationForce l;
  l.normal = (-normal_coeff * dot(v_ij, g.n)) * g.n;
  if constexpr (Tangential)
    l.tangential = -tangential_coeff * tangential_part(p.surface_velocity ? v_surface : v_ij, g.n);
  return l;
}

template <bool Tangential>
inline LubricationForce lubrication_force(const PairGeometry& g, const Vec3& v_ij, const Vec3& v_surface,
                                          const LubricationParams& p) {
  const double h = lubrication_gap(g.h, g.d_ij, p);
  const double normal_coeff = normal_lubrication_coefficient(g.d_ij, h, p);
  const double tangential_coeff =
      Tangential ? tangential_lubrication_prefactor(g.ri, g.rj, g.d_ij, p) * std::log(g.d_ij / h) : 0.0;
  return lubrication_force_from<Tangential>(g, v_ij, v_surface, normal_coeff, tangential_coeff, p);
}

/// The damping coefficient a lubricated pair adds to the resistance of each of its spheres, for the step bound of
/// docs/model.md §M8: the normal 3π η d_ij² / (2h) plus 3.5 times the tangential one of Eq. 1 (with the rotations
/// the tangential mode of two equal spheres, I = m d²/10, damps 3.5 times faster than its translation alone), both
/// at the clamped gap. Zero beyond the outer cut-off.
inline double lubrication_damping(const PairGeometry& g, const LubricationParams& p) {
  if (g.h >= p.h_outer * g.d_ij) return 0.0;
  const double h = std::max(g.h, p.h_inner * g.d_ij);
  double c = 1.5 * std::numbers::pi * p.eta * g.d_ij * g.d_ij / h;
  if (p.tangential) {
    const double sum_d = 2.0 * (g.ri + g.rj);
    const double diff = 2.0 * (g.ri - g.rj) / sum_d;
    c += 3.5 * 0.8 * std::numbers::pi * p.eta * g.d_ij * (1.0 + g.d_ij / sum_d + diff * diff) * std::log(g.d_ij / h);
  }
  return c;
}

}  // namespace rheodem::core
