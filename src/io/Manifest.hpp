// A campaign directory, as `rheodem sweep SWEEP.toml --out DIR` writes it:
//
//   DIR/manifest.json        every run: task id, name, state point, seed, settings, scene hash (read by programs)
//   DIR/manifest.tsv         the same, one row per run (for people, awk and Slurm scripts)
//   DIR/sweep.toml           the sweep file as expanded
//   DIR/runs/NAME/scene.toml the run's full scene; the run writes its outputs beside it
//
// Paths in the manifest are relative to DIR, so a campaign can be moved or copied off a cluster as a whole.
// manifest.json is written last: a directory with one is a complete expansion.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "io/Sweep.hpp"

namespace rheodem::io {

struct ManifestCoordinate {
  std::string key;
  std::string label;             ///< the value as text (as in the run name)
  std::optional<double> number;  ///< the value, when it is a number
};

struct ManifestRun {
  std::size_t task = 0;
  std::string name;
  std::size_t point = 0;
  std::string point_name;
  std::optional<std::int64_t> seed;
  std::vector<ManifestCoordinate> coordinates;
  std::string scene_hash;
  std::filesystem::path dir;  ///< DIR/runs/NAME, absolute

  std::filesystem::path scene() const { return dir / "scene.toml"; }
  std::filesystem::path file(const char* file_name) const { return dir / file_name; }
};

struct Manifest {
  std::filesystem::path dir;  ///< absolute
  std::string name;
  std::string sweep_file, base_scene;
  std::vector<std::string> axes;  ///< the state point's keys and parameters, in sweep order
  std::string seed_key;
  std::size_t points = 0;
  std::vector<ManifestRun> runs;
};

/// What writing a campaign changed.
struct CampaignUpdate {
  std::size_t runs = 0;
  std::size_t new_scenes = 0;          ///< runs whose directory did not exist
  std::vector<std::string> changed;    ///< runs whose scene differs from the one on disk (outputs are stale)
  std::vector<std::string> left_over;  ///< directories under DIR/runs that are no run of this manifest
};

/// Writes (or brings up to date) the campaign in `dir`; scene files are rewritten only when they change.
CampaignUpdate write_campaign(const std::filesystem::path& dir, const SweepSpec& spec,
                              const std::vector<SweepRun>& runs, const std::string& sweep_text);

/// True when `dir` holds a manifest.json.
bool is_campaign(const std::filesystem::path& dir);

/// Reads DIR/manifest.json; throws SceneError naming the file when it is missing or malformed.
Manifest read_manifest(const std::filesystem::path& dir);

}  // namespace rheodem::io
