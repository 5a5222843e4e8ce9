#pragma once
// Node registry: maps the names used in graph lines to factories, with a description for
// `primereach nodes` (ports and parameters, gst-inspect style) and the port types the graph check
// uses (graphs/port_types.hpp).
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "graphs/port_types.hpp"
#include "nodes/node.hpp"

namespace pr {

struct NodeDoc {
  using ParamDocs = std::vector<std::pair<std::string, std::string>>;
  NodeDoc() = default;
  /// The first six as a user node writes them ({name, "", summary, inputs, outputs, params}).
  NodeDoc(std::string name_, std::string kind_, std::string summary_, std::string inputs_, std::string outputs_,
          ParamDocs params_, Placement placement_ = Placement::kPerStream, std::string example_ = {},
          Ports ports_ = {})
      : name(std::move(name_)), kind(std::move(kind_)), summary(std::move(summary_)), inputs(std::move(inputs_)),
        outputs(std::move(outputs_)), params(std::move(params_)), placement(placement_),
        example(std::move(example_)), ports(std::move(ports_)) {}

  std::string name;
  std::string kind;     // "reader", "source", "node" (set by the registry)
  std::string summary;
  std::string inputs, outputs;  // free text: what it takes and gives, with the nuances ports lack
  /// name, "default — meaning" ("required — ...", "(none) — ..."; ranges as "a | b" in the meaning).
  ParamDocs params;
  Placement placement = Placement::kPerStream;  // nodes: one per stream, or shared by all streams
  std::string example;  // a graph line that uses it
  /// Port types (graphs/port_types.hpp). ports.known == false: unchecked (anything in, anything out).
  Ports ports;
};

/// A link source (zmq_source) yields envelopes of many streams, already merged and sequenced.
using NodeFactory = std::function<std::unique_ptr<Node>(const Params&)>;
using ReaderFactory = std::function<std::vector<Recording>(const Params&)>;
using LinkFactory = std::function<std::unique_ptr<Source>(const Params&)>;

class Registry {
 public:
  static const Registry& instance();

  /// Adds a user node (call before building graphs that use it); it then works in graph lines
  /// and `nodes` lists it. Throws ConfigError if the name is taken.
  static void register_node(NodeDoc doc, NodeFactory factory);
  static void register_reader(NodeDoc doc, ReaderFactory factory);

  bool is_reader(const std::string& n) const { return readers_.count(n) > 0; }
  bool is_link(const std::string& n) const { return links_.count(n) > 0; }
  bool is_node(const std::string& n) const { return nodes_.count(n) > 0; }

  std::vector<Recording> open(const std::string& n, const Params& p) const;
  std::unique_ptr<Source> open_link(const std::string& n, const Params& p) const;
  std::unique_ptr<Node> make(const std::string& n, const Params& p) const;

  const std::vector<NodeDoc>& docs() const { return docs_; }
  /// The doc of `n`, or nullptr when unknown.
  const NodeDoc* doc(const std::string& n) const;
  /// Throws ConfigError listing the known names if `n` is unknown.
  void check_known(const std::string& n, std::size_t position) const;

 private:
  Registry();
  static Registry& mutable_instance();
  void add_reader(NodeDoc d, ReaderFactory f);
  void add_link(NodeDoc d, LinkFactory f);
  void add_node(NodeDoc d, NodeFactory f);

  std::map<std::string, ReaderFactory> readers_;
  std::map<std::string, LinkFactory> links_;
  std::map<std::string, NodeFactory> nodes_;
  std::vector<NodeDoc> docs_;
};

}  // namespace pr
