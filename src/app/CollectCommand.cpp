#include "app/CollectCommand.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "analysis/BlockAverage.hpp"
#include "analysis/Ensemble.hpp"
#include "app/CampaignTask.hpp"
#include "io/AtomicFile.hpp"
#include "io/Manifest.hpp"
#include "io/Sweep.hpp"

namespace rheodem::app {

namespace {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;
using analysis::MeanError;

constexpr const char* kErrorFormula =
    "m = sum(m_r)/R; s_within = sqrt(sum(s_r^2))/R; s_between = sqrt(sum((m_r - m)^2)/(R(R-1))); "
    "stderr = max(s_within, s_between) for R >= 2, s_1 for R = 1 (random-effects estimate of the error of m with "
    "the realisation variance truncated at zero; analysis/Ensemble.hpp)";

/// Summary scalars that describe the state point (averaged over its realisations in the flow curve).
const std::vector<std::string> kScalars = {"phi", "gammadot_hat", "eta_hat", "St", "N"};

/// `v` to 12 significant digits.
double tidy(double v) {
  if (!std::isfinite(v)) return v;
  char buffer[40];
  std::snprintf(buffer, sizeof buffer, "%.12g", v);
  return std::strtod(buffer, nullptr);
}

struct RunData {
  const io::ManifestRun* run = nullptr;
  RunState state = RunState::Pending;
  bool included = false;
  std::optional<bool> steady;  ///< summary.json "stopping".steady; absent: a fixed-length run, steady unknown
  std::string stopping_mode;
  double wall_seconds = 0.0;
  std::map<std::string, double> scalars;
  std::vector<std::pair<std::string, MeanError>> quantities;
};

std::optional<Json> read_json(const fs::path& path) {
  std::ifstream in(path);
  if (!in) return std::nullopt;
  try {
    return Json::parse(in);
  } catch (const std::exception& e) {
    std::cerr << "rheodem collect: warning: " << path.string() << " is not valid JSON (" << e.what() << "); left out"
              << std::endl;
    return std::nullopt;
  }
}

std::optional<MeanError> mean_error(const Json& j) {
  if (!j.is_object() || !j.contains("mean") || !j.contains("stderr")) return std::nullopt;
  if (!j["mean"].is_number() || !j["stderr"].is_number()) return std::nullopt;
  return MeanError{j["mean"].get<double>(), j["stderr"].get<double>(), 1, 0};
}

/// σ^C_xy/σ_xy and σ^F_xy/σ_xy of a run from its stress.csv, over the summary's averaging window with its block
/// length (the delta method over block means, as `rheodem analyze` does).
void add_stress_fractions(RunData& d, const Json& summary) {
  if (!summary.contains("averaging")) return;
  const auto from_step = summary["averaging"].value("from_step", std::int64_t{0});
  const auto block = std::max<std::size_t>(1, summary["averaging"].value("block_samples", std::size_t{1}));
  std::ifstream in(d.run->file("stress.csv"));
  std::string line;
  if (!std::getline(in, line)) return;
  std::map<std::string, std::size_t> column;
  std::istringstream header(line);
  for (std::string name; std::getline(header, name, ',');) column[name] = column.size();
  for (const char* needed : {"step", "sigma_xy", "contact_xy", "fluid_xy"})
    if (!column.count(needed)) return;
  std::vector<double> total, contact, fluid;
  while (std::getline(in, line)) {
    std::vector<double> v;
    std::istringstream fields(line);
    for (std::string f; std::getline(fields, f, ',');) v.push_back(std::strtod(f.c_str(), nullptr));
    if (v.size() < column.size() || v[column["step"]] < static_cast<double>(from_step)) continue;
    total.push_back(v[column["sigma_xy"]]);
    contact.push_back(v[column["contact_xy"]]);
    fluid.push_back(v[column["fluid_xy"]]);
  }
  if (total.size() < 2) return;
  auto ratio = [](const std::vector<double>& m) { return m[0] / m[1]; };
  d.quantities.emplace_back("contact_fraction", analysis::derived_average({contact, total}, block, ratio));
  d.quantities.emplace_back("fluid_fraction", analysis::derived_average({fluid, total}, block, ratio));
}

void add_analysis(RunData& d) {
  const auto a = read_json(d.run->file("analysis.json"));
  if (!a) return;
  for (const char* net : {"contact", "lubrication"}) {
    if (!a->contains("fabric") || !(*a)["fabric"].contains(net)) continue;
    if (const auto m = mean_error((*a)["fabric"][net].value("A12", Json())))
      d.quantities.emplace_back(std::string("A12_") + net, *m);
  }
  if (a->contains("correlation") && (*a)["correlation"].contains("xi"))
    if (const auto m = mean_error((*a)["correlation"]["xi"])) d.quantities.emplace_back("xi", *m);
}

RunData load_run(const io::ManifestRun& run, bool steady_only) {
  RunData d;
  d.run = &run;
  const RunInfo info = inspect_run(run);
  d.state = info.state;
  d.wall_seconds = info.wall_seconds;
  if (d.state != RunState::Done) return d;
  const auto summary = read_json(run.file("summary.json"));
  if (!summary) return d;
  if (summary->contains("stopping") && (*summary)["stopping"].is_object()) {
    const Json& s = (*summary)["stopping"];
    if (s.contains("steady") && s["steady"].is_boolean()) d.steady = s["steady"].get<bool>();
    d.stopping_mode = s.value("mode", "");
  }
  d.included = !steady_only || d.steady.value_or(false);
  for (const auto& key : kScalars)
    if (summary->contains(key) && (*summary)[key].is_number()) d.scalars[key] = (*summary)[key].get<double>();
  for (const auto& [key, value] : summary->items())
    if (const auto m = mean_error(value)) d.quantities.emplace_back(key, *m);
  add_stress_fractions(d, *summary);
  add_analysis(d);
  return d;
}

/// Every quantity some run has, in the order the runs give them.
std::vector<std::string> quantity_names(const std::vector<RunData>& runs) {
  std::vector<std::string> names;
  for (const auto& d : runs)
    for (const auto& [name, value] : d.quantities)
      if (std::find(names.begin(), names.end(), name) == names.end()) names.push_back(name);
  return names;
}

struct PointData {
  const io::ManifestRun* first = nullptr;  ///< a run of the point (its coordinates)
  std::vector<const RunData*> included;
  std::size_t runs = 0, steady = 0, steady_unknown = 0, not_done = 0;
  std::map<std::string, analysis::EnsembleAverage> averages;
  std::map<std::string, double> scalars;  ///< means over the included runs
};

std::vector<PointData> points_of(const io::Manifest& m, const std::vector<RunData>& runs,
                                 const std::vector<std::string>& names) {
  std::vector<PointData> points(m.points);
  for (const auto& d : runs) {
    PointData& p = points.at(d.run->point);
    if (!p.first) p.first = d.run;
    ++p.runs;
    if (!d.included) {
      p.not_done += d.state != RunState::Done;
      continue;
    }
    p.included.push_back(&d);
    if (d.steady)
      p.steady += *d.steady;
    else
      ++p.steady_unknown;
  }
  for (auto& p : points) {
    for (const auto& name : names) {
      std::vector<MeanError> values;
      for (const RunData* d : p.included)
        for (const auto& [n, v] : d->quantities)
          if (n == name) values.push_back(v);
      p.averages[name] = analysis::ensemble_average(values);
    }
    for (const auto& key : kScalars) {
      double sum = 0.0;
      std::size_t n = 0;
      for (const RunData* d : p.included)
        if (d->scalars.count(key)) sum += d->scalars.at(key), ++n;
      // To 12 digits: these describe the state point, and their last bits depend on summation order (a continued
      // run sums the particle volumes of phi in another order than the uninterrupted one).
      if (n > 0) p.scalars[key] = tidy(sum / static_cast<double>(n));
    }
  }
  return points;
}

std::string number(double v) {
  return std::isfinite(v) ? io::shortest_number(v) : "";
}

std::string csv_field(const std::string& text) {
  if (text.find_first_of(",\"\n") == std::string::npos) return text;
  std::string q = "\"";
  for (const char c : text) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

Json json_number(double v) {
  if (!std::isfinite(v)) return nullptr;
  if (v == std::round(v) && std::abs(v) < 9e15) return static_cast<std::int64_t>(v);  // N, counts: no "100.0"
  return v;
}

Json coordinate_json(const io::ManifestCoordinate& c) {
  return c.number ? Json(*c.number) : Json(c.label);
}

/// The summary scalars as columns, less those that an axis of the same name gives already (a parameter `St`).
std::vector<std::string> scalar_columns(const io::Manifest& m) {
  std::vector<std::string> out;
  for (const auto& s : kScalars)
    if (std::find(m.axes.begin(), m.axes.end(), s) == m.axes.end()) out.push_back(s);
  return out;
}

void write_flow_curve_csv(const fs::path& path, const io::Manifest& m, const std::vector<PointData>& points,
                          const std::vector<std::string>& names) {
  io::AtomicFile file(path.string());
  std::ostream& out = file.stream();
  out << "point,name";
  for (const auto& a : m.axes) out << ',' << csv_field(a);
  const auto scalars = scalar_columns(m);
  for (const auto& s : scalars) out << ',' << s;
  out << ",realisations,steady,steady_unknown,runs_not_done";
  for (const auto& n : names) out << ',' << n << ',' << n << "_stderr";
  out << '\n';
  for (std::size_t i = 0; i < points.size(); ++i) {
    const PointData& p = points[i];
    out << i << ',' << csv_field(p.first ? p.first->point_name : "");
    for (std::size_t a = 0; a < m.axes.size(); ++a) out << ',' << csv_field(p.first->coordinates[a].label);
    for (const auto& s : scalars) out << ',' << (p.scalars.count(s) ? number(p.scalars.at(s)) : "");
    out << ',' << p.included.size() << ',' << p.steady << ',' << p.steady_unknown << ',' << p.not_done;
    for (const auto& n : names) out << ',' << number(p.averages.at(n).mean) << ',' << number(p.averages.at(n).error);
    out << '\n';
  }
  file.commit();
}

Json point_json(std::size_t index, const io::Manifest& m, const PointData& p, const std::vector<std::string>& names) {
  Json j;
  j["point"] = index;
  j["name"] = p.first->point_name;
  j["coordinates"] = Json::object();
  for (std::size_t a = 0; a < m.axes.size(); ++a)
    j["coordinates"][m.axes[a]] = coordinate_json(p.first->coordinates[a]);
  for (const auto& s : kScalars) j[s] = p.scalars.count(s) ? json_number(p.scalars.at(s)) : Json(nullptr);
  j["realisations"] = p.included.size();
  j["steady"] = p.steady;
  j["steady_unknown"] = p.steady_unknown;
  j["runs_not_done"] = p.not_done;
  j["runs"] = Json::array();
  for (const RunData* d : p.included) j["runs"].push_back(d->run->name);
  j["quantities"] = Json::object();
  for (const auto& n : names) {
    const auto& e = p.averages.at(n);
    j["quantities"][n] = {{"mean", json_number(e.mean)},
                          {"stderr", json_number(e.error)},
                          {"stderr_within", json_number(e.error_within)},
                          {"stderr_between", json_number(e.error_between)},
                          {"n", e.realisations}};
  }
  return j;
}

void write_flow_curve_json(const fs::path& path, const io::Manifest& m, const std::vector<PointData>& points,
                           const std::vector<std::string>& names, bool steady_only) {
  Json j;
  j["format"] = "rheodem flow curve";
  j["format_version"] = 1;
  j["campaign"] = m.name;
  j["axes"] = m.axes;
  j["runs_included"] = steady_only ? "done runs that reached a steady state" : "every done run";
  j["stderr"] = kErrorFormula;
  j["points"] = Json::array();
  for (std::size_t i = 0; i < points.size(); ++i) j["points"].push_back(point_json(i, m, points[i], names));
  io::AtomicFile file(path.string());
  file.stream() << j.dump(2) << "\n";
  file.commit();
}

void write_runs_csv(const fs::path& path, const io::Manifest& m, const std::vector<RunData>& runs,
                    const std::vector<std::string>& names) {
  io::AtomicFile file(path.string());
  std::ostream& out = file.stream();
  out << "task,name,point";
  for (const auto& a : m.axes) out << ',' << csv_field(a);
  out << ",seed,state,included,steady,stopping,wall_seconds";
  const auto scalars = scalar_columns(m);
  for (const auto& s : scalars) out << ',' << s;
  for (const auto& n : names) out << ',' << n << ',' << n << "_stderr";
  out << '\n';
  for (const auto& d : runs) {
    const io::ManifestRun& r = *d.run;
    out << r.task << ',' << csv_field(r.name) << ',' << r.point;
    for (const auto& c : r.coordinates) out << ',' << csv_field(c.label);
    out << ',' << (r.seed ? std::to_string(*r.seed) : "") << ',' << state_name(d.state) << ','
        << (d.included ? "yes" : "no") << ',' << (d.steady ? (*d.steady ? "yes" : "no") : "") << ',' << d.stopping_mode
        << ',' << number(d.wall_seconds);
    for (const auto& s : scalars) out << ',' << (d.scalars.count(s) ? number(tidy(d.scalars.at(s))) : "");
    for (const auto& n : names) {
      const auto it =
          std::find_if(d.quantities.begin(), d.quantities.end(), [&](const auto& q) { return q.first == n; });
      out << ',' << (it != d.quantities.end() ? number(it->second.mean) + "," + number(it->second.error) : ",");
    }
    out << '\n';
  }
  file.commit();
}

void print_table(const std::vector<PointData>& points, const std::vector<std::string>& names) {
  std::vector<std::string> shown;
  for (const char* q : {"sigma_xy", "eta_s", "mu", "contact_fraction"})
    if (std::find(names.begin(), names.end(), q) != names.end()) shown.push_back(q);
  std::printf("  %-36s %3s", "state point", "R");
  for (const auto& q : shown) std::printf("  %-22s", q.c_str());
  std::printf("\n");
  for (const auto& p : points) {
    std::printf("  %-36s %3zu", p.first->point_name.c_str(), p.included.size());
    for (const auto& q : shown) {
      const auto& e = p.averages.at(q);
      char cell[64];
      std::snprintf(cell, sizeof cell, std::isfinite(e.mean) ? "%.5g +- %.2g" : "-", e.mean, e.error);
      std::printf("  %-22s", cell);
    }
    std::printf("\n");
  }
}

}  // namespace

int collect_command(const CollectOptions& options) {
  const io::Manifest m = io::read_manifest(options.dir);
  std::vector<RunData> runs;
  for (const auto& r : m.runs) runs.push_back(load_run(r, options.steady_only));
  const std::vector<std::string> names = quantity_names(runs);
  const std::vector<PointData> points = points_of(m, runs, names);
  write_flow_curve_csv(m.dir / "flow_curve.csv", m, points, names);
  write_flow_curve_json(m.dir / "flow_curve.json", m, points, names, options.steady_only);
  write_runs_csv(m.dir / "runs.csv", m, runs, names);
  const auto done = std::count_if(runs.begin(), runs.end(), [](const RunData& d) { return d.state == RunState::Done; });
  const auto used = std::count_if(runs.begin(), runs.end(), [](const RunData& d) { return d.included; });
  std::cout << "rheodem collect: " << m.points << " state points from " << used << " runs (" << done << " of "
            << m.runs.size() << " done)" << std::endl;
  print_table(points, names);
  std::cout << "rheodem collect: wrote " << (m.dir / "flow_curve.csv").string() << ", flow_curve.json, runs.csv"
            << std::endl;
  if (done < static_cast<long>(m.runs.size()))
    std::cout << "rheodem collect: " << m.runs.size() - static_cast<std::size_t>(done)
              << " run(s) not done yet: `rheodem sweep " << m.dir.string() << " --status`" << std::endl;
  return 0;
}

}  // namespace rheodem::app
