#include "app/curation_graph.hpp"

#include <algorithm>
#include <fmt/format.h>

#include "app/cli.hpp"  // set_link_security
#include "nodes/mixed_reader.hpp"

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
    if (o.paths.empty()) throw ConfigError("curate: give at least one recording path");
  }
  if (o.send.empty() && o.out.empty()) throw ConfigError("curate: --out is required");
  if (!o.send.empty() && !o.receive.empty()) throw ConfigError("curate: --send and --receive exclude each other");
  if (!o.sender_name.empty() && o.send.empty()) throw ConfigError("curate: --sender-name goes with --send");
  if ((o.senders != 1 || o.sender_timeout_s >= 0) && o.receive.empty())
    throw ConfigError("curate: --senders and --sender-timeout go with --receive");
  if (o.senders < 1) throw ConfigError("curate: --senders must be at least 1");
  if ((!o.curve_key.empty() || o.insecure) && o.send.empty() && o.receive.empty())
    throw ConfigError("curate: --curve-key and --insecure go with --send or --receive");
  if (!o.curve_server.empty() && o.send.empty()) throw ConfigError("curate: --curve-server goes with --send");
  if (!o.curve_allow.empty() && o.receive.empty()) throw ConfigError("curate: --curve-allow goes with --receive");

  // Each path's format: its FORMAT: prefix, else --format. One format gives that format's preset
  // exactly; several give mixed_reader and the union of the presets' event detectors.
  std::vector<std::string> formats, plain_paths, prefixed_paths;
  for (const auto& entry : o.paths) {
    auto [format, path] = split_format_prefix(entry);
    if (format.empty()) format = o.format;
    if (format.empty())
      throw ConfigError(fmt::format("curate: {} has no format: give --format or write it as FORMAT:PATH", entry));
    if (std::find(formats.begin(), formats.end(), format) == formats.end()) formats.push_back(format);
    plain_paths.push_back(path);
    prefixed_paths.push_back(format + ":" + path);
  }
  const bool mixed = formats.size() > 1;
  const std::string format = formats.empty() ? o.format : formats.front();
  const auto has = [&](const char* f) { return std::find(formats.begin(), formats.end(), f) != formats.end(); };

  NodeSpec r{mixed ? "mixed_reader" : format == "bvh" ? "bvh_reader" : format + "_reader", {}};
  r.params.set("path", join(mixed ? prefixed_paths : plain_paths));
  if (!o.gaze.empty()) {
    if (mixed || (format != "mps" && format != "adt")) throw ConfigError("curate: --gaze applies to mps and adt folders");
    r.params.set("gaze", o.gaze);
  }
  full.nodes.push_back(r);
  full.nodes.push_back({"gaze_projector", {}});
  if (!o.gaze_out.empty()) {
    std::string file = o.gaze_out;
    if (o.paths.size() > 1 || format == "hdepic" || format == "bvh") {
      if (file.find("{recording}") == std::string::npos) {
        auto dot = file.rfind('.');
        file = dot == std::string::npos ? file + "-{recording}" : file.substr(0, dot) + "-{recording}" + file.substr(dot);
      }
    }
    Params p;
    p.set("file", file);
    full.nodes.push_back({"gaze_csv_writer", p});
  }
  if (mixed) {
    // in_hand_detector picks hands or body per stream (hands=auto) and is silent on HD-EPIC's
    // streams (they bring their events); reach_detector acts only on bodies without objects.
    if (has("adt") || has("hot3d") || has("mps")) {
      Params p;
      if (o.hand_threshold_m >= 0) p.set("hand_threshold_m", num(o.hand_threshold_m));
      full.nodes.push_back({"in_hand_detector", p});
    }
    if (has("bvh")) {
      Params p;
      p.set("bodies_only", "true");
      full.nodes.push_back({"reach_detector", p});
    }
  } else if (format == "bvh") {
    full.nodes.push_back({"reach_detector", {}});
  } else if (format != "hdepic") {
    Params p;
    if (format == "hot3d") p.set("hands", "hands");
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
    if (!o.sender_name.empty()) p.set("name", o.sender_name);
    cli::set_link_security(p, o.curve_key, "curve_server", o.curve_server, o.insecure);
    part.nodes.push_back({"zmq_sink", p});
  } else {
    Params p;
    p.set("endpoint", o.receive);
    if (o.senders != 1) p.set("producers", fmt::format("{}", o.senders));
    if (o.sender_timeout_s >= 0) p.set("peer_timeout_s", num(o.sender_timeout_s));
    cli::set_link_security(p, o.curve_key, "curve_allow", o.curve_allow, o.insecure);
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
