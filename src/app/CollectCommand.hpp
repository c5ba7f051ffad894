// `rheodem collect DIR [--steady-only]`: the ensemble flow curve of a campaign.
//
// One row per state point (the sweep's axes without the seed), from the runs that are done (summary.json completed,
// of the manifest's scene): every summary quantity with {mean, stderr} as the ensemble average over the
// realisations with an error that combines the within-run errors and the spread between realisations
// (analysis/Ensemble.hpp states and justifies the formula), plus
//   contact_fraction, fluid_fraction   σ^C_xy/σ_xy and σ^F_xy/σ_xy per run from its stress.csv over the summary's
//                                      averaging window, errors by blocks of the summary's block length;
//   contacts_per_particle, lubricated_per_particle   the coordination numbers Z_c = 2 contacts/N, Z_l (summary);
//   A12_contact, A12_lubrication, xi   fabric A_12 of the contact and lubrication networks and the velocity
//                                      correlation length, where `rheodem analyze` wrote analysis.json beside
//                                      summary.json;
// and the number of realisations, how many of them reached a steady state (summary.json "stopping": "steady"; runs
// without it are counted as unknown), and how many runs of the point are not done.
//
// Writes DIR/flow_curve.csv (people), DIR/flow_curve.json (programs: the same, plus the within and between parts
// of each error and the runs of each point) and DIR/runs.csv (one row per run: its state and its own values).
#pragma once

#include <string>

namespace rheodem::app {

struct CollectOptions {
  std::string dir;
  bool steady_only = false;  ///< leave out runs whose summary says they did not reach a steady state
};

/// Returns the exit status; a directory without a manifest throws io::SceneError (status 2).
int collect_command(const CollectOptions& options);

}  // namespace rheodem::app
