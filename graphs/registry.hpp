#pragma once
// Node registry: maps the names used in graph lines to factories, with a description for
// `primereach nodes` (ports and parameters, gst-inspect style).
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "nodes/node.hpp"

namespace pr {

struct NodeDoc {
  std::string name;
  std::string kind;     // "reader", "source", "node"
  std::string summary;
  std::string inputs, outputs;
  std::vector<std::pair<std::string, std::string>> params;  // name, "default — meaning"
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
