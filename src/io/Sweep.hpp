// Sweep files: a base scene, axes over scene keys, couplings, realisations; expanded into one scene per run.
//
//   base = "../scenes/default.toml"        # relative to the sweep file
//   realisations = 2                       # seeds 1..2 of particles.seed (or seeds = [11, 12]; seed_key = ...)
//   [set]                                  # every run
//   particles.count = 1000
//   [axes]                                 # every combination; the first axis varies slowest
//   packing.phi = [0.50, 0.55, 0.60]
//   St = { from = 0.01, to = 1, points = 3, scale = "log" }     # a parameter: no dot, read by couplings
//   [couplings]                            # keys that follow others, evaluated per run (io/Expression.hpp)
//   shear.gammadot_hat = "St * fluid.eta_hat"
//
// Expansion checks everything before anything is written or run: every key is a scene key (`rheodem keys`), axes
// are non-empty without repeated values, ranges have points >= 1 (and positive ends on a log scale), couplings read
// known numbers and form no loop, and every run's scene passes the scene parser (io::parse_scene), so a bad value
// stops the sweep with the same message `rheodem run` would give. Errors are SceneError (exit status 2).
//
// Each run gets a name built from its state point and seed (`phi=0.55_gammadot_hat=0.001_seed=2`), stable when axes
// are extended or reordered in value, and a scene: the base scene with the run's settings, written out in full
// (comments dropped, initial.file made absolute) so that the run directory holds everything the run read. Its
// FNV-1a hash identifies the run's inputs: results whose scene has another hash belong to an older sweep.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "io/Expression.hpp"

namespace rheodem::io {

/// A value an axis, [set] or coupling gives: its TOML literal (as the scene gets it), its number when it is one
/// (what couplings read) and its text in run names.
struct SweepValue {
  std::string literal;
  std::optional<double> number;
  std::string label;
};

using Setting = std::pair<std::string, SweepValue>;

struct SweepAxis {
  std::string key;  ///< "section.key" (a scene key) or a parameter name without a dot (read by couplings only)
  std::vector<SweepValue> values;
  bool is_parameter() const { return key.find('.') == std::string::npos; }
};

struct SweepCoupling {
  std::string key;
  Expression expression;
};

struct SweepSpec {
  std::string file;                      ///< the sweep file as given (for messages)
  std::string name;                      ///< campaign name: the file's stem
  std::string base_scene;                ///< absolute path
  std::vector<Setting> fixed;            ///< [set]
  std::vector<SweepAxis> axes;           ///< in file order; the first varies slowest
  std::vector<SweepCoupling> couplings;  ///< in evaluation order: each after the couplings it reads
  std::string seed_key = "particles.seed";
  std::vector<std::int64_t> seeds;  ///< one run per seed and state point; empty: one, with the base scene's seed
};

/// Reads and checks a sweep file (not yet the runs' scenes: expand_sweep does that). Throws SceneError.
SweepSpec parse_sweep(const std::string& path);

struct SweepRun {
  std::size_t task = 0;   ///< row of the manifest (array task id)
  std::string name;       ///< directory name under DIR/runs
  std::size_t point = 0;  ///< index of the state point (the axes' values without the seed)
  std::string point_name;
  std::optional<std::int64_t> seed;
  std::vector<Setting> coordinates;  ///< the axes' values: the state point
  std::vector<Setting> settings;     ///< every scene key the run sets: [set], axes, couplings, seed
  std::string scene_text;
  std::string scene_hash;
};

/// Every run of the sweep, its scene checked by io::parse_scene. Throws SceneError.
std::vector<SweepRun> expand_sweep(const SweepSpec& spec);

/// FNV-1a (64 bit) of `text`, as 16 hex digits: identifies a run's scene.
std::string scene_hash(const std::string& text);

/// The shortest text that reads back to `v` (1e-04, 0.55, 1000): how numbers appear in run names and tables.
std::string shortest_number(double v);

/// Every scene key in the order `rheodem keys` lists them.
const std::vector<std::string>& scene_keys();

}  // namespace rheodem::io
