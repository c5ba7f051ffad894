#include "io/Sweep.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <sstream>
#include <toml.hpp>

#include "io/Scene.hpp"

namespace rheodem::io {

namespace {

namespace fs = std::filesystem;

/// The most runs one sweep may expand into: far beyond any campaign, small enough to stop a typo (points = 1e9).
constexpr std::size_t kMaxRuns = 1'000'000;

[[noreturn]] void fail(const std::string& where, const std::string& why) {
  throw SceneError(where + ": " + why);
}

/// Shortest text that reads back to `v`; with `keep_float` an integral value keeps a ".0" so TOML reads a float.
std::string number_text(double v, bool keep_float) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, v);
  std::string text(buffer, result.ptr);
  if (keep_float && text.find_first_of(".e") == std::string::npos) text += ".0";
  return text;
}

/// A computed value (range point, coupling) rounded to 12 significant digits, so that 10^(log10(1e-4) + 1) is 1e-3
/// and not 0.0010000000000000002: what a person would have typed.
double tidy(double v) {
  if (!std::isfinite(v) || v == 0.0) return v;
  char buffer[40];
  std::snprintf(buffer, sizeof buffer, "%.12g", v);
  return std::strtod(buffer, nullptr);
}

SweepValue computed_value(double v) {
  // Integral values are written as TOML integers, which the scene parser takes for integer and float keys alike.
  return {number_text(v, false), v, number_text(v, false)};
}

std::string toml_string(const std::string& text) {
  std::string q = "\"";
  for (const char c : text) {
    if (c == '"' || c == '\\') q += '\\';
    if (c == '\n') {
      q += "\\n";
      continue;
    }
    q += c;
  }
  return q + "\"";
}

/// Letters, digits and . + - stay; anything else in a run name becomes '-'.
std::string name_safe(const std::string& text) {
  std::string out = text;
  for (char& c : out)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '.' && c != '+' && c != '-') c = '-';
  return out;
}

/// A TOML value from a sweep or base scene as a SweepValue (relative file names resolved against `dir`).
SweepValue value_of(const toml::value& v, const std::string& key, const fs::path& dir, const std::string& where) {
  SweepValue out;
  if (v.is_boolean()) {
    out.literal = out.label = v.as_boolean() ? "true" : "false";
  } else if (v.is_integer()) {
    out.number = static_cast<double>(v.as_integer());
    out.literal = out.label = std::to_string(v.as_integer());
  } else if (v.is_floating()) {
    out.number = v.as_floating();
    out.literal = number_text(v.as_floating(), true);
    out.label = number_text(v.as_floating(), false);
  } else if (v.is_string()) {
    std::string s = v.as_string().str;
    // A relative initial.file is relative to the file that names it; the run's scene lives elsewhere.
    if (key == "initial.file" && !s.empty() && fs::path(s).is_relative()) s = fs::absolute(dir / s).string();
    out.literal = toml_string(s);
    out.label = name_safe(fs::path(s).filename().string());
  } else if (v.is_array()) {
    for (const auto& element : v.as_array()) {
      const SweepValue e = value_of(element, key, dir, where);
      out.literal += (out.literal.empty() ? "" : ", ") + e.literal;
      out.label += (out.label.empty() ? "" : "x") + e.label;
    }
    out.literal = "[" + out.literal + "]";
  } else {
    fail(where, key + ": only numbers, strings, booleans and arrays of them can be scene values");
  }
  return out;
}

bool is_range(const toml::value& v) {
  if (!v.is_table()) return false;
  for (const char* k : {"from", "to", "points", "scale"})
    if (v.as_table().count(k)) return true;
  return false;
}

double range_number(const toml::table& t, const char* name, const std::string& where) {
  const auto it = t.find(name);
  if (it == t.end()) fail(where, std::string("a range needs '") + name + "'");
  if (it->second.is_integer()) return static_cast<double>(it->second.as_integer());
  if (!it->second.is_floating() || !std::isfinite(it->second.as_floating()))
    fail(where, std::string("range '") + name + "' must be a finite number");
  return it->second.as_floating();
}

/// `{ from = a, to = b, points = n, scale = "linear" | "log" }`: n values from a to b, both included.
std::vector<SweepValue> range_values(const toml::table& t, const std::string& where) {
  for (const auto& [k, v] : t)
    if (k != "from" && k != "to" && k != "points" && k != "scale")
      fail(where, "unknown range key '" + k + "'; a range is { from = A, to = B, points = N, scale = \"log\" }");
  const double from = range_number(t, "from", where), to = range_number(t, "to", where);
  const auto points = t.find("points");
  if (points == t.end() || !points->second.is_integer()) fail(where, "a range needs an integer 'points'");
  const std::int64_t n = points->second.as_integer();
  if (n < 1) fail(where, "a range needs points >= 1 (got " + std::to_string(n) + ")");
  if (static_cast<std::size_t>(n) > kMaxRuns) fail(where, "a range of " + std::to_string(n) + " points is too many");
  std::string scale = "linear";
  if (t.count("scale")) {
    if (!t.at("scale").is_string()) fail(where, "range 'scale' must be \"linear\" or \"log\"");
    scale = t.at("scale").as_string().str;
  }
  if (scale != "linear" && scale != "log")
    fail(where, "range 'scale' must be \"linear\" or \"log\", not \"" + scale + "\"");
  const bool log = scale == "log";
  if (log && !(from > 0.0 && to > 0.0))
    fail(where, "a log range needs positive ends (from = " + number_text(from, false) +
                    ", to = " + number_text(to, false) + ")");
  if (n == 1 && from != to) fail(where, "a range of 1 point needs from = to");
  std::vector<SweepValue> values;
  for (std::int64_t k = 0; k < n; ++k) {
    const double f = n == 1 ? 0.0 : static_cast<double>(k) / static_cast<double>(n - 1);
    double v = log ? std::exp(std::log(from) + f * (std::log(to) - std::log(from))) : from + f * (to - from);
    if (k == 0) v = from;
    if (k == n - 1) v = to;
    values.push_back(computed_value(tidy(v)));
  }
  return values;
}

/// A table entry flattened to its full key, with its place in the file (tables have no order in toml11).
struct Entry {
  std::string key;
  toml::value value;
  std::uint_least32_t line = 0, column = 0;
};

/// `[section]` bodies flattened to "a.b" keys: `a.b = v`, `a = { b = v }` and `"a.b" = v` alike; in file order.
/// With `ranges`, a table holding from/to/points/scale is a value (a range), not a level.
std::vector<Entry> flatten(const toml::value& table, const std::string& where, bool ranges) {
  std::vector<Entry> out;
  for (const auto& [k1, v1] : table.as_table()) {
    if (!v1.is_table() || (ranges && is_range(v1)) || k1.find('.') != std::string::npos) {
      out.push_back({k1, v1, v1.location().line(), v1.location().column()});
      continue;
    }
    for (const auto& [k2, v2] : v1.as_table()) {
      if (v2.is_table() && !(ranges && is_range(v2))) fail(where, "'" + k1 + "." + k2 + "' is nested too deeply");
      out.push_back({k1 + "." + k2, v2, v2.location().line(), v2.location().column()});
    }
  }
  std::sort(out.begin(), out.end(),
            [](const Entry& a, const Entry& b) { return a.line != b.line ? a.line < b.line : a.column < b.column; });
  return out;
}

std::string section_hint(const std::string& key) {
  const std::string section = key.substr(0, key.find('.'));
  std::string hint;
  for (const auto& k : scene_keys())
    if (k.rfind(section + ".", 0) == 0) hint += (hint.empty() ? "" : ", ") + k;
  return hint.empty() ? "; `rheodem keys` lists them" : "; known keys in [" + section + "]: " + hint;
}

void check_scene_key(const std::string& key, const std::string& where) {
  const auto& keys = scene_keys();
  if (std::find(keys.begin(), keys.end(), key) == keys.end())
    fail(where, "unknown scene key '" + key + "'" + section_hint(key));
}

toml::value parse_toml_file(const std::string& path, const std::string& what) {
  std::ifstream probe(path);
  if (!probe) throw SceneError(what + " '" + path + "' cannot be opened");
  try {
    return toml::parse(path);
  } catch (const std::exception& e) {
    throw SceneError(path + ": not valid TOML:\n" + e.what());
  }
}

}  // namespace

std::string shortest_number(double v) {
  return number_text(v, false);
}

const std::vector<std::string>& scene_keys() {
  static const std::vector<std::string> keys = [] {
    std::vector<std::string> out;
    std::istringstream in(describe_keys());
    std::string line;
    while (std::getline(in, line))
      if (!line.empty()) out.push_back(line.substr(0, line.find(' ')));
    return out;
  }();
  return keys;
}

std::string scene_hash(const std::string& text) {
  std::uint64_t h = 14695981039346656037ull;
  for (const char c : text) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ull;
  }
  char buffer[17];
  std::snprintf(buffer, sizeof buffer, "%016llx", static_cast<unsigned long long>(h));
  return buffer;
}

namespace {

std::vector<SweepValue> axis_values(const Entry& e, const fs::path& dir, const std::string& where) {
  std::vector<SweepValue> values;
  if (is_range(e.value)) {
    values = range_values(e.value.as_table(), where);
  } else if (e.value.is_array()) {
    for (const auto& v : e.value.as_array()) values.push_back(value_of(v, e.key, dir, where));
  } else {
    fail(where, "an axis is a list [a, b, ...] or a range { from = A, to = B, points = N, scale = \"log\" }");
  }
  if (values.empty()) fail(where, "the axis has no values");
  std::set<std::string> seen;
  for (const auto& v : values)
    if (!seen.insert(v.literal).second) fail(where, "the value " + v.literal + " appears twice");
  return values;
}

/// Orders the couplings so that each comes after the couplings it reads; a loop is an error naming it.
std::vector<SweepCoupling> order_couplings(std::vector<SweepCoupling> couplings, const std::string& file) {
  std::map<std::string, const SweepCoupling*> by_key;
  for (const auto& c : couplings) by_key[c.key] = &c;
  std::vector<SweepCoupling> ordered;
  std::map<std::string, int> mark;  // 1: on the current path, 2: placed
  std::vector<std::string> path;
  std::function<void(const SweepCoupling&)> visit = [&](const SweepCoupling& c) {
    if (mark[c.key] == 2) return;
    if (mark[c.key] == 1) {
      std::string loop;
      for (auto it = std::find(path.begin(), path.end(), c.key); it != path.end(); ++it) loop += *it + " -> ";
      fail(file, "[couplings] form a loop: " + loop + c.key);
    }
    mark[c.key] = 1;
    path.push_back(c.key);
    for (const auto& name : c.expression.names())
      if (by_key.count(name)) visit(*by_key.at(name));
    path.pop_back();
    mark[c.key] = 2;
    ordered.push_back(c);
  };
  for (const auto& c : couplings) visit(c);
  return ordered;
}

void parse_seeds(const toml::value& doc, SweepSpec& spec) {
  const bool has_count = doc.as_table().count("realisations") > 0, has_list = doc.as_table().count("seeds") > 0;
  if (has_count && has_list) fail(spec.file, "give realisations or seeds, not both");
  if (has_count) {
    const auto& r = doc.as_table().at("realisations");
    if (!r.is_integer() || r.as_integer() < 1) fail(spec.file, "realisations must be an integer >= 1");
    if (static_cast<std::size_t>(r.as_integer()) > kMaxRuns) fail(spec.file, "realisations is too large");
    for (std::int64_t s = 1; s <= r.as_integer(); ++s) spec.seeds.push_back(s);
  }
  if (has_list) {
    const auto& list = doc.as_table().at("seeds");
    if (!list.is_array() || list.as_array().empty()) fail(spec.file, "seeds must be a non-empty list of integers");
    for (const auto& s : list.as_array()) {
      if (!s.is_integer() || s.as_integer() < 0) fail(spec.file, "seeds must be integers >= 0");
      if (std::find(spec.seeds.begin(), spec.seeds.end(), s.as_integer()) != spec.seeds.end())
        fail(spec.file, "seed " + std::to_string(s.as_integer()) + " appears twice");
      spec.seeds.push_back(s.as_integer());
    }
  }
  if (doc.as_table().count("seed_key")) {
    const auto& k = doc.as_table().at("seed_key");
    if (!k.is_string()) fail(spec.file, "seed_key must be a string naming a scene key");
    spec.seed_key = k.as_string().str;
    check_scene_key(spec.seed_key, spec.file + ": seed_key");
  }
}

void parse_axes_and_set(const toml::value& doc, SweepSpec& spec, const fs::path& dir) {
  const auto& top = doc.as_table();
  if (top.count("set")) {
    if (!top.at("set").is_table()) fail(spec.file, "[set] must be a table of scene keys");
    for (const auto& e : flatten(top.at("set"), spec.file + ": [set]", false)) {
      const std::string where = spec.file + ": [set] " + e.key;
      check_scene_key(e.key, spec.file + ": [set]");
      spec.fixed.emplace_back(e.key, value_of(e.value, e.key, dir, where));
    }
  }
  if (top.count("axes")) {
    if (!top.at("axes").is_table()) fail(spec.file, "[axes] must be a table of scene keys or parameters");
    for (const auto& e : flatten(top.at("axes"), spec.file + ": [axes]", true)) {
      if (e.key.find('.') != std::string::npos) check_scene_key(e.key, spec.file + ": [axes]");
      spec.axes.push_back({e.key, axis_values(e, dir, spec.file + ": [axes] " + e.key)});
    }
  }
}

void parse_couplings(const toml::value& doc, SweepSpec& spec) {
  const auto& top = doc.as_table();
  if (!top.count("couplings")) return;
  if (!top.at("couplings").is_table()) fail(spec.file, "[couplings] must be a table of key = \"expression\"");
  std::vector<SweepCoupling> couplings;
  for (const auto& e : flatten(top.at("couplings"), spec.file + ": [couplings]", false)) {
    const std::string where = spec.file + ": [couplings] " + e.key;
    if (!e.value.is_string()) fail(where, "a coupling is an expression in quotes, e.g. \"St * fluid.eta_hat\"");
    if (e.key.find('.') != std::string::npos) check_scene_key(e.key, spec.file + ": [couplings]");
    try {
      couplings.push_back({e.key, Expression::parse(e.value.as_string().str)});
    } catch (const ExpressionError& err) {
      fail(where, err.what());
    }
  }
  spec.couplings = order_couplings(std::move(couplings), spec.file);
}

/// A key is given by one of axes, [set], couplings and seeds only; parameters must be read by some coupling.
void check_roles(const SweepSpec& spec) {
  std::map<std::string, std::string> role;
  auto claim = [&](const std::string& key, const std::string& what) {
    const auto [it, fresh] = role.emplace(key, what);
    if (!fresh) fail(spec.file, key + " is given both as " + it->second + " and as " + what);
  };
  for (const auto& a : spec.axes) claim(a.key, "an axis");
  for (const auto& s : spec.fixed) claim(s.first, "a [set] key");
  for (const auto& c : spec.couplings) claim(c.key, "a coupling");
  if (!spec.seeds.empty()) claim(spec.seed_key, "the seed key of the realisations");
  std::set<std::string> read;
  for (const auto& c : spec.couplings) read.insert(c.expression.names().begin(), c.expression.names().end());
  for (const auto& [key, what] : role)
    if (key.find('.') == std::string::npos && !read.count(key))
      fail(spec.file, what + " '" + key +
                          "' is neither a scene key (section.key) nor read by any coupling; `rheodem keys` lists "
                          "the scene keys");
}

}  // namespace

SweepSpec parse_sweep(const std::string& path) {
  SweepSpec spec;
  spec.file = path;
  spec.name = fs::path(path).stem().string();
  const toml::value doc = parse_toml_file(path, "sweep file");
  const fs::path dir = fs::absolute(path).parent_path();
  for (const auto& [key, value] : doc.as_table()) {
    static const std::set<std::string> known = {"base", "realisations", "seeds",    "seed_key",
                                                "set",  "axes",         "couplings"};
    if (!known.count(key))
      fail(path, "unknown entry '" + key +
                     "'; a sweep file has base, realisations or seeds, seed_key, [set], "
                     "[axes] and [couplings]");
  }
  if (!doc.as_table().count("base") || !doc.as_table().at("base").is_string())
    fail(path, "base = \"SCENE.toml\" (the base scene, relative to the sweep file) is missing");
  spec.base_scene = fs::absolute(dir / doc.as_table().at("base").as_string().str).lexically_normal().string();
  parse_seeds(doc, spec);
  parse_axes_and_set(doc, spec, dir);
  parse_couplings(doc, spec);
  check_roles(spec);
  return spec;
}

namespace {

/// The base scene as key -> value, and the scene text of a run with its settings on top.
class SceneWriter {
 public:
  explicit SceneWriter(const std::string& base_path) {
    const toml::value doc = parse_toml_file(base_path, "base scene");
    const fs::path dir = fs::path(base_path).parent_path();
    for (const auto& [section, body] : doc.as_table())
      if (!body.is_table()) fail(base_path, "top-level key '" + section + "' is not a section");
    for (const auto& e : flatten(doc, base_path, false)) {
      check_scene_key(e.key, base_path);
      base_.emplace(e.key, value_of(e.value, e.key, dir, base_path + ": " + e.key));
    }
  }

  const std::map<std::string, SweepValue>& base() const { return base_; }

  /// Every key of the base scene and the settings, sections and keys in `rheodem keys` order.
  std::string text(const std::string& header, const std::vector<Setting>& settings) const {
    std::map<std::string, std::string> value = literals(settings);
    std::ostringstream out;
    out << header;
    std::string section;
    for (const auto& key : scene_keys()) {
      const auto it = value.find(key);
      if (it == value.end()) continue;
      const std::string s = key.substr(0, key.find('.'));
      if (s != section) out << "[" << (section = s) << "]\n";
      out << key.substr(key.find('.') + 1) << " = " << it->second << "\n";
    }
    return out.str();
  }

 private:
  std::map<std::string, std::string> literals(const std::vector<Setting>& settings) const {
    std::map<std::string, std::string> value;
    for (const auto& [k, v] : base_) value[k] = v.literal;
    for (const auto& [k, v] : settings) value[k] = v.literal;
    return value;
  }
  std::map<std::string, SweepValue> base_;
};

/// The value of every coupling for one run, in evaluation order; `known` holds what they may read.
std::vector<Setting> evaluate_couplings(const SweepSpec& spec, std::map<std::string, SweepValue> known,
                                        const std::string& where) {
  std::vector<Setting> out;
  for (const auto& c : spec.couplings) {
    double v = 0.0;
    try {
      v = c.expression.evaluate([&](const std::string& name) {
        const auto it = known.find(name);
        if (it == known.end())
          throw SceneError(name + " is not an axis, a coupling, a [set] key or a key of the base scene");
        if (!it->second.number) throw SceneError(name + " (" + it->second.literal + ") is not a number");
        return *it->second.number;
      });
    } catch (const SceneError& e) {
      fail(where, "[couplings] " + c.key + " = \"" + c.expression.text() + "\": " + e.what());
    }
    if (!std::isfinite(v))
      fail(where, "[couplings] " + c.key + " = \"" + c.expression.text() + "\" is " + number_text(v, false));
    const SweepValue value = computed_value(tidy(v));
    known[c.key] = value;
    out.emplace_back(c.key, value);
  }
  return out;
}

/// What each axis is called in run names: the key's last part (`phi`), or the whole key with '_' for '.' where two
/// axes share a last part.
std::vector<std::string> axis_labels(const SweepSpec& spec) {
  std::vector<std::string> labels;
  std::map<std::string, int> uses;
  for (const auto& a : spec.axes) ++uses[a.key.substr(a.key.rfind('.') + 1)];
  for (const auto& a : spec.axes) {
    std::string label = a.key.substr(a.key.rfind('.') + 1);
    if (uses[label] > 1) {
      label = a.key;
      std::replace(label.begin(), label.end(), '.', '_');
    }
    labels.push_back(label);
  }
  return labels;
}

std::size_t count_points(const SweepSpec& spec) {
  std::size_t points = 1;
  for (const auto& a : spec.axes) {
    if (points > kMaxRuns / a.values.size()) fail(spec.file, "the axes give more than 1e6 state points");
    points *= a.values.size();
  }
  const std::size_t seeds = std::max<std::size_t>(1, spec.seeds.size());
  if (points > kMaxRuns / seeds) fail(spec.file, "the sweep gives more than 1e6 runs");
  return points;
}

}  // namespace

namespace {

/// State point `p`: the axes' values (the last axis varying fastest) and its name.
SweepRun state_point(const SweepSpec& spec, const std::vector<std::string>& labels, std::size_t p) {
  SweepRun point;
  point.point = p;
  std::size_t rest = p;
  for (std::size_t a = spec.axes.size(); a-- > 0;) {
    const auto& axis = spec.axes[a];
    point.coordinates.insert(point.coordinates.begin(), {axis.key, axis.values[rest % axis.values.size()]});
    rest /= axis.values.size();
  }
  for (std::size_t a = 0; a < spec.axes.size(); ++a)
    point.point_name += (a ? "_" : "") + labels[a] + "=" + name_safe(point.coordinates[a].second.label);
  if (point.point_name.empty()) point.point_name = "base";
  return point;
}

/// The run's settings ([set], scene axes, couplings, seed, in that order) and its scene, checked by the scene parser.
void resolve_run(SweepRun& run, const SweepSpec& spec, const SceneWriter& writer) {
  const std::string where = spec.file + ", run " + run.name;
  std::map<std::string, SweepValue> known = writer.base();  // what couplings may read
  for (const auto& s : spec.fixed) known[s.first] = s.second;
  for (const auto& c : run.coordinates) known[c.first] = c.second;
  if (run.seed) known[spec.seed_key] = computed_value(static_cast<double>(*run.seed));
  auto is_scene_key = [](const Setting& s) { return s.first.find('.') != std::string::npos; };
  run.settings = spec.fixed;
  for (const auto& c : run.coordinates)
    if (is_scene_key(c)) run.settings.push_back(c);
  for (auto& c : evaluate_couplings(spec, known, where))
    if (is_scene_key(c)) run.settings.push_back(std::move(c));
  if (run.seed) run.settings.emplace_back(spec.seed_key, known[spec.seed_key]);
  std::string header = "# Run " + run.name + " of a rheodem sweep: its base scene with\n";
  for (const auto& [k, v] : run.settings) header += "#   " + k + " = " + v.literal + "\n";
  header += "# (written by `rheodem sweep`; `rheodem run` reads it as any scene)\n";
  run.scene_text = writer.text(header, run.settings);
  run.scene_hash = scene_hash(run.scene_text);
  parse_scene(run.scene_text, where, {});  // every check `rheodem run` makes of a scene, before anything runs
}

}  // namespace

std::vector<SweepRun> expand_sweep(const SweepSpec& spec) {
  const SceneWriter writer(spec.base_scene);
  const std::vector<std::string> labels = axis_labels(spec);
  const std::size_t points = count_points(spec);
  std::vector<std::optional<std::int64_t>> seeds(spec.seeds.begin(), spec.seeds.end());
  if (seeds.empty()) seeds.push_back(std::nullopt);  // one run per point, with the base scene's seed
  std::vector<SweepRun> runs;
  std::set<std::string> names;
  for (std::size_t p = 0; p < points; ++p) {
    const SweepRun point = state_point(spec, labels, p);
    for (const auto& seed : seeds) {  // the realisations of a point are neighbours in the manifest
      SweepRun run = point;
      run.task = runs.size();
      run.seed = seed;
      run.name = !seed               ? point.point_name
                 : spec.axes.empty() ? "seed=" + std::to_string(*seed)
                                     : point.point_name + "_seed=" + std::to_string(*seed);
      if (!names.insert(run.name).second) fail(spec.file, "two runs would be named '" + run.name + "'");
      resolve_run(run, spec, writer);
      runs.push_back(std::move(run));
    }
  }
  return runs;
}

}  // namespace rheodem::io
