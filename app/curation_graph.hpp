#pragma once
// The preset curation graph per input format, as a graph line users can print and edit.
#include <string>
#include <vector>

#include "graphs/graph_spec.hpp"

namespace pr {

struct CurateOptions {
  std::string format;
  std::vector<std::string> paths;
  std::string out;
  std::string gaze_out;
  std::string gaze;
  std::string eval_out;  // non-empty: a metrics node writes the evaluation (ground truth) here
  double window_s = 10;
  double near_miss_m = 0.05;
  double min_movement_m = 0.20;
  long long split_seed = 0;
  double hand_threshold_m = -1;  // < 0: the format's default
  std::string send, receive;
  std::string split_after = "prime_detector";
  std::string sender_name;       // --send: how the receiver names this process (zmq_sink name)
  int senders = 1;               // --receive: processes sending to it (zmq_source producers)
  double sender_timeout_s = -1;  // --receive: a silent sender is dead after this (< 0: the default)
  // The zmq edge's CURVE keys (nodes/io/link_security.hpp) or --insecure for a plain one that
  // leaves the machine: --send takes curve_key + curve_server, --receive curve_key + curve_allow.
  std::string curve_key, curve_server, curve_allow;
  bool insecure = false;
};

/// reader ! gaze_projector [! gaze_csv_writer] ! event source ! prime_detector ! sequence_cutter
/// [! metrics] ! dataset_writer — or the half before/after `split_after` with a zmq edge.
GraphSpec curation_graph(const CurateOptions& o);

}  // namespace pr
