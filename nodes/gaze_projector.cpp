#include "nodes/gaze_projector.hpp"

#include <algorithm>
#include <type_traits>

#include "nodes/algo/interpolate.hpp"
#include "nodes/pipeline.hpp"

namespace pr {

GazeProjector::GazeProjector(const Params& p)
    : max_gap_(s_to_ns(p.real("max_gap_s", 0.5))),
      max_pending_(s_to_ns(p.real("max_pending_s", 5.0))),
      pose_history_(s_to_ns(p.real("pose_history_s", 2.0))) {
  p.check_all_used(type());
}

GazeProjector::Outcome GazeProjector::pose_at(const State& s, TimeNs t, bool at_end, Pose& out) const {
  if (s.poses.empty()) return at_end ? Outcome::kDropBefore : Outcome::kWait;
  const PoseSample& last = s.poses.back();
  if (s.period == 0 && !at_end) return Outcome::kWait;  // one row so far: period unknown
  if (t < s.first_pose) {
    if (s.first_pose - t <= s.period && s.poses.front().t == s.first_pose) {
      out = s.poses.front().world_T_device;
      return Outcome::kResolved;
    }
    return Outcome::kDropBefore;
  }
  if (t > last.t) {
    if (!at_end) return Outcome::kWait;
    if (t - last.t <= s.period) {
      out = last.world_T_device;
      return Outcome::kResolved;
    }
    return Outcome::kDropAfter;
  }
  // Bracketing rows a.t ≤ t ≤ b.t.
  const std::size_t i = s.poses.lower_bound(t, [](const PoseSample& p, TimeNs v) { return p.t < v; });
  if (i >= s.poses.size()) return Outcome::kDropGap;
  if (s.poses[i].t == t) {
    out = s.poses[i].world_T_device;
    return Outcome::kResolved;
  }
  if (i == 0) return Outcome::kDropGap;  // older than the kept history
  const PoseSample& b = s.poses[i];
  const PoseSample& a = s.poses[i - 1];
  if (b.t - a.t > max_gap_) return Outcome::kDropGap;
  out = interpolate(a.world_T_device, b.world_T_device, weight(a.t, b.t, t));
  return Outcome::kResolved;
}

void GazeProjector::count(State& s, Outcome o, int kind) {
  switch (o) {
    case Outcome::kDropBefore: ++s.dropped_before[kind]; break;
    case Outcome::kDropAfter: ++s.dropped_after[kind]; break;
    case Outcome::kDropGap: ++s.dropped_gap[kind]; break;
    default: break;
  }
}

void GazeProjector::project(const State& s, const GazeSample& g, const Pose& world_T_device) {
  const Pose world_T_gaze = world_T_device * s.device_T_gaze;
  ray_out_.samples.push_back({g.t, world_T_gaze.t, (world_T_gaze.q * g.dir).normalized(), g.depth_m});
}

void GazeProjector::project(const State&, const HandSample& h, const Pose& world_T_device) {
  HandSample w = h;
  w.left_wrist = world_T_device.apply(h.left_wrist);
  w.right_wrist = world_T_device.apply(h.right_wrist);
  w.left_palm = world_T_device.apply(h.left_palm);
  w.right_palm = world_T_device.apply(h.right_palm);
  w.in_device_frame = false;
  hand_out_.samples.push_back(w);
}

template <class Sample>
void GazeProjector::drain(State& s, RingBuffer<Sample>& wait, bool at_end) {
  const int kind = std::is_same_v<Sample, GazeSample> ? 0 : 1;
  while (!wait.empty()) {
    Pose pose;
    Outcome o = pose_at(s, wait.front().t, at_end, pose);
    if (o == Outcome::kWait) break;
    if (o == Outcome::kResolved) project(s, wait.front(), pose);
    else count(s, o, kind);
    wait.pop_front();
  }
  // Bound the wait: gaze without any trajectory must not grow without limit.
  while (!at_end && wait.size() > 1 && wait.back().t - wait.front().t > max_pending_) {
    wait.pop_front();
    ++s.dropped_overflow[kind];
  }
}

void GazeProjector::flush(StreamId sid, State& s, Emitter& out) {
  if (!ray_out_.samples.empty()) {
    TimeNs t = ray_out_.samples.front().t;
    s.rays += static_cast<std::int64_t>(ray_out_.samples.size());
    out.emit(sid, t, std::move(ray_out_));
    ray_out_ = {};
  }
  if (!hand_out_.samples.empty()) {
    TimeNs t = hand_out_.samples.front().t;
    s.hands += static_cast<std::int64_t>(hand_out_.samples.size());
    out.emit(sid, t, std::move(hand_out_));
    hand_out_ = {};
  }
}

void GazeProjector::process(const Envelope& in, Emitter& out) {
  const StreamId sid = in.header.stream;
  switch (in.type()) {
    case MsgType::kStreamInfo: {
      State& s = streams_[sid];
      s = State{};
      s.device_T_gaze = in.get<StreamInfo>()->device_T_gaze;
      out.emit(in);
      return;
    }
    case MsgType::kPose: {
      State& s = streams_[sid];
      out.emit(in);  // the head pose travels on
      for (const auto& p : in.get<PoseBatch>()->samples) {
        if (!s.poses.empty() && p.t <= s.poses.back().t) continue;  // readers keep order
        if (s.first_pose == kNoTime) s.first_pose = p.t;
        else if (s.period == 0) s.period = p.t - s.poses.back().t;
        s.poses.push_back(p);
      }
      drain(s, s.gaze_wait, false);
      drain(s, s.hand_wait, false);
      while (s.poses.size() > 2 && s.poses.back().t - s.poses[1].t > pose_history_) s.poses.pop_front();
      flush(sid, s, out);
      return;
    }
    case MsgType::kGazeSample: {
      State& s = streams_[sid];
      for (const auto& g : in.get<GazeSampleBatch>()->samples) s.gaze_wait.push_back(g);
      drain(s, s.gaze_wait, false);
      flush(sid, s, out);
      return;
    }
    case MsgType::kHand: {
      const auto* b = in.get<HandBatch>();
      if (b->samples.empty() || !b->samples.front().in_device_frame) {
        out.emit(in);
        return;
      }
      State& s = streams_[sid];
      for (const auto& h : b->samples) s.hand_wait.push_back(h);
      drain(s, s.hand_wait, false);
      flush(sid, s, out);
      return;
    }
    case MsgType::kEndOfStream: {
      std::vector<std::pair<std::string, std::int64_t>> counters;
      auto it = streams_.find(sid);
      if (it != streams_.end()) {
        State& s = it->second;
        drain(s, s.gaze_wait, true);
        drain(s, s.hand_wait, true);
        flush(sid, s, out);
        counters = {{"rays", s.rays}, {"hands", s.hands}};
        for (int k = 0; k < 2; ++k) {
          const std::string pre = k == 0 ? "gaze_dropped_" : "hand_dropped_";
          counters.insert(counters.end(), {{pre + "before_trajectory", s.dropped_before[k]},
                                           {pre + "after_trajectory", s.dropped_after[k]},
                                           {pre + "in_gap", s.dropped_gap[k]},
                                           {pre + "waiting_too_long", s.dropped_overflow[k]}});
        }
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
