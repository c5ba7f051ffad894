#include "io/Manifest.hpp"

#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "io/Scene.hpp"
#include "io/TextFile.hpp"

namespace rheodem::io {

namespace {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

Json value_json(const SweepValue& v) {
  if (v.number) return *v.number;
  if (v.literal == "true" || v.literal == "false") return v.literal == "true";
  return v.label;
}

Json run_json(const SweepRun& run) {
  Json j;
  j["task"] = run.task;
  j["name"] = run.name;
  j["point"] = run.point;
  j["point_name"] = run.point_name;
  j["seed"] = run.seed ? Json(*run.seed) : Json(nullptr);
  j["coordinates"] = Json::object();
  for (const auto& [k, v] : run.coordinates) j["coordinates"][k] = value_json(v);
  j["settings"] = Json::object();
  for (const auto& [k, v] : run.settings) j["settings"][k] = v.literal;
  j["scene"] = "runs/" + run.name + "/scene.toml";
  j["scene_hash"] = run.scene_hash;
  return j;
}

std::string manifest_tsv(const SweepSpec& spec, const std::vector<SweepRun>& runs) {
  std::ostringstream out;
  out << "task\tname\tpoint";
  for (const auto& a : spec.axes) out << '\t' << a.key;
  out << "\tseed\tscene_hash\n";
  for (const auto& r : runs) {
    out << r.task << '\t' << r.name << '\t' << r.point;
    for (const auto& c : r.coordinates) out << '\t' << c.second.label;
    out << '\t' << (r.seed ? std::to_string(*r.seed) : "") << '\t' << r.scene_hash << '\n';
  }
  return out.str();
}

Json manifest_json(const SweepSpec& spec, const std::vector<SweepRun>& runs) {
  Json j;
  j["format"] = "rheodem sweep manifest";
  j["format_version"] = 1;
  j["name"] = spec.name;
  j["sweep_file"] = fs::absolute(spec.file).lexically_normal().string();
  j["base_scene"] = spec.base_scene;
  j["axes"] = Json::array();
  for (const auto& a : spec.axes) j["axes"].push_back(a.key);
  j["couplings"] = Json::object();
  for (const auto& c : spec.couplings) j["couplings"][c.key] = c.expression.text();
  j["seed_key"] = spec.seed_key;
  j["seeds"] = spec.seeds;
  j["points"] = runs.empty() ? 0 : runs.back().point + 1;
  j["runs"] = Json::array();
  for (const auto& r : runs) j["runs"].push_back(run_json(r));
  return j;
}

}  // namespace

CampaignUpdate write_campaign(const fs::path& dir, const SweepSpec& spec, const std::vector<SweepRun>& runs,
                              const std::string& sweep_text) {
  CampaignUpdate update;
  update.runs = runs.size();
  fs::create_directories(dir / "runs");
  fs::create_directories(dir / "logs");
  std::set<std::string> names;
  for (const auto& r : runs) {
    names.insert(r.name);
    const fs::path scene = dir / "runs" / r.name / "scene.toml";
    if (!fs::exists(scene.parent_path())) {
      ++update.new_scenes;
      fs::create_directories(scene.parent_path());
    }
    if (fs::exists(scene)) {
      if (read_text(scene) == r.scene_text) continue;
      // Outputs beside the old scene are another run's: the runners see the hash differ and start afresh.
      if (fs::exists(scene.parent_path() / "summary.json") || fs::exists(scene.parent_path() / "checkpoint.h5"))
        update.changed.push_back(r.name);
    }
    write_text(scene, r.scene_text);
  }
  for (const auto& entry : fs::directory_iterator(dir / "runs"))
    if (entry.is_directory() && !names.count(entry.path().filename().string()))
      update.left_over.push_back(entry.path().filename().string());
  write_text(dir / "sweep.toml", sweep_text);
  write_text(dir / "manifest.tsv", manifest_tsv(spec, runs));
  write_text(dir / "manifest.json", manifest_json(spec, runs).dump(2) + "\n");
  return update;
}

bool is_campaign(const fs::path& dir) {
  return fs::is_regular_file(dir / "manifest.json");
}

namespace {

ManifestRun read_run(const Json& r, const fs::path& dir, const std::vector<std::string>& axes) {
  ManifestRun run;
  run.task = r.at("task").get<std::size_t>();
  run.name = r.at("name").get<std::string>();
  run.point = r.at("point").get<std::size_t>();
  run.point_name = r.at("point_name").get<std::string>();
  if (!r.at("seed").is_null()) run.seed = r.at("seed").get<std::int64_t>();
  for (const auto& key : axes) {
    const Json& v = r.at("coordinates").at(key);
    ManifestCoordinate c{key, "", std::nullopt};
    if (v.is_number()) {
      c.number = v.get<double>();
      c.label = shortest_number(*c.number);  // as in the run's name
    } else {
      c.label = v.is_boolean() ? (v.get<bool>() ? "true" : "false") : v.get<std::string>();
    }
    run.coordinates.push_back(std::move(c));
  }
  run.scene_hash = r.at("scene_hash").get<std::string>();
  run.dir = dir / fs::path(r.at("scene").get<std::string>()).parent_path();
  return run;
}

}  // namespace

Manifest read_manifest(const fs::path& dir) {
  const fs::path path = dir / "manifest.json";
  std::ifstream in(path);
  if (!in)
    throw SceneError("'" + dir.string() +
                     "' is no campaign directory (no manifest.json; write one with "
                     "`rheodem sweep SWEEP.toml --out " +
                     dir.string() + "`)");
  Manifest m;
  try {
    const Json j = Json::parse(in);
    if (j.at("format").get<std::string>() != "rheodem sweep manifest") throw SceneError("not a rheodem manifest");
    m.dir = fs::absolute(dir).lexically_normal();
    m.name = j.at("name").get<std::string>();
    m.sweep_file = j.at("sweep_file").get<std::string>();
    m.base_scene = j.at("base_scene").get<std::string>();
    m.axes = j.at("axes").get<std::vector<std::string>>();
    m.seed_key = j.at("seed_key").get<std::string>();
    m.points = j.at("points").get<std::size_t>();
    for (const auto& r : j.at("runs")) m.runs.push_back(read_run(r, m.dir, m.axes));
  } catch (const std::exception& e) {
    throw SceneError(path.string() + ": not a readable rheodem manifest: " + e.what());
  }
  for (std::size_t i = 0; i < m.runs.size(); ++i)
    if (m.runs[i].task != i) throw SceneError(path.string() + ": run " + std::to_string(i) + " is out of order");
  return m;
}

}  // namespace rheodem::io
