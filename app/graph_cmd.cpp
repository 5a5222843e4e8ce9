// primereach graph — draws a graph: its Graphviz dot on stdout, or with --svg an SVG file.
//   primereach graph --dot "adt_reader path=rec ! gaze_projector ! ..." [--svg g.svg]
//   primereach graph -f curation.graph [--svg g.svg]
// The graph is checked first (structure, then port types): a structural error stops it (exit 64);
// a type error is logged, the graph is still drawn (the element in red) and the exit code is 64.
#include <fmt/format.h>
#include <iostream>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "graphs/graph_check.hpp"
#include "graphs/graph_dot.hpp"
#include "graphs/port_types.hpp"
#include "graphs/registry.hpp"
#include "nodes/io/csv.hpp"

namespace pr::cli {

void add_graph(CLI::App& app, int& rc) {
  auto* cmd = app.add_subcommand("graph", "draw a graph (a line or a graph file) as Graphviz dot, or as SVG with --svg");
  auto line = std::make_shared<std::string>();
  auto file = std::make_shared<std::string>();
  auto svg = std::make_shared<std::string>();
  cmd->add_option("--dot", *line, "the graph line to draw");
  cmd->add_option("-f,--file", *file, "a graph file to draw (the graph language spread over lines)");
  cmd->add_option("--svg", *svg, "write an SVG here (Graphviz: dot -Tsvg) instead of printing the dot text");
  cmd->callback([line, file, svg, &rc] {
    try {
      if (line->empty() == file->empty()) throw ConfigError("graph: give the graph as --dot LINE or -f FILE (one of them)");
      const GraphSpec spec = line->empty() ? parse_graph_file(*file) : parse_graph_line(*line);
      for (std::size_t i = 0; i < spec.nodes.size(); ++i)
        if (spec.nodes[i].type == "generator" && !Registry::instance().doc("generator"))
          throw ConfigError(fmt::format(
              "{}: graph: the generator node lives in primereach-model (it needs libtorch); draw this graph with "
              "`primereach run LINE --print-graph=dot | dot -Tsvg -o OUT.svg`",
              element_where(spec, i)));
      check_structure(spec);
      const PortReport ports = analyse_ports(spec);
      for (const auto& w : ports.warnings) spdlog::warn("{}", w);
      for (const auto& e : ports.errors) spdlog::error("{}", e);
      const std::string dot = to_dot(spec);
      if (svg->empty()) {
        std::cout << dot;
      } else {
        write_svg(dot, *svg);
        spdlog::info("graph: wrote {}", *svg);
      }
      rc = ports.errors.empty() ? kOk : kUsage;
    } catch (const ConfigError& e) {
      spdlog::error("{}", e.what());
      rc = kUsage;
    } catch (const DataError& e) {
      spdlog::error("{}", e.what());
      rc = kDataErr;
    }
  });
}

}  // namespace pr::cli
