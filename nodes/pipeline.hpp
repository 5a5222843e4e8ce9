#pragma once
// Running nodes without TBB: the exception-to-error rule and sequence stamping shared with the
// graph adapter, and a plain sequential pipeline for tests and the "bare" benchmark.
#include <functional>
#include <memory>
#include <unordered_map>
#include <vector>

#include "nodes/node.hpp"

namespace pr {

/// Stamps each emitted envelope with the next sequence number of its stream (per hop), and with
/// the input's arrival time when it has none (Emitter::input_wall_ns).
class StampingEmitter : public Emitter {
 public:
  explicit StampingEmitter(std::function<void(Envelope)> sink) : sink_(std::move(sink)) {}
  using Emitter::emit;
  void emit(Envelope env) override {
    env.header.seq = next_[env.header.stream]++;
    if (env.header.t_emit == 0) env.header.t_emit = input_wall_ns;
    sink_(std::move(env));
  }

 private:
  std::function<void(Envelope)> sink_;
  std::unordered_map<StreamId, std::uint64_t> next_;
};

/// Calls node.process; an exception becomes an ErrorReport envelope (naming the node and the
/// input's stream:seq) emitted downstream, so one bad message never stops the graph.
/// Returns false if the node threw.
bool process_safely(Node& node, const Envelope& in, Emitter& out);
bool finish_safely(Node& node, Emitter& out);

/// Forwards an EndOfStream envelope with the node's per-stream counters added
/// ("<node>.<name>" += value), so they travel in-band to the final sink.
void forward_end_of_stream(const Envelope& in, Emitter& out, const std::string& node,
                           const std::vector<std::pair<std::string, std::int64_t>>& counters);

/// Nodes in a line, driven on the calling thread.
class SequentialPipeline {
 public:
  explicit SequentialPipeline(std::vector<std::unique_ptr<Node>> nodes,
                              std::function<void(const Envelope&)> on_output = {});
  ~SequentialPipeline();
  void push(const Envelope& e);
  /// Calls finish() on every node, first to last.
  void finish();
  /// Everything the last node emitted (unless on_output was given).
  std::vector<Envelope>& output() { return output_; }
  Node& node(std::size_t i) { return *nodes_.at(i); }

 private:
  void deliver(std::size_t index, const Envelope& e);

  std::vector<std::unique_ptr<Node>> nodes_;
  std::vector<std::unique_ptr<StampingEmitter>> emitters_;
  std::function<void(const Envelope&)> on_output_;
  std::vector<Envelope> output_;
};

}  // namespace pr
