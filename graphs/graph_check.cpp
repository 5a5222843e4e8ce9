#include "graphs/graph_check.hpp"

#include <algorithm>
#include <fmt/format.h>
#include <map>
#include <string>
#include <vector>

#include "graphs/registry.hpp"
#include "nodes/node.hpp"

namespace pr {
namespace {

// "line 1, column 5: pd: prime_detector", the way messages start.
std::string at(const GraphSpec& g, std::size_t i) { return element_where(g, i) + ": " + element_label(g.nodes[i]); }

// "pd: prime_detector (line 1, column 5)", for an element named inside a message.
std::string named(const GraphSpec& g, std::size_t i) {
  return fmt::format("{} ({})", element_label(g.nodes[i]), element_where(g, i));
}

}  // namespace

void check_structure(const GraphSpec& spec) {
  const auto& reg = Registry::instance();
  const std::size_t n = spec.nodes.size();
  if (n == 0) throw ConfigError("graph: no elements");

  // Types, with the registry's list of known names.
  for (std::size_t i = 0; i < n; ++i) {
    try {
      reg.check_known(spec.nodes[i].type, i + 1);
    } catch (const ConfigError& e) {
      const std::string p = spec.nodes[i].pos.str();
      throw ConfigError(fmt::format("{}{}{}", p.empty() ? "" : p + ": ", e.what(),
                                    spec.nodes[i].name.empty() ? "" : " (named '" + spec.nodes[i].name + "')"));
    }
  }

  // Edges name elements.
  const auto edges = spec.all_edges();
  for (std::size_t k = 0; k < edges.size(); ++k) {
    const EdgeSpec& e = edges[k];
    if (e.from < n && e.to < n) continue;
    auto end = [&](std::size_t i) { return i < n ? named(spec, i) : fmt::format("element {} (none)", i + 1); };
    throw ConfigError(fmt::format("graph: edge {} ({} -> {}) names an element that does not exist (the graph has {})",
                                  k + 1, end(e.from), end(e.to), n));
  }

  // Names unique.
  std::map<std::string, std::size_t> names;
  for (std::size_t i = 0; i < n; ++i) {
    const std::string& nm = spec.nodes[i].name;
    if (nm.empty()) continue;
    auto [it, fresh] = names.emplace(nm, i);
    if (!fresh)
      throw ConfigError(fmt::format("{}: name '{}' used twice: {} and {}", at(spec, i), nm, named(spec, it->second),
                                    named(spec, i)));
  }

  std::vector<std::vector<std::size_t>> succ(n), pred(n);
  for (const auto& e : edges) {
    succ[e.from].push_back(e.to);
    pred[e.to].push_back(e.from);
  }
  auto is_source = [&](std::size_t i) { return reg.is_reader(spec.nodes[i].type) || reg.is_link(spec.nodes[i].type); };

  bool any_source = false;
  for (std::size_t i = 0; i < n; ++i) any_source = any_source || is_source(i);

  for (std::size_t i = 0; i < n; ++i)
    if (is_source(i) && !pred[i].empty())
      throw ConfigError(fmt::format("{}: a source has an input (from {}); a reader or link only starts a chain", at(spec, i),
                                    named(spec, pred[i].front())));

  for (std::size_t i = 0; i < n; ++i) {
    if (!is_source(i) && pred[i].empty())
      throw ConfigError(fmt::format("{}: no input: a dangling branch (only readers and links start a chain; "
                                    "link an element into it){}",
                                    at(spec, i), any_source ? "" : "; the graph has no source at all"));
    if (is_source(i) && succ[i].empty())
      throw ConfigError(fmt::format("{}: reads into nothing (a source needs '!' and an element after it)", at(spec, i)));
  }

  if (!any_source)  // every element has an input: only a cycle gets here
    throw ConfigError(fmt::format("{}: the graph has no source: it must start at a reader or a link (zmq_source, "
                                  "live_source)",
                                  at(spec, 0)));

  // Cycles: depth-first, naming the elements on the first one found.
  {
    std::vector<int> state(n, 0);  // 0 new, 1 on the stack, 2 done
    std::vector<std::size_t> stack;
    std::vector<std::size_t> cycle;
    auto dfs = [&](auto&& self, std::size_t u) -> bool {
      state[u] = 1;
      stack.push_back(u);
      for (std::size_t v : succ[u]) {
        if (state[v] == 1) {
          auto it = std::find(stack.begin(), stack.end(), v);
          cycle.assign(it, stack.end());
          cycle.push_back(v);
          return true;
        }
        if (state[v] == 0 && self(self, v)) return true;
      }
      stack.pop_back();
      state[u] = 2;
      return false;
    };
    for (std::size_t i = 0; i < n && cycle.empty(); ++i)
      if (state[i] == 0) dfs(dfs, i);
    if (!cycle.empty()) {
      std::string path;
      for (std::size_t j = 0; j < cycle.size(); ++j)
        path += (j ? " -> " : "") + (j + 1 < cycle.size() ? named(spec, cycle[j]) : element_label(spec.nodes[cycle[j]]));
      throw ConfigError(fmt::format("{}: a cycle: {}", at(spec, cycle.front()), path));
    }
  }
}

void check_graph(const GraphSpec& spec) {
  check_structure(spec);
  check_types(spec);
}

}  // namespace pr
