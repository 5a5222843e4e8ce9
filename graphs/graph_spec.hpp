#pragma once
// A graph description: nodes and the edges between them, written in the manner of gst-launch.
//
// A line is one chain, each element's output into the next one's input:
//   adt_reader path=rec ! gaze_projector ! prime_detector window_s=10 ! dataset_writer out=ds
// A graph is several chains. An element may be named (`NAME:` before its type) and referred to
// as `NAME.`: at the start of a chain, the chain continues from that element's output (a branch);
// after a '!', the chain ends in that element's input (a join). A new chain starts where an
// element is followed by a word that is not `key=value` and not '!':
//   adt_reader path=a ! j.   bvh_reader path=b.bvh ! j.
//   j: gaze_projector ! t: tee ! dataset_writer out=ds   t. ! gaze_csv_writer file=g.csv
// `tee` sends every message to every branch (any element with several successors does too; tee
// names the fork). Sources (readers, zmq_source, live_source) have no input; every other element
// has at least one.
//
// In a graph file (`primereach run -f FILE`) the same language is spread over lines: a line that
// ends in '!' continues on the next (blank and comment lines between are skipped), any other line
// ends its chain, and '#' starts a comment to the end of the line (not inside a "quoted value"; in
// a command-line graph '#' is an ordinary character).
// Parse errors and graph errors name file:line:column (or "line L, column C") and the element.
//
// The grammar, precisely:
//   graph   := chain { chain }
//   chain   := head { '!' element } [ '!' ref ]     a join (`! j.`) ends its chain
//   head    := element | ref                        a branch (`t.`) must be followed by '!'
//   element := [ label ] TYPE { KEY '=' VALUE }
//   label   := [ '@' ] NAME ':'                     also in one word with the type: `t:tee`
//   ref     := [ '@' ] NAME '.'
//   NAME    := [A-Za-z_][A-Za-z0-9_-]*
// VALUE may be quoted ("a b", with \" and \\ escapes; spaces, '!', '#' and line breaks are kept).
// A reference may come before the element it names. A reference takes no parameters (they go
// where the name is defined). `@NAME:` is an anonymous label: it links like a name but leaves the
// element unnamed; to_line() writes such labels (`@tee1`) for unnamed elements it must refer to.
// A chain ends at a join, where a word after an element's parameters starts the next one, and in
// a file at a line end. An unlabelled element that starts a chain right after another element's
// parameters and that nothing links is an error ("b: expected key=value or '!', got 'oops'"): it
// is a missing '=' or '!' far more often than a graph of its own. So is a graph of several elements
// without a single '!'. A graph that is one chain in the order written (names or not) has the
// chain form: `edges` empty.
#include <cstddef>
#include <string>
#include <vector>

#include "nodes/params.hpp"

namespace pr {

/// Where an element was written (file empty for a command-line graph; line and column 1-based;
/// 0 when the element was built in code).
struct SourcePos {
  std::string file;
  int line = 0, column = 0;
  /// "file:line:column", "line L, column C" for a command line, or "" when unknown.
  std::string str() const;
};

struct NodeSpec {
  std::string type;
  Params params;
  std::string name{};  // `name:` label, unique in the graph; empty when unnamed
  SourcePos pos{};
};

struct EdgeSpec {
  std::size_t from = 0, to = 0;  // indices into GraphSpec::nodes
  bool operator==(const EdgeSpec&) const = default;
};

struct GraphSpec {
  std::vector<NodeSpec> nodes;
  /// Empty: the nodes form one chain, nodes[i] → nodes[i + 1] (what code that builds a preset
  /// line writes). Otherwise every edge, in the order written.
  std::vector<EdgeSpec> edges;

  /// `edges`, or the chain's edges when `edges` is empty.
  std::vector<EdgeSpec> all_edges() const;
  /// True when the graph is one chain (no branch, no join).
  bool is_chain() const;
  /// The text form again: parse_graph_line(g.to_line()) gives g back (nodes, names, params, edges;
  /// not positions). A chain is written as one chain; a DAG with the names it needs.
  std::string to_line() const;
};

/// How an element is named in messages: "prime_detector" or "pd: prime_detector".
std::string element_label(const NodeSpec& n);
/// Where element i was written: pos.str(), or "element i+1" when the position is unknown.
std::string element_where(const GraphSpec& spec, std::size_t i);

/// Same nodes (type, name, params) and same edges; positions are ignored.
bool same_graph(const GraphSpec& a, const GraphSpec& b);

/// Parses the line (or several chains on one line). Throws ConfigError naming the element, its
/// column and the offending token.
GraphSpec parse_graph_line(const std::string& line);
/// Parses a graph file's text; `file` names it in positions and errors.
GraphSpec parse_graph_text(const std::string& text, const std::string& file);
/// Reads and parses a graph file. Throws ConfigError (file:line:column) or DataError (unreadable).
GraphSpec parse_graph_file(const std::string& path);

}  // namespace pr
