// Random bidisperse packings at a target volume fraction (docs/model.md §M3).
//
// Diameters d_s = 1 and d_l = size_ratio, equal total volume of the two species (N_s / N_l = size_ratio³), placed at
// random in a periodic orthogonal box whose volume gives exactly the target φ = Σ π d_i³ / 6 / V. The result is
// deterministic in the seed, free of crystalline order, and has overlaps only where φ is above random close packing
// (there the overlap energy is minimised, so overlaps are small).
#pragma once

#include <cstdint>
#include <vector>

#include "core/Vec3.hpp"

namespace rheodem::core {

struct PackingSpec {
  std::size_t count = 2000;    ///< total number of spheres N ≥ 2
  double phi = 0.5;            ///< target volume fraction, 0 < φ < 0.74
  double size_ratio = 1.4;     ///< d_l / d_s
  std::uint64_t seed = 1;      ///< RNG seed; same seed, same packing
  Vec3 aspect{1.0, 1.0, 1.0};  ///< box edge ratios; the box is scaled isotropically to reach φ
};

struct Packing {
  Vec3 lengths;  ///< box edges; particles lie in [0, L) on each axis
  std::vector<Vec3> positions;
  std::vector<double> diameters;
  /// Largest overlap δ / d_ij left in the packing, d_ij = d_i d_j / (d_i + d_j), over all pairs and periodic images.
  /// Exactly 0 for φ ≤ 0.635 (ratio 1.4, box edges of a few d_l or more); around jamming (φ ≈ 0.64) it can be ~1e-9 or
  /// ~1e-3; at φ = 0.68 it is 0.08 – 0.17 for N = 500 … 30000 (mean overlap ≈ 0.02).
  double max_overlap_fraction = 0;
};

/// Number of large spheres generate_packing makes: round(N / (1 + ratio³)) (equal volume of the two species), at
/// least 1 and at most N − 1.
std::size_t large_sphere_count(std::size_t count, double size_ratio);

/// The box generate_packing(spec) makes (edges ∝ spec.aspect, volume Σ π d³ / 6 / φ), to round-off, without making
/// the packing: for checks of the box against the cut-offs before anything is allocated. Throws like
/// generate_packing for an impossible spec.
Vec3 packing_box(const PackingSpec& spec);

/// Generates a packing (method and trade-offs: Packing.cpp). Throws std::invalid_argument, naming the field, for
/// impossible specs: N < 2, φ outside (0, 0.74), ratio ≤ 0 or non-finite, an aspect component ≤ 0 or non-finite, or
/// a box edge below 1/8 of the neighbour cut-off (≈ 0.2 d_s: extreme aspect). The species are shuffled over the
/// indices. With one compiler and platform the same spec gives a bitwise identical packing.
Packing generate_packing(const PackingSpec& spec);

}  // namespace rheodem::core
