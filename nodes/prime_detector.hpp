#pragma once
// prime_detector — finds the prime time t_p of each pick/put event (paper Eq. 2, curation.md §4).
//
// Input:  GazeRayBatch, EventBatch, StreamInfo; everything is forwarded unchanged (an EventBatch
//         before the answers to its events).
// Output: Prime for each primed event, Discard (stage "prime_detector") for the others:
//         "no location", "no gaze", "no gaze in window", "not primed", "not primed (annotation)",
//         "window no longer in history".
// t_p = the first gaze sample in W = [t_e − w, t_e] (or [window_start, t_e] when the event gives
// one: HD-EPIC's put rule, and the in_hand_detector's lift time of a put) whose ray hits the target
// (slab test) or passes within near_miss_m of it (object in front). The Prime's or Discard's event
// carries the window start that was used as its window_start. Events carrying a dataset prime
// (HD-EPIC priming_info) use it when use_annotated=true. Streaming: the node keeps only the last w + margin seconds of rays per
// stream and answers an event as soon as rays up to t_e have arrived (at once, usually), or as
// soon as a ray that primes it has (rays come in time order: the first hit is t_p, whatever follows).
//
// Parameters: window_s = 10, near_miss_m = 0.05, margin_s = 5, use_annotated = true
// Counters on EndOfStream: prime_detector.{events, primed, hits, near_misses}
// Example: ... ! in_hand_detector ! prime_detector window_s=10 ! sequence_cutter ! ...
#include <deque>

#include "nodes/algo/ring_buffer.hpp"
#include <unordered_map>
#include <vector>

#include "nodes/node.hpp"

namespace pr {

class PrimeDetector : public Node {
 public:
  explicit PrimeDetector(const Params& p = {});
  std::string type() const override { return "prime_detector"; }
  void process(const Envelope& in, Emitter& out) override;

 private:
  struct State {
    bool has_gaze = true;
    RingBuffer<GazeRay> rays;
    TimeNs newest = kNoTime;         // newest ray time: every ray ≤ this has arrived
    std::vector<Event> waiting;      // events whose t_e is beyond the rays seen so far
    TimeNs pruned_before = kNoTime;  // rays older than this are gone
    std::int64_t events = 0, primed = 0, hits = 0, near_misses = 0;
  };

  void answer(StreamId sid, State& s, const Event& e, Emitter& out);
  void discard(StreamId sid, State& s, const Event& e, const char* reason, Emitter& out);
  void answer_ready(StreamId sid, State& s, Emitter& out, bool at_end);
  bool primed_so_far(const State& s, const Event& e) const;
  void prune(State& s);

  TimeNs window_, margin_;
  double near_miss_m_;
  bool use_annotated_;
  std::unordered_map<StreamId, State> streams_;
};

}  // namespace pr
