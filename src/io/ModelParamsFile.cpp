#include "io/ModelParamsFile.hpp"

#include <cmath>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <toml.hpp>

#include "io/Scene.hpp"
#include "io/TextFile.hpp"

namespace rheodem::io {

namespace {

using Json = nlohmann::ordered_json;

/// The text with the NaN, Infinity and -Infinity tokens that Python's json module writes (allow_nan, its default)
/// outside strings replaced by null, which strict JSON has: a parameter given so is then not a finite number, as it
/// would not be either way, and such a token under another key is ignored like the key itself. Lines are kept, so
/// the parser's line numbers are the file's.
std::string python_tokens_as_null(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  bool in_string = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      out += c;
      if (c == '\\' && i + 1 < text.size())
        out += text[++i];
      else if (c == '"')
        in_string = false;
      continue;
    }
    if (c == '"') in_string = true;
    bool replaced = false;
    for (const std::string_view token : {"NaN", "Infinity", "-Infinity"}) {
      if (text.compare(i, token.size(), token) == 0) {
        out += "null";
        i += token.size() - 1;
        replaced = true;
        break;
      }
    }
    if (!replaced) out += c;
  }
  return out;
}

/// The parser's message without its "[json.exception.parse_error.101] " tag: "parse error at line L, column C: ...".
std::string parse_error_message(const std::string& what) {
  const auto tag_end = what.find("] ");
  return what.rfind("[json.exception.", 0) == 0 && tag_end != std::string::npos ? what.substr(tag_end + 2) : what;
}

analysis::ModelParams from_json(const std::string& path, const std::string& text, analysis::ModelParams params) {
  Json doc;
  try {
    doc = Json::parse(python_tokens_as_null(text));
  } catch (const Json::exception& e) {  // a parse error, or a number beyond double's range (out_of_range)
    throw SceneError(path + ": not valid JSON: " + parse_error_message(e.what()));
  }
  const Json* table = doc.is_object() && doc.contains("parameters") ? &doc.at("parameters") : nullptr;
  if (!table || !table->is_object()) throw SceneError(path + ": no \"parameters\" object");
  for (const auto& [name, value] : table->items()) {
    const Json* v = &value;
    if (v->is_object()) v = v->contains("value") ? &v->at("value") : nullptr;
    if (!v || !v->is_number() || !std::isfinite(v->get<double>()))
      throw SceneError(path + ": parameters." + name + " is not a finite number (nor an object with one as \"value\")");
    set_model_param(params, name, v->get<double>(), path);
  }
  return params;
}

analysis::ModelParams from_toml(const std::string& path, const std::string& text, analysis::ModelParams params) {
  toml::value doc;
  try {
    std::istringstream in(text);
    doc = toml::parse(in, path);
  } catch (const std::exception& e) {
    throw SceneError(path + ": not valid TOML (nor JSON): " + e.what());
  }
  if (!doc.is_table() || !doc.contains("parameters") || !doc.at("parameters").is_table())
    throw SceneError(path + ": no [parameters] table");
  for (const auto& [name, value] : doc.at("parameters").as_table()) {
    double x = 0.0;
    if (value.is_floating())
      x = value.as_floating();
    else if (value.is_integer())
      x = static_cast<double>(value.as_integer());
    else
      throw SceneError(path + ": parameters." + name + " is not a number");
    set_model_param(params, name, x, path);
  }
  return params;
}

}  // namespace

std::string model_param_names() {
  std::string names;
  for (const auto& p : analysis::model_parameters()) names += (names.empty() ? "" : ", ") + std::string(p.name);
  return names;
}

void set_model_param(analysis::ModelParams& params, const std::string& name, double value, const std::string& where) {
  std::string key = name;
  for (char& c : key)
    if (c == '-') c = '_';
  for (const auto& p : analysis::model_parameters()) {
    if (key == p.name) {
      params.*p.member = value;
      return;
    }
  }
  throw SceneError(where + ": unknown model parameter '" + name + "'; known: " + model_param_names());
}

analysis::ModelParams read_model_params(const std::string& path, analysis::ModelParams base) {
  const std::optional<std::string> file = read_text(path);
  if (!file) throw SceneError(path + ": cannot read the model parameter file");
  const std::string& text = *file;
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first != std::string::npos && text[first] == '{') return from_json(path, text, base);
  return from_toml(path, text, base);
}

}  // namespace rheodem::io
