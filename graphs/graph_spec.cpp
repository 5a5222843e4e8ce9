#include "graphs/graph_spec.hpp"

#include <fmt/format.h>

#include "nodes/node.hpp"

namespace pr {
namespace {

// Splits on whitespace, keeping "quoted values" (with \" escapes) together; '!' is its own token.
std::vector<std::string> tokenize(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  bool quoted = false, have = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    char c = line[i];
    if (quoted) {
      if (c == '\\' && i + 1 < line.size()) { cur += line[++i]; continue; }
      if (c == '"') { quoted = false; continue; }
      cur += c;
      continue;
    }
    if (c == '"') { quoted = true; have = true; continue; }
    if (c == ' ' || c == '\t' || c == '\n' || c == '\r') {
      if (have) { out.push_back(cur); cur.clear(); have = false; }
      continue;
    }
    if (c == '!') {
      if (have) { out.push_back(cur); cur.clear(); have = false; }
      out.push_back("!");
      continue;
    }
    cur += c;
    have = true;
  }
  if (quoted) throw ConfigError("graph line: unterminated quote");
  if (have) out.push_back(cur);
  return out;
}

bool needs_quotes(const std::string& v) {
  return v.empty() || v.find_first_of(" \t\r\n\"!") != std::string::npos;
}

}  // namespace

GraphSpec parse_graph_line(const std::string& line) {
  GraphSpec g;
  auto tokens = tokenize(line);
  bool expect_type = true;
  for (const auto& t : tokens) {
    if (t == "!") {
      if (expect_type) throw ConfigError(fmt::format("graph line: '!' without a node before it (element {})", g.nodes.size() + 1));
      expect_type = true;
      continue;
    }
    if (expect_type) {
      if (t.find('=') != std::string::npos)
        throw ConfigError(fmt::format("graph line: element {} starts with a parameter '{}', not a node type", g.nodes.size() + 1, t));
      g.nodes.push_back({t, {}});
      expect_type = false;
      continue;
    }
    auto eq = t.find('=');
    if (eq == std::string::npos || eq == 0)
      throw ConfigError(fmt::format("graph line: {}: expected key=value, got '{}'", g.nodes.back().type, t));
    std::string k = t.substr(0, eq);
    if (g.nodes.back().params.has(k))
      throw ConfigError(fmt::format("graph line: {}: parameter '{}' given twice", g.nodes.back().type, k));
    g.nodes.back().params.set(k, t.substr(eq + 1));
  }
  if (g.nodes.empty()) throw ConfigError("graph line: no nodes");
  if (expect_type) throw ConfigError("graph line: ends with '!'");
  return g;
}

std::string GraphSpec::to_line() const {
  std::string out;
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    if (i) out += " ! ";
    out += nodes[i].type;
    for (const auto& [k, v] : nodes[i].params.values()) {
      std::string val = v;
      if (needs_quotes(v)) {
        std::string q = "\"";
        for (char c : v) { if (c == '"' || c == '\\') q += '\\'; q += c; }
        val = q + "\"";
      }
      out += fmt::format(" {}={}", k, val);
    }
  }
  return out;
}

}  // namespace pr
