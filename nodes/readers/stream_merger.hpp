#pragma once
// Merges the sources of one recording into one stream: StreamInfo, the preamble, then every
// source's envelopes ordered by (t_capture, source index), then EndOfStream. The order depends
// only on the data, never on thread timing, so a run is reproducible byte for byte.
#include <deque>
#include <vector>

#include "nodes/node.hpp"

namespace pr {

class StreamMerger {
 public:
  StreamMerger(StreamId stream, const Recording& rec, std::size_t n_sources);

  /// Hands over the next envelope of `source`, or marks the source finished (end = true).
  void push(std::size_t source, Envelope env);
  void end(std::size_t source);

  /// The next envelope in stream order, if it can be decided yet.
  bool pop(Envelope& out);
  bool finished() const { return eos_sent_; }
  /// True if `source` has nothing queued (the merger is waiting for it).
  bool starved(std::size_t source) const { return queues_[source].empty() && !ended_[source]; }

 private:
  StreamId stream_;
  std::deque<Envelope> head_;  // StreamInfo + preamble, sent first
  std::vector<std::deque<Envelope>> queues_;
  std::vector<bool> ended_;
  std::string recording_;
  bool eos_sent_ = false;
};

/// Reads a whole recording on the calling thread in merged order (tests, the bare benchmark).
template <class F>
void read_recording_sequentially(StreamId stream, Recording& rec, F&& on_envelope) {
  StreamMerger m(stream, rec, rec.sources.size());
  Envelope e;
  for (;;) {
    while (m.pop(e)) on_envelope(e);
    if (m.finished()) return;
    for (std::size_t i = 0; i < rec.sources.size(); ++i) {
      if (!m.starved(i)) continue;
      Envelope next;
      if (rec.sources[i]->next(next)) m.push(i, std::move(next));
      else m.end(i);
    }
  }
}

}  // namespace pr
