#include "nodes/pipeline.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "nodes/io/output_error.hpp"

namespace pr {

bool process_safely(Node& node, const Envelope& in, Emitter& out) {
  out.input_wall_ns = in.header.t_emit;
  try {
    node.process(in, out);
    return true;
  } catch (const std::exception& ex) {
    auto where = fmt::format("stream {}:seq {}", in.header.stream, in.header.seq);
    spdlog::error("{}: {} ({} message): {}", node.type(), where, to_string(in.type()), ex.what());
    // A bad input spoils one message; an output that cannot be written spoils the run.
    const bool fatal = dynamic_cast<const OutputError*>(&ex) != nullptr;
    out.emit(make_envelope(in.header.stream, 0, in.header.t_capture,
                           ErrorReport{node.type(), where, ex.what(), fatal}));
    // An end of stream must still travel on, or downstream never flushes the stream.
    if (in.type() == MsgType::kEndOfStream) out.emit(in);
    return false;
  }
}

bool finish_safely(Node& node, Emitter& out) {
  out.input_wall_ns = 0;
  try {
    node.finish(out);
    return true;
  } catch (const std::exception& ex) {
    spdlog::error("{}: at finish: {}", node.type(), ex.what());
    out.emit(make_envelope(0, 0, 0, ErrorReport{node.type(), "finish", ex.what(), true}));
    return false;
  }
}

void forward_end_of_stream(const Envelope& in, Emitter& out, const std::string& node,
                           const std::vector<std::pair<std::string, std::int64_t>>& counters) {
  EndOfStream eos = *in.get<EndOfStream>();
  for (const auto& [name, value] : counters) eos.counters[node + "." + name] += value;
  out.emit(in.header.stream, in.header.t_capture, std::move(eos));
}

SequentialPipeline::SequentialPipeline(std::vector<std::unique_ptr<Node>> nodes,
                                       std::function<void(const Envelope&)> on_output)
    : nodes_(std::move(nodes)), on_output_(std::move(on_output)) {
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    emitters_.push_back(std::make_unique<StampingEmitter>([this, i](Envelope e) {
      if (i + 1 < nodes_.size()) deliver(i + 1, e);
      else if (on_output_) on_output_(e);
      else output_.push_back(std::move(e));
    }));
  }
}

SequentialPipeline::~SequentialPipeline() = default;

void SequentialPipeline::deliver(std::size_t index, const Envelope& e) {
  process_safely(*nodes_[index], e, *emitters_[index]);
}

void SequentialPipeline::push(const Envelope& e) {
  if (nodes_.empty()) {
    if (on_output_) on_output_(e);
    else output_.push_back(e);
    return;
  }
  deliver(0, e);
}

void SequentialPipeline::finish() {
  for (std::size_t i = 0; i < nodes_.size(); ++i) finish_safely(*nodes_[i], *emitters_[i]);
}

}  // namespace pr
