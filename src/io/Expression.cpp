#include "io/Expression.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <map>

namespace rheodem::io {

struct Expression::Node {
  enum class Kind { Number, Name, Negate, Binary, Call } kind = Kind::Number;
  double number = 0.0;
  std::string name;  ///< variable or function name
  char op = 0;       ///< + - * / ^ for Binary
  std::vector<std::shared_ptr<const Node>> args;
};

namespace {

using NodePtr = std::shared_ptr<const Expression::Node>;
using Node = Expression::Node;

struct Function {
  std::size_t arity;
  double (*apply)(const std::vector<double>&);
};

const std::map<std::string, Function>& functions() {
  static const std::map<std::string, Function> table = {
      {"sqrt", {1, [](const std::vector<double>& a) { return std::sqrt(a[0]); }}},
      {"exp", {1, [](const std::vector<double>& a) { return std::exp(a[0]); }}},
      {"log", {1, [](const std::vector<double>& a) { return std::log(a[0]); }}},
      {"log10", {1, [](const std::vector<double>& a) { return std::log10(a[0]); }}},
      {"abs", {1, [](const std::vector<double>& a) { return std::abs(a[0]); }}},
      {"floor", {1, [](const std::vector<double>& a) { return std::floor(a[0]); }}},
      {"ceil", {1, [](const std::vector<double>& a) { return std::ceil(a[0]); }}},
      {"round", {1, [](const std::vector<double>& a) { return std::round(a[0]); }}},
      {"pow", {2, [](const std::vector<double>& a) { return std::pow(a[0], a[1]); }}},
      {"min", {2, [](const std::vector<double>& a) { return std::min(a[0], a[1]); }}},
      {"max", {2, [](const std::vector<double>& a) { return std::max(a[0], a[1]); }}},
  };
  return table;
}

/// Recursive-descent parser over the grammar in Expression.hpp.
class Parser {
 public:
  explicit Parser(const std::string& text) : text_(text) {}

  NodePtr parse_all() {
    NodePtr root = expr();
    skip_space();
    if (pos_ < text_.size()) fail("unexpected '" + std::string(1, text_[pos_]) + "'");
    return root;
  }
  std::vector<std::string> names;

 private:
  [[noreturn]] void fail(const std::string& why) const {
    throw ExpressionError("expression \"" + text_ + "\": " + why + " at position " + std::to_string(pos_ + 1));
  }
  void skip_space() {
    while (pos_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
  }
  bool accept(char c) {
    skip_space();
    if (pos_ < text_.size() && text_[pos_] == c) {
      ++pos_;
      return true;
    }
    return false;
  }
  static NodePtr binary(char op, NodePtr a, NodePtr b) {
    auto n = std::make_shared<Node>();
    n->kind = Node::Kind::Binary;
    n->op = op;
    n->args = {std::move(a), std::move(b)};
    return n;
  }

  /// A left-associative level of the grammar: operands from `operand` joined by the operators `a` and `b`.
  NodePtr left_associative(char a, char b, NodePtr (Parser::*operand)()) {
    NodePtr left = (this->*operand)();
    for (;;) {
      const char op = accept(a) ? a : accept(b) ? b : '\0';
      if (op == '\0') return left;
      left = binary(op, left, (this->*operand)());
    }
  }
  NodePtr expr() { return left_associative('+', '-', &Parser::term); }
  NodePtr term() { return left_associative('*', '/', &Parser::unary); }
  NodePtr unary() {
    if (accept('+')) return unary();
    if (accept('-')) {
      auto n = std::make_shared<Node>();
      n->kind = Node::Kind::Negate;
      n->args = {unary()};
      return n;
    }
    NodePtr base = primary();
    if (accept('^')) return binary('^', base, unary());
    return base;
  }
  NodePtr primary() {
    skip_space();
    if (pos_ >= text_.size()) fail("expected a number, a name or '('");
    if (accept('(')) {
      NodePtr inner = expr();
      if (!accept(')')) fail("expected ')'");
      return inner;
    }
    const char c = text_[pos_];
    if (std::isdigit(static_cast<unsigned char>(c)) || c == '.') return number();
    if (std::isalpha(static_cast<unsigned char>(c)) || c == '_') return name_or_call();
    fail("expected a number, a name or '(' but found '" + std::string(1, c) + "'");
  }
  NodePtr number() {
    const char* begin = text_.c_str() + pos_;
    char* end = nullptr;
    const double v = std::strtod(begin, &end);
    if (end == begin) fail("malformed number");
    pos_ += static_cast<std::size_t>(end - begin);
    auto n = std::make_shared<Node>();
    n->number = v;
    return n;
  }
  std::string identifier() {
    const std::size_t start = pos_;
    while (pos_ < text_.size() && (std::isalnum(static_cast<unsigned char>(text_[pos_])) || text_[pos_] == '_')) ++pos_;
    return text_.substr(start, pos_ - start);
  }
  NodePtr name_or_call() {
    std::string name = identifier();
    if (pos_ < text_.size() && text_[pos_] == '.') {  // section.key
      ++pos_;
      const std::string key = identifier();
      if (key.empty()) fail("expected a key after '" + name + ".'");
      name += "." + key;
    }
    auto n = std::make_shared<Node>();
    if (accept('(')) {
      const auto f = functions().find(name);
      if (f == functions().end()) fail("unknown function '" + name + "'");
      n->kind = Node::Kind::Call;
      n->name = name;
      do n->args.push_back(expr());
      while (accept(','));
      if (!accept(')')) fail("expected ')' after the arguments of " + name);
      if (n->args.size() != f->second.arity)
        fail(name + " takes " + std::to_string(f->second.arity) + " argument(s), not " +
             std::to_string(n->args.size()));
      return n;
    }
    n->kind = Node::Kind::Name;
    n->name = name;
    if (std::find(names.begin(), names.end(), name) == names.end()) names.push_back(name);
    return n;
  }

  const std::string& text_;
  std::size_t pos_ = 0;
};

double evaluate_node(const Node& n, const std::function<double(const std::string&)>& value_of) {
  switch (n.kind) {
    case Node::Kind::Number:
      return n.number;
    case Node::Kind::Name:
      return value_of(n.name);
    case Node::Kind::Negate:
      return -evaluate_node(*n.args[0], value_of);
    case Node::Kind::Binary: {
      const double a = evaluate_node(*n.args[0], value_of), b = evaluate_node(*n.args[1], value_of);
      switch (n.op) {
        case '+':
          return a + b;
        case '-':
          return a - b;
        case '*':
          return a * b;
        case '/':
          return a / b;
        default:
          return std::pow(a, b);
      }
    }
    case Node::Kind::Call: {
      std::vector<double> args;
      for (const auto& a : n.args) args.push_back(evaluate_node(*a, value_of));
      return functions().at(n.name).apply(args);
    }
  }
  return 0.0;
}

}  // namespace

Expression Expression::parse(const std::string& text) {
  Parser parser(text);
  Expression e;
  e.text_ = text;
  e.root_ = parser.parse_all();
  e.names_ = std::move(parser.names);
  return e;
}

double Expression::evaluate(const std::function<double(const std::string&)>& value_of) const {
  return evaluate_node(*root_, value_of);
}

}  // namespace rheodem::io
