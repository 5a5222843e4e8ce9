#include "nodes/readers/stream_merger.hpp"

namespace pr {

StreamMerger::StreamMerger(StreamId stream, const Recording& rec, std::size_t n_sources)
    : stream_(stream), queues_(n_sources), ended_(n_sources, false), recording_(rec.info.recording) {
  head_.push_back(make_envelope(stream, 0, 0, StreamInfo(rec.info)));
  for (const auto& e : rec.preamble) {
    Envelope copy = e;
    copy.header.stream = stream;
    head_.push_back(std::move(copy));
  }
}

void StreamMerger::push(std::size_t source, Envelope env) {
  env.header.stream = stream_;
  queues_[source].push_back(std::move(env));
}

void StreamMerger::end(std::size_t source) { ended_[source] = true; }

bool StreamMerger::pop(Envelope& out) {
  if (!head_.empty()) {
    out = std::move(head_.front());
    head_.pop_front();
    return true;
  }
  if (eos_sent_) return false;
  std::size_t best = queues_.size();
  for (std::size_t i = 0; i < queues_.size(); ++i) {
    if (queues_[i].empty()) {
      if (!ended_[i]) return false;  // cannot decide until this source speaks
      continue;
    }
    if (best == queues_.size() || queues_[i].front().header.t_capture < queues_[best].front().header.t_capture)
      best = i;
  }
  if (best == queues_.size()) {
    out = make_envelope(stream_, 0, 0, EndOfStream{recording_, false, {}});
    eos_sent_ = true;
    return true;
  }
  out = std::move(queues_[best].front());
  queues_[best].pop_front();
  return true;
}

}  // namespace pr
