#include "io/ModelParamsFile.hpp"

#include <cmath>
#include <fstream>
#include <sstream>
#include <toml.hpp>

#include "io/JsonReader.hpp"
#include "io/Scene.hpp"

namespace rheodem::io {

namespace {

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw SceneError(path + ": cannot read the model parameter file");
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

analysis::ModelParams from_json(const std::string& path, const std::string& text, analysis::ModelParams params) {
  JsonValue doc;
  try {
    doc = parse_json(text);
  } catch (const JsonError& e) {
    throw SceneError(path + ": not valid JSON: " + e.what());
  }
  const JsonValue* table = doc.is_object() ? doc.find("parameters") : nullptr;
  if (!table || !table->is_object()) throw SceneError(path + ": no \"parameters\" object");
  for (std::size_t k = 0; k < table->keys.size(); ++k) {
    const std::string& name = table->keys[k];
    const JsonValue* v = &table->items[k];
    if (v->is_object()) v = v->find("value");
    if (!v || !v->is_number() || !std::isfinite(v->number))
      throw SceneError(path + ": parameters." + name + " is not a finite number (nor an object with one as \"value\")");
    set_model_param(params, name, v->number, path);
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
  const std::string text = read_text(path);
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first != std::string::npos && text[first] == '{') return from_json(path, text, base);
  return from_toml(path, text, base);
}

}  // namespace rheodem::io
