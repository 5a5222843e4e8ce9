#pragma once
// Builds a GraphSpec in code, the way oneTBB's make_edge or Holoscan's add_flow connect nodes:
// add elements, then link them. The result is the same GraphSpec the graph language gives
// (graphs/graph_spec.hpp): the builder, a graph line and a graph file written for the same graph
// are same_graph().
//
//   GraphBuilder g;
//   auto r = g.add("adt_reader", {{"path", "rec"}});
//   auto p = g.add("gaze_projector");
//   g.link(r, p);
//   auto t = g.tee(p, "t");                   // a tee after p, named t (unnamed: to_line() writes @tee1)
//   auto w = g.add("dataset_writer", {{"out", "ds"}}, "writer");
//   auto c = g.add("gaze_csv_writer", {{"file", "g.csv"}});
//   g.link(t, w).link(t, c);
//   RunStats st = g.run();                    // check_graph, then run_graph
//
// is the graph
//   adt_reader path=rec ! gaze_projector ! t: tee ! writer: dataset_writer out=ds
//   t. ! gaze_csv_writer file=g.csv
// (a graph file may write it on these two lines; a line has them side by side). Edges keep the order of the link() calls (tee() links once). A
// builder whose links make one chain in the order the elements were added (each added element
// linked from the one before) gives the chain form, edges empty, like the line
// `adt_reader path=rec ! gaze_projector`.
#include <cstddef>
#include <initializer_list>
#include <map>
#include <string>
#include <utility>

#include "graphs/graph_spec.hpp"
#include "graphs/runner.hpp"
#include "nodes/params.hpp"

namespace pr {

/// An element of one GraphBuilder (its index in GraphSpec::nodes).
struct NodeRef {
  std::size_t index = 0;
  bool operator==(const NodeRef&) const = default;
};

/// An element's parameters for GraphBuilder::add: {{"key", "value"}, ...}, a std::map or a Params.
class ParamList {
 public:
  using KeyValues = std::map<std::string, std::string>;
  ParamList() = default;
  ParamList(std::initializer_list<std::pair<const std::string, std::string>> kv) : kv_(kv) {}
  ParamList(KeyValues kv) : kv_(std::move(kv)) {}
  ParamList(const Params& p) : kv_(p.values()) {}
  const KeyValues& values() const { return kv_; }

 private:
  KeyValues kv_;
};

class GraphBuilder {
 public:
  /// Adds an element (a registered type; checked by check_graph, not here). `name` is its `NAME:`
  /// label (a letter or '_', then letters, digits, '_' or '-'; ConfigError otherwise); names are
  /// not checked for uniqueness here (check_structure does).
  NodeRef add(const std::string& type, const ParamList& params = {}, const std::string& name = {});

  /// An edge from's output → to's input. Throws ConfigError for an element of another builder.
  GraphBuilder& link(NodeRef from, NodeRef to);

  /// Adds a `tee` fed by `from` and returns it; branches link from it.
  NodeRef tee(NodeRef from, const std::string& name = {});

  std::size_t size() const { return spec_.nodes.size(); }
  const NodeSpec& node(NodeRef r) const;

  /// The graph: the chain form (edges empty) when it is one chain in the order added, else every
  /// edge in the order linked. Throws ConfigError for several elements and no link at all (the
  /// chain form could not tell them from a chain).
  GraphSpec spec() const;

  /// check_graph(spec()) (graphs/graph_check.hpp), then run_graph.
  RunStats run(const RunOptions& options = {}) const;

 private:
  void check_ref(NodeRef r, const char* what) const;
  GraphSpec spec_;  // edges as linked, never in the chain form
};

}  // namespace pr
