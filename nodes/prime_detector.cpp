#include "nodes/prime_detector.hpp"

#include <algorithm>

#include "nodes/algo/intersect.hpp"
#include "nodes/pipeline.hpp"

namespace pr {

PrimeDetector::PrimeDetector(const Params& p)
    : window_(s_to_ns(p.real("window_s", 10.0))),
      margin_(s_to_ns(p.real("margin_s", 5.0))),
      near_miss_m_(p.real("near_miss_m", 0.05)),
      use_annotated_(p.flag("use_annotated", true)) {
  p.check_all_used(type());
}

void PrimeDetector::discard(StreamId sid, State& s, const Event& e, const char* reason, Emitter& out) {
  out.emit(sid, e.t_event, Discard{e, type(), reason});
}

void PrimeDetector::answer(StreamId sid, State& s, const Event& event, Emitter& out) {
  // The window searched travels on with the answer (index.json's window_start).
  Event e = event;
  e.window_start = e.window_start != kNoTime ? std::max(e.window_start, e.t_event - window_) : e.t_event - window_;
  const TimeNs start = e.window_start;
  if (use_annotated_ && e.annotated_unprimed) return discard(sid, s, e, "not primed (annotation)", out);
  if (use_annotated_ && e.annotated_prime != kNoTime) {
    ++s.primed;
    out.emit(sid, e.t_event, Prime{e, e.annotated_prime, "annotated", 0.0});
    return;
  }
  if (s.pruned_before != kNoTime && start < s.pruned_before)
    return discard(sid, s, e, "window no longer in history", out);
  bool any = false;
  for (std::size_t i = s.rays.lower_bound(start, [](const GazeRay& r, TimeNs t) { return r.t < t; });
       i < s.rays.size() && s.rays[i].t <= e.t_event; ++i) {
    const GazeRay& ray = s.rays[i];
    any = true;
    IntersectResult r = intersect(ray.origin, ray.dir, e.target, near_miss_m_);
    if (r.primed()) {
      ++s.primed;
      if (r.hit) ++s.hits;
      else ++s.near_misses;
      out.emit(sid, e.t_event, Prime{e, ray.t, r.hit ? "hit" : "near_miss", r.hit ? 0.0 : r.delta});
      return;
    }
  }
  discard(sid, s, e, any ? "not primed" : "no gaze in window", out);
}

bool PrimeDetector::primed_so_far(const State& s, const Event& e) const {
  if (e.annotated_unprimed || e.annotated_prime != kNoTime) return false;  // answer() decides those
  const TimeNs start = e.window_start != kNoTime ? std::max(e.window_start, e.t_event - window_) : e.t_event - window_;
  if (s.pruned_before != kNoTime && start < s.pruned_before) return false;
  for (std::size_t i = s.rays.lower_bound(start, [](const GazeRay& r, TimeNs t) { return r.t < t; });
       i < s.rays.size() && s.rays[i].t <= e.t_event; ++i)
    if (intersect(s.rays[i].origin, s.rays[i].dir, e.target, near_miss_m_).primed()) return true;
  return false;
}

void PrimeDetector::answer_ready(StreamId sid, State& s, Emitter& out, bool at_end) {
  // Events are answered in t_e order once rays up to t_e are in (or at the end of the stream).
  // An event whose window already holds a priming ray is answered at once: rays arrive in time
  // order, so the first one found is t_p whatever comes later (a live stream's events often come
  // before the rays up to t_e do).
  std::sort(s.waiting.begin(), s.waiting.end(), [](const Event& a, const Event& b) {
    return a.t_event != b.t_event ? a.t_event < b.t_event : a.key < b.key;
  });
  std::vector<Event> still;
  for (const Event& e : s.waiting) {
    if (at_end || (s.newest != kNoTime && e.t_event <= s.newest) || primed_so_far(s, e)) answer(sid, s, e, out);
    else still.push_back(e);
  }
  s.waiting.swap(still);
}

void PrimeDetector::prune(State& s) {
  if (s.newest == kNoTime) return;
  TimeNs keep_from = s.newest - window_ - margin_;
  for (const auto& e : s.waiting) keep_from = std::min(keep_from, e.t_event - window_);
  while (!s.rays.empty() && s.rays.front().t < keep_from) {
    s.rays.pop_front();
    s.pruned_before = keep_from;
  }
}

void PrimeDetector::process(const Envelope& in, Emitter& out) {
  const StreamId sid = in.header.stream;
  switch (in.type()) {
    case MsgType::kStreamInfo: {
      State& s = streams_[sid];
      s = State{};
      s.has_gaze = in.get<StreamInfo>()->has_gaze;
      out.emit(in);
      return;
    }
    case MsgType::kGazeRay: {
      State& s = streams_[sid];
      out.emit(in);
      for (const auto& r : in.get<GazeRayBatch>()->samples) {
        if (s.newest != kNoTime && r.t <= s.newest) continue;
        s.rays.push_back(r);
        s.newest = r.t;
      }
      answer_ready(sid, s, out, false);
      prune(s);
      return;
    }
    case MsgType::kEvent: {
      out.emit(in);  // the event goes on before its answer (live_publisher reports both)
      State& s = streams_[sid];
      for (const auto& e : in.get<EventBatch>()->events) {
        ++s.events;
        if (!e.has_location) discard(sid, s, e, "no location", out);
        else if (!s.has_gaze && !(use_annotated_ && (e.annotated_prime != kNoTime || e.annotated_unprimed)))
          discard(sid, s, e, "no gaze", out);
        else s.waiting.push_back(e);
      }
      answer_ready(sid, s, out, false);
      return;
    }
    case MsgType::kEndOfStream: {
      std::vector<std::pair<std::string, std::int64_t>> counters;
      auto it = streams_.find(sid);
      if (it != streams_.end()) {
        State& s = it->second;
        answer_ready(sid, s, out, true);
        counters = {{"events", s.events}, {"primed", s.primed}, {"hits", s.hits}, {"near_misses", s.near_misses}};
        streams_.erase(it);
      }
      forward_end_of_stream(in, out, type(), counters);
      return;
    }
    default:
      out.emit(in);
  }
}

}  // namespace pr
