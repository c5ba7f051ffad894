// Scenes: TOML files holding every parameter of the model in its dimensionless groups (docs/model.md §M2).
//
// A scene is parsed once, with `--set section.key=value` overrides applied on top, into an immutable Scene that is
// passed down. Every key is known (an unknown one is an error naming it), every value is type- and range-checked
// here, before anything is written. `rheodem keys` lists the keys (README.md, "Running a scene", has the table).
#pragma once

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/Params.hpp"
#include "core/Vec3.hpp"

namespace rheodem::io {

/// A scene that cannot be run: the message names the key (or file and line) and what is allowed.
class SceneError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct Scene {
  std::string source;  ///< file name, for messages
  std::string text;    ///< the scene as given (with overrides listed after it)
  std::vector<std::string> overrides;

  // [particles], [packing]
  std::size_t count = 2000;
  std::uint64_t seed = 1;
  double size_ratio = 1.4;
  double phi = 0.5;
  // [initial]
  std::string initial_file;     ///< particle CSV or LAMMPS data file of explicit particles; empty for a random packing
  bool initial_lammps = false;  ///< initial_file is a LAMMPS data file (not a particle CSV): the box comes from it
  std::string initial_format_reason;  ///< why initial_file was taken for its format, for messages
  /// particles.count / packing.phi were given with initial_file where they would override it (see parse_scene): they
  /// must then agree with the file (io/InitialFile.hpp checks them against its particles).
  bool count_must_match_file = false;
  bool phi_must_match_file = false;
  // [box]
  std::optional<core::Vec3> box_lengths;
  double box_strain = 0.0;
  // [contact], [fluid], [shear]
  double mu_p = 1.0;
  double kt_over_kn = 2.0 / 7.0;
  double eta_hat = 0.0;
  bool tangential_lubrication = true;
  bool surface_velocity = true;
  double h_inner = 0.001;
  double h_outer = 0.05;
  std::string integration = "explicit";  ///< fluid.integration: "explicit" or "implicit" (docs/model.md §M16)
  double implicit_tolerance = 1e-3;
  double gammadot_hat = 0.0;
  // [run]
  std::optional<double> strain;       ///< total strain to run
  std::optional<std::int64_t> steps;  ///< or a number of steps
  double discard_strain = 0.0;
  std::int64_t discard_steps = 0;
  /// run.until: "length" (run.strain / run.steps) or "steady" (stop once steady and accurate, at the latest at
  /// run.max_strain; analysis/SteadyDetection.hpp).
  std::string until = "length";
  std::optional<double> target_error;  ///< relative standard error of σ_xy and P to reach (steady; 0.03)
  std::optional<double> max_strain;    ///< strain at which a steady-targeted run stops in any case
  std::optional<double> min_strain;    ///< strain before which it does not stop (steady; 1)
  bool stops_when_steady() const { return until == "steady"; }
  std::optional<double> dt;  ///< explicit time step; automatic when absent
  double skin = 0.1;
  std::int64_t sample_every = 50;
  double max_overlap = 1.0;
  double progress_seconds = 5.0;
  // [parallel]
  bool deterministic = false;
  std::string decomposition = "cartesian";  ///< "cartesian" or "metis"
  std::int64_t rebalance_every = 50;
  double rebalance_threshold = 1.1;
  // [output]
  std::optional<std::int64_t> trajectory_every;  ///< steps between frames; from trajectory_strain when absent
  double trajectory_strain = 0.05;
  std::optional<std::int64_t> observables_every;  ///< steps between stress records; run.sample_every when absent
  std::int64_t pairs_every = 0;                   ///< steps between pair records (0: none)
  std::int64_t checkpoint_every = 0;              ///< steps between checkpoints (0: at the end and on SIGTERM only)
  double checkpoint_seconds = 1800.0;             ///< wall-clock seconds between checkpoints (0: none by time)

  /// Steps between trajectory frames (0: none) for time step dt.
  std::int64_t trajectory_interval(double time_step) const;
  /// Steps between stress records in the run file.
  std::int64_t observables_interval() const;

  /// The engine parameters, with dt filled in (automatic when not given) from the smallest diameter d_min.
  core::SimulationParams simulation_params(double d_min) const;
};

/// Largest values of the keys (`rheodem keys` gives each key's range): beyond them a value is a typo or an overflow,
/// not a run.
inline constexpr std::int64_t kMaxParticles = 100'000'000;     ///< the random packing is made serially on every rank
inline constexpr std::int64_t kMaxSteps = 10'000'000'000'000;  ///< 1e13 steps, also the limit on run.strain's steps
inline constexpr double kMaxStrain = 1e6;
inline constexpr double kMaxBoxEdge = 1e4;  ///< in d_s; also checked on the box of a LAMMPS data file

/// Reads `path` (a regular file), applies `overrides` ("section.key=value", the value in TOML syntax or a bare
/// string) and checks everything. Throws SceneError.
///
/// Precedence: an override replaces the scene's value, and the same key twice among the overrides is an error. With
/// explicit particles (initial.file) the keys of the random packing (particles.count, .seed, .size_ratio,
/// packing.phi) would be ignored, so giving them is an error, except for one given in the scene file when
/// initial.file comes from an override (the command line then replaces the scene's packing as a whole), and for
/// particles.count and packing.phi, which may be given to assert what the file holds (checked when it is read).
Scene load_scene(const std::string& path, const std::vector<std::string>& overrides);
/// Same, from TOML text already in memory.
Scene parse_scene(const std::string& text, const std::string& source, const std::vector<std::string>& overrides);

/// Checks the run length against the start-up left out of the averages, once the number of steps is known
/// (`n_steps` total steps at time step `dt`): run.discard_steps and run.discard_strain must leave at least one step.
/// Throws SceneError.
void check_run_length(const Scene& scene, std::int64_t n_steps, double dt);

/// The scene as the run used it: every key with its value (defaults filled in, dt resolved), as TOML that
/// parse_scene reads back to the same scene.
std::string resolved_scene_toml(const Scene& scene, double dt);

/// One line per known key: "section.key  type  default  meaning".
std::string describe_keys();

}  // namespace rheodem::io
