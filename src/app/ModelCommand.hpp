// `rheodem model`: the constitutive model of Ness & Sun, Section V (docs/model.md §M13, "The constitutive model") at
// state points given as lists/ranges or as a CSV table; prints a table and writes CSV.
//
//   rheodem model --phi 0.5,0.55 --gammadot-hat 1e-5:1:11:log [--eta-hat 2.15e-3] [--out FILE.csv]
//   rheodem model --table POINTS.csv [--allow-extra-columns] [--params FIT.json|FILE.toml] [--alpha-f-hard 0.05]
//
// A value list is comma separated; each item is a number, START:STOP:COUNT (COUNT evenly spaced values, both ends
// included) or START:STOP:COUNT:log (logarithmically spaced). The three lists are combined as a grid, φ outermost,
// then η̂_f, then γ̂̇ (so each flow curve is contiguous). Parameters: Table 1 by default, then --params FILE, then the
// single-parameter flags (--phi-c, --alpha-c-hard, ...; `rheodem model --help` lists them), each overriding the
// one before. Every problem with the input (a bad number or range, φ outside (0, 1), γ̂̇ ≤ 0, η̂_f < 0, an unknown
// column or parameter, an unreadable file) throws io::SceneError, which main turns into one message and exit 2.
#pragma once

#include <map>
#include <string>
#include <vector>

namespace CLI {
class App;
}

namespace rheodem::app {

struct ModelOptions {
  std::string phi;                                     ///< value list of φ
  std::string gammadot_hat;                            ///< value list of γ̂̇
  std::string eta_hat = "2.15e-3";                     ///< value list of η̂_f (default: the paper's Fig. 2)
  std::string table;                                   ///< CSV of state points (columns phi, gammadot_hat, eta_hat)
  bool allow_extra_columns = false;                    ///< ignore other columns of the table (e.g. a flow_curve.csv)
  std::string params_file;                             ///< TOML [parameters] or JSON {"parameters": ...}
  std::map<std::string, std::string> parameter_flags;  ///< parameter name -> value as given on the command line
  std::string out;                                     ///< CSV output
  bool quiet = false;                                  ///< do not print the table
};

/// Adds the `model` subcommand and its options (bound to options) to cli.
CLI::App* add_model_subcommand(CLI::App& cli, ModelOptions& options);

/// Parses a value list ("0.5", "0.5,0.6", "0.48:0.68:11", "1e-5:1:6:log"); throws io::SceneError naming flag.
std::vector<double> parse_value_list(const std::string& text, const std::string& flag);

/// Runs the command (printing and writing only when print_and_write, i.e. on rank 0). Returns the exit code.
int model_command(const ModelOptions& options, bool print_and_write);

}  // namespace rheodem::app
