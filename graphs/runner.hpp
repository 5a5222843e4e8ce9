#pragma once
// Builds a oneTBB flow graph from a GraphSpec (a chain, or a DAG with branches and joins) and runs it:
//
//   per recording:  file input_node → limiter ┐
//                   file input_node → limiter ┼→ merge (serial) → per-stream nodes (serial) ┐
//                   ...                       ┘                                              │
//   per recording:  ...                                                                      ┼→ shared nodes → tally
//
// Each file's limiter bounds how many of its envelopes are alive anywhere in the graph (an
// envelope's flow token releases the limiter when the last copy is destroyed), so a fast reader
// never fills memory: back-pressure reaches the file. Per-stream nodes are instantiated once per
// recording; shared nodes (writers, zmq_sink) once, and so is everything downstream of a shared
// node. A DAG: each source (reader or link) is a node with no input; every recording of every
// reader gets its own instances of the per-stream nodes reachable from its reader, wired as the
// edges say, into the one instance of each shared node; an element with several successors (tee)
// sends each of them every message. Streams are numbered 1, 2, ... over the readers in order (a
// link's streams keep theirs unless there are several sources). A per-stream element fed by two
// branches of the same stream is refused (their messages would interleave in no fixed order);
// joining different sources' streams, or any branches into a shared element, is fine. The tally
// counts what leaves the per-stream part (elements with no per-stream successor) and what shared
// leaves emit; in a DAG each sequence, discard, error and stream end is counted once however many
// branches deliver it (batches, in RunStats::emitted, once per branch end). Node exceptions become ErrorReport envelopes (nodes/pipeline.hpp); the graph always
// reaches wait_for_all before anything is destroyed. RunOptions::sequential runs chains only.
#include <atomic>
#include <cstdint>
#include <map>
#include <set>
#include <memory>
#include <string>

#include "graphs/graph_spec.hpp"
#include "messages/envelope.hpp"

namespace pr {

struct RunOptions {
  int threads = 0;                // 0 = all cores (tbb::global_control)
  std::size_t in_flight_per_file = 8;  // chunks (or batches) of one file alive at once
  double progress_interval_s = 0; // > 0: progress on stderr (a bar on a terminal, else log lines)
  bool sequential = false;        // run on the calling thread without TBB (the "bare" runner)
  bool profile = false;           // time spent in each node and file stage (RunStats::profile)
  /// Non-empty: only the recordings with these ids (StreamInfo::recording) run (one shard's unit).
  std::set<std::string> only_recordings;
};

struct RunStats {
  std::int64_t recordings = 0;
  std::int64_t envelopes = 0;                    // envelopes read from sources
  std::map<std::string, std::int64_t> samples;   // by payload kind, as read
  std::map<std::string, std::int64_t> emitted;   // by payload kind, reaching the end of the graph
  std::int64_t errors = 0;                       // ErrorReports seen at the end of the graph
  std::int64_t fatal_errors = 0;
  std::int64_t sequences = 0, discarded = 0;
  double seconds = 0;
  /// With RunOptions::profile: seconds of work per stage ("node prime_detector", "read objects",
  /// "parse objects", ...), summed over streams. A stage's total bounds the run's speed when it
  /// is serial.
  std::map<std::string, double> profile;
};

/// Builds and runs the graph to completion. Throws ConfigError for an invalid graph (naming the
/// element) before anything runs.
RunStats run_graph(const GraphSpec& spec, const RunOptions& options = {});

/// Number of samples an envelope carries (1 for non-batch payloads).
std::int64_t sample_count(const Envelope& e);

}  // namespace pr
