#include "graphs/graph_builder.hpp"

#include <fmt/format.h>

#include "graphs/graph_check.hpp"
#include "nodes/node.hpp"

namespace pr {
namespace {

bool valid_name(const std::string& s) {
  auto alpha = [](char c) { return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || c == '_'; };
  if (s.empty() || !alpha(s[0])) return false;
  for (char c : s)
    if (!alpha(c) && !(c >= '0' && c <= '9') && c != '-') return false;
  return true;
}

}  // namespace

NodeRef GraphBuilder::add(const std::string& type, const ParamList& params, const std::string& name) {
  if (type.empty()) throw ConfigError(fmt::format("GraphBuilder: element {}: empty type", spec_.nodes.size() + 1));
  if (!name.empty() && !valid_name(name))
    throw ConfigError(fmt::format("GraphBuilder: element {} ({}): bad name '{}': a name is a letter or '_' followed "
                                  "by letters, digits, '_' or '-'",
                                  spec_.nodes.size() + 1, type, name));
  NodeSpec n;
  n.type = type;
  n.params = Params(params.values());
  n.name = name;
  spec_.nodes.push_back(std::move(n));
  return NodeRef{spec_.nodes.size() - 1};
}

void GraphBuilder::check_ref(NodeRef r, const char* what) const {
  if (r.index >= spec_.nodes.size())
    throw ConfigError(fmt::format("GraphBuilder::{}: element {} does not exist (the builder has {})", what, r.index + 1,
                                  spec_.nodes.size()));
}

GraphBuilder& GraphBuilder::link(NodeRef from, NodeRef to) {
  check_ref(from, "link");
  check_ref(to, "link");
  spec_.edges.push_back({from.index, to.index});
  return *this;
}

NodeRef GraphBuilder::tee(NodeRef from, const std::string& name) {
  check_ref(from, "tee");
  NodeRef t = add("tee", {}, name);
  link(from, t);
  return t;
}

const NodeSpec& GraphBuilder::node(NodeRef r) const {
  check_ref(r, "node");
  return spec_.nodes[r.index];
}

GraphSpec GraphBuilder::spec() const {
  GraphSpec g = spec_;
  if (g.nodes.size() > 1 && g.edges.empty()) {
    std::string names;
    for (const auto& n : g.nodes) names += (names.empty() ? "" : ", ") + (n.name.empty() ? n.type : n.name + ": " + n.type);
    throw ConfigError(fmt::format("GraphBuilder: {} elements and no link between them ({})", g.nodes.size(), names));
  }
  bool chain = g.edges.size() + 1 == g.nodes.size();
  for (std::size_t i = 0; chain && i < g.edges.size(); ++i)
    chain = g.edges[i].from == i && g.edges[i].to == i + 1;
  if (chain) g.edges.clear();
  return g;
}

RunStats GraphBuilder::run(const RunOptions& options) const {
  const GraphSpec g = spec();
  check_graph(g);
  return run_graph(g, options);
}

}  // namespace pr
