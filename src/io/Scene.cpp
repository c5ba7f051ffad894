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
#include "io/InitialFile.hpp"
#include "io/ParticleCsv.hpp"
#include "io/Preflight.hpp"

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

[[noreturn]] void out_of_range(const std::string& what) {
  throw what;
}

/// An integer count of steps in [lo, kMaxSteps]; `range` is the message ("must be an integer in [1, 1e13]").
std::int64_t steps_in(const Value& v, std::int64_t lo, const char* range) {
  if (v.i < lo || v.i > kMaxSteps) out_of_range(range);
  return v.i;
}

/// A number in [lo, hi] (NaN and infinities fail: every bound is finite).
double number_in(const Value& v, double lo, double hi, const char* range) {
  if (!(v.f >= lo && v.f <= hi)) out_of_range(range);
  return v.f;
}

/// A number in (0, hi].
double positive_up_to(const Value& v, double hi, const char* range) {
  if (!(v.f > 0.0 && v.f <= hi)) out_of_range(range);
  return v.f;
}

std::vector<KeySpec> particle_and_box_keys() {
  return {
      {"particles.count", Kind::Integer, "2000",
       "number of spheres N of the random packing, in [2, 1e8] (and what the memory holds: ~2 kB per sphere)",
       [](Scene& s, const Value& v) {
         // Above kMaxParticles check_consistency explains with the memory estimate; here only what cannot be a size.
         if (v.i < 2) out_of_range("must be an integer in [2, 1e8]");
         s.count = static_cast<std::size_t>(v.i);
       }},
      {"particles.seed", Kind::Integer, "1", "seed of the random packing, an integer >= 0",
       [](Scene& s, const Value& v) {
         if (v.i < 0) out_of_range("must be an integer >= 0");
         s.seed = static_cast<std::uint64_t>(v.i);
       }},
      {"particles.size_ratio", Kind::Float, "1.4", "large/small diameter ratio d_l/d_s, in [1, 10]",
       [](Scene& s, const Value& v) { s.size_ratio = number_in(v, 1.0, 10.0, "must lie in [1, 10]"); }},
      {"packing.phi", Kind::Float, "0.5",
       "solid volume fraction of the random packing, 0 < phi < 0.74 (above ~0.64 it starts with overlaps)",
       [](Scene& s, const Value& v) {
         if (!(v.f > 0.0 && v.f < 0.74)) out_of_range("must lie in (0, 0.74)");
         s.phi = v.f;
       }},
      {"initial.file", Kind::String, "\"\"",
       "explicit particles: a particle CSV (its first line after '#' comments is the header "
       "id,diameter,x,y,z,vx,vy,vz,wx,wy,wz; needs box.lengths) or a LAMMPS data file of atom_style sphere (an "
       "'N atoms' header line; box.lengths and box.strain come from its box and must not be given); the content "
       "decides, a name ending in .csv marks a CSV",
       [](Scene& s, const Value& v) { s.initial_file = v.s; }},
      {"box.lengths", Kind::Float3, "cube",
       "box edges [Lx, Ly, Lz] in d_s, each in (0, 1e4] (random packings keep their ratios)",
       [](Scene& s, const Value& v) {
         for (int a = 0; a < 3; ++a)
           if (!(v.v3[a] > 0.0 && v.v3[a] <= kMaxBoxEdge)) out_of_range("must be three numbers in (0, 1e4]");
         s.box_lengths = v.v3;
       }},
      {"box.strain", Kind::Float, "0", "initial box strain xy/Ly, |strain Ly| <= Lx/2",
       [](Scene& s, const Value& v) {
         s.box_strain = number_in(v, -50.0, 50.0, "must satisfy |box.strain * Ly| <= Lx / 2");
       }},
  };
}

std::vector<KeySpec> physics_keys() {
  return {
      {"contact.mu_p", Kind::Float, "1", "Coulomb friction coefficient mu_p, in [0, 100] (0: frictionless)",
       [](Scene& s, const Value& v) { s.mu_p = number_in(v, 0.0, 100.0, "must lie in [0, 100]"); }},
      {"contact.kt_over_kn", Kind::Float, "0.2857142857", "tangential/normal stiffness k_t/k_n, in [0, 10]",
       [](Scene& s, const Value& v) { s.kt_over_kn = number_in(v, 0.0, 10.0, "must lie in [0, 10]"); }},
      {"fluid.eta_hat", Kind::Float, "0",
       "fluid viscosity eta_f / sqrt(k_n rho d), in [0, 100] (0: dry, no lubrication)",
       [](Scene& s, const Value& v) { s.eta_hat = number_in(v, 0.0, 100.0, "must lie in [0, 100]"); }},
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
       [](Scene& s, const Value& v) { s.h_outer = positive_up_to(v, 1.0, "must lie in (0, 1]"); }},
      {"fluid.integration", Kind::String, "\"explicit\"",
       "\"explicit\" (lubrication in the velocity Verlet kicks; it limits dt) or \"implicit\" (backward Euler in "
       "the lubrication, docs/model.md M16; dt from the contacts and the shear alone)",
       [](Scene& s, const Value& v) {
         if (v.s != "explicit" && v.s != "implicit") out_of_range("must be \"explicit\" or \"implicit\"");
         s.integration = v.s;
       }},
      {"fluid.implicit_tolerance", Kind::Float, "1e-3",
       "fluid.integration = \"implicit\": the solve's relative stopping tolerance (docs/model.md M16.4), in "
       "[1e-12, 0.1]",
       [](Scene& s, const Value& v) {
         if (!(v.f >= 1e-12 && v.f <= 0.1)) out_of_range("must lie in [1e-12, 0.1]");
         s.implicit_tolerance = v.f;
       }},
      {"shear.gammadot_hat", Kind::Float, "0", "shear rate gammadot sqrt(rho d^3 / k_n), in [0, 10] (0: no shear)",
       [](Scene& s, const Value& v) { s.gammadot_hat = number_in(v, 0.0, 10.0, "must lie in [0, 10]"); }},
  };
}

std::vector<KeySpec> run_keys() {
  return {
      {"run.strain", Kind::Float, "-", "total strain to run (sheared scenes), in (0, 1e6]",
       [](Scene& s, const Value& v) {
         s.strain = positive_up_to(v, kMaxStrain, "must be a finite number in (0, 1e6]");
       }},
      {"run.steps", Kind::Integer, "-", "number of steps to run (instead of run.strain), in [1, 1e13]",
       [](Scene& s, const Value& v) { s.steps = steps_in(v, 1, "must be an integer in [1, 1e13]"); }},
      {"run.discard_strain", Kind::Float, "0", "start-up strain left out of the averages, >= 0 and < run.strain",
       [](Scene& s, const Value& v) {
         s.discard_strain = number_in(v, 0.0, kMaxStrain, "must be a finite number in [0, 1e6] (and < run.strain)");
       }},
      {"run.discard_steps", Kind::Integer, "0",
       "start-up steps left out of the averages, >= 0 and fewer than the run's steps",
       [](Scene& s, const Value& v) {
         s.discard_steps = steps_in(v, 0, "must be an integer in [0, 1e13] (and below the run's steps)");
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
      {"run.dt", Kind::Float, "automatic", "time step in t0 = sqrt(rho d^3 / k_n), in (0, 1]",
       [](Scene& s, const Value& v) { s.dt = positive_up_to(v, 1.0, "must lie in (0, 1]"); }},
      {"run.skin", Kind::Float, "0.1", "neighbour-list skin in d_s, in (0, 1]",
       [](Scene& s, const Value& v) { s.skin = positive_up_to(v, 1.0, "must lie in (0, 1]"); }},
      {"run.sample_every", Kind::Integer, "50", "steps between stress samples, in [1, 1e13]",
       [](Scene& s, const Value& v) { s.sample_every = steps_in(v, 1, "must be >= 1 (an integer in [1, 1e13])"); }},
      {"run.max_overlap", Kind::Float, "1", "overlap delta/d_ij at which the run stops as unstable, in (0, 2]",
       [](Scene& s, const Value& v) { s.max_overlap = positive_up_to(v, 2.0, "must lie in (0, 2]"); }},
      {"run.progress_seconds", Kind::Float, "5", "seconds between progress lines (0: none), in [0, 1e9]",
       [](Scene& s, const Value& v) {
         s.progress_seconds = number_in(v, 0.0, 1e9, "must be >= 0 (a finite number in [0, 1e9])");
       }},
  };
}

std::vector<KeySpec> parallel_keys() {
  return {
      {"parallel.deterministic", Kind::Boolean, "false",
       "sum pair forces in partner-id order: trajectories independent of memory order and rank count",
       [](Scene& s, const Value& v) { s.deterministic = v.b; }},
      {"parallel.decomposition", Kind::String, "\"cartesian\"",
       "how the box is split over ranks: \"cartesian\" (grid of ranks) or \"metis\" (METIS over cells)",
       [](Scene& s, const Value& v) {
         if (v.s != "cartesian" && v.s != "metis") out_of_range("must be \"cartesian\" or \"metis\"");
         s.decomposition = v.s;
       }},
      {"parallel.rebalance_every", Kind::Integer, "50",
       "metis: neighbour-list rebuilds between load checks, in [1, 1e6]",
       [](Scene& s, const Value& v) {
         if (v.i < 1 || v.i > 1'000'000) out_of_range("must be >= 1 (an integer in [1, 1e6])");
         s.rebalance_every = v.i;
       }},
      {"parallel.rebalance_threshold", Kind::Float, "1.1",
       "metis: re-partition when max/mean work (pair evaluations) per rank exceeds this, in [1, 100]",
       [](Scene& s, const Value& v) {
         s.rebalance_threshold = number_in(v, 1.0, 100.0, "must be >= 1 (a finite number in [1, 100])");
       }},
  };
}

std::vector<KeySpec> output_keys() {
  return {
      {"output.trajectory_every", Kind::Integer, "from trajectory_strain",
       "steps between trajectory frames in run.h5 (0: no trajectory), in [0, 1e13]",
       [](Scene& s, const Value& v) { s.trajectory_every = steps_in(v, 0, "must be >= 0 (an integer in [0, 1e13])"); }},
      {"output.trajectory_strain", Kind::Float, "0.05",
       "strain between trajectory frames (sheared scenes; unsheared: every 1000 steps), in (0, 1e6]",
       [](Scene& s, const Value& v) {
         s.trajectory_strain = positive_up_to(v, kMaxStrain, "must be > 0 (a finite number in (0, 1e6])");
       }},
      {"output.observables_every", Kind::Integer, "run.sample_every",
       "steps between stress records in run.h5, a multiple of run.sample_every, in [1, 1e13]",
       [](Scene& s, const Value& v) {
         s.observables_every = steps_in(v, 1, "must be >= 1 (an integer in [1, 1e13])");
       }},
      {"output.pairs_every", Kind::Integer, "0",
       "steps between pair records (contact and lubrication network) in run.h5 (0: none), in [0, 1e13]",
       [](Scene& s, const Value& v) { s.pairs_every = steps_in(v, 0, "must be >= 0 (an integer in [0, 1e13])"); }},
      {"output.checkpoint_every", Kind::Integer, "0",
       "steps between checkpoints in DIR/checkpoint.h5 (0: only at the end and on SIGTERM), in [0, 1e13]",
       [](Scene& s, const Value& v) { s.checkpoint_every = steps_in(v, 0, "must be >= 0 (an integer in [0, 1e13])"); }},
      {"output.checkpoint_seconds", Kind::Float, "1800",
       "wall-clock seconds between checkpoints (0: none by time), in [0, 1e9]",
       [](Scene& s, const Value& v) {
         s.checkpoint_seconds = number_in(v, 0.0, 1e9, "must be a finite number >= 0 (in [0, 1e9])");
       }},
  };
}

const std::vector<KeySpec>& key_table() {
  static const std::vector<KeySpec> table = [] {
    std::vector<KeySpec> all;
    for (auto&& group : {particle_and_box_keys(), physics_keys(), run_keys(), parallel_keys(), output_keys()})
      all.insert(all.end(), group.begin(), group.end());
    return all;
  }();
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

std::string known_sections() {
  std::vector<std::string> sections;
  for (const auto& k : key_table()) {
    const std::string name = k.name;
    const std::string section = name.substr(0, name.find('.'));
    if (std::find(sections.begin(), sections.end(), section) == sections.end()) sections.push_back(section);
  }
  std::string out;
  for (const auto& section : sections) out += (out.empty() ? "" : ", ") + section;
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

/// Where each given key came from: the scene file (`source`) or an override ("--set key").
using GivenKeys = std::map<std::string, std::pair<toml::value, std::string>>;

bool from_override(const GivenKeys& given, const std::string& key) {
  const auto it = given.find(key);
  return it != given.end() && it->second.second.rfind("--set", 0) == 0;
}

/// With explicit particles the random packing's keys would be ignored. One from the scene file is replaced as a
/// whole by an initial.file override; otherwise seed and size_ratio are errors, and count and phi must agree with
/// the file (flagged here, compared when it is read: io/InitialFile.hpp).
void check_packing_keys_with_file(Scene& s, const GivenKeys& given) {
  const bool file_overrides = from_override(given, "initial.file");
  for (const char* key : {"particles.count", "packing.phi", "particles.seed", "particles.size_ratio"}) {
    const auto it = given.find(key);
    if (it == given.end() || (file_overrides && !from_override(given, key))) continue;
    const std::string name = key;
    if (name == "particles.count") {
      s.count_must_match_file = true;
    } else if (name == "packing.phi") {
      s.phi_must_match_file = true;
    } else {
      throw SceneError(it->second.second + ": " + name + " is given with initial.file '" + s.initial_file +
                       "', where it would be ignored: the particles and their diameters come from the file; remove " +
                       name);
    }
  }
}

/// initial.file: a readable regular file whose format its content decides (io/InitialFile.hpp), with the box keys
/// that format needs. `strain_given`: box.strain was set in the scene or an override (even to its default).
void check_initial_file(Scene& s, bool strain_given) {
  try {
    const InitialFormatChoice choice = detect_initial_format(s.initial_file);
    s.initial_lammps = choice.format == InitialFormat::LammpsData;
    s.initial_format_reason = choice.reason;
  } catch (const SceneError& e) {
    throw SceneError(s.source + ": " + e.what());
  }
  if (s.initial_lammps) {
    const std::string why = " must not be given with a LAMMPS data file as initial.file ('" + s.initial_file + "', " +
                            s.initial_format_reason + "): the box and its strain come from the file";
    if (s.box_lengths) throw SceneError(s.source + ": box.lengths" + why);
    if (strain_given) throw SceneError(s.source + ": box.strain" + why);
  } else if (!s.box_lengths) {
    throw SceneError(s.source +
                     ": initial.file needs box.lengths (the box the particles fill; read as a particle CSV, " +
                     s.initial_format_reason + ")");
  }
}

void check_run_keys(const Scene& s) {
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
    throw SceneError(s.source + ": run.discard_steps (" + std::to_string(s.discard_steps) +
                     ") must be smaller than run.steps (" + std::to_string(*s.steps) + ")");
}

void check_output_keys(const Scene& s) {
  if (s.observables_every && *s.observables_every % s.sample_every != 0)
    throw SceneError(s.source + ": output.observables_every (" + std::to_string(*s.observables_every) +
                     ") must be a multiple of run.sample_every (" + std::to_string(s.sample_every) + ")");
  if (s.pairs_every % s.sample_every != 0)
    throw SceneError(s.source + ": output.pairs_every (" + std::to_string(s.pairs_every) +
                     ") must be a multiple of run.sample_every (" + std::to_string(s.sample_every) +
                     "): pair records come from the stress tally of sampling steps");
}

void check_consistency(Scene& s, const GivenKeys& given) {
  if (s.h_inner >= s.h_outer)
    throw SceneError(s.source + ": fluid.h_inner (" + std::to_string(s.h_inner) +
                     ") must be smaller than fluid.h_outer (" + std::to_string(s.h_outer) + ")");
  if (s.count > static_cast<std::size_t>(kMaxParticles)) {
    std::ostringstream msg;
    msg << s.source << ": particles.count = " << s.count << " must be an integer in [2, 1e8]: a run of that many "
        << "spheres needs about " << format_bytes(estimated_bytes_per_process(s.count, s, 1))
        << " of memory on one rank (estimate: " << format_bytes(estimated_bytes_per_process(s.count, s, 1) / s.count)
        << " per sphere for the packing, particle store, neighbour list, halo and contact history), and the random "
        << "packing is made serially";
    throw SceneError(msg.str());
  }
  check_stopping(s);
  check_run_keys(s);
  if (!s.initial_file.empty()) {
    check_initial_file(s, given.count("box.strain") > 0);
    check_packing_keys_with_file(s, given);
  }
  check_output_keys(s);
  if (s.box_lengths && std::abs(s.box_strain * s.box_lengths->y) > 0.5 * s.box_lengths->x)
    throw SceneError(s.source + ": box.strain * Ly must not exceed Lx / 2");
}

/// The sections and keys of the scene file, then the overrides, which win; the same key twice among the overrides
/// is an error (one would silently lose). A section of the file that no key knows is an error even when empty.
GivenKeys collect_given_keys(const std::string& text, const std::string& source,
                             const std::vector<std::string>& overrides) {
  GivenKeys given;
  const toml::value doc = parse_toml(text, source);
  if (!doc.is_table()) throw SceneError(source + ": a scene is a TOML table");
  for (const auto& [section, body] : doc.as_table()) {
    if (!body.is_table()) {
      throw SceneError(source + ": top-level key '" + section +
                       "' is not a section; known keys: " + known_keys_hint(""));
    }
    if (body.as_table().empty() && known_keys_hint(section).empty())
      throw SceneError(source + ": unknown section [" + section + "]; known sections: " + known_sections());
    for (const auto& [key, value] : body.as_table()) given[section + "." + key] = {value, source};
  }
  std::map<std::string, std::string> first_override;
  for (const auto& o : overrides) {
    const auto eq = o.find('=');
    if (eq == std::string::npos || eq == 0) throw SceneError("--set '" + o + "': expected section.key=value");
    const std::string name = o.substr(0, eq);
    const auto [earlier, inserted] = first_override.emplace(name, o);
    if (!inserted)
      throw SceneError("--set " + name + " is given twice ('" + earlier->second + "' and '" + o +
                       "'): give each key once");
    given[name] = {parse_override_value(o.substr(eq + 1)), "--set " + name};
  }
  return given;
}

}  // namespace

core::SimulationParams Scene::simulation_params(double d_min) const {
  core::SimulationParams p;
  p.contact.kn = 1.0;
  p.contact.kt = kt_over_kn;
  p.contact.mu_p = mu_p;
  p.lubrication.eta = eta_hat;
  p.lubrication.tangential = tangential_lubrication;
  p.lubrication.surface_velocity = surface_velocity;
  p.lubrication.h_inner = h_inner;
  p.lubrication.h_outer = h_outer;
  p.lubrication.implicit = integration == "implicit";
  p.lubrication.implicit_tolerance = implicit_tolerance;
  p.shear_rate = gammadot_hat;
  p.dt = dt ? *dt : core::automatic_time_step(p.contact, p.lubrication, d_min, gammadot_hat).chosen;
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

  const GivenKeys given = collect_given_keys(text, source, overrides);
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
  check_consistency(scene, given);
  return scene;
}

Scene load_scene(const std::string& path, const std::vector<std::string>& overrides) {
  // A directory opens as an empty stream on Linux, and an empty scene is valid TOML: refuse anything but a file.
  std::error_code error;
  const auto status = std::filesystem::status(path, error);
  if (std::filesystem::is_directory(status))
    throw SceneError("scene file '" + path + "' is a directory, not a scene (TOML) file");
  if (std::filesystem::exists(status) && !std::filesystem::is_regular_file(status))
    throw SceneError("scene file '" + path + "' is not a regular file (a device, pipe or socket)");
  std::ifstream in(path);
  if (!in) throw SceneError("scene file '" + path + "' cannot be opened");
  std::stringstream buffer;
  buffer << in.rdbuf();
  return parse_scene(buffer.str(), path, overrides);
}

void check_run_length(const Scene& scene, std::int64_t n_steps, double dt) {
  auto text = [](double v) {
    std::ostringstream out;
    out << v;
    return out.str();
  };
  const std::string length = std::to_string(n_steps) + " steps" +
                             (scene.strain ? " (run.strain " + text(*scene.strain) + " at shear.gammadot_hat " +
                                                 text(scene.gammadot_hat) + " and dt " + text(dt) + ")"
                                           : std::string());
  if (scene.discard_steps >= n_steps)
    throw SceneError(scene.source + ": run.discard_steps (" + std::to_string(scene.discard_steps) +
                     ") must be smaller than the run length, " + length + ": nothing would be left to average");
  const double run_strain = static_cast<double>(n_steps) * scene.gammadot_hat * dt;
  if (scene.gammadot_hat > 0.0 && scene.discard_strain >= run_strain)
    throw SceneError(scene.source + ": run.discard_strain (" + text(scene.discard_strain) +
                     ") must be smaller than the run's strain, " + text(run_strain) + " in " + length +
                     ": nothing would be left to average");
}

std::int64_t Scene::trajectory_interval(double time_step) const {
  if (trajectory_every) return *trajectory_every;
  if (gammadot_hat > 0.0) {
    // Clamped before rounding: llround of a value beyond the int64 range is undefined (it gave 1, a frame a step).
    // An interval beyond any run length (kMaxSteps) means the first frame only, as intended.
    const double interval = trajectory_strain / (gammadot_hat * time_step);
    return std::llround(std::clamp(interval, 1.0, static_cast<double>(kMaxSteps)));
  }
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
  // With explicit particles the packing keys do not apply, and giving them with initial.file is an error.
  if (s.initial_file.empty()) {
    out << "[particles]\ncount = " << s.count << "\nseed = " << s.seed << "\nsize_ratio = " << s.size_ratio << "\n";
    out << "[packing]\nphi = " << s.phi << "\n";
  } else {
    out << "# [particles], [packing]: the particles come from initial.file\n";
    out << "[initial]\nfile = " << quoted(s.initial_file) << "\n";
  }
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
      << "\nh_outer = " << s.h_outer << "\nintegration = " << quoted(s.integration)
      << "\nimplicit_tolerance = " << s.implicit_tolerance << "\n";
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
