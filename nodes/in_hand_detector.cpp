#include "nodes/in_hand_detector.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include "nodes/pipeline.hpp"

namespace pr {

InHandDetector::InHandDetector(const Params& p)
    : hand_threshold_(p.real("hand_threshold_m", 0.15)),
      speed_threshold_(p.real("speed_threshold", 0.05)),
      angular_threshold_(p.real("angular_threshold", 0.3)),
      box_distance_(p.str("distance", "center") == "box"),
      search_(s_to_ns(p.real("search_s", 1.0))),
      max_hand_lag_(s_to_ns(p.real("max_hand_lag_s", 30.0))),
      same_frame_(s_to_ns(p.real("same_frame_s", 0.005))),
      hands_mode_(p.str("hands", "auto")) {
  std::string d = p.str("distance", "center");
  if (d != "center" && d != "box") throw ConfigError("in_hand_detector: distance must be center or box");
  if (hands_mode_ != "auto" && hands_mode_ != "body" && hands_mode_ != "hands")
    throw ConfigError("in_hand_detector: hands must be auto, body or hands");
  p.check_all_used(type());
}

Target InHandDetector::target_of(const Track& tr, const Pose& pose) const {
  if (!tr.info.has_box) return Target::point(pose.t);
  Vec3 lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
  for (int c = 0; c < 8; ++c) {
    Vec3 corner((c & 1) ? tr.info.box_max.x() : tr.info.box_min.x(), (c & 2) ? tr.info.box_max.y() : tr.info.box_min.y(),
                (c & 4) ? tr.info.box_max.z() : tr.info.box_min.z());
    Vec3 w = pose.apply(corner);
    lo = lo.cwiseMin(w);
    hi = hi.cwiseMax(w);
  }
  return Target::box(lo, hi);
}

// 1/0 when decidable, -1 while hands have not reached the frame's time yet.
int InHandDetector::near_at(const State& s, const Track& tr, const Frame& f) const {
  if (!s.hands_possible) return 0;
  if (s.hand_watermark == kNoTime || s.hand_watermark < f.t) return -1;
  // The hand sample nearest in time (within 0.1 s) stands for the hand at this frame.
  const std::size_t i = s.hands.lower_bound(f.t, [](const HandPoints& h, TimeNs t) { return h.t < t; });
  const HandPoints* best = nullptr;
  TimeNs best_dt = 100'000'000;
  for (std::size_t c : {i, i == 0 ? i : i - 1}) {
    if (c >= s.hands.size()) continue;
    TimeNs dt = std::llabs(s.hands[c].t - f.t);
    if (dt <= best_dt) { best = &s.hands[c]; best_dt = dt; }
  }
  if (!best) return 0;
  const bool use_box = box_distance_ && tr.info.has_box;
  const Target box = use_box ? target_of(tr, f.pose) : Target{};
  for (const Vec3& p : best->points) {
    const double d = use_box ? (p - p.cwiseMax(box.min).cwiseMin(box.max)).norm() : (p - f.pose.t).norm();
    if (d < hand_threshold_) return 1;
  }
  return 0;
}

void InHandDetector::add_hands(State& s, HandPoints h) {
  if (s.hand_watermark != kNoTime && h.t <= s.hand_watermark) return;
  s.hand_watermark = h.t;
  s.hands.push_back(std::move(h));
}

// How far apart two poses are, in units of what the thresholds allow over span_s (> 1: moved).
double InHandDetector::offset(const Frame& a, const Frame& b, double span_s) const {
  const double d = (a.pose.t - b.pose.t).norm() / (speed_threshold_ * span_s);
  // Rotation angle between the poses: 2·asin(|vec(q_a⁻¹ q_b)|), no acos per frame.
  const double s = std::min(1.0, (a.pose.q.conjugate() * b.pose.q).vec().norm());
  return std::max(d, 2 * std::asin(s) / (angular_threshold_ * span_s));
}

// A start is a pick, a stop a put, when a segment boundary of the matching kind lies within
// ±search of it and the moving state does not change in between.
bool InHandDetector::confirmed(const Track& tr, const Candidate& c) const {
  const auto& marks = c.action == Action::kPick ? tr.onsets : tr.offsets;
  for (TimeNs b : marks) {
    if (std::llabs(b - c.t) > search_) continue;
    const TimeNs lo = std::min(b, c.t), hi = std::max(b, c.t);
    const bool change_between = std::any_of(tr.changes.begin(), tr.changes.end(),
                                            [&](TimeNs x) { return x != c.t && x > lo && x < hi; });
    if (!change_between) return true;
  }
  return false;
}

void InHandDetector::advance_track(State& s, Track& tr, bool at_end, std::vector<Event>& events) {
  const std::size_t end = tr.base + tr.frames.size();
  // Motion state from the centred 5-frame velocity (and rotation) of the poses.
  while (tr.smoothed < end) {
    const std::size_t i = tr.smoothed;
    // Frames i−2 .. i+2; at the stream's ends the 5-frame window shifts inward rather than
    // shrinking, so jitter is always averaged over the same span.
    std::size_t b = std::max<std::size_t>(i + 2, 4);
    if (b >= end) {
      if (!at_end) break;
      b = end - 1;
    }
    const std::size_t a = std::min(i >= 2 ? i - 2 : 0, b >= 4 ? b - 4 : 0);
    const double span = ns_to_s(frame(tr, b).t - frame(tr, a).t);
    const int moving = span > 0 && offset(frame(tr, a), frame(tr, b), span) > 1 ? 1 : 0;
    if (tr.last_state >= 0 && moving != tr.last_state) {
      // Refine to the raw boundary: the frames within the same tolerance of the rest pose, less
      // a last one whose step is larger than the steps between the rest frames (their noise).
      auto step = [&](std::size_t k) { return offset(frame(tr, k), frame(tr, k - 1), span); };
      if (moving == 1) {
        const std::size_t rest = i >= tr.base + 3 ? i - 3 : tr.base;
        std::size_t m = i;
        for (std::size_t k = rest; k < b; ++k)
          if (offset(frame(tr, k + 1), frame(tr, rest), span) > 1) { m = k; break; }
        double noise = 0;
        for (std::size_t k = rest + 1; k < m; ++k) noise = std::max(noise, step(k));
        while (m > rest && step(m) > 2 * noise + 0.01) --m;
        tr.candidates.push_back({Action::kPick, frame(tr, m).t, frame(tr, m).pose});
      } else {
        // The smoothed state turns stationary up to 3 frames after the object arrives: look back.
        std::size_t f = b;
        const std::size_t lo = i >= tr.base + 4 ? i - 4 : tr.base;
        while (f > lo && offset(frame(tr, f - 1), frame(tr, b), span) <= 1) --f;
        double noise = 0;
        for (std::size_t k = f + 2; k <= b; ++k) noise = std::max(noise, step(k));
        while (f < b && step(f + 1) > 2 * noise + 0.01) ++f;
        tr.candidates.push_back({Action::kPut, frame(tr, f).t, frame(tr, f).pose});
      }
      tr.changes.push_back(tr.candidates.back().t);
    }
    tr.last_state = moving;
    ++tr.smoothed;
  }
  // Hand proximity, and the in-hand segment boundaries it implies.
  while (tr.neared < end) {
    const Frame& f = frame(tr, tr.neared);
    int n = near_at(s, tr, f);
    if (n < 0) {
      // Hands may lag the objects a little; a hand stream that stopped must not hold frames forever.
      if (!at_end && tr.frames.back().t - f.t < max_hand_lag_) break;
      n = 0;
    }
    if (n == 1 && tr.last_near != 1) tr.onsets.push_back(f.t);
    if (n == 0 && tr.last_near == 1) tr.offsets.push_back(f.t);
    tr.last_near = n;
    ++tr.neared;
  }
  // A candidate is decided once proximity and motion are known up to t_e + search (or the stream
  // ended); candidates are decided in time order, so a carry's pick comes before its put.
  auto time_of = [&](std::size_t next) { return next > tr.base ? frame(tr, next - 1).t : kNoTime; };
  const TimeNs known_until = std::min(time_of(tr.neared), time_of(tr.smoothed));
  std::size_t decided = 0;
  for (; decided < tr.candidates.size(); ++decided) {
    const Candidate& c = tr.candidates[decided];
    if (!at_end && (known_until == kNoTime || known_until < c.t + search_)) break;
    const bool pick = c.action == Action::kPick;
    if (!confirmed(tr, c)) {
      (pick ? s.starts_not_picks : s.stops_not_puts)++;
      continue;
    }
    Event e;
    e.t_event = c.t;
    e.action = c.action;
    e.object_uid = tr.info.uid;
    e.object = tr.info.name.empty() ? std::to_string(tr.info.uid) : tr.info.name;
    e.key = fmt::format("{}@{}", tr.info.uid, c.t);
    e.target = target_of(tr, c.pose);
    e.source = "in_hand";
    if (pick) {
      tr.lift = c.t;
    } else {
      if (tr.lift != kNoTime && tr.lift < c.t) e.window_start = tr.lift;
      tr.lift = kNoTime;
    }
    events.push_back(std::move(e));
    (pick ? s.picks : s.puts)++;
  }
  tr.candidates.erase(tr.candidates.begin(), tr.candidates.begin() + static_cast<std::ptrdiff_t>(decided));
  // Keep only what pending decisions and the smoother still need.
  TimeNs horizon = known_until == kNoTime ? kNoTime : known_until - 3 * search_;
  while (tr.frames.size() > 8 && horizon != kNoTime && tr.frames.front().t < horizon && tr.base + 4 < tr.smoothed &&
         tr.base + 1 < tr.neared) {
    tr.frames.pop_front();
    ++tr.base;
  }
  auto old = [&](TimeNs t) { return horizon != kNoTime && t < horizon - search_; };
  for (auto* marks : {&tr.onsets, &tr.offsets, &tr.changes})
    marks->erase(std::remove_if(marks->begin(), marks->end(), old), marks->end());
}

void InHandDetector::advance(StreamId sid, State& s, bool at_end, Emitter& out) {
  std::vector<Event> events;
  for (auto& [uid, tr] : s.tracks) advance_track(s, tr, at_end, events);
  if (!s.hands.empty()) {
    // Keep the hands that object frames not yet seen, or not yet decided, may still need.
    TimeNs oldest_needed = s.object_watermark == kNoTime ? s.hand_watermark - max_hand_lag_
                                                         : std::min(s.hand_watermark, s.object_watermark);
    for (const auto& [uid, tr] : s.tracks)
      if (tr.neared < tr.base + tr.frames.size())
        oldest_needed = std::min(oldest_needed, tr.frames[tr.neared - tr.base].t);
    oldest_needed = std::max(oldest_needed, s.hand_watermark - max_hand_lag_);
    while (s.hands.size() > 2 && s.hands[1].t < oldest_needed - 200'000'000) s.hands.pop_front();
  }
  if (events.empty()) return;
  std::sort(events.begin(), events.end(), [](const Event& a, const Event& b) {
    return a.t_event != b.t_event ? a.t_event < b.t_event : a.key < b.key;
  });
  TimeNs t0 = events.front().t_event;
  out.emit(sid, t0, EventBatch{std::move(events)});
}

void InHandDetector::process(const Envelope& in, Emitter& out) {
  const StreamId sid = in.header.stream;
  switch (in.type()) {
    case MsgType::kStreamInfo: {
      State& s = streams_[sid];
      s = State{};
      const auto* info = in.get<StreamInfo>();
      s.use_body = hands_mode_ == "body" || (hands_mode_ == "auto" && info->has_body);
      s.hands_possible = s.use_body ? info->has_body : info->has_hands;
      s.silent = info->has_events;  // a stream that brings its own events (live `has`) decides itself
      out.emit(in);
      return;
    }
    case MsgType::kObjectInfo: {
      State& s = streams_[sid];
      for (const auto& o : in.get<ObjectInfoBatch>()->objects) s.infos[o.uid] = o;
      out.emit(in);
      return;
    }
    case MsgType::kObjectState: {
      State& s = streams_[sid];
      out.emit(in);
      if (s.silent) return;
      for (const auto& o : in.get<ObjectStateBatch>()->samples) {
        auto info = s.infos.find(o.uid);
        if (info != s.infos.end() && !info->second.is_dynamic) continue;  // static objects never move
        Track& tr = s.tracks[o.uid];
        if (tr.frames.empty() && tr.base == 0) {
          // An object the catalogue does not list is taken as dynamic, without a box.
          if (info != s.infos.end()) tr.info = info->second;
          else tr.info = ObjectInfo{o.uid, std::to_string(o.uid), "", true, false, Vec3::Zero(), Vec3::Zero()};
        }
        if (!tr.frames.empty()) {
          const TimeNs prev = tr.frames.back().t;
          if (o.t <= prev) continue;
          if (o.t - prev < same_frame_) {  // a second timestamp of the same frame
            ++s.same_frame_rows;
            continue;
          }
        }
        tr.frames.push_back({o.t, o.world_T_object});
        if (tr.frames.size() > s.max_frames_held) s.max_frames_held = tr.frames.size();
        s.object_watermark = std::max(s.object_watermark == kNoTime ? o.t : s.object_watermark, o.t);
      }
      advance(sid, s, false, out);
      return;
    }
    case MsgType::kBody: {
      State& s = streams_[sid];
      out.emit(in);
      if (!s.use_body) return;
      for (const auto& b : in.get<BodyBatch>()->samples) add_hands(s, {b.t, {b.joints[20], b.joints[21]}});
      advance(sid, s, false, out);
      return;
    }
    case MsgType::kHand: {
      State& s = streams_[sid];
      out.emit(in);
      const auto* hb = in.get<HandBatch>();
      if (s.use_body || hb->samples.empty() || hb->samples.front().in_device_frame) return;
      for (const auto& h : hb->samples) {
        HandPoints hp{h.t, {}};
        if (h.left_valid) hp.points.insert(hp.points.end(), {h.left_wrist, h.left_palm});
        if (h.right_valid) hp.points.insert(hp.points.end(), {h.right_wrist, h.right_palm});
        add_hands(s, std::move(hp));
      }
      advance(sid, s, false, out);
      return;
    }
    case MsgType::kEndOfStream: {
      std::vector<std::pair<std::string, std::int64_t>> counters;
      auto it = streams_.find(sid);
      if (it != streams_.end()) {
        const State& s = it->second;
        advance(sid, it->second, true, out);
        counters = {{"picks", s.picks},
                    {"puts", s.puts},
                    {"objects", static_cast<std::int64_t>(s.tracks.size())},
                    {"max_frames_held", static_cast<std::int64_t>(s.max_frames_held)},
                    {"starts_not_picks", s.starts_not_picks},
                    {"stops_not_puts", s.stops_not_puts},
                    {"same_frame_rows", s.same_frame_rows}};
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
