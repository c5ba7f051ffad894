// A minimal streaming JSON writer (objects, arrays, numbers at full precision, strings, null) for summary files.
#pragma once

#include <cmath>
#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

namespace rheodem::io {

class JsonWriter {
 public:
  explicit JsonWriter(std::ostream& out) : out_(out) { out_.precision(17); }

  JsonWriter& begin_object(const std::string& key = "") { return open(key, '{'); }
  JsonWriter& end_object() { return close('}'); }
  JsonWriter& begin_array(const std::string& key = "") { return open(key, '['); }
  JsonWriter& end_array() { return close(']'); }

  JsonWriter& value(const std::string& key, double v) {
    prefix(key);
    if (std::isfinite(v))
      out_ << v;
    else
      out_ << "null";  // JSON has no inf/nan
    return *this;
  }
  JsonWriter& value(const std::string& key, std::int64_t v) {
    prefix(key);
    out_ << v;
    return *this;
  }
  JsonWriter& value(const std::string& key, bool v) {
    prefix(key);
    out_ << (v ? "true" : "false");
    return *this;
  }
  JsonWriter& value(const std::string& key, const std::string& v) {
    prefix(key);
    write_string(v);
    return *this;
  }
  JsonWriter& value(const std::string& key, const char* v) { return value(key, std::string(v)); }
  JsonWriter& null(const std::string& key) {
    prefix(key);
    out_ << "null";
    return *this;
  }

 private:
  JsonWriter& open(const std::string& key, char bracket) {
    prefix(key);
    out_ << bracket;
    first_.push_back(true);
    return *this;
  }
  JsonWriter& close(char bracket) {
    first_.pop_back();
    out_ << '\n' << std::string(2 * first_.size(), ' ') << bracket;
    if (first_.empty()) out_ << '\n';
    return *this;
  }
  void prefix(const std::string& key) {
    if (!first_.empty()) {
      if (!first_.back()) out_ << ',';
      first_.back() = false;
      out_ << '\n' << std::string(2 * first_.size(), ' ');
    }
    if (!key.empty()) {
      write_string(key);
      out_ << ": ";
    }
  }
  void write_string(const std::string& s) {
    out_ << '"';
    for (char c : s) {
      switch (c) {
        case '"':
          out_ << "\\\"";
          break;
        case '\\':
          out_ << "\\\\";
          break;
        case '\n':
          out_ << "\\n";
          break;
        case '\t':
          out_ << "\\t";
          break;
        case '\r':
          out_ << "\\r";
          break;
        default:
          if (static_cast<unsigned char>(c) < 0x20) {
            const char* hex = "0123456789abcdef";
            out_ << "\\u00" << hex[(c >> 4) & 0xf] << hex[c & 0xf];
          } else {
            out_ << c;
          }
      }
    }
    out_ << '"';
  }

  std::ostream& out_;
  std::vector<bool> first_;
};

}  // namespace rheodem::io
