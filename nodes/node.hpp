#pragma once
// A node is a small class that knows nothing of TBB: it takes one envelope at a time and emits
// zero or more envelopes. graphs/ adapts it to a tbb::flow node; tests drive it directly
// (tests/util/node_harness.hpp), the way MediaPipe's CalculatorRunner drives a calculator.
//
// Conventions every node follows:
//  - Messages a node does not handle are forwarded unchanged, so nodes compose in a line.
//  - Per-stream state is keyed by Header::stream; a node instance may see many streams.
//  - A node never keeps an Envelope (only payload data): envelopes carry the source's flow token.
//  - End of stream arrives in-band (MsgType::kEndOfStream): flush that stream's state, forward it.
//  - Bad data is reported by throwing (the adapter turns it into an ErrorReport downstream) or by
//    emitting an ErrorReport and continuing.
#include <memory>
#include <string>
#include <vector>

#include "messages/envelope.hpp"
#include "nodes/params.hpp"

namespace pr {

class Emitter {
 public:
  virtual ~Emitter() = default;
  /// The adapter stamps the per-stream sequence number of this hop.
  virtual void emit(Envelope env) = 0;

  template <class T>
  void emit(StreamId stream, TimeNs t_capture, T&& body) {
    emit(make_envelope(stream, 0, t_capture, std::forward<T>(body)));
  }

  /// Wall-clock ns at which the input being processed entered the graph (its header's t_emit;
  /// 0 for recordings). The adapter stamps it on emitted envelopes that have none, so a live
  /// result knows when the input that decided it arrived (latency, docs/live-output.md).
  TimeNs input_wall_ns = 0;
};

/// How the graph builder places a node.
enum class Placement {
  kPerStream,  // one serial instance per recording chain (stateful per stream)
  kShared,     // one serial instance after all chains merge (writers, network sinks)
};

class Node {
 public:
  virtual ~Node() = default;
  /// Registry name (the file name: "prime_detector").
  virtual std::string type() const = 0;
  virtual Placement placement() const { return Placement::kPerStream; }
  virtual void process(const Envelope& in, Emitter& out) = 0;
  /// Called once after every input has ended (end of the whole graph run).
  virtual void finish(Emitter& out) {}
};

/// A producer of envelopes (one file of a recording, a network link). Single-threaded use.
class Source {
 public:
  virtual ~Source() = default;
  virtual std::string name() const = 0;
  /// Fills `out` with the next envelope and returns true, or returns false at the end.
  /// Envelopes of one source are in non-decreasing t_capture order.
  virtual bool next(Envelope& out) = 0;
};

/// One recording opened by a reader: its description and the sources of its files.
struct Recording {
  StreamInfo info;
  std::vector<std::unique_ptr<Source>> sources;
  std::vector<Envelope> preamble;  // emitted right after StreamInfo (object catalogue, errors)
};

/// Thrown for unusable configuration (bad parameter, missing required file).
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace pr
