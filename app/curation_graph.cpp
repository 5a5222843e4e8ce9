#include "app/curation_graph.hpp"

#include <fmt/format.h>

#include "nodes/node.hpp"

namespace pr {

namespace {
std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ",") + x;
  return s;
}
std::string num(double v) { return fmt::format("{}", v); }
}  // namespace

GraphSpec curation_graph(const CurateOptions& o) {
  GraphSpec full;
  if (!o.receive.empty() && !o.paths.empty())
    throw ConfigError("curate: --receive takes no paths (the sending process reads them)");
  if (o.receive.empty()) {
    if (o.format.empty()) throw ConfigError("curate: --format is required");
    if (o.paths.empty()) throw ConfigError("curate: give at least one recording path");
  }
  if (o.send.empty() && o.out.empty()) throw ConfigError("curate: --out is required");
  if (!o.send.empty() && !o.receive.empty()) throw ConfigError("curate: --send and --receive exclude each other");

  const std::string reader = o.format == "bvh" ? "bvh_reader" : o.format + "_reader";
  NodeSpec r{reader, {}};
  r.params.set("path", join(o.paths));
  if (!o.gaze.empty()) {
    if (o.format != "mps" && o.format != "adt") throw ConfigError("curate: --gaze applies to mps and adt folders");
    r.params.set("gaze", o.gaze);
  }
  full.nodes.push_back(r);
  full.nodes.push_back({"gaze_projector", {}});
  if (!o.gaze_out.empty()) {
    std::string file = o.gaze_out;
    if (o.paths.size() > 1 || o.format == "hdepic" || o.format == "bvh") {
      if (file.find("{recording}") == std::string::npos) {
        auto dot = file.rfind('.');
        file = dot == std::string::npos ? file + "-{recording}" : file.substr(0, dot) + "-{recording}" + file.substr(dot);
      }
    }
    Params p;
    p.set("file", file);
    full.nodes.push_back({"gaze_csv_writer", p});
  }
  if (o.format == "bvh") {
    full.nodes.push_back({"reach_detector", {}});
  } else if (o.format != "hdepic") {
    Params p;
    if (o.format == "hot3d") p.set("hands", "hands");
    if (o.hand_threshold_m >= 0) p.set("hand_threshold_m", num(o.hand_threshold_m));
    full.nodes.push_back({"in_hand_detector", p});
  }
  {
    Params p;
    p.set("window_s", num(o.window_s));
    p.set("near_miss_m", num(o.near_miss_m));
    full.nodes.push_back({"prime_detector", p});
  }
  {
    Params p;
    p.set("min_movement_m", num(o.min_movement_m));
    full.nodes.push_back({"sequence_cutter", p});
  }
  full.nodes.push_back({"feature_encoder", {}});
  if (!o.eval_out.empty()) {
    Params p;
    p.set("out", o.eval_out);
    p.set("split_seed", fmt::format("{}", o.split_seed));
    full.nodes.push_back({"metrics", p});
  }
  {
    Params p;
    p.set("out", o.out.empty() ? std::string("unused") : o.out);
    p.set("split_seed", fmt::format("{}", o.split_seed));
    full.nodes.push_back({"dataset_writer", p});
  }
  if (o.send.empty() && o.receive.empty()) return full;

  // Cut after the named node: the sender keeps [reader .. split_after] + zmq_sink, the receiver
  // runs zmq_source + the rest. The receiver cannot know the reader, so it rebuilds the tail.
  std::size_t cut = 0;
  for (std::size_t i = 1; i < full.nodes.size(); ++i)
    if (full.nodes[i].type == o.split_after) cut = i;
  if (o.receive.empty() && cut == 0)
    throw ConfigError(fmt::format("curate: --split-after {}: no such node in this graph", o.split_after));
  GraphSpec part;
  if (!o.send.empty()) {
    part.nodes.assign(full.nodes.begin(), full.nodes.begin() + static_cast<std::ptrdiff_t>(cut) + 1);
    Params p;
    p.set("endpoint", o.send);
    part.nodes.push_back({"zmq_sink", p});
  } else {
    Params p;
    p.set("endpoint", o.receive);
    part.nodes.push_back({"zmq_source", p});
    // The tail after the split point is format-independent.
    bool after = false;
    for (const auto& n : full.nodes) {
      if (after) part.nodes.push_back(n);
      if (n.type == o.split_after) after = true;
    }
    if (!after) throw ConfigError(fmt::format("curate: --split-after {}: no such node", o.split_after));
  }
  return part;
}

}  // namespace pr
