#pragma once
// A graph description: a line of nodes joined by '!', in the manner of gst-launch:
//   adt_reader path=rec ! gaze_projector ! prime_detector window_s=10 ! dataset_writer out=ds
// The first element is a source (a reader or zmq_source); the rest are nodes.
#include <string>
#include <vector>

#include "nodes/params.hpp"

namespace pr {

struct NodeSpec {
  std::string type;
  Params params;
};

struct GraphSpec {
  std::vector<NodeSpec> nodes;
  /// The line form again (parse(to_line(g)) == g).
  std::string to_line() const;
};

/// Throws ConfigError naming the element and the offending token.
GraphSpec parse_graph_line(const std::string& line);

}  // namespace pr
