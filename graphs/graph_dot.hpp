#pragma once
// A graph as Graphviz dot (`primereach graph`, `--print-graph=dot`), and its SVG through `dot`.
//
// One node per element, its label the type (and `name:`), its parameters and its placement;
// sources are drawn as an inverted house, per-stream nodes as rounded boxes, shared nodes (one
// instance after every stream has merged: writers, sinks) as double-outlined boxes in another
// colour, unchecked nodes (no port info) dashed. Each edge is labelled with the kinds that can flow
// on it (graphs/port_types.hpp), but for StreamInfo, EndOfStream and ErrorReport, which flow on
// every edge; the kinds its upstream element adds itself are in bold. An element whose needs are
// not met is outlined in red (and one whose soft needs are not met in orange), with the message
// as its tooltip.
#include <string>

#include "graphs/graph_spec.hpp"

namespace pr {

/// The graph in dot (a `digraph`), never throws for type errors (they are drawn).
std::string to_dot(const GraphSpec& spec);

/// True when Graphviz's `dot` is on PATH.
bool have_graphviz();

/// Runs `dot -Tsvg` on `dot_text` and writes the SVG to `out`: into a temporary file beside it,
/// renamed into place when dot succeeded, so `out` is never half-written. Throws ConfigError when
/// `dot` is not installed, DataError when it fails (with its message) or `out` cannot be written.
void write_svg(const std::string& dot_text, const std::string& out);

}  // namespace pr
