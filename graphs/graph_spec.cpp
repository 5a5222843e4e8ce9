#include "graphs/graph_spec.hpp"

#include <cerrno>
#include <cstring>
#include <fmt/format.h>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "nodes/io/csv.hpp"  // DataError
#include "nodes/node.hpp"

namespace pr {
namespace {

// ------------------------------------------------------------------ tokens

struct Token {
  enum Kind { kWord, kBang, kEol } kind = kWord;
  std::string text;           // the word with quotes removed and escapes applied
  std::string raw;            // the word as written (for messages about quoting)
  bool quoted = false;        // some part of the word was quoted: never '!', a label or a reference
  bool unterminated = false;  // a quote opened in this word is never closed
  int line = 0, column = 0;   // of the word's first character
};

Token mark(Token::Kind kind, const char* text, int line, int column) {
  Token t;
  t.kind = kind;
  t.text = t.raw = text;
  t.line = line;
  t.column = column;
  return t;
}

// Splits on whitespace, keeping "quoted values" (with \" and \\ escapes) together; '!' is its own
// token. In a file ('#' comments, line ends matter) a kEol token ends every line that had tokens;
// in a line, '#' is an ordinary character and line breaks are whitespace.
std::vector<Token> tokenize(const std::string& text, bool file_mode) {
  std::vector<Token> out;
  Token cur;
  bool have = false, quoted = false, line_has_tokens = false;
  int line = 1, column = 0;
  std::size_t word_start = 0;
  auto flush_at = [&](std::size_t end) {
    if (!have) return;
    cur.raw = text.substr(word_start, end - word_start);
    out.push_back(std::move(cur));
    cur = Token{};
    have = false;
    line_has_tokens = true;
  };
  std::size_t i = 0;
  auto flush = [&] { flush_at(i); };
  auto start = [&] {
    if (have) return;
    have = true;
    word_start = i;
    cur.line = line;
    cur.column = column;
  };
  for (; i < text.size(); ++i) {
    const char c = text[i];
    ++column;
    if (quoted) {
      if (c == '\\' && i + 1 < text.size()) {
        cur.text += text[++i];
        ++column;
        if (text[i] == '\n') { ++line; column = 0; }
        continue;
      }
      if (c == '"') { quoted = false; continue; }
      cur.text += c;
      if (c == '\n') { ++line; column = 0; }
      continue;
    }
    if (c == '"') {
      start();
      quoted = true;
      cur.quoted = true;
      continue;
    }
    if (c == '\n') {
      flush();
      if (file_mode && line_has_tokens) out.push_back(mark(Token::kEol, "", line, column));
      line_has_tokens = false;
      ++line;
      column = 0;
      continue;
    }
    if (c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v') {
      flush();
      continue;
    }
    if (c == '#' && file_mode) {
      flush();
      while (i + 1 < text.size() && text[i + 1] != '\n') ++i;
      continue;
    }
    if (c == '!') {
      flush();
      out.push_back(mark(Token::kBang, "!", line, column));
      line_has_tokens = true;
      continue;
    }
    start();
    cur.text += c;
  }
  if (quoted) cur.unterminated = true;
  flush_at(text.size());
  if (file_mode && line_has_tokens) out.push_back(mark(Token::kEol, "", line, column + 1));
  return out;
}

// NAME: [A-Za-z_][A-Za-z0-9_-]*, or '@' and such a name (an anonymous label: it links elements
// but gives the element no name; to_line() writes them for unnamed elements it must refer to).
bool valid_name(const std::string& s, bool allow_anonymous) {
  std::size_t i = 0;
  if (allow_anonymous && !s.empty() && s[0] == '@') i = 1;
  if (i >= s.size()) return false;
  auto alpha = [](char c) { return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || c == '_'; };
  auto digit = [](char c) { return c >= '0' && c <= '9'; };
  if (!alpha(s[i])) return false;
  for (++i; i < s.size(); ++i)
    if (!alpha(s[i]) && !digit(s[i]) && s[i] != '-') return false;
  return true;
}

bool anonymous(const std::string& label) { return !label.empty() && label[0] == '@'; }

bool needs_quotes(const std::string& v) {
  return v.empty() || v.find_first_of(" \t\r\n\f\v\"!#") != std::string::npos;
}

std::string quote_value(const std::string& v) {
  if (!needs_quotes(v)) return v;
  std::string q = "\"";
  for (char c : v) {
    if (c == '"' || c == '\\') q += '\\';
    q += c;
  }
  return q + "\"";
}

std::string write_element(const NodeSpec& n, const std::string& label) {
  std::string out = label.empty() ? "" : label + ": ";
  out += n.type;
  for (const auto& [k, v] : n.params.values()) out += fmt::format(" {}={}", k, quote_value(v));
  return out;
}

// ------------------------------------------------------------------ parser

class Parser {
 public:
  Parser(std::string file, bool file_mode) : file_(std::move(file)), file_mode_(file_mode) {}

  GraphSpec parse(const std::string& text) {
    tokens_ = tokenize(text, file_mode_);
    for (const Token& t : tokens_) step(t);
    finish();
    return std::move(g_);
  }

 private:
  // One end of an edge: a node written in place, or a `NAME.` reference (resolved at the end).
  struct End {
    bool is_ref = false;
    std::size_t index = 0;  // into g_.nodes, or into refs_
  };
  struct Ref {
    std::string name;
    Token token;
  };
  struct Candidate {  // an element that started a chain right after another element's parameters
    std::size_t node, before;
    Token token;
  };
  enum class State { kStart, kInElement, kAfterBang, kAfterLabel, kAfterStartRef, kAfterJoin };
  enum class Word { kParam, kLabel, kRef, kType };

  std::string file_;
  bool file_mode_;
  std::vector<Token> tokens_;
  GraphSpec g_;
  std::vector<std::string> labels_;  // per node, as written ("t", "@tee1" or "")
  std::map<std::string, std::size_t> named_;
  std::vector<Ref> refs_;
  std::vector<std::pair<End, End>> edges_;
  std::vector<Candidate> candidates_;
  std::vector<std::map<std::string, Token>> param_tokens_;

  State st_ = State::kStart;
  End tail_;           // the chain's last element (kInElement, kAfterStartRef)
  End from_;           // what the pending '!' links from (kAfterBang, kAfterLabel after a '!')
  bool label_linked_ = false;  // the pending label came after a '!'
  std::string label_;
  Token label_token_, last_bang_;
  bool had_line_end_ = false;  // a chain has been ended by a line end (file)

  SourcePos pos(const Token& t) const { return SourcePos{file_, t.line, t.column}; }

  [[noreturn]] void fail(const Token& t, const std::string& msg) const {
    throw ConfigError(fmt::format("{}: {}", pos(t).str(), msg));
  }

  std::string describe(std::size_t node) const {
    const std::string& l = labels_[node];
    return l.empty() ? g_.nodes[node].type : l + ": " + g_.nodes[node].type;
  }
  std::string describe(const End& e) const {
    return e.is_ref ? "'" + refs_[e.index].name + ".'" : describe(e.index);
  }

  // What a word is; the label or reference name (without ':' or '.') and a label's type, if the
  // word was written `NAME:TYPE`.
  Word classify(const Token& t, std::string& name, std::string& type) const {
    const std::string& s = t.text;
    if (s.find('=') != std::string::npos) return Word::kParam;
    if (t.quoted) return Word::kType;
    if (s.size() > 1 && s.back() == ':') {
      name = s.substr(0, s.size() - 1);
      if (!valid_name(name, true))
        fail(t, fmt::format("bad label '{}': a name is a letter or '_' followed by letters, digits, '_' or '-'", s));
      return Word::kLabel;
    }
    if (s.size() > 1 && s.back() == '.') {
      name = s.substr(0, s.size() - 1);
      if (!valid_name(name, true))
        fail(t, fmt::format("bad reference '{}': a name is a letter or '_' followed by letters, digits, '_' or '-'", s));
      return Word::kRef;
    }
    const auto colon = s.find(':');
    if (colon != std::string::npos && colon + 1 < s.size() && valid_name(s.substr(0, colon), true) &&
        s.find(':', colon + 1) == std::string::npos) {
      name = s.substr(0, colon);
      type = s.substr(colon + 1);
      return Word::kLabel;
    }
    return Word::kType;
  }

  std::string names_list() const {
    std::string out;
    for (const auto& [n, i] : named_) out += (out.empty() ? "" : ", ") + n;
    return out;
  }

  std::size_t add_node(const Token& type_token, const std::string& type, int column_offset,
                       const std::string& label, const Token* label_token) {
    if (!label.empty()) {
      auto it = named_.find(label);
      if (it != named_.end())
        fail(*label_token, fmt::format("name '{}' used twice: {} at {} and {}: {} at {}", label, describe(it->second),
                                       g_.nodes[it->second].pos.str(), label, type, pos(type_token).str()));
    }
    NodeSpec n;
    n.type = type;
    if (!anonymous(label)) n.name = label;
    n.pos = pos(type_token);
    n.pos.column += column_offset;  // `NAME:TYPE` in one word: the type starts after the colon
    g_.nodes.push_back(std::move(n));
    labels_.push_back(label);
    param_tokens_.emplace_back();
    const std::size_t i = g_.nodes.size() - 1;
    if (!label.empty()) named_[label] = i;
    return i;
  }

  End ref_end(const std::string& name, const Token& t) {
    refs_.push_back({name, t});
    return End{true, refs_.size() - 1};
  }

  void add_param(std::size_t node, const Token& t) {
    const auto eq = t.text.find('=');
    if (eq == 0) fail(t, fmt::format("{}: expected key=value, got '{}'", describe(node), t.text));
    const std::string k = t.text.substr(0, eq);
    NodeSpec& n = g_.nodes[node];
    if (n.params.has(k)) {
      const Token& first = param_tokens_[node].at(k);
      fail(t, fmt::format("{}: parameter '{}' given twice ('{}' at {}, then '{}')", describe(node), k, first.text,
                          pos(first).str(), t.text));
    }
    n.params.set(k, t.text.substr(eq + 1));
    param_tokens_[node][k] = t;
  }

  // A new element (type word, possibly after a label); links it from from_ when it follows '!'.
  void element(const Token& t, const std::string& type, int column_offset, bool linked, const std::string& label,
               const Token* label_token, const End* implicit_after) {
    if (type.empty()) fail(t, "empty element type");
    const std::size_t i = add_node(t, type, column_offset, label, label_token);
    if (linked) edges_.push_back({from_, End{false, i}});
    if (implicit_after && label.empty()) candidates_.push_back({i, implicit_after->index, t});
    tail_ = End{false, i};
    st_ = State::kInElement;
  }

  void step(const Token& t) {
    if (t.unterminated) {
      if (st_ == State::kInElement && !tail_.is_ref)
        fail(t, fmt::format("{}: unterminated quote in '{}'", describe(tail_.index), t.raw));
      fail(t, fmt::format("unterminated quote in '{}'", t.raw));
    }
    if (t.kind == Token::kEol) return eol(t);
    if (t.kind == Token::kBang) return bang(t);
    std::string name, type;
    const Word w = classify(t, name, type);
    switch (st_) {
      case State::kStart:
      case State::kAfterJoin:
      case State::kInElement:
      case State::kAfterBang: {
        const bool linked = st_ == State::kAfterBang;
        if (w == Word::kParam) {
          if (st_ == State::kInElement) return add_param(tail_.index, t);
          if (st_ == State::kAfterJoin)
            fail(t, fmt::format("reference {} takes no parameters, got '{}' (give them where '{}:' is defined)",
                                describe(edges_.back().second), t.text, refs_[edges_.back().second.index].name));
          fail(t, fmt::format("element {}: parameter '{}' before a node type{}", g_.nodes.size() + 1, t.text,
                              linked ? fmt::format(" (after '!' after {})", describe(from_)) : ""));
        }
        if (w == Word::kLabel) {
          label_ = name;
          label_token_ = t;
          label_linked_ = linked;
          if (!type.empty()) {
            element(t, type, static_cast<int>(name.size()) + 1, linked, label_, &label_token_, nullptr);
            return;
          }
          st_ = State::kAfterLabel;
          return;
        }
        if (w == Word::kRef) {
          const End r = ref_end(name, t);
          if (linked) {
            edges_.push_back({from_, r});
            st_ = State::kAfterJoin;
          } else {
            tail_ = r;
            st_ = State::kAfterStartRef;
          }
          return;
        }
        const End before = tail_;
        element(t, t.text, 0, linked, "", nullptr, st_ == State::kInElement ? &before : nullptr);
        return;
      }
      case State::kAfterLabel:
        if (w == Word::kType) {
          element(t, t.text, 0, label_linked_, label_, &label_token_, nullptr);
          return;
        }
        fail(label_token_, fmt::format("label '{}:' with no element type after it (got '{}')", label_, t.text));
      case State::kAfterStartRef:
        if (w == Word::kParam)
          fail(t, fmt::format("reference {} takes no parameters, got '{}' (give them where '{}:' is defined)",
                              describe(tail_), t.text, refs_[tail_.index].name));
        fail(t, fmt::format("reference {} at the start of a chain must be followed by '!', got '{}'", describe(tail_),
                            t.text));
    }
  }

  void bang(const Token& t) {
    switch (st_) {
      case State::kStart:
        fail(t, had_line_end_ && file_mode_
                    ? std::string("'!' with no element before it (a chain continues on the next line only when its "
                                  "line ends in '!')")
                    : std::string("'!' with no element before it"));
      case State::kAfterBang:
        fail(t, fmt::format("'!' right after '!' (after {}): an element is missing between them", describe(from_)));
      case State::kAfterLabel:
        fail(label_token_, fmt::format("label '{}:' with no element type after it (got '!')", label_));
      case State::kAfterJoin:
        fail(t, fmt::format("'!' after the join {}: a join ends its chain (to go on from {}, start a chain with '{}. ! ...')",
                            describe(edges_.back().second), refs_[edges_.back().second.index].name,
                            refs_[edges_.back().second.index].name));
      case State::kInElement:
      case State::kAfterStartRef:
        from_ = tail_;
        last_bang_ = t;
        st_ = State::kAfterBang;
        return;
    }
  }

  void eol(const Token& t) {
    switch (st_) {
      case State::kAfterBang:
        return;  // the line ends in '!': the chain goes on
      case State::kAfterLabel:
        fail(label_token_, fmt::format("label '{}:' with no element type after it (the line ends)", label_));
      case State::kAfterStartRef:
        fail(refs_[tail_.index].token,
             fmt::format("reference {} at the start of a chain must be followed by '!' (the line ends)", describe(tail_)));
      default:
        st_ = State::kStart;
        had_line_end_ = true;
    }
  }

  void finish() {
    const Token end = tokens_.empty() ? mark(Token::kEol, "", 1, 1) : tokens_.back();
    switch (st_) {
      case State::kAfterBang:
        fail(last_bang_, fmt::format("{}: the graph ends with '!' (nothing after it to link to)", describe(from_)));
      case State::kAfterLabel:
        fail(label_token_, fmt::format("label '{}:' with no element type after it (the graph ends)", label_));
      case State::kAfterStartRef:
        fail(refs_[tail_.index].token,
             fmt::format("reference {} at the start of a chain must be followed by '!' (the graph ends)", describe(tail_)));
      default:
        break;
    }
    if (g_.nodes.empty()) {
      Token at = end;
      at.line = 1;
      at.column = 1;
      fail(at, file_mode_ ? "no nodes in the graph (only blank lines and comments)" : "no nodes in the graph");
    }
    // References, forward ones included.
    auto resolve = [&](const End& e) -> std::size_t {
      if (!e.is_ref) return e.index;
      const Ref& r = refs_[e.index];
      auto it = named_.find(r.name);
      if (it == named_.end())
        fail(r.token, named_.empty()
                          ? fmt::format("reference '{}.' to an undefined name (no element is named; name one with "
                                        "'{}: TYPE')", r.name, r.name)
                          : fmt::format("reference '{}.' to an undefined name (names: {})", r.name, names_list()));
      return it->second;
    };
    std::vector<bool> linked(g_.nodes.size(), false);
    for (const auto& [a, b] : edges_) {
      EdgeSpec e{resolve(a), resolve(b)};
      linked[e.from] = linked[e.to] = true;
      g_.edges.push_back(e);
    }
    // A word after an element's parameters starts a new chain; alone and linked to nothing it is
    // far more likely a parameter without '=' (or a missing '!') than a graph of its own.
    for (const Candidate& c : candidates_)
      if (!linked[c.node])
        fail(c.token, fmt::format("{}: expected key=value or '!', got '{}' (an element after another's parameters "
                                  "starts a new chain, and nothing links this one)",
                                  describe(c.before), c.token.text));
    if (g_.nodes.size() > 1 && g_.edges.empty()) {
      const NodeSpec& n = g_.nodes[1];
      throw ConfigError(fmt::format("{}: {}: linked to nothing (there is no '!' in the graph{})", n.pos.str(),
                                    describe(1),
                                    file_mode_ ? "; a line that does not end in '!' ends its chain" : ""));
    }
    bool chain = g_.edges.size() + 1 == g_.nodes.size();
    for (std::size_t i = 0; chain && i < g_.edges.size(); ++i)
      chain = g_.edges[i].from == i && g_.edges[i].to == i + 1;
    if (chain) g_.edges.clear();  // the chain form
  }
};

}  // namespace

GraphSpec parse_graph_line(const std::string& line) { return Parser("", false).parse(line); }

GraphSpec parse_graph_text(const std::string& text, const std::string& file) {
  return Parser(file, true).parse(text);
}

GraphSpec parse_graph_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path, fmt::format("cannot read the graph file ({})", std::strerror(errno)));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw DataError(path, "cannot read the graph file (read error)");
  return parse_graph_text(text.str(), path);
}

std::string SourcePos::str() const {
  if (line == 0) return "";
  if (file.empty()) return fmt::format("line {}, column {}", line, column);
  return fmt::format("{}:{}:{}", file, line, column);
}

std::string element_label(const NodeSpec& n) { return n.name.empty() ? n.type : n.name + ": " + n.type; }

std::string element_where(const GraphSpec& spec, std::size_t i) {
  const std::string s = spec.nodes.at(i).pos.str();
  return s.empty() ? fmt::format("element {}", i + 1) : s;
}

std::vector<EdgeSpec> GraphSpec::all_edges() const {
  if (!edges.empty()) return edges;
  std::vector<EdgeSpec> chain;
  for (std::size_t i = 0; i + 1 < nodes.size(); ++i) chain.push_back({i, i + 1});
  return chain;
}

bool GraphSpec::is_chain() const {
  const auto e = all_edges();
  if (e.size() + 1 != nodes.size() && !(nodes.size() <= 1 && e.empty())) return false;
  for (std::size_t i = 0; i < e.size(); ++i)
    if (e[i].from != i || e[i].to != i + 1) return false;
  return true;
}

bool same_graph(const GraphSpec& a, const GraphSpec& b) {
  if (a.nodes.size() != b.nodes.size() || a.all_edges() != b.all_edges()) return false;
  for (std::size_t i = 0; i < a.nodes.size(); ++i)
    if (a.nodes[i].type != b.nodes[i].type || a.nodes[i].name != b.nodes[i].name ||
        a.nodes[i].params.values() != b.nodes[i].params.values())
      return false;
  return true;
}

std::string GraphSpec::to_line() const {
  const std::size_t n = nodes.size();
  if (is_chain()) {
    std::string out;
    for (std::size_t i = 0; i < n; ++i) out += (i ? " ! " : "") + write_element(nodes[i], nodes[i].name);
    return out;
  }
  const auto e = all_edges();
  for (const auto& x : e)
    if (x.from >= n || x.to >= n)
      throw ConfigError(fmt::format("to_line: an edge {} -> {} names no element ({} elements)", x.from, x.to, n));
  // Chains in an order that parses back to the same node order (elements are written where they
  // are defined, in index order) and the same edge order (one '!' per edge, in order). A chain
  // starts with the next element to define or, when the next edge leaves an element already
  // written, with a reference to it; it goes on while the next edge leaves its last element, and
  // ends at a reference (a join) when that edge's target is not the next element to define.
  struct Item {
    std::size_t node;
    bool ref;
  };
  std::vector<std::vector<Item>> chains;
  std::size_t d = 0, k = 0;
  while (k < e.size() || d < n) {
    std::vector<Item> c;
    std::size_t tail;
    if (k < e.size() && e[k].from < d) {
      c.push_back({e[k].from, true});
      tail = e[k].from;
    } else {
      c.push_back({d, false});
      tail = d++;
    }
    while (k < e.size() && e[k].from == tail) {
      const std::size_t v = e[k++].to;
      if (v == d) {
        c.push_back({v, false});
        tail = d++;
      } else {
        c.push_back({v, true});
        break;
      }
    }
    chains.push_back(std::move(c));
  }
  // Labels: the element's name, or one made up ('@' + type + number: anonymous, so it parses back
  // to an unnamed element) for an unnamed element that is referred to, or that is linked to nothing
  // (a bare element after another's parameters would read as a missing '=').
  std::vector<bool> needs(n, false), linked(n, false);
  for (const auto& c : chains)
    for (const Item& it : c)
      if (it.ref) needs[it.node] = true;
  for (const auto& x : e) linked[x.from] = linked[x.to] = true;
  for (std::size_t i = 1; i < n; ++i)
    if (!linked[i]) needs[i] = true;
  std::vector<std::string> label(n);
  std::set<std::string> used;
  for (std::size_t i = 0; i < n; ++i) {
    if (!nodes[i].name.empty()) { label[i] = nodes[i].name; continue; }
    if (!needs[i]) continue;
    std::string base;
    for (char ch : nodes[i].type)
      base += ((ch >= 'A' && ch <= 'Z') || (ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') || ch == '_' || ch == '-')
                  ? ch
                  : '_';
    if (!valid_name(base, false)) base = "n" + base;
    for (int num = 1;; ++num) {
      std::string l = fmt::format("@{}{}", base, num);
      if (used.insert(l).second) { label[i] = l; break; }
    }
  }
  std::string out;
  for (const auto& c : chains) {
    if (!out.empty()) out += "  ";
    for (std::size_t j = 0; j < c.size(); ++j) {
      if (j) out += " ! ";
      out += c[j].ref ? label[c[j].node] + "." : write_element(nodes[c[j].node], label[c[j].node]);
    }
  }
  return out;
}

}  // namespace pr
