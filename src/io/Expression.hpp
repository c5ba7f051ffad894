// Arithmetic expressions for the couplings of a sweep file: `shear.gammadot_hat = "St * fluid.eta_hat"`.
//
// Grammar (usual precedence, `^` right-associative and above unary minus, so -2^2 = -4):
//   expr    = term { ("+" | "-") term }
//   term    = unary { ("*" | "/") unary }
//   unary   = ("-" | "+") unary | power
//   power   = primary [ "^" unary ]
//   primary = number | name | name "(" expr { "," expr } ")" | "(" expr ")"
// Names are identifiers, optionally dotted once (`St`, `fluid.eta_hat`); functions: sqrt, exp, log (natural),
// log10, abs, pow, min, max, floor, ceil, round. An expression is parsed once and evaluated per state point with
// the values of the names it uses.
#pragma once

#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace rheodem::io {

/// A malformed expression: the message quotes it and points at the position.
class ExpressionError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class Expression {
 public:
  /// Parses `text`; throws ExpressionError.
  static Expression parse(const std::string& text);

  const std::string& text() const { return text_; }
  /// The names the expression reads, each once, in order of first appearance.
  const std::vector<std::string>& names() const { return names_; }
  /// The value with each name looked up by `value_of` (which may throw).
  double evaluate(const std::function<double(const std::string&)>& value_of) const;

  struct Node;

 private:
  std::string text_;
  std::vector<std::string> names_;
  std::shared_ptr<const Node> root_;
};

}  // namespace rheodem::io
