#include "app/ModelCommand.hpp"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>

#include "analysis/ConstitutiveModel.hpp"
#include "io/AtomicFile.hpp"
#include "io/ModelParamsFile.hpp"
#include "io/Scene.hpp"

namespace rheodem::app {

namespace {

constexpr std::size_t kMaxPoints = 10'000'000;  // a guard against a mistyped range, not a limit of the model

/// The CSV columns, in order (docs/model.md CM8 and README "rheodem model").
constexpr std::array<const char*, 19> kColumns{"phi",
                                               "gammadot_hat",
                                               "eta_hat",
                                               "St",
                                               "P_hat",
                                               "sigma_xy_hat",
                                               "eta_s",
                                               "mu",
                                               "I_V",
                                               "I_I",
                                               "K",
                                               "regime",
                                               "P_hat_contact",
                                               "P_hat_fluid",
                                               "P_hard_contact",
                                               "P_hard_fluid",
                                               "P_QS",
                                               "P_soft_contact",
                                               "P_soft_fluid"};
/// The columns the short printed table shows.
constexpr std::size_t kPrintedColumns = 12;

std::string trim(const std::string& s) {
  const auto a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  return s.substr(a, s.find_last_not_of(" \t\r") - a + 1);
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> parts;
  std::string part;
  std::istringstream in(s);
  while (std::getline(in, part, sep)) parts.push_back(trim(part));
  if (!s.empty() && s.back() == sep) parts.emplace_back();
  return parts;
}

/// A finite number and nothing else, or SceneError("where: ...").
double parse_number(const std::string& text, const std::string& where) {
  const std::string t = trim(text);
  char* end = nullptr;
  const double v = t.empty() ? 0.0 : std::strtod(t.c_str(), &end);
  if (t.empty() || end != t.c_str() + t.size() || !std::isfinite(v))
    throw io::SceneError(where + ": not a finite number: '" + t + "'");
  return v;
}

std::vector<double> parse_range(const std::vector<std::string>& parts, const std::string& where) {
  const bool logarithmic = parts.size() == 4 && parts[3] == "log";
  if (parts.size() != 3 && !(parts.size() == 4 && (logarithmic || parts[3] == "lin")))
    throw io::SceneError(where + ": a range is START:STOP:COUNT or START:STOP:COUNT:log");
  const double start = parse_number(parts[0], where), stop = parse_number(parts[1], where);
  const double count = parse_number(parts[2], where);
  if (count < 2 || count != std::floor(count) || count > static_cast<double>(kMaxPoints))
    throw io::SceneError(where + ": COUNT must be a whole number >= 2, not '" + parts[2] + "'");
  if (logarithmic && !(start > 0.0 && stop > 0.0))
    throw io::SceneError(where + ": a logarithmic range needs START > 0 and STOP > 0");
  const auto n = static_cast<std::size_t>(count);
  std::vector<double> values(n);
  for (std::size_t k = 0; k < n; ++k) {
    const double f = static_cast<double>(k) / static_cast<double>(n - 1);
    // In log10 so that decades come out exact: 1e-5:1:6:log gives 1e-05, 0.0001, ..., 1.
    values[k] = logarithmic ? std::pow(10.0, std::log10(start) + f * (std::log10(stop) - std::log10(start)))
                            : start + f * (stop - start);
  }
  values.front() = start;  // exactly the given ends, whatever the rounding
  values.back() = stop;
  return values;
}

std::string flag_name(const std::string& parameter) {
  std::string flag = "--" + parameter;
  std::replace(flag.begin(), flag.end(), '_', '-');
  return flag;
}

analysis::ModelParams resolve_params(const ModelOptions& options) {
  analysis::ModelParams params;
  if (!options.params_file.empty()) params = io::read_model_params(options.params_file, params);
  for (const auto& [name, text] : options.parameter_flags)
    if (!text.empty()) io::set_model_param(params, name, parse_number(text, flag_name(name)), flag_name(name));
  try {
    analysis::validate(params);
  } catch (const std::invalid_argument& e) {
    throw io::SceneError(e.what());
  }
  return params;
}

std::vector<analysis::StatePoint> grid_points(const ModelOptions& options) {
  if (options.phi.empty() || options.gammadot_hat.empty())
    throw io::SceneError("give --phi and --gammadot-hat (value lists), or --table FILE.csv");
  const auto phis = parse_value_list(options.phi, "--phi");
  const auto rates = parse_value_list(options.gammadot_hat, "--gammadot-hat");
  const auto etas = parse_value_list(options.eta_hat, "--eta-hat");
  if (phis.size() * rates.size() * etas.size() > kMaxPoints)
    throw io::SceneError("more than " + std::to_string(kMaxPoints) + " state points");
  std::vector<analysis::StatePoint> points;
  for (const double phi : phis)
    for (const double eta : etas)
      for (const double rate : rates) points.push_back({phi, rate, eta});
  return points;
}

/// The state points of a CSV table: a header naming phi, gammadot_hat and eta_hat (any order), then one row per
/// point; blank lines and lines starting with '#' are skipped.
std::vector<analysis::StatePoint> table_points(const std::string& path, bool allow_extra_columns) {
  std::ifstream in(path);
  if (!in) throw io::SceneError(path + ": cannot read the state-point table");
  const std::array<const char*, 3> wanted{"phi", "gammadot_hat", "eta_hat"};
  std::array<std::size_t, 3> index{};
  std::size_t width = 0, lineno = 0;
  bool have_header = false;
  std::vector<analysis::StatePoint> points;
  for (std::string line; std::getline(in, line);) {
    ++lineno;
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') continue;
    const auto fields = split(t, ',');
    const std::string where = path + ":" + std::to_string(lineno);
    if (!have_header) {
      for (std::size_t c = 0; c < fields.size(); ++c) {
        const auto w = std::find_if(wanted.begin(), wanted.end(), [&](const char* n) { return fields[c] == n; });
        if (std::count(fields.begin(), fields.end(), fields[c]) > 1)
          throw io::SceneError(where + ": repeated column '" + fields[c] + "'");
        if (w == wanted.end() && !allow_extra_columns)
          throw io::SceneError(where + ": unknown column '" + fields[c] +
                               "'; the table's columns are phi, gammadot_hat, eta_hat (--allow-extra-columns "
                               "ignores others)");
        if (w != wanted.end()) index[static_cast<std::size_t>(w - wanted.begin())] = c + 1;
      }
      for (std::size_t k = 0; k < wanted.size(); ++k)
        if (index[k] == 0) throw io::SceneError(where + ": no column '" + wanted[k] + "' in the header");
      width = fields.size();
      have_header = true;
      continue;
    }
    if (fields.size() != width)
      throw io::SceneError(where + ": " + std::to_string(fields.size()) + " fields, the header has " +
                           std::to_string(width));
    analysis::StatePoint p;
    p.phi = parse_number(fields[index[0] - 1], where + ": phi");
    p.gammadot_hat = parse_number(fields[index[1] - 1], where + ": gammadot_hat");
    p.eta_hat = parse_number(fields[index[2] - 1], where + ": eta_hat");
    try {
      analysis::validate(p);
    } catch (const std::invalid_argument& e) {
      throw io::SceneError(where + ": " + e.what());
    }
    points.push_back(p);
  }
  if (!have_header) throw io::SceneError(path + ": empty table (no header)");
  if (points.empty()) throw io::SceneError(path + ": no state points below the header");
  return points;
}

/// The values of one prediction in the order of kColumns (the regime is written apart: it is text).
std::array<double, kColumns.size()> row_values(const analysis::ModelPrediction& m) {
  const auto& p = m.pressure;
  return {m.point.phi,
          m.point.gammadot_hat,
          m.point.eta_hat,
          m.st,
          p.total,
          m.sigma_xy,
          m.eta_s,
          m.mu,
          m.i_v,
          m.i_i,
          m.k,
          0.0,
          p.contact(),
          p.fluid,
          p.hard_contact,
          p.hard_fluid,
          p.quasistatic,
          p.soft_contact,
          p.soft_fluid};
}

constexpr std::size_t kRegimeColumn = 11;

void write_csv(const std::string& path, const std::vector<analysis::ModelPrediction>& predictions) {
  io::AtomicFile file(path);
  auto& out = file.stream();
  for (std::size_t c = 0; c < kColumns.size(); ++c) out << (c ? "," : "") << kColumns[c];
  out << '\n';
  for (const auto& m : predictions) {
    const auto values = row_values(m);
    for (std::size_t c = 0; c < kColumns.size(); ++c) {
      if (c) out << ',';
      if (c == kRegimeColumn) {
        out << m.regime.name;
      } else {
        // The shortest text that reads back to the same double ("1e-05", not "1.0000000000000001e-05").
        char number[32];
        const auto end = std::to_chars(number, number + sizeof number, values[c]).ptr;
        out.write(number, end - number);
      }
    }
    out << '\n';
  }
  file.commit();
}

void print_table(std::ostream& out, const analysis::ModelParams& params,
                 const std::vector<analysis::ModelPrediction>& predictions) {
  out << "# constitutive model (docs/model.md CM1-CM7):";
  for (const auto& p : analysis::model_parameters()) out << ' ' << p.name << '=' << params.*p.member;
  out << '\n';
  char cell[64];
  for (std::size_t c = 0; c < kPrintedColumns; ++c) {
    std::snprintf(cell, sizeof cell, c + 1 < kPrintedColumns ? "%-12s " : "%s", kColumns[c]);
    out << cell;
  }
  out << '\n';
  for (const auto& m : predictions) {
    const auto values = row_values(m);
    for (std::size_t c = 0; c + 1 < kPrintedColumns; ++c) {
      std::snprintf(cell, sizeof cell, "%-12.5g ", values[c]);
      out << cell;
    }
    out << m.regime.name << '\n';
  }
}

}  // namespace

std::vector<double> parse_value_list(const std::string& text, const std::string& flag) {
  const std::string where = flag + " '" + text + "'";
  std::vector<double> values;
  for (const auto& item : split(text, ',')) {
    if (item.empty()) throw io::SceneError(where + ": empty item in the list");
    const auto parts = split(item, ':');
    if (parts.size() == 1) {
      values.push_back(parse_number(item, where));
    } else {
      const auto range = parse_range(parts, where);
      values.insert(values.end(), range.begin(), range.end());
    }
    if (values.size() > kMaxPoints)
      throw io::SceneError(where + ": more than " + std::to_string(kMaxPoints) + " values");
  }
  if (values.empty()) throw io::SceneError(where + ": no values");
  return values;
}

CLI::App* add_model_subcommand(CLI::App& cli, ModelOptions& options) {
  auto* cmd = cli.add_subcommand("model", "the constitutive model (Ness & Sun Section V) at given state points");
  cmd->add_option("--phi", options.phi, "volume fractions: list a,b,.. and/or ranges START:STOP:COUNT[:log]");
  cmd->add_option("--gammadot-hat", options.gammadot_hat, "shear rates gammadot_hat (list/range as --phi)");
  cmd->add_option("--eta-hat", options.eta_hat, "fluid viscosities eta_hat (list/range; default 2.15e-3)");
  cmd->add_option("--table", options.table, "CSV of state points with columns phi, gammadot_hat, eta_hat");
  cmd->add_flag("--allow-extra-columns", options.allow_extra_columns,
                "ignore columns of --table other than phi, gammadot_hat, eta_hat (e.g. a flow_curve.csv)");
  cmd->add_option("--params", options.params_file,
                  "parameter file: TOML [parameters] or JSON {\"parameters\": ...} (model_fit.json of fit_model.py)");
  for (const auto& p : analysis::model_parameters()) {
    std::ostringstream help;
    help << p.meaning << " (Table 1: " << analysis::ModelParams{}.*p.member << ")";
    cmd->add_option(flag_name(p.name), options.parameter_flags[p.name], help.str());
  }
  cmd->add_option("--out", options.out, "write the predictions as CSV (every column, full precision)");
  cmd->add_flag("--quiet", options.quiet, "do not print the table");
  return cmd;
}

int model_command(const ModelOptions& options, bool print_and_write) {
  const analysis::ModelParams params = resolve_params(options);
  const bool grid_given = !options.phi.empty() || !options.gammadot_hat.empty();
  if (!options.table.empty() && grid_given) throw io::SceneError("give --table or --phi/--gammadot-hat, not both");
  const auto points =
      options.table.empty() ? grid_points(options) : table_points(options.table, options.allow_extra_columns);
  std::vector<analysis::ModelPrediction> predictions;
  predictions.reserve(points.size());
  for (const auto& point : points) {
    try {
      predictions.push_back(analysis::predict(point, params));
    } catch (const std::invalid_argument& e) {
      throw io::SceneError(e.what());
    }
  }
  if (!print_and_write) return 0;
  if (!options.out.empty()) write_csv(options.out, predictions);
  if (!options.quiet) print_table(std::cout, params, predictions);
  if (!options.out.empty() && !options.quiet)
    std::cout << "# wrote " << predictions.size() << " rows to " << options.out << '\n';
  return 0;
}

}  // namespace rheodem::app
