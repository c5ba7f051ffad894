// A small JSON reader (RFC 8259 plus the NaN/Infinity tokens Python's json module writes) for parameter files such
// as the model_fit.json of scripts/fit_model.py. The whole document becomes a tree of JsonValue; errors name the
// line and column.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

namespace rheodem::io {

class JsonError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct JsonValue {
  enum class Kind { Null, Boolean, Number, String, Array, Object };
  Kind kind = Kind::Null;
  bool boolean = false;
  double number = 0.0;
  std::string string;
  std::vector<JsonValue> items;   ///< array elements, or object values (in file order)
  std::vector<std::string> keys;  ///< object keys, parallel to items

  bool is_object() const { return kind == Kind::Object; }
  bool is_number() const { return kind == Kind::Number; }
  /// The value under key in an object (the last one if repeated), or nullptr.
  const JsonValue* find(const std::string& key) const;
};

/// Parses one JSON document (trailing whitespace allowed, nothing else); throws JsonError("line L, column C: ...").
JsonValue parse_json(const std::string& text);

}  // namespace rheodem::io
