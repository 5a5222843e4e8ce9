#include "nodes/reach_detector.hpp"

#include "nodes/pipeline.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>

namespace pr {
namespace {

constexpr int kPelvis = 0, kLeftWrist = 20, kRightWrist = 21;
constexpr const char* kSide[2] = {"left", "right"};
constexpr const char* kObject[2] = {"left_wrist_target", "right_wrist_target"};

}  // namespace

ReachDetector::ReachDetector(const Params& p) {
  cfg_.reach_speed = p.real("reach_speed", cfg_.reach_speed);
  cfg_.rest_speed = p.real("rest_speed", cfg_.rest_speed);
  cfg_.rest_hold_s = p.real("rest_hold_s", cfg_.rest_hold_s);
  cfg_.min_reach_m = p.real("min_reach_m", cfg_.min_reach_m);
  cfg_.min_body_dist_m = p.real("min_body_dist_m", cfg_.min_body_dist_m);
  cfg_.above_pelvis_m = p.real("above_pelvis_m", cfg_.above_pelvis_m);
  cfg_.debounce_s = p.real("debounce_s", cfg_.debounce_s);
  cfg_.smooth_frames = static_cast<int>(p.integer("smooth_frames", cfg_.smooth_frames));
  cfg_.max_gap_s = p.real("max_gap_s", cfg_.max_gap_s);
  cfg_.head_to_pelvis_m = p.real("head_to_pelvis_m", cfg_.head_to_pelvis_m);
  cfg_.bodies_only = p.flag("bodies_only", cfg_.bodies_only);
  p.check_all_used("reach_detector");

  auto bad = [](const std::string& what) { return ConfigError("reach_detector: " + what); };
  if (cfg_.rest_speed <= 0) throw bad(fmt::format("rest_speed={} must be positive", cfg_.rest_speed));
  if (cfg_.reach_speed <= cfg_.rest_speed)
    throw bad(fmt::format("reach_speed={} must exceed rest_speed={}", cfg_.reach_speed, cfg_.rest_speed));
  if (cfg_.rest_hold_s < 0 || cfg_.min_reach_m < 0 || cfg_.min_body_dist_m < 0 || cfg_.debounce_s < 0)
    throw bad("rest_hold_s, min_reach_m, min_body_dist_m and debounce_s must not be negative");
  if (cfg_.smooth_frames < 2 || cfg_.smooth_frames > 1000)
    throw bad(fmt::format("smooth_frames={} must be in 2..1000", cfg_.smooth_frames));
  if (cfg_.max_gap_s <= 0) throw bad(fmt::format("max_gap_s={} must be positive", cfg_.max_gap_s));
  rest_hold_ns_ = s_to_ns(cfg_.rest_hold_s);
  debounce_ns_ = s_to_ns(cfg_.debounce_s);
  max_gap_ns_ = s_to_ns(cfg_.max_gap_s);
}

void ReachDetector::process(const Envelope& in, Emitter& out) {
  const StreamId id = in.header.stream;
  switch (in.type()) {
    case MsgType::kStreamInfo: {
      if (const auto* info = in.get<StreamInfo>()) {
        Stream& s = streams_[id];
        s.up = info->world_up == 'z' ? 2 : 1;
        // Objects mean the in_hand_detector decides; a client's own events mean the client does.
        // bodies_only: a mixed curation, where hands without a body are an MPS recording's.
        s.active = !info->has_objects && !info->has_events && (info->has_body || !cfg_.bodies_only);
        s.use_hands = !info->has_body;
      }
      out.emit(in);
      return;
    }
    case MsgType::kPose: {
      out.emit(in);
      const auto* batch = in.get<PoseBatch>();
      if (batch && !batch->samples.empty()) {
        Stream& s = streams_[id];
        s.head = batch->samples.back().world_T_device.t;
        s.has_head = true;
      }
      return;
    }
    case MsgType::kBody:
    case MsgType::kHand: {
      out.emit(in);
      Stream& s = streams_[id];
      if (!s.active) return;
      std::vector<Event> events;
      if (const auto* body = in.get<BodyBatch>()) {
        for (const auto& b : body->samples) {
          if (!b.joints[kLeftWrist].allFinite() || !b.joints[kRightWrist].allFinite()) {
            ++s.skipped;
            continue;
          }
          add_sample(s, b.t, {b.joints[kLeftWrist], b.joints[kRightWrist]}, {true, true}, b.joints[kPelvis], events);
        }
      } else if (const auto* hands = in.get<HandBatch>(); hands && s.use_hands) {
        for (const auto& h : hands->samples) {
          if (h.in_device_frame || !s.has_head) {
            ++s.skipped;  // hands need the world frame (gaze_projector) and a head position
            continue;
          }
          Vec3 pelvis = s.head;
          pelvis[s.up] -= cfg_.head_to_pelvis_m;
          add_sample(s, h.t, {h.left_wrist, h.right_wrist}, {h.left_valid, h.right_valid}, pelvis, events);
        }
      }
      if (events.empty()) return;
      std::stable_sort(events.begin(), events.end(),
                       [](const Event& a, const Event& b) { return a.t_event < b.t_event; });
      TimeNs t0 = events.front().t_event;
      out.emit(id, t0, EventBatch{std::move(events)});
      return;
    }
    case MsgType::kEndOfStream: {
      std::vector<std::pair<std::string, std::int64_t>> counters = {{"events", 0}};
      auto it = streams_.find(id);
      if (it != streams_.end()) {
        counters = {{"events", it->second.events}};
        if (it->second.skipped > 0) counters.push_back({"skipped_samples", it->second.skipped});
        streams_.erase(it);  // drops any unconfirmed rest
      }
      forward_end_of_stream(in, out, type(), counters);
      return;
    }
    default: out.emit(in); return;
  }
}

void ReachDetector::add_sample(Stream& s, TimeNs t, std::array<Vec3, 2> wrist, std::array<bool, 2> valid,
                               const Vec3& pelvis, std::vector<Event>& events) {
  for (int side = 0; side < 2; ++side) valid[side] = valid[side] && wrist[side].allFinite();
  if ((s.last_t != kNoTime && t <= s.last_t) || !(valid[0] || valid[1]) || !pelvis.allFinite()) {
    ++s.skipped;  // speeds need strictly increasing times and real positions
    return;
  }
  if (s.last_t != kNoTime && t - s.last_t > max_gap_ns_) {
    // Never bridge a gap: restart both wrists (the debounce memory survives).
    s.window.clear();
    for (auto& w : s.wrists) {
      TimeNs keep = w.last_event;
      w = Wrist{};
      w.last_event = keep;
    }
  }
  s.last_t = t;
  s.window.push_back({t, {wrist[0], wrist[1]}, {valid[0], valid[1]}, pelvis});
  const auto n = static_cast<std::size_t>(cfg_.smooth_frames);
  if (s.window.size() > n) s.window.pop_front();
  if (s.window.size() < n) return;
  const Sample& first = s.window.front();
  const Sample& last = s.window.back();
  const Sample& mid = s.window[n / 2];
  double dt = ns_to_s(last.t - first.t);
  for (int side = 0; side < 2; ++side) {
    if (!(first.valid[side] && last.valid[side] && mid.valid[side])) {
      // A hand the tracker lost: its reach starts over once it is seen again.
      TimeNs keep = s.wrists[side].last_event;
      s.wrists[side] = Wrist{};
      s.wrists[side].last_event = keep;
      continue;
    }
    double speed = (last.wrist[side] - first.wrist[side]).norm() / dt;
    update(s, side, mid.t, mid.wrist[side], mid.pelvis, speed, events);
  }
}

void ReachDetector::update(Stream& s, int side, TimeNs t, const Vec3& p, const Vec3& pelvis, double speed,
                           std::vector<Event>& events) {
  Wrist& w = s.wrists[side];
  switch (w.phase) {
    case Phase::kIdle:
      if (speed < cfg_.rest_speed || !w.has_start) {
        w.start = p;
        w.has_start = true;
      }
      if (speed > cfg_.reach_speed) w.phase = Phase::kMoving;
      return;
    case Phase::kMoving:
      if (speed < cfg_.rest_speed) {
        w.phase = Phase::kResting;
        w.rest_t = t;
        w.rest_p = p;
        w.rest_pelvis = pelvis;
      }
      return;
    case Phase::kResting: break;
  }
  if (speed >= cfg_.rest_speed) {  // the rest did not hold: still the same movement
    w.phase = Phase::kMoving;
    return;
  }
  if (t - w.rest_t < rest_hold_ns_) return;

  // Rest confirmed: accept or reject the reach, then wait for the next one from here.
  w.phase = Phase::kIdle;
  Vec3 rel = w.rest_p - w.rest_pelvis;
  double above = rel[s.up];
  rel[s.up] = 0;
  bool away = rel.norm() >= cfg_.min_body_dist_m || above >= cfg_.above_pelvis_m;
  bool far = (w.rest_p - w.start).norm() >= cfg_.min_reach_m;
  bool debounced = w.last_event != kNoTime && w.rest_t - w.last_event < debounce_ns_;
  w.start = p;
  if (!away || !far || debounced) {
    spdlog::debug("reach_detector: {} wrist rest at {} rejected (away {}, far {}, debounced {})", kSide[side],
                  w.rest_t, away, far, debounced);
    return;
  }
  Event e;
  e.t_event = w.rest_t;
  e.action = Action::kPick;
  e.object = kObject[side];
  e.key = fmt::format("{}@{}", kSide[side], w.rest_t);
  e.target = Target::point(w.rest_p);
  e.source = "reach";
  e.has_location = true;
  events.push_back(std::move(e));
  w.last_event = w.rest_t;
  ++s.events;
}

}  // namespace pr
