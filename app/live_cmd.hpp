#pragma once
// The live curation graph of `primereach live` (also run in-process by `primereach bench live`).
#include <string>

#include "graphs/graph_spec.hpp"

namespace pr::cli {

struct LiveArgs {
  std::string listen, out, publish, jsonl, checkpoint, condition, device = "cpu";
  double idle_s = 10, progress_s = 5, duration_s = 0, window_s = 10, near_miss_m = 0.05, min_movement_m = 0.20;
  double index_interval_s = 5;
  int index_every = 20, threads = 0, stop_after = 0, dno_iters = 0, queue = 4096;
  unsigned split_seed = 0;
  // CURVE (nodes/io/link_security.hpp): the receiver's key pair for --listen and --publish, the
  // devices allowed to send, the subscribers allowed to listen (default: the same list).
  std::string curve_key, curve_allow, publish_allow;
  bool insecure = false;
};

/// TBB threads for the live graph: `requested`, or the cores + 4. Some of the live graph's threads
/// mostly wait (the source blocked on its queue, the dataset writer in fsync); with only the cores,
/// a prime could wait behind them for milliseconds (bench live (a): p99 6 ms at 8 streams with
/// cores + 2, under 2 ms with cores + 4, on 2 cores).
int live_threads(int requested);

/// live_source ! gaze_projector ! in_hand_detector ! reach_detector ! prime_detector !
/// sequence_cutter ! feature_encoder [! live_publisher] [! generator out=OUT/generated] !
/// dataset_writer live=true
GraphSpec live_graph(const LiveArgs& a);

}  // namespace pr::cli
