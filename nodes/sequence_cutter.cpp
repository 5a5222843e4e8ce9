#include "nodes/sequence_cutter.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "nodes/algo/fnv1a.hpp"
#include "nodes/pipeline.hpp"

namespace pr {

Vec3 to_y_up(const Vec3& p, char world_up) {
  if (world_up == 'z') return {p.x(), p.z(), -p.y()};
  return p;
}

Target to_y_up(const Target& t, char world_up) {
  if (world_up != 'z') return t;
  Target o = t;
  o.center = to_y_up(t.center, 'z');
  // y' = z keeps order; z' = −y swaps min and max.
  o.min = {t.min.x(), t.min.z(), -t.max.y()};
  o.max = {t.max.x(), t.max.z(), -t.min.y()};
  return o;
}

std::string sequence_id(const std::string& dataset, const std::string& recording, const Event& e) {
  std::string raw = dataset + "_" + recording + "_" + e.key + "_" + to_string(e.action);
  for (char& c : raw)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.')) c = '-';
  // The id names files (joints/<id>.npy): names from input can be of any length, so a long one
  // keeps its start and ends in a hash of the whole, well under the file system's 255 bytes.
  if (raw.size() > kMaxSequenceIdBytes) raw = fmt::format("{}-{:016x}", raw.substr(0, kMaxSequenceIdBytes - 17), fnv1a64(raw));
  return raw;
}

std::string prompt_for(Action a) {
  return a == Action::kPick ? "The person moves across and picks an object."
                            : "The person moves across and puts an object.";
}

SequenceCutter::SequenceCutter(const Params& p)
    : fps_(p.real("fps", 20.0)),
      lead_(s_to_ns(p.real("lead_s", 2.0))),
      max_gap_(s_to_ns(p.real("max_gap_s", 0.25))),
      keep_(s_to_ns(p.real("keep_s", 20.0))),
      min_movement_(p.real("min_movement_m", 0.20)) {
  if (fps_ <= 0) throw ConfigError("sequence_cutter: fps must be positive");
  p.check_all_used(type());
}

std::int64_t SequenceCutter::grid(TimeNs t) const { return std::llround(static_cast<double>(t) * 1e-9 * fps_); }
TimeNs SequenceCutter::grid_time(std::int64_t k) const { return static_cast<TimeNs>(std::llround(k * 1e9 / fps_)); }

bool SequenceCutter::ready(const State& s, const Prime& p) const {
  if (!s.info.has_body) return true;
  if (s.body.empty()) return false;
  return s.body.back().t >= grid_time(grid(p.event.t_event) + 1);
}

// Linear interpolation of the body at time t; false outside the samples or across a gap.
bool SequenceCutter::sample(const State& s, TimeNs t, BodyPose& out) const {
  if (s.body.empty() || t < s.body.front().t || t > s.body.back().t) return false;
  const std::size_t i = s.body.lower_bound(t, [](const BodySample& b, TimeNs v) { return b.t < v; });
  if (s.body[i].t == t) {
    out = s.body[i].joints;
    return true;
  }
  const BodySample& b = s.body[i];
  const BodySample& a = s.body[i - 1];
  if (b.t - a.t > max_gap_) return false;
  double w = static_cast<double>(t - a.t) / static_cast<double>(b.t - a.t);
  for (int j = 0; j < kBodyJoints; ++j) out[j] = a.joints[j] + w * (b.joints[j] - a.joints[j]);
  return true;
}

void SequenceCutter::cut(StreamId sid, State& s, const Prime& p, bool at_end, Emitter& out) {
  const Event& e = p.event;
  Sequence q;
  q.dataset = s.info.dataset;
  q.recording = s.info.recording;
  q.id = sequence_id(q.dataset, q.recording, e);
  q.event = e;
  q.event.target = to_y_up(e.target, s.info.world_up);
  q.t_prime = p.t_prime;
  q.prime_kind = p.kind;
  q.text = prompt_for(e.action);
  std::int64_t first = grid(p.t_prime - lead_);
  std::int64_t last = grid(e.t_event);
  auto discard = [&](const char* reason) { out.emit(sid, e.t_event, Discard{e, type(), reason}); };

  if (!s.info.has_body) {
    q.first_frame = first;
    q.prime_frame = static_cast<std::int32_t>(grid(p.t_prime) - first);
    q.n_frames = 0;
    ++s.no_motion;
    out.emit(sid, e.t_event, std::move(q));
    return;
  }
  if (s.body.empty()) return discard("no body at event");
  // Clip so that frame s−1 and frame e+1 exist (curation.md §5).
  const std::int64_t k_min = static_cast<std::int64_t>(std::ceil(static_cast<double>(s.first_body) * 1e-9 * fps_ - 1e-9));
  const std::int64_t k_max = static_cast<std::int64_t>(std::floor(static_cast<double>(s.body.back().t) * 1e-9 * fps_ + 1e-9));
  first = std::max(first, k_min + 1);
  last = std::min(last, k_max - 1);
  if (last < first + 1) return discard(last < first ? "no body at event" : "too short");
  const std::int64_t kp = grid(p.t_prime) - first;
  if (kp < 0) return discard("body starts after the prime");
  q.first_frame = first;
  q.prime_frame = static_cast<std::int32_t>(kp);
  q.n_frames = static_cast<std::int32_t>(last - first + 1);
  q.joints.resize(static_cast<std::size_t>(q.n_frames) + 2);
  for (std::int64_t k = first - 1; k <= last + 1; ++k) {
    BodyPose& f = q.joints[static_cast<std::size_t>(k - (first - 1))];
    if (!sample(s, grid_time(k), f)) return discard("body gap");
    for (auto& j : f) j = to_y_up(j, s.info.world_up);
  }
  // The gaze direction nearest each frame s..e.
  if (!s.gaze.empty()) {
    q.gaze.assign(static_cast<std::size_t>(q.n_frames) * 3, std::numeric_limits<double>::quiet_NaN());
    for (std::int64_t k = first; k <= last; ++k) {
      const TimeNs tk = grid_time(k);
      const std::size_t i = s.gaze.lower_bound(tk, [](const GazeRay& r, TimeNs v) { return r.t < v; });
      const GazeRay* best = nullptr;
      for (std::size_t c : {i, i == 0 ? i : i - 1})
        if (c < s.gaze.size() && (!best || std::llabs(s.gaze[c].t - tk) < std::llabs(best->t - tk))) best = &s.gaze[c];
      if (!best || std::llabs(best->t - tk) > 100'000'000) continue;
      const Vec3 d = to_y_up(best->dir, s.info.world_up);
      for (int c = 0; c < 3; ++c) q.gaze[static_cast<std::size_t>(k - first) * 3 + c] = d[c];
    }
  }
  double moved = 0;
  const BodyPose& a = q.joints[1];
  const BodyPose& b = q.joints[q.joints.size() - 2];
  for (int j = 0; j < kBodyJoints; ++j) moved = std::max(moved, (b[j] - a[j]).norm());
  if (moved < min_movement_) return discard("minimal movement");
  (void)at_end;
  ++s.sequences;
  out.emit(sid, e.t_event, std::move(q));
}

void SequenceCutter::cut_ready(StreamId sid, State& s, bool at_end, Emitter& out) {
  std::vector<Prime> keep;
  for (const auto& p : s.waiting) {
    if (at_end || ready(s, p)) cut(sid, s, p, at_end, out);
    else keep.push_back(p);
  }
  s.waiting = std::move(keep);
  // Drop body samples that neither a waiting prime nor a future one can need.
  if (s.body.empty()) return;
  TimeNs keep_from = s.body.back().t - keep_;
  for (const auto& p : s.waiting) keep_from = std::min(keep_from, grid_time(grid(p.t_prime - lead_) - 2));
  while (s.body.size() > 2 && s.body[1].t <= keep_from) s.body.pop_front();
  while (s.gaze.size() > 2 && s.gaze[1].t <= keep_from) s.gaze.pop_front();
}

void SequenceCutter::process(const Envelope& in, Emitter& out) {
  const StreamId sid = in.header.stream;
  switch (in.type()) {
    case MsgType::kStreamInfo: {
      State& s = streams_[sid];
      s = State{};
      s.info = *in.get<StreamInfo>();
      out.emit(in);
      return;
    }
    case MsgType::kBody: {
      State& s = streams_[sid];
      out.emit(in);
      for (const auto& b : in.get<BodyBatch>()->samples) {
        if (!s.body.empty() && b.t <= s.body.back().t) continue;
        if (s.first_body == kNoTime) s.first_body = b.t;
        s.body.push_back(b);
      }
      cut_ready(sid, s, false, out);
      return;
    }
    case MsgType::kGazeRay: {
      State& s = streams_[sid];
      out.emit(in);
      for (const auto& r : in.get<GazeRayBatch>()->samples)
        if (s.gaze.empty() || r.t > s.gaze.back().t) s.gaze.push_back(r);
      // Keep the gaze bounded when no body arrives (pruned with the body otherwise).
      if (s.body.empty())
        while (s.gaze.size() > 2 && s.gaze.back().t - s.gaze[1].t > keep_) s.gaze.pop_front();
      return;
    }
    case MsgType::kPrime: {
      out.emit(in);  // the prime goes on at once (live_publisher), the sequence when it is cut
      State& s = streams_[sid];
      s.waiting.push_back(*in.get<Prime>());
      cut_ready(sid, s, false, out);
      return;
    }
    case MsgType::kEndOfStream: {
      std::vector<std::pair<std::string, std::int64_t>> counters;
      auto it = streams_.find(sid);
      if (it != streams_.end()) {
        cut_ready(sid, it->second, true, out);
        counters = {{"sequences", it->second.sequences}, {"no_motion", it->second.no_motion}};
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
