#include "nodes/live/replay.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <limits>
#include <optional>
#include <random>
#include <set>
#include <thread>
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <zmq.hpp>

#include "nodes/algo/interpolate.hpp"
#include "nodes/readers/stream_merger.hpp"

namespace pr::live {

namespace {

constexpr TimeNs kInf = std::numeric_limits<TimeNs>::max();
constexpr TimeNs kSecond = 1'000'000'000;
constexpr TimeNs kMaxPoseGap = 500'000'000;    // the gaze projector's max_gap_s default
constexpr std::size_t kMaxBatchSamples = 4096;  // keeps every message far below 16 MiB

// Sample kinds in tie-break order (equal last-sample times are sent in this order).
enum Kind { kPoseKind, kGazeKind, kHandsKind, kObjectsKind, kBodyKind, kEventKind };

std::uint64_t fnv1a(std::string_view s) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

/// Uniform [0, 1) from the engine's bits (the same on every standard library).
double uniform01(std::mt19937_64& g) { return static_cast<double>(g() >> 11) * 0x1.0p-53; }

/// a / b rounded towards −∞ (b > 0).
TimeNs floor_div(TimeNs a, TimeNs b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

/// Full-rate recorded poses, enough of them to map hand samples to the device frame. The lookup
/// is the gaze projector's (nodes/gaze_projector.cpp), so a receiver mapping the hands back with
/// the same poses lands where the recording was.
class PoseHistory {
 public:
  enum class Outcome { kWait, kResolved, kDrop };

  void add(const PoseSample& p) {
    if (!poses_.empty() && p.t <= poses_.back().t) return;
    if (first_ == kNoTime) first_ = p.t;
    else if (period_ == 0) period_ = p.t - poses_.back().t;
    poses_.push_back(p);
  }

  /// The pose at t; `final`: no pose after the newest one will come in time.
  Outcome at(TimeNs t, bool final, Pose& out) const {
    if (poses_.empty()) return final ? Outcome::kDrop : Outcome::kWait;
    const PoseSample& last = poses_.back();
    if (period_ == 0 && !final) return Outcome::kWait;
    if (t < first_) {
      if (first_ - t <= period_ && poses_.front().t == first_) {
        out = poses_.front().world_T_device;
        return Outcome::kResolved;
      }
      return Outcome::kDrop;
    }
    if (t > last.t) {
      if (!final) return Outcome::kWait;
      if (t - last.t <= period_) {
        out = last.world_T_device;
        return Outcome::kResolved;
      }
      return Outcome::kDrop;
    }
    auto it = std::lower_bound(poses_.begin(), poses_.end(), t, [](const PoseSample& p, TimeNs v) { return p.t < v; });
    if (it->t == t) {
      out = it->world_T_device;
      return Outcome::kResolved;
    }
    if (it == poses_.begin()) return Outcome::kDrop;  // older than the kept history
    const PoseSample& b = *it;
    const PoseSample& a = *(it - 1);
    if (b.t - a.t > kMaxPoseGap) return Outcome::kDrop;
    out = interpolate(a.world_T_device, b.world_T_device, weight(a.t, b.t, t));
    return Outcome::kResolved;
  }

  /// Forgets poses no lookup at or after `horizon` needs (keeps the last one at or before it).
  void prune(TimeNs horizon) {
    while (poses_.size() > 2 && poses_[1].t <= horizon) poses_.pop_front();
  }

 private:
  std::deque<PoseSample> poses_;
  TimeNs first_ = kNoTime, period_ = 0;
};

/// Resampling to a fixed rate: for each tick origin + k/rate, the recorded sample nearest the tick
/// (the earlier one on a tie), each sample at most once, with its own time and value. Needs one
/// sample of look-ahead: the latest sample is decided when the next one comes.
template <class S>
class NearestPicker {
 public:
  explicit NearestPicker(double rate_hz) : period_ns_(1e9 / rate_hz) {}

  void add(const S& s, TimeNs origin, std::vector<S>& out) {
    if (origin_ == kNoTime) origin_ = origin;
    if (prev_ && s.t < prev_->t) return;  // readers keep time order; never send backwards
    bool s_used = false;
    for (TimeNs tick = tick_time(); tick <= s.t; tick = tick_time()) {
      const bool take_prev = prev_ && tick - prev_->t <= s.t - tick;
      if (take_prev) {
        if (!prev_used_) out.push_back(*prev_);
        prev_used_ = true;
      } else if (!s_used) {
        out.push_back(s);
        s_used = true;
      }
      ++k_;
    }
    prev_ = s;
    prev_used_ = s_used;
  }
  /// No sample to come is older than `watermark`: the latest sample is decided once any later one
  /// would be farther from the next tick than it is (so a source that stops early holds nothing).
  void advance(TimeNs watermark, std::vector<S>& out) {
    if (prev_ && !prev_used_ && watermark != kNoTime && watermark - tick_time() >= tick_time() - prev_->t) {
      out.push_back(*prev_);
      prev_used_ = true;
    }
  }
  /// End of stream: the last sample is the nearest there is to the next tick.
  void finish(std::vector<S>& out) {
    if (prev_ && !prev_used_) {
      out.push_back(*prev_);
      prev_used_ = true;
    }
  }
  /// The time of a sample that may still be sent (kInf if none).
  TimeNs pending() const { return prev_ && !prev_used_ ? prev_->t : kInf; }

 private:
  TimeNs tick_time() const { return origin_ + static_cast<TimeNs>(std::llround(static_cast<double>(k_) * period_ns_)); }

  double period_ns_;
  TimeNs origin_ = kNoTime;
  std::int64_t k_ = 0;
  std::optional<S> prev_;
  bool prev_used_ = false;
};

struct Pending {
  TimeNs t_last;
  Kind kind;
  std::size_t samples;
  Body body;
};

}  // namespace

// ------------------------------------------------------------------------------------ options

void check(const ReplayOptions& o) {
  if (o.profile != "" && o.profile != "gen2")
    throw ConfigError(fmt::format("replay: --profile {}: the only profile is gen2", o.profile));
  if (!(o.speed >= 0) || !std::isfinite(o.speed)) throw ConfigError("replay: --speed must be >= 0 (0 = as fast as possible)");
  if (!(o.batch_ms > 0) || o.batch_ms > 60000) throw ConfigError("replay: --batch-ms must be in (0, 60000]");
  if (!(o.drop >= 0 && o.drop <= 1)) throw ConfigError("replay: --drop must be a probability in [0, 1]");
  if (!(o.jitter_ms >= 0) || !std::isfinite(o.jitter_ms)) throw ConfigError("replay: --jitter-ms must be >= 0");
  if (o.loop < 1) throw ConfigError("replay: --loop must be at least 1");
  if (!(o.max_gap_s > 0)) throw ConfigError("replay: max_gap_s must be > 0");
  if (o.sndhwm < 1) throw ConfigError("replay: sndhwm must be at least 1");
  if (o.linger_ms < 0) throw ConfigError("replay: linger_ms must be >= 0");
}

bool PlannedMessage::is_sample() const {
  return !std::holds_alternative<Hello>(msg.body) && !std::holds_alternative<ObjectInfo>(msg.body) &&
         !std::holds_alternative<Bye>(msg.body);
}

nlohmann::json to_json(const ReplayCounts& c) {
  nlohmann::json j;
  j["stream"] = c.stream;
  j["recording"] = c.recording;
  j["messages_planned"] = c.messages_planned;
  j["messages_sent"] = c.messages_sent;
  j["dropped"] = c.dropped;
  j["could_not_send"] = c.could_not_send;
  j["samples_sent"] = c.samples_sent;
  j["samples_planned"] = c.samples_planned;
  j["reader_errors"] = c.reader_errors;
  j["hands_without_pose"] = c.hands_without_pose;
  j["loops_done"] = c.loops_done;
  j["first_t_ns"] = c.first_t == kNoTime ? nlohmann::json() : nlohmann::json(c.first_t);
  j["last_t_ns"] = c.last_t == kNoTime ? nlohmann::json() : nlohmann::json(c.last_t);
  j["wall_s"] = c.wall_s;
  j["stopped"] = c.stopped;
  if (!c.error.empty()) j["error"] = c.error;
  return j;
}

// ------------------------------------------------------------------------------------ plan

struct ReplayPlan::Impl {
  Impl(RecordingOpener open_fn, std::string stream_id, ReplayOptions options)
      : open(std::move(open_fn)), stream(std::move(stream_id)), o(std::move(options)), gen2(o.profile == "gen2"),
        batch_ns(gen2 ? 100'000'000 : std::max<TimeNs>(1, static_cast<TimeNs>(std::llround(o.batch_ms * 1e6)))),
        drop_rng(o.seed ^ fnv1a(stream)), jitter_rng((o.seed ^ fnv1a(stream)) + 0x9E3779B97F4A7C15ull) {
    check(o);
    counts.stream = stream;
  }

  RecordingOpener open;
  std::string stream;
  ReplayOptions o;
  bool gen2;
  TimeNs batch_ns;
  std::mt19937_64 drop_rng, jitter_rng;
  ReplayCounts counts;

  // Reading: one pass per loop.
  std::optional<Recording> rec;
  std::unique_ptr<StreamMerger> merger;
  int pass = 0;
  TimeNs shift = 0;                        // added to every time of this pass
  TimeNs first_sensor = kNoTime;           // pass 0: first pose/gaze/hands/body sample
  TimeNs first_any = kNoTime, last_any = kNoTime;  // pass 0: every sample

  // What the recording has (from its StreamInfo).
  bool keep_poses = false;       // hands may need mapping to the device frame
  bool hands_from_body = false;  // gen2 without hands: the body's wrists

  enum class Phase { kSamples, kBye, kDone } phase = Phase::kSamples;
  std::uint64_t seq = 0;
  std::deque<PlannedMessage> ready;

  TimeNs origin = kNoTime;     // first sample time: the batch grid and the resampling ticks start here
  TimeNs watermark = kNoTime;  // no sample to come is older than this (merged order)
  TimeNs flushed = kNoTime;    // samples before this are planned

  std::deque<PoseSample> pose_q;
  std::deque<GazeSample> gaze_q;
  std::deque<HandSample> hand_q;
  std::deque<ObjectState> object_q;
  std::deque<BodySample> body_q;
  std::deque<Event> event_q;
  std::deque<HandSample> hand_wait;  // world-frame hands waiting for a pose
  PoseHistory poses;
  NearestPicker<PoseSample> pose_pick{10.0};
  NearestPicker<GazeSample> gaze_pick{30.0};
  NearestPicker<HandSample> hand_pick{10.0};

  double pace = 0;
  TimeNs paced_t = kNoTime;

  // ---------------------------------------------------------------- message bookkeeping

  void plan_control(Body body) {
    PlannedMessage m;
    m.msg.stream = stream;
    m.msg.seq = seq++;
    m.msg.body = std::move(body);
    m.pace_s = pace;
    ++counts.messages_planned;
    ready.push_back(std::move(m));
  }

  void plan_sample(Pending p) {
    PlannedMessage m;
    m.msg.stream = stream;
    m.msg.seq = seq++;
    m.msg.body = std::move(p.body);
    m.t_last = p.t_last;
    m.samples = p.samples;
    if (paced_t != kNoTime && p.t_last > paced_t)
      pace += std::min(ns_to_s(p.t_last - paced_t), o.max_gap_s);
    if (paced_t == kNoTime || p.t_last > paced_t) paced_t = p.t_last;
    m.pace_s = pace;
    if (o.drop > 0 && uniform01(drop_rng) < o.drop) {
      m.dropped = true;
      ++counts.dropped;
    }
    if (o.jitter_ms > 0) m.jitter_s = uniform01(jitter_rng) * o.jitter_ms * 1e-3;
    counts.samples_planned[type_name(m.msg.body)] += static_cast<std::int64_t>(m.samples);
    if (counts.first_t == kNoTime) counts.first_t = p.t_last;
    counts.last_t = std::max(counts.last_t == kNoTime ? p.t_last : counts.last_t, p.t_last);
    ++counts.messages_planned;
    ready.push_back(std::move(m));
  }

  // ---------------------------------------------------------------- reading

  void start_pass() {
    rec.emplace(open());
    merger = std::make_unique<StreamMerger>(1, *rec, rec->sources.size());
  }

  bool pull(Envelope& e) {
    for (;;) {
      if (merger->pop(e)) return true;
      if (merger->finished()) return false;
      for (std::size_t i = 0; i < rec->sources.size(); ++i) {
        if (!merger->starved(i)) continue;
        Envelope n;
        if (rec->sources[i]->next(n)) merger->push(i, std::move(n));
        else merger->end(i);
      }
    }
  }

  /// Device time of a time read in this pass.
  TimeNs map_time(TimeNs t) const {
    if (pass == 0) return t;
    const TimeNs start = first_sensor != kNoTime ? first_sensor : first_any;
    return std::max(t, start) + shift;
  }

  void note_time(TimeNs t, bool sensor) {
    if (pass != 0) return;
    if (sensor && (first_sensor == kNoTime || t < first_sensor)) first_sensor = t;
    if (first_any == kNoTime || t < first_any) first_any = t;
    if (last_any == kNoTime || t > last_any) last_any = t;
  }

  void step() {
    if (!merger) start_pass();
    Envelope e;
    if (!pull(e)) {
      end_pass();
      return;
    }
    switch (e.type()) {
      case MsgType::kStreamInfo:
        if (pass == 0) hello(*e.get<StreamInfo>());
        return;
      case MsgType::kObjectInfo:
        if (pass == 0 && !gen2)
          for (const auto& obj : e.get<ObjectInfoBatch>()->objects) plan_control(obj);
        return;
      case MsgType::kError:
        ++counts.reader_errors;
        if (const auto* r = e.get<ErrorReport>(); r && r->fatal)
          spdlog::warn("replay {}: reader: {}: {}", stream, r->where, r->message);
        return;
      case MsgType::kEndOfStream:
        end_pass();
        return;
      default:
        break;
    }
    samples(e);
    try_flush(false);
  }

  void hello(const StreamInfo& info) {
    counts.recording = info.recording;
    Hello h;
    h.dataset = info.dataset;
    h.device = gen2 ? "aria-gen2" : "replay";
    h.world_up = info.world_up;
    h.has_device_T_cpf = true;
    h.device_T_cpf = info.device_T_gaze;
    h.has_list = true;
    if (gen2) {
      if (info.has_pose) h.has.push_back("pose");
      if (info.has_gaze) h.has.push_back("gaze");
      if (info.has_hands || info.has_body) h.has.push_back("hands");
      hands_from_body = !info.has_hands && info.has_body;
      keep_poses = info.has_hands || info.has_body;
    } else {
      if (info.has_pose) h.has.push_back("pose");
      if (info.has_gaze) h.has.push_back("gaze");
      if (info.has_hands) h.has.push_back("hands");
      if (info.has_objects) h.has.insert(h.has.end(), {"object_info", "objects"});
      if (info.has_body) h.has.push_back("body");
      if (info.has_events) h.has.push_back("event");
      keep_poses = info.has_hands;  // in case they are world-frame (HOT3D)
    }
    plan_control(std::move(h));
  }

  void end_pass() {
    merger.reset();
    rec.reset();
    ++counts.loops_done;
    ++pass;
    const TimeNs start = first_sensor != kNoTime ? first_sensor : first_any;
    if (pass < o.loop && start != kNoTime) {
      shift += (last_any - start) + kSecond;
      return;
    }
    finish();
  }

  void finish() {
    std::vector<PoseSample> p;
    std::vector<GazeSample> g;
    std::vector<HandSample> h;
    pose_pick.finish(p);
    gaze_pick.finish(g);
    hand_pick.finish(h);
    pose_q.insert(pose_q.end(), p.begin(), p.end());
    gaze_q.insert(gaze_q.end(), g.begin(), g.end());
    for (const auto& s : h) route_hand(s);
    resolve_hands(true);
    try_flush(true);
    phase = Phase::kBye;
  }

  // ---------------------------------------------------------------- samples

  void set_origin(TimeNs t) {
    if (origin == kNoTime) origin = t;
  }

  void route_hand(const HandSample& h) {
    if (h.in_device_frame) hand_q.push_back(h);
    else hand_wait.push_back(h);
  }

  void samples(const Envelope& e) {
    const TimeNs tc = map_time(e.header.t_capture);
    std::vector<PoseSample> picked_pose;
    std::vector<GazeSample> picked_gaze;
    std::vector<HandSample> picked_hands;
    if (const auto* b = e.get<PoseBatch>()) {
      for (PoseSample s : b->samples) {
        note_time(s.t, true);
        s.t = map_time(s.t);
        set_origin(s.t);
        if (keep_poses) poses.add(s);
        if (gen2) pose_pick.add(s, origin, picked_pose);
        else pose_q.push_back(s);
      }
    } else if (const auto* b = e.get<GazeSampleBatch>()) {
      for (GazeSample s : b->samples) {
        note_time(s.t, true);
        s.t = map_time(s.t);
        set_origin(s.t);
        if (gen2) gaze_pick.add(s, origin, picked_gaze);
        else gaze_q.push_back(s);
      }
    } else if (const auto* b = e.get<HandBatch>()) {
      for (HandSample s : b->samples) {
        note_time(s.t, true);
        s.t = map_time(s.t);
        set_origin(s.t);
        if (gen2 && !hands_from_body) hand_pick.add(s, origin, picked_hands);
        else if (!gen2) route_hand(s);
      }
    } else if (const auto* b = e.get<BodyBatch>()) {
      for (BodySample s : b->samples) {
        note_time(s.t, true);
        s.t = map_time(s.t);
        set_origin(s.t);
        if (!gen2) {
          body_q.push_back(s);
        } else if (hands_from_body) {
          HandSample h;
          h.t = s.t;
          h.left_wrist = h.left_palm = s.joints[20];   // HumanML3D left wrist
          h.right_wrist = h.right_palm = s.joints[21];  // right wrist
          h.left_valid = h.right_valid = true;
          h.in_device_frame = false;
          hand_pick.add(h, origin, picked_hands);
        }
      }
    } else if (const auto* b = e.get<ObjectStateBatch>()) {
      if (!gen2)
        for (ObjectState s : b->samples) {
          note_time(s.t, false);
          s.t = map_time(s.t);
          set_origin(s.t);
          object_q.push_back(s);
        }
    } else if (const auto* b = e.get<EventBatch>()) {
      if (!gen2)
        for (Event ev : b->events) {
          note_time(ev.t_event, false);
          ev.t_event = map_time(ev.t_event);
          if (ev.window_start != kNoTime) ev.window_start = map_time(ev.window_start);
          set_origin(ev.t_event);
          // Keep the queue in event-time order (a reader's batch need not be).
          auto at = std::upper_bound(event_q.begin(), event_q.end(), ev.t_event,
                                     [](TimeNs t, const Event& x) { return t < x.t_event; });
          event_q.insert(at, std::move(ev));
        }
    } else {
      return;  // not a sample payload
    }
    if (!gen2 || !std::holds_alternative<ObjectStateBatch>(*e.payload)) {
      if (watermark == kNoTime || tc > watermark) watermark = tc;
    }
    if (gen2) {
      pose_pick.advance(watermark, picked_pose);
      gaze_pick.advance(watermark, picked_gaze);
      hand_pick.advance(watermark, picked_hands);
    }
    pose_q.insert(pose_q.end(), picked_pose.begin(), picked_pose.end());
    gaze_q.insert(gaze_q.end(), picked_gaze.begin(), picked_gaze.end());
    for (const auto& h : picked_hands) route_hand(h);
    resolve_hands(false);
  }

  /// Maps waiting world-frame hands to the device frame with the pose at their time.
  void resolve_hands(bool at_end) {
    while (!hand_wait.empty()) {
      HandSample h = hand_wait.front();
      // Poses arrive in merged order: past kMaxPoseGap behind the watermark, none can bracket h.
      const bool final = at_end || (watermark != kNoTime && watermark - h.t > kMaxPoseGap);
      Pose world_T_device;
      auto outcome = poses.at(h.t, final, world_T_device);
      if (outcome == PoseHistory::Outcome::kWait) break;
      hand_wait.pop_front();
      if (outcome == PoseHistory::Outcome::kDrop) {
        ++counts.hands_without_pose;
        continue;
      }
      const Pose device_T_world = world_T_device.inverse();
      if (h.left_valid) {
        h.left_wrist = device_T_world.apply(h.left_wrist);
        h.left_palm = device_T_world.apply(h.left_palm);
      }
      if (h.right_valid) {
        h.right_wrist = device_T_world.apply(h.right_wrist);
        h.right_palm = device_T_world.apply(h.right_palm);
      }
      h.in_device_frame = true;
      hand_q.push_back(h);
    }
    TimeNs horizon = watermark == kNoTime ? kNoTime : watermark;
    if (!hand_wait.empty()) horizon = std::min(horizon, hand_wait.front().t);
    horizon = std::min(horizon, hand_pick.pending());
    if (horizon != kNoTime) poses.prune(horizon);
  }

  // ---------------------------------------------------------------- batching

  TimeNs window(TimeNs t) const { return floor_div(t - origin, batch_ns); }

  template <class Batch, class S>
  void take(std::deque<S>& q, TimeNs boundary, Kind kind, std::vector<Pending>& out) {
    while (!q.empty() && q.front().t < boundary) {
      Batch b;
      const TimeNs w = window(q.front().t);
      while (!q.empty() && q.front().t < boundary && window(q.front().t) == w && b.samples.size() < kMaxBatchSamples) {
        b.samples.push_back(std::move(q.front()));
        q.pop_front();
      }
      const TimeNs t_last = b.samples.back().t;
      const std::size_t n = b.samples.size();
      out.push_back({t_last, kind, n, std::move(b)});
    }
  }

  /// Plans every batch whose window no sample to come can fall into.
  void try_flush(bool final) {
    if (origin == kNoTime) return;
    TimeNs boundary = kInf;
    if (!final) {
      if (watermark == kNoTime) return;
      TimeNs low = watermark;
      low = std::min({low, pose_pick.pending(), gaze_pick.pending(), hand_pick.pending()});
      if (!hand_wait.empty()) low = std::min(low, hand_wait.front().t);
      boundary = origin + floor_div(low - origin, batch_ns) * batch_ns;
      if (flushed != kNoTime && boundary <= flushed) return;
    }
    std::vector<Pending> out;
    take<PoseBatch>(pose_q, boundary, kPoseKind, out);
    take<GazeSampleBatch>(gaze_q, boundary, kGazeKind, out);
    take<HandBatch>(hand_q, boundary, kHandsKind, out);
    take<ObjectStateBatch>(object_q, boundary, kObjectsKind, out);
    take<BodyBatch>(body_q, boundary, kBodyKind, out);
    while (!event_q.empty() && event_q.front().t_event < boundary) {
      const TimeNs t = event_q.front().t_event;
      out.push_back({t, kEventKind, 1, std::move(event_q.front())});
      event_q.pop_front();
    }
    std::stable_sort(out.begin(), out.end(), [](const Pending& a, const Pending& b) {
      return a.t_last != b.t_last ? a.t_last < b.t_last : a.kind < b.kind;
    });
    for (auto& p : out) plan_sample(std::move(p));
    flushed = boundary;
  }
};

ReplayPlan::ReplayPlan(RecordingOpener open, std::string stream, ReplayOptions options)
    : impl_(std::make_unique<Impl>(std::move(open), std::move(stream), std::move(options))) {}

ReplayPlan::~ReplayPlan() = default;

bool ReplayPlan::next(PlannedMessage& out) {
  Impl& m = *impl_;
  while (m.ready.empty()) {
    if (m.phase == Impl::Phase::kDone) return false;
    if (m.phase == Impl::Phase::kBye) {
      m.plan_control(Bye{});
      m.phase = Impl::Phase::kDone;
      break;
    }
    m.step();
  }
  out = std::move(m.ready.front());
  m.ready.pop_front();
  return true;
}

void ReplayPlan::finish_early() {
  Impl& m = *impl_;
  if (m.phase == Impl::Phase::kDone) return;
  m.ready.clear();  // planned but never sent: the receiver sees a gap before bye
  m.merger.reset();
  m.rec.reset();
  m.phase = Impl::Phase::kBye;
}

const ReplayCounts& ReplayPlan::counts() const { return impl_->counts; }

std::vector<PlannedMessage> plan_messages(RecordingOpener open, const std::string& stream, const ReplayOptions& o) {
  ReplayPlan plan(std::move(open), stream, o);
  std::vector<PlannedMessage> out;
  PlannedMessage m;
  while (plan.next(m)) out.push_back(std::move(m));
  return out;
}

// ------------------------------------------------------------------------------------ sending

ReplayStream::ReplayStream(RecordingOpener open, std::string stream, std::string endpoint, ReplayOptions options)
    : open_(std::move(open)), stream_(std::move(stream)), endpoint_(std::move(endpoint)), options_(std::move(options)) {
  check(options_);
}

ReplayCounts ReplayStream::run(const std::atomic<bool>& stop) {
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - start).count(); };

  ReplayCounts sent;  // the sending side's counters; the plan keeps the rest
  std::string error;
  ReplayPlan plan(open_, stream_, options_);

  zmq::context_t ctx(1);
  zmq::socket_t sock(ctx, zmq::socket_type::push);
  sock.set(zmq::sockopt::sndhwm, options_.sndhwm);
  sock.set(zmq::sockopt::linger, options_.linger_ms);
  try {
    sock.connect(endpoint_);
  } catch (const zmq::error_t& e) {
    ReplayCounts c = plan.counts();
    c.stream = stream_;
    c.error = fmt::format("replay {}: cannot connect to {} ({})", stream_, endpoint_, e.what());
    spdlog::error("{}", c.error);
    return c;
  }

  double sent_pace = 0;  // device seconds played (long gaps shortened), of the latest message sent
  auto try_send = [&](const PlannedMessage& m) -> bool {
    const std::string bytes = encode(m.msg);
    zmq::message_t z(bytes.data(), bytes.size());
    if (!sock.send(z, zmq::send_flags::dontwait)) return false;  // EAGAIN: the queue is full
    ++sent.messages_sent;
    if (m.is_sample()) sent.samples_sent[type_name(m.msg.body)] += static_cast<std::int64_t>(m.samples);
    if (m.t_last != kNoTime) sent.last_t = m.t_last;
    sent_pace = std::max(sent_pace, m.pace_s);
    return true;
  };
  auto send = [&](const PlannedMessage& m) {
    if (!try_send(m)) ++sent.could_not_send;
  };

  // Messages due later (jitter), ordered by send time then seq; bounded so that a fast replay
  // (speed 0) does not read the whole recording ahead.
  struct Due {
    double at;
    PlannedMessage m;
  };
  auto later = [](const Due& a, const Due& b) { return a.at != b.at ? a.at > b.at : a.m.msg.seq > b.m.msg.seq; };
  std::vector<Due> heap;
  constexpr std::size_t kMaxHeld = 4096;

  const double speed = options_.speed;
  auto due_of = [&](const PlannedMessage& m) { return speed > 0 ? m.pace_s / speed : 0.0; };

  PlannedMessage look;
  bool have = false;
  std::optional<PlannedMessage> bye;
  auto pull = [&] {
    try {
      have = plan.next(look);
    } catch (const std::exception& e) {
      error = fmt::format("replay {}: {}", stream_, e.what());
      spdlog::error("{}", error);
      have = false;
    }
    if (have && std::holds_alternative<Bye>(look.msg.body)) {
      bye = std::move(look);
      have = false;
    }
  };
  pull();

  double next_progress = options_.progress_s > 0 ? options_.progress_s : std::numeric_limits<double>::infinity();
  bool stopped = false;
  for (;;) {
    if (stop.load()) {
      stopped = true;
      break;
    }
    const double now = elapsed();
    while (have && heap.size() < kMaxHeld && due_of(look) <= now) {
      if (!look.dropped) {
        const double at = due_of(look) + look.jitter_s;
        heap.push_back({at, std::move(look)});
        std::push_heap(heap.begin(), heap.end(), later);
      }
      pull();
    }
    while (!heap.empty() && heap.front().at <= now) {
      std::pop_heap(heap.begin(), heap.end(), later);
      send(heap.back().m);
      heap.pop_back();
    }
    if (!have && heap.empty()) break;
    if (now >= next_progress) {
      const auto& pc = plan.counts();
      spdlog::info("replay {}: {} messages sent, {:.1f} s of recording played (loop {}), {} dropped, {} could not send",
                   stream_, sent.messages_sent, sent_pace, std::min(pc.loops_done + 1, options_.loop), pc.dropped,
                   sent.could_not_send);
      next_progress += options_.progress_s;
    }
    double wake = now + 0.05;  // look at the stop flag at least every 50 ms
    if (!heap.empty()) wake = std::min(wake, heap.front().at);
    if (have && heap.size() < kMaxHeld) wake = std::min(wake, due_of(look));
    if (wake > now) std::this_thread::sleep_until(start + std::chrono::duration_cast<Clock::duration>(
                                                              std::chrono::duration<double>(wake)));
  }

  // bye: the plan's own, or one made now after a stop or an error. Retried for up to a second
  // (it is what makes the receiver flush the stream), never blocking.
  if (!bye) {
    plan.finish_early();
    PlannedMessage m;
    try {
      if (plan.next(m) && std::holds_alternative<Bye>(m.msg.body)) bye = std::move(m);
    } catch (const std::exception&) {
    }
  }
  if (bye) {
    bool ok = false;
    for (int i = 0; i < 100 && !(ok = try_send(*bye)); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    if (!ok) ++sent.could_not_send;
  }
  sock.close();
  ctx.close();  // waits up to linger_ms for queued messages to reach the receiver

  ReplayCounts c = plan.counts();
  c.stream = stream_;
  c.messages_sent = sent.messages_sent;
  c.could_not_send = sent.could_not_send;
  c.samples_sent = sent.samples_sent;
  c.wall_s = elapsed();
  c.stopped = stopped;
  c.error = error;
  std::string by_type;
  for (const auto& [k, v] : c.samples_sent) by_type += fmt::format("{}{} {}", by_type.empty() ? "" : ", ", k, v);
  spdlog::info("replay {}: {} in {:.1f} s: {} of {} messages sent (samples: {}), {} dropped, {} could not send, "
               "{} reader errors{}",
               stream_, stopped ? "stopped" : (error.empty() ? "done" : "failed"), c.wall_s, c.messages_sent,
               c.messages_planned, by_type.empty() ? "none" : by_type, c.dropped, c.could_not_send, c.reader_errors,
               c.hands_without_pose ? fmt::format(", {} hands without a pose", c.hands_without_pose) : "");
  return c;
}

// ------------------------------------------------------------------------------------ ids, sources

std::string sanitise_stream_id(std::string_view id) {
  std::string s;
  for (char c : id) {
    if (s.size() == 128) break;
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-';
    s += ok ? c : '_';
  }
  return s.empty() ? std::string("stream") : s;
}

std::vector<std::string> stream_ids(const std::vector<std::string>& recording_ids, const std::string& given) {
  std::vector<std::string> out;
  if (!given.empty()) {
    if (!valid_stream_id(given))
      throw ConfigError(fmt::format("replay: --stream '{}': 1-128 characters of [A-Za-z0-9._-]", given));
    if (recording_ids.size() == 1) return {given};
    for (std::size_t i = 0; i < recording_ids.size(); ++i) {
      out.push_back(fmt::format("{}-{}", given, i + 1));
      if (out.back().size() > 128)
        throw ConfigError(fmt::format("replay: --stream '{}' is too long for {} streams", given, recording_ids.size()));
    }
    return out;
  }
  std::set<std::string> taken;
  for (const auto& r : recording_ids) {
    std::string id = sanitise_stream_id(r);
    for (int k = 2; taken.count(id); ++k) {
      const std::string suffix = fmt::format("-{}", k);
      id = sanitise_stream_id(r).substr(0, 128 - suffix.size()) + suffix;
    }
    taken.insert(id);
    out.push_back(id);
  }
  return out;
}

std::vector<ReplaySource> replay_sources(const ReaderOpen& open_reader, const std::string& format,
                                         const std::vector<std::string>& paths, const Params& extra) {
  if (format != "adt" && format != "mps" && format != "hot3d" && format != "bvh")
    throw ConfigError(fmt::format("replay: --format {}: one of adt, mps, hot3d, bvh", format));
  if (paths.empty()) throw ConfigError("replay: give at least one recording path");
  const std::string reader = format == "bvh" ? "bvh_reader" : format + "_reader";
  std::vector<ReplaySource> out;
  for (const auto& path : paths) {
    Params p = extra;
    p.set("path", path);
    for (auto& rec : open_reader(reader, p)) {
      const std::string id = rec.info.recording, source = rec.info.source;
      auto held = std::make_shared<std::optional<Recording>>(std::move(rec));
      auto open = [held, open_reader, reader, extra, id, source]() -> Recording {
        if (held->has_value()) {  // the first pass reads what was opened while listing
          Recording r = std::move(**held);
          held->reset();
          return r;
        }
        Params q = extra;
        q.set("path", source);
        for (auto& r : open_reader(reader, q))
          if (r.info.recording == id) return std::move(r);
        throw ConfigError(fmt::format("replay: reopening {} did not give recording {}", source, id));
      };
      out.push_back({id, std::move(open)});
    }
  }
  return out;
}

}  // namespace pr::live
