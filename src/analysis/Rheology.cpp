#include "analysis/Rheology.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>

namespace rheodem::analysis {

namespace {

/// A ratio of means that the samples leave undefined is reported as absent, not as NaN: I_I = γ̇ / sqrt(P) when the
/// mean pressure is ≤ 0, μ or I_V when it is 0. When only some blocks' means make it undefined (P changes sign from
/// block to block) the mean stands and its error is unbounded: +inf (written as null in summary.json).
std::optional<MeanError> defined_or_absent(MeanError m) {
  if (!std::isfinite(m.mean)) return std::nullopt;
  if (!std::isfinite(m.error)) m.error = std::numeric_limits<double>::infinity();
  return m;
}

}  // namespace

EnergyBalance energy_balance(std::span<const core::StressSample> window) {
  EnergyBalance b;
  b.residual = b.imbalance = std::numeric_limits<double>::quiet_NaN();
  if (window.empty()) return b;
  for (const auto& sample : window) {
    const core::EnergySample& e = sample.energy;
    b.power_in += e.power_in;
    b.dissipation_lubrication_normal += e.dissipation_lubrication_normal;
    b.dissipation_lubrication_tangential += e.dissipation_lubrication_tangential;
    b.dissipation_sliding += e.dissipation_sliding;
  }
  const double n = static_cast<double>(window.size());
  b.power_in /= n;
  b.dissipation_lubrication_normal /= n;
  b.dissipation_lubrication_tangential /= n;
  b.dissipation_sliding /= n;
  b.dissipation = b.dissipation_lubrication_normal + b.dissipation_lubrication_tangential + b.dissipation_sliding;
  const double span = window.back().time - window.front().time;
  if (span > 0.0) b.energy_rate = (window.back().energy.energy() - window.front().energy.energy()) / span;
  // |⟨P_in⟩|: a mean power in ≤ 0 against a positive dissipation (a broken run) gives ε ≤ −1, not a sign flip.
  if (span > 0.0 && b.power_in != 0.0) b.residual = (b.power_in - b.dissipation - b.energy_rate) / std::abs(b.power_in);
  const double scale = std::max({std::abs(b.power_in), b.dissipation, std::abs(b.energy_rate)});
  if (span > 0.0 && b.power_in != 0.0 && scale > 0.0)
    b.imbalance = (b.power_in - b.dissipation - b.energy_rate) / scale;
  return b;
}

SteadyState steady_state(const std::vector<core::StressSample>& samples, double gammadot, double eta,
                         std::size_t n_particles, double discard_strain, std::int64_t discard_steps) {
  enum Series { Sxy, P, SxyC, SxyF, SxyK, PC, PF, PK, N1, N2, Zc, Zl, kCount };
  std::vector<std::vector<double>> s(kCount);
  SteadyState out;
  bool first = true;
  std::size_t first_index = 0;
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const core::StressSample& sample = samples[k];
    if (sample.strain < discard_strain || sample.step <= discard_steps) continue;
    if (first) {
      first_index = k;
      out.from_strain = sample.strain;
      out.from_step = sample.step;
      first = false;
    }
    const core::Tensor3 total = sample.total();
    s[Sxy].push_back(total(0, 1));
    s[P].push_back(pressure_of(total));
    s[SxyC].push_back(sample.contact(0, 1));
    s[SxyF].push_back(sample.fluid(0, 1));
    s[SxyK].push_back(sample.kinetic(0, 1));
    s[PC].push_back(pressure_of(sample.contact));
    s[PF].push_back(pressure_of(sample.fluid));
    s[PK].push_back(pressure_of(sample.kinetic));
    s[N1].push_back(total(0, 0) - total(1, 1));
    s[N2].push_back(total(1, 1) - total(2, 2));
    s[Zc].push_back(2.0 * static_cast<double>(sample.contacts) / static_cast<double>(n_particles));
    s[Zl].push_back(2.0 * static_cast<double>(sample.lubricated) / static_cast<double>(n_particles));
  }
  out.samples = s[Sxy].size();
  if (out.samples < 2) {
    throw std::runtime_error("only " + std::to_string(out.samples) +
                             " stress samples after the discarded start-up: run longer (run.strain / run.steps), "
                             "discard less (run.discard_strain) or sample more often (run.sample_every)");
  }
  out.sigma_xy = block_average(s[Sxy]);
  out.block = out.sigma_xy.block;
  out.pressure = block_average(s[P]);
  out.sigma_xy_contact = block_average(s[SxyC]);
  out.sigma_xy_fluid = block_average(s[SxyF]);
  out.sigma_xy_kinetic = block_average(s[SxyK]);
  out.pressure_contact = block_average(s[PC]);
  out.pressure_fluid = block_average(s[PF]);
  out.pressure_kinetic = block_average(s[PK]);
  out.n1 = block_average(s[N1]);
  out.n2 = block_average(s[N2]);
  out.contacts_per_particle = block_average(s[Zc]);
  out.lubricated_per_particle = block_average(s[Zl]);
  // The averaged samples are the last ones (strain and step grow along the series).
  out.energy = energy_balance(std::span<const core::StressSample>(samples).subspan(first_index));

  // Derived ratios use the larger of the σ_xy and P block lengths.
  const std::size_t block = std::max(out.sigma_xy.block, out.pressure.block);
  const std::vector<std::span<const double>> sp = {s[Sxy], s[P]};
  if (eta > 0.0 && gammadot > 0.0) {
    out.eta_s = defined_or_absent(
        derived_average(sp, block, [&](const std::vector<double>& m) { return m[0] / (eta * gammadot); }));
    out.i_v = defined_or_absent(
        derived_average(sp, block, [&](const std::vector<double>& m) { return eta * gammadot / m[1]; }));
  }
  if (gammadot > 0.0) {
    out.mu = defined_or_absent(derived_average(sp, block, [](const std::vector<double>& m) { return m[0] / m[1]; }));
    out.i_i = defined_or_absent(
        derived_average(sp, block, [&](const std::vector<double>& m) { return gammadot / std::sqrt(m[1]); }));
  }
  return out;
}

}  // namespace rheodem::analysis
