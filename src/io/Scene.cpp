#include "io/Scene.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <toml.hpp>

#include "core/TimeStep.hpp"
#include "io/ParticleCsv.hpp"

namespace rheodem::io {

namespace {

enum class Kind { Integer, Float, Boolean, String, Float3 };

const char* kind_name(Kind k) {
  switch (k) {
    case Kind::Integer:
      return "an integer";
    case Kind::Float:
      return "a number";
    case Kind::Boolean:
      return "true or false";
    case Kind::String:
      return "a string";
    case Kind::Float3:
      return "an array of 3 numbers";
  }
  return "?";
}

/// A parsed value of the key's kind.
struct Value {
  std::int64_t i = 0;
  double f = 0.0;
  bool b = false;
  std::string s;
  core::Vec3 v3;
};

struct KeySpec {
  const char* name;  ///< "section.key"
  Kind kind;
  const char* default_text;
  const char* meaning;
  std::function<void(Scene&, const Value&)> apply;  ///< checks the range and stores; throws std::string on a bad value
};

[[noreturn]] void out_of_range(const char* what) {
  throw std::string(what);
}

const std::vector<KeySpec>& key_table() {
  static const std::vector<KeySpec> table = {
      {"particles.count", Kind::Integer, "2000", "number of spheres N (random packing), N >= 2",
       [](Scene& s, const Value& v) {
         if (v.i < 2 || v.i > 2'000'000'000) out_of_range("must be an integer in [2, 2e9]");
         s.count = static_cast<std::size_t>(v.i);
       }},
      {"particles.seed", Kind::Integer, "1", "seed of the random packing, >= 0",
       [](Scene& s, const Value& v) {
         if (v.i < 0) out_of_range("must be >= 0");
         s.seed = static_cast<std::uint64_t>(v.i);
       }},
      {"particles.size_ratio", Kind::Float, "1.4", "large/small diameter ratio d_l/d_s, in [1, 10]",
       [](Scene& s, const Value& v) {
         if (!(v.f >= 1.0 && v.f <= 10.0)) out_of_range("must lie in [1, 10]");
         s.size_ratio = v.f;
       }},
      {"packing.phi", Kind::Float, "0.5", "solid volume fraction of the random packing, 0 < phi < 0.74",
       [](Scene& s, const Value& v) {
         if (!(v.f > 0.0 && v.f < 0.74)) out_of_range("must lie in (0, 0.74)");
         s.phi = v.f;
       }},
      {"initial.file", Kind::String, "\"\"",
       "explicit particles: a CSV (first line after '#' comments the header id,diameter,x,y,z,vx,vy,vz,wx,wy,wz; "
       "needs box.lengths) or, for any other file, a LAMMPS data file of atom_style sphere (box.lengths and "
       "box.strain come from its box and must not be given)",
       [](Scene& s, const Value& v) { s.initial_file = v.s; }},
      {"box.lengths", Kind::Float3, "cube", "box edges [Lx, Ly, Lz] in d_s (random packings keep their ratios)",
       [](Scene& s, const Value& v) {
         if (!(v.v3.x > 0 && v.v3.y > 0 && v.v3.z > 0) || !std::isfinite(v.v3.x + v.v3.y + v.v3.z))
           out_of_range("must be three positive finite numbers");
         s.box_lengths = v.v3;
       }},
      {"box.strain", Kind::Float, "0", "initial box strain xy/Ly, |strain Ly| <= Lx/2",
       [](Scene& s, const Value& v) {
         if (!(std::abs(v.f) <= 50.0)) out_of_range("must satisfy |box.strain * Ly| <= Lx / 2");
         s.box_strain = v.f;
       }},
      {"contact.mu_p", Kind::Float, "1", "Coulomb friction coefficient mu_p >= 0 (0: frictionless)",
       [](Scene& s, const Value& v) {
         if (!(v.f >= 0.0 && std::isfinite(v.f))) out_of_range("must be a finite number >= 0");
         s.mu_p = v.f;
       }},
      {"contact.kt_over_kn", Kind::Float, "0.2857142857", "tangential/normal stiffness k_t/k_n, in [0, 10]",
       [](Scene& s, const Value& v) {
         if (!(v.f >= 0.0 && v.f <= 10.0)) out_of_range("must lie in [0, 10]");
         s.kt_over_kn = v.f;
       }},
      {"fluid.eta_hat", Kind::Float, "0", "fluid viscosity eta_f / sqrt(k_n rho d) >= 0 (0: dry, no lubrication)",
       [](Scene& s, const Value& v) {
         if (!(v.f >= 0.0 && v.f <= 100.0)) out_of_range("must lie in [0, 100]");
         s.eta_hat = v.f;
       }},
      {"fluid.tangential", Kind::Boolean, "true", "include the tangential lubrication force",
       [](Scene& s, const Value& v) { s.tangential_lubrication = v.b; }},
      {"fluid.surface_velocity", Kind::Boolean, "true",
       "tangential lubrication from the relative surface velocity (false: the paper's v_i - v_j)",
       [](Scene& s, const Value& v) { s.surface_velocity = v.b; }},
      {"fluid.h_inner", Kind::Float, "0.001", "inner lubrication cut-off, in d_ij, 0 < h_inner < h_outer",
       [](Scene& s, const Value& v) {
         if (!(v.f > 0.0 && v.f < 1.0)) out_of_range("must lie in (0, 1)");
         s.h_inner = v.f;
       }},
      {"fluid.h_outer", Kind::Float, "0.05", "outer lubrication cut-off, in d_ij, h_inner < h_outer <= 1",
       [](Scene& s, const Value& v) {
         if (!(v.f > 0.0 && v.f <= 1.0)) out_of_range("must lie in (0, 1]");
         s.h_outer = v.f;
       }},
      {"shear.gammadot_hat", Kind::Float, "0", "shear rate gammadot sqrt(rho d^3 / k_n), in [0, 10] (0: no shear)",
       [](Scene& s, const Value& v) {
         if (!(v.f >= 0.0 && v.f <= 10.0)) out_of_range("must lie in [0, 10]");
         s.gammadot_hat = v.f;
       }},
      {"run.strain", Kind::Float, "-", "total strain to run (sheared scenes), > 0",
       [](Scene& s, const Value& v) {
         if (!(v.f > 0.0 && std::isfinite(v.f))) out_of_range("must be a finite number > 0");
         s.strain = v.f;
       }},
      {"run.steps", Kind::Integer, "-", "number of steps to run (instead of run.strain), >= 1",
       [](Scene& s, const Value& v) {
         if (v.i < 1) out_of_range("must be >= 1");
         s.steps = v.i;
       }},
      {"run.discard_strain", Kind::Float, "0", "start-up strain left out of the averages, >= 0 and < run.strain",
       [](Scene& s, const Value& v) {
         if (!(v.f >= 0.0 && std::isfinite(v.f))) out_of_range("must be a finite number >= 0");
         s.discard_strain = v.f;
       }},
      {"run.discard_steps", Kind::Integer, "0", "start-up steps left out of the averages (unsheared scenes), >= 0",
       [](Scene& s, const Value& v) {
         if (v.i < 0) out_of_range("must be >= 0");
         s.discard_steps = v.i;
       }},
      {"run.until", Kind::String, "\"length\"",
       "\"length\" (run.strain or run.steps) or \"steady\" (stop when steady with errors <= run.target_error)",
       [](Scene& s, const Value& v) {
         if (v.s != "length" && v.s != "steady") out_of_range("must be \"length\" or \"steady\"");
         s.until = v.s;
       }},
      {"run.target_error", Kind::Float, "0.03",
       "run.until = \"steady\": relative standard error of sigma_xy and P to reach, in [1e-4, 0.5]",
       [](Scene& s, const Value& v) {
         if (!(v.f >= 1e-4 && v.f <= 0.5)) out_of_range("must lie in [1e-4, 0.5]");
         s.target_error = v.f;
       }},
      {"run.max_strain", Kind::Float, "-",
       "run.until = \"steady\": strain at which the run stops in any case, in (0, 1e6]",
       [](Scene& s, const Value& v) {
         if (!(v.f > 0.0 && v.f <= 1e6)) out_of_range("must lie in (0, 1e6]");
         s.max_strain = v.f;
       }},
      {"run.min_strain", Kind::Float, "1",
       "run.until = \"steady\": strain before which the run does not stop, in [0, 1e6]",
       [](Scene& s, const Value& v) {
         if (!(v.f >= 0.0 && v.f <= 1e6)) out_of_range("must lie in [0, 1e6]");
         s.min_strain = v.f;
       }},
      {"run.dt", Kind::Float, "automatic", "time step in t0 = sqrt(rho d^3 / k_n), > 0",
       [](Scene& s, const Value& v) {
         if (!(v.f > 0.0 && v.f <= 1.0)) out_of_range("must lie in (0, 1]");
         s.dt = v.f;
       }},
      {"run.skin", Kind::Float, "0.1", "neighbour-list skin in d_s, in (0, 1]",
       [](Scene& s, const Value& v) {
         if (!(v.f > 0.0 && v.f <= 1.0)) out_of_range("must lie in (0, 1]");
         s.skin = v.f;
       }},
      {"run.sample_every", Kind::Integer, "50", "steps between stress samples, >= 1",
       [](Scene& s, const Value& v) {
         if (v.i < 1) out_of_range("must be >= 1");
         s.sample_every = v.i;
       }},
      {"run.max_overlap", Kind::Float, "1", "overlap delta/d_ij at which the run stops as unstable, in (0, 2]",
       [](Scene& s, const Value& v) {
         if (!(v.f > 0.0 && v.f <= 2.0)) out_of_range("must lie in (0, 2]");
         s.max_overlap = v.f;
       }},
      {"parallel.deterministic", Kind::Boolean, "false",
       "sum pair forces in partner-id order: trajectories independent of memory order and rank count",
       [](Scene& s, const Value& v) { s.deterministic = v.b; }},
      {"parallel.decomposition", Kind::String, "\"cartesian\"",
       "how the box is split over ranks: \"cartesian\" (grid of ranks) or \"metis\" (METIS over cells)",
       [](Scene& s, const Value& v) {
         if (v.s != "cartesian" && v.s != "metis") out_of_range("must be \"cartesian\" or \"metis\"");
         s.decomposition = v.s;
       }},
      {"parallel.rebalance_every", Kind::Integer, "50", "metis: neighbour-list rebuilds between load checks, >= 1",
       [](Scene& s, const Value& v) {
         if (v.i < 1) out_of_range("must be >= 1");
         s.rebalance_every = v.i;
       }},
      {"parallel.rebalance_threshold", Kind::Float, "1.1",
       "metis: re-partition when max/mean work (pair evaluations) per rank exceeds this, >= 1",
       [](Scene& s, const Value& v) {
         if (!(v.f >= 1.0)) out_of_range("must be >= 1");
         s.rebalance_threshold = v.f;
       }},
      {"run.progress_seconds", Kind::Float, "5", "seconds between progress lines (0: none), >= 0",
       [](Scene& s, const Value& v) {
         if (!(v.f >= 0.0)) out_of_range("must be >= 0");
         s.progress_seconds = v.f;
       }},
      {"output.trajectory_every", Kind::Integer, "from trajectory_strain",
       "steps between trajectory frames in run.h5 (0: no trajectory), >= 0",
       [](Scene& s, const Value& v) {
         if (v.i < 0) out_of_range("must be >= 0");
         s.trajectory_every = v.i;
       }},
      {"output.trajectory_strain", Kind::Float, "0.05",
       "strain between trajectory frames (sheared scenes; unsheared: every 1000 steps), > 0",
       [](Scene& s, const Value& v) {
         if (!(v.f > 0.0)) out_of_range("must be > 0");
         s.trajectory_strain = v.f;
       }},
      {"output.observables_every", Kind::Integer, "run.sample_every",
       "steps between stress records in run.h5, a multiple of run.sample_every",
       [](Scene& s, const Value& v) {
         if (v.i < 1) out_of_range("must be >= 1");
         s.observables_every = v.i;
       }},
      {"output.pairs_every", Kind::Integer, "0",
       "steps between pair records (contact and lubrication network) in run.h5 (0: none), >= 0",
       [](Scene& s, const Value& v) {
         if (v.i < 0) out_of_range("must be >= 0");
         s.pairs_every = v.i;
       }},
      {"output.checkpoint_every", Kind::Integer, "0",
       "steps between checkpoints in DIR/checkpoint.h5 (0: only at the end and on SIGTERM), >= 0",
       [](Scene& s, const Value& v) {
         if (v.i < 0) out_of_range("must be >= 0");
         s.checkpoint_every = v.i;
       }},
      {"output.checkpoint_seconds", Kind::Float, "1800",
       "wall-clock seconds between checkpoints (0: none by time), >= 0",
       [](Scene& s, const Value& v) {
         if (!(v.f >= 0.0 && std::isfinite(v.f))) out_of_range("must be a finite number >= 0");
         s.checkpoint_seconds = v.f;
       }},
  };
  return table;
}

const KeySpec* find_key(const std::string& name) {
  for (const auto& k : key_table())
    if (name == k.name) return &k;
  return nullptr;
}

std::string known_keys_hint(const std::string& section) {
  std::string out;
  for (const auto& k : key_table()) {
    const std::string name = k.name;
    if (section.empty() || name.rfind(section + ".", 0) == 0) out += (out.empty() ? "" : ", ") + name;
  }
  return out;
}

/// Converts a TOML value to the key's kind, or explains why it cannot.
Value convert(const KeySpec& key, const toml::value& tv, const std::string& where) {
  Value v;
  auto wrong = [&]() -> SceneError { return SceneError(where + ": " + key.name + " must be " + kind_name(key.kind)); };
  switch (key.kind) {
    case Kind::Integer:
      if (!tv.is_integer()) throw wrong();
      v.i = tv.as_integer();
      break;
    case Kind::Float:
      if (tv.is_floating())
        v.f = tv.as_floating();
      else if (tv.is_integer())
        v.f = static_cast<double>(tv.as_integer());
      else
        throw wrong();
      break;
    case Kind::Boolean:
      if (!tv.is_boolean()) throw wrong();
      v.b = tv.as_boolean();
      break;
    case Kind::String:
      if (!tv.is_string()) throw wrong();
      v.s = tv.as_string().str;
      break;
    case Kind::Float3: {
      if (!tv.is_array() || tv.as_array().size() != 3) throw wrong();
      for (int a = 0; a < 3; ++a) {
        const auto& e = tv.as_array()[static_cast<std::size_t>(a)];
        if (e.is_floating())
          v.v3[a] = e.as_floating();
        else if (e.is_integer())
          v.v3[a] = static_cast<double>(e.as_integer());
        else
          throw wrong();
      }
      break;
    }
  }
  return v;
}

toml::value parse_toml(const std::string& text, const std::string& source) {
  std::istringstream in(text);
  try {
    return toml::parse(in, source);
  } catch (const std::exception& e) {
    throw SceneError(source + ": not valid TOML:\n" + e.what());
  }
}

/// Parses the value of an override: TOML syntax first ("1e-3", "true", "[1,2,3]", "\"a b\""), else a bare string.
toml::value parse_override_value(const std::string& text) {
  try {
    std::istringstream in("v = " + text);
    const toml::value doc = toml::parse(in, "--set");
    return toml::find(doc, "v");
  } catch (const std::exception&) {
    return toml::value(text);
  }
}

/// run.until = "steady" replaces the run's length and its discarded start-up with the steady-state test; the keys of
/// one way must not be given with the other (they would be ignored).
void check_stopping(Scene& s) {
  if (!s.stops_when_steady()) {
    for (const auto& [key, given] :
         {std::pair{"run.target_error", s.target_error.has_value()},
          std::pair{"run.max_strain", s.max_strain.has_value()}, std::pair{"run.min_strain", s.min_strain.has_value()}})
      if (given) throw SceneError(s.source + ": " + key + " needs run.until = \"steady\"");
    return;
  }
  const std::string why =
      " cannot be given with run.until = \"steady\": the run stops when it is steady and "
      "accurate, at the latest at run.max_strain, and the start-up transient is found from the "
      "stresses";
  if (s.strain) throw SceneError(s.source + ": run.strain" + why);
  if (s.steps) throw SceneError(s.source + ": run.steps" + why);
  if (s.discard_strain > 0.0) throw SceneError(s.source + ": run.discard_strain" + why);
  if (s.discard_steps > 0) throw SceneError(s.source + ": run.discard_steps" + why);
  if (!(s.gammadot_hat > 0.0))
    throw SceneError(s.source + ": run.until = \"steady\" needs shear.gammadot_hat > 0 (a sheared scene)");
  if (!s.max_strain) throw SceneError(s.source + ": run.until = \"steady\" needs run.max_strain");
  if (!s.target_error) s.target_error = 0.03;
  if (!s.min_strain) s.min_strain = 1.0;
  if (*s.min_strain >= *s.max_strain)
    throw SceneError(s.source + ": run.min_strain (" + std::to_string(*s.min_strain) +
                     ") must be smaller than run.max_strain (" + std::to_string(*s.max_strain) + ")");
}

/// `strain_given`: box.strain was set in the scene or an override (even to its default).
void check_consistency(Scene& s, bool strain_given) {
  check_stopping(s);
  if (s.h_inner >= s.h_outer)
    throw SceneError(s.source + ": fluid.h_inner (" + std::to_string(s.h_inner) +
                     ") must be smaller than fluid.h_outer (" + std::to_string(s.h_outer) + ")");
  if (s.strain && s.steps) throw SceneError(s.source + ": give run.strain or run.steps, not both");
  if (s.gammadot_hat > 0.0) {
    if (!s.strain && !s.steps && !s.stops_when_steady())
      throw SceneError(s.source + ": a sheared scene needs run.strain (or run.steps, or run.until = \"steady\")");
  } else {
    if (s.strain) throw SceneError(s.source + ": run.strain needs shear.gammadot_hat > 0; use run.steps instead");
    if (!s.steps) throw SceneError(s.source + ": an unsheared scene needs run.steps");
    if (s.discard_strain > 0.0)
      throw SceneError(s.source + ": run.discard_strain needs shear.gammadot_hat > 0; use run.discard_steps");
  }
  if (s.strain && s.discard_strain >= *s.strain)
    throw SceneError(s.source + ": run.discard_strain (" + std::to_string(s.discard_strain) +
                     ") must be smaller than run.strain (" + std::to_string(*s.strain) + ")");
  if (s.steps && s.discard_steps >= *s.steps)
    throw SceneError(s.source + ": run.discard_steps must be smaller than run.steps");
  if (!s.initial_file.empty()) {
    std::ifstream probe(s.initial_file);
    if (!probe) throw SceneError(s.source + ": initial.file '" + s.initial_file + "' cannot be opened");
    // Not a particle CSV (no CSV header): read as a LAMMPS data file, whose box is the one the particles fill.
    s.initial_lammps = !is_particle_csv(s.initial_file);
    if (s.initial_lammps) {
      const std::string why = " must not be given with a LAMMPS data file as initial.file ('" + s.initial_file +
                              "'): the box and its strain come from the file";
      if (s.box_lengths) throw SceneError(s.source + ": box.lengths" + why);
      if (strain_given) throw SceneError(s.source + ": box.strain" + why);
    } else if (!s.box_lengths) {
      throw SceneError(s.source + ": initial.file needs box.lengths (the box the particles fill)");
    }
  }
  if (s.observables_every && *s.observables_every % s.sample_every != 0)
    throw SceneError(s.source + ": output.observables_every (" + std::to_string(*s.observables_every) +
                     ") must be a multiple of run.sample_every (" + std::to_string(s.sample_every) + ")");
  if (s.pairs_every % s.sample_every != 0)
    throw SceneError(s.source + ": output.pairs_every (" + std::to_string(s.pairs_every) +
                     ") must be a multiple of run.sample_every (" + std::to_string(s.sample_every) +
                     "): pair records come from the stress tally of sampling steps");
  if (s.box_lengths && std::abs(s.box_strain * s.box_lengths->y) > 0.5 * s.box_lengths->x)
    throw SceneError(s.source + ": box.strain * Ly must not exceed Lx / 2");
}

}  // namespace

core::SimulationParams Scene::simulation_params(double d_min) const {
  core::SimulationParams p;
  p.contact.kn = 1.0;
  p.contact.kt = kt_over_kn;
  p.contact.mu_p = mu_p;
  p.fluid.eta = eta_hat;
  p.fluid.tangential = tangential_lubrication;
  p.fluid.surface_velocity = surface_velocity;
  p.fluid.h_inner = h_inner;
  p.fluid.h_outer = h_outer;
  p.shear_rate = gammadot_hat;
  p.dt = dt ? *dt : core::automatic_time_step(p.contact, p.fluid, d_min, gammadot_hat).chosen;
  p.skin = skin;
  p.sample_every = static_cast<std::size_t>(sample_every);
  p.max_overlap = max_overlap;
  p.deterministic = deterministic;
  return p;
}

Scene parse_scene(const std::string& text, const std::string& source, const std::vector<std::string>& overrides) {
  Scene scene;
  scene.source = source;
  scene.text = text;
  scene.overrides = overrides;

  // Collect (key -> value, where) from the file, then from the overrides, which win.
  std::map<std::string, std::pair<toml::value, std::string>> given;
  const toml::value doc = parse_toml(text, source);
  if (!doc.is_table()) throw SceneError(source + ": a scene is a TOML table");
  for (const auto& [section, body] : doc.as_table()) {
    if (!body.is_table()) {
      throw SceneError(source + ": top-level key '" + section +
                       "' is not a section; known keys: " + known_keys_hint(""));
    }
    for (const auto& [key, value] : body.as_table()) given[section + "." + key] = {value, source};
  }
  for (const auto& o : overrides) {
    const auto eq = o.find('=');
    if (eq == std::string::npos || eq == 0) throw SceneError("--set '" + o + "': expected section.key=value");
    const std::string name = o.substr(0, eq);
    given[name] = {parse_override_value(o.substr(eq + 1)), "--set " + name};
  }

  for (const auto& [name, entry] : given) {
    const KeySpec* key = find_key(name);
    if (!key) {
      const auto dot = name.find('.');
      const std::string section = dot == std::string::npos ? name : name.substr(0, dot);
      const std::string hint = known_keys_hint(section);
      throw SceneError(
          entry.second + ": unknown key '" + name + "'" +
          (hint.empty() ? "; known keys: " + known_keys_hint("") : "; known keys in [" + section + "]: " + hint));
    }
    const Value v = convert(*key, entry.first, entry.second);
    try {
      key->apply(scene, v);
    } catch (const std::string& why) {
      throw SceneError(entry.second + ": " + name + " " + why);
    }
    // A relative initial.file in a scene file is relative to that file; on the command line, to the working dir.
    if (name == "initial.file" && entry.second == source && !scene.initial_file.empty() &&
        std::filesystem::path(scene.initial_file).is_relative()) {
      scene.initial_file = (std::filesystem::path(source).parent_path() / scene.initial_file).string();
    }
  }
  for (const auto& o : overrides) scene.text += "\n# --set " + o;
  check_consistency(scene, given.count("box.strain") > 0);
  return scene;
}

Scene load_scene(const std::string& path, const std::vector<std::string>& overrides) {
  std::ifstream in(path);
  if (!in) throw SceneError("scene file '" + path + "' cannot be opened");
  std::stringstream buffer;
  buffer << in.rdbuf();
  return parse_scene(buffer.str(), path, overrides);
}

std::int64_t Scene::trajectory_interval(double time_step) const {
  if (trajectory_every) return *trajectory_every;
  if (gammadot_hat > 0.0)
    return std::max<std::int64_t>(1, std::llround(trajectory_strain / (gammadot_hat * time_step)));
  return 1000;
}

std::int64_t Scene::observables_interval() const {
  return observables_every ? *observables_every : sample_every;
}

std::string resolved_scene_toml(const Scene& s, double dt) {
  std::ostringstream out;
  out.precision(17);
  auto quoted = [](const std::string& text) {
    std::string q = "\"";
    for (const char c : text) {
      if (c == '"' || c == '\\') q += '\\';
      q += c;
    }
    return q + "\"";
  };
  auto boolean = [](bool b) { return b ? "true" : "false"; };
  out << "# every key as the run used it (defaults filled in, dt resolved)\n";
  out << "[particles]\ncount = " << s.count << "\nseed = " << s.seed << "\nsize_ratio = " << s.size_ratio << "\n";
  out << "[packing]\nphi = " << s.phi << "\n";
  if (!s.initial_file.empty()) out << "[initial]\nfile = " << quoted(s.initial_file) << "\n";
  out << "[box]\n";
  if (s.box_lengths)
    out << "lengths = [" << s.box_lengths->x << ", " << s.box_lengths->y << ", " << s.box_lengths->z << "]\n";
  if (s.initial_lammps)
    out << "# lengths and strain: from the LAMMPS data file initial.file\n";
  else
    out << "strain = " << s.box_strain << "\n";
  out << "[contact]\nmu_p = " << s.mu_p << "\nkt_over_kn = " << s.kt_over_kn << "\n";
  out << "[fluid]\neta_hat = " << s.eta_hat << "\ntangential = " << boolean(s.tangential_lubrication)
      << "\nsurface_velocity = " << boolean(s.surface_velocity) << "\nh_inner = " << s.h_inner
      << "\nh_outer = " << s.h_outer << "\n";
  out << "[shear]\ngammadot_hat = " << s.gammadot_hat << "\n";
  out << "[run]\n";
  if (s.strain) out << "strain = " << *s.strain << "\n";
  if (s.steps) out << "steps = " << *s.steps << "\n";
  out << "until = " << quoted(s.until) << "\n";
  if (s.stops_when_steady())
    out << "target_error = " << *s.target_error << "\nmax_strain = " << *s.max_strain
        << "\nmin_strain = " << *s.min_strain << "\n";
  if (s.gammadot_hat > 0.0)
    out << "discard_strain = " << s.discard_strain << "\n";
  else
    out << "discard_steps = " << s.discard_steps << "\n";
  out << "dt = " << dt << "\nskin = " << s.skin << "\nsample_every = " << s.sample_every
      << "\nmax_overlap = " << s.max_overlap << "\nprogress_seconds = " << s.progress_seconds << "\n";
  out << "[parallel]\ndeterministic = " << boolean(s.deterministic) << "\ndecomposition = " << quoted(s.decomposition)
      << "\nrebalance_every = " << s.rebalance_every << "\nrebalance_threshold = " << s.rebalance_threshold << "\n";
  out << "[output]\ntrajectory_every = " << s.trajectory_interval(dt)
      << "\nobservables_every = " << s.observables_interval() << "\npairs_every = " << s.pairs_every
      << "\ncheckpoint_every = " << s.checkpoint_every << "\ncheckpoint_seconds = " << s.checkpoint_seconds << "\n";
  return out.str();
}

std::string describe_keys() {
  std::size_t name_width = 0, default_width = 0;
  for (const auto& k : key_table()) {
    name_width = std::max(name_width, std::string(k.name).size());
    default_width = std::max(default_width, std::string(k.default_text).size());
  }
  std::ostringstream out;
  for (const auto& k : key_table()) {
    const std::string name = k.name, def = k.default_text;
    out << name << std::string(name_width + 2 - name.size(), ' ') << def
        << std::string(default_width + 2 - def.size(), ' ') << k.meaning << "\n";
  }
  return out.str();
}

}  // namespace rheodem::io
