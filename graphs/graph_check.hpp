#pragma once
// Checks a GraphSpec before anything runs. Every error is a ConfigError that names the element
// (type, `name:` when it has one) and where it was written (SourcePos::str()), and for an edge
// both of its ends.
#include "graphs/graph_spec.hpp"

namespace pr {

/// Structure: every type known to the registry; names unique; references resolved (the parser
/// does this, a builder may not); no cycle (names the elements on it); sources (readers, links)
/// have no input and every other element has one (a dangling branch names its element); at least
/// one source.
void check_structure(const GraphSpec& spec);

/// Port types (graphs/port_types.hpp): what can reach each element's input against what it needs.
void check_types(const GraphSpec& spec);

/// Both, structure first.
void check_graph(const GraphSpec& spec);

}  // namespace pr
