// reach_detector on hand-made body streams (reach and rest, arm swing, debounce, interleaved
// streams, Z-up) and, for information, on the bundled Bandai-Namco and CMU recordings.
#include "nodes/reach_detector.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>

#include "nodes/bvh_reader.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace reach_detector_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

using test::env;

constexpr int kLW = 20, kRW = 21;

// A standing body: pelvis at (0, 0.95, 0) facing +Z, wrists hanging at the sides.
BodyPose standing() {
  BodyPose j;
  for (auto& p : j) p = Vec3(0, 1.2, 0);
  j[0] = Vec3(0, 0.95, 0);
  j[kLW] = Vec3(0.2, 0.8, 0);
  j[kRW] = Vec3(-0.2, 0.8, 0);
  return j;
}

// Minimum-jerk position fraction and speed factor at phase s in [0, 1].
double mj(double s) {
  s = std::clamp(s, 0.0, 1.0);
  return s * s * s * (10 - 15 * s + 6 * s * s);
}
double mj_rate(double s) { return s <= 0 || s >= 1 ? 0.0 : 30 * s * s * (1 - s) * (1 - s); }

struct Move {
  int wrist;
  double t0, duration;
  Vec3 from, to;
};

// Position of `m.wrist` at time t given the moves (in time order): at rest between moves.
Vec3 wrist_at(const std::vector<Move>& moves, int wrist, double t, const Vec3& rest) {
  Vec3 p = rest;
  for (const auto& m : moves) {
    if (m.wrist != wrist || t < m.t0) continue;
    p = m.from + mj((t - m.t0) / m.duration) * (m.to - m.from);
  }
  return p;
}

// Samples at `rate` Hz for `seconds`, in batches of `per_batch`, bracketed by StreamInfo and EOS.
std::vector<Envelope> stream(StreamId id, double rate, double seconds,
                             const std::function<BodyPose(double)>& body, int per_batch = 4, char up = 'y') {
  std::vector<Envelope> out;
  StreamInfo info;
  info.dataset = "bvh";
  info.recording = fmt::format("syn{}", id);
  info.world_up = up;
  info.has_body = true;
  out.push_back(env(info, id, 0));
  BodyBatch b;
  int n = static_cast<int>(std::lround(seconds * rate));
  for (int k = 0; k < n; ++k) {
    double t = k / rate;
    b.samples.push_back({s_to_ns(t), body(t)});
    if (static_cast<int>(b.samples.size()) == per_batch || k + 1 == n) {
      TimeNs t0 = b.samples.front().t;
      out.push_back(env(std::move(b), id, t0));
      b = {};
    }
  }
  out.push_back(env(EndOfStream{info.recording, false, {}}, id, s_to_ns(seconds)));
  return out;
}

std::vector<Envelope> run(const std::vector<Envelope>& in, Params p = {}) {
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<ReachDetector>(p));
  return test::run_nodes(in, std::move(nodes));
}

std::vector<std::pair<StreamId, Event>> events_of(const std::vector<Envelope>& out) {
  std::vector<std::pair<StreamId, Event>> ev;
  for (const auto& e : out)
    if (const auto* b = e.get<EventBatch>())
      for (const auto& x : b->events) ev.push_back({e.header.stream, x});
  return ev;
}

std::int64_t eos_count(const std::vector<Envelope>& out, StreamId id) {
  for (const auto& e : out)
    if (const auto* eos = e.get<EndOfStream>(); eos && e.header.stream == id) {
      auto it = eos->counters.find("reach_detector.events");
      return it == eos->counters.end() ? -1 : it->second;
    }
  return -2;
}

// The first time after the speed peak at which the true wrist speed drops below `v`.
double rest_onset(const Move& m, double v) {
  double dist = (m.to - m.from).norm();
  for (double s = 0.5; s < 1; s += 1e-5)
    if (mj_rate(s) * dist / m.duration < v) return m.t0 + s * m.duration;
  return m.t0 + m.duration;
}

std::function<BodyPose(double)> body_with(const std::vector<Move>& moves, const BodyPose& base = standing()) {
  return [moves, base](double t) {
    BodyPose j = base;
    j[kLW] = wrist_at(moves, kLW, t, j[kLW]);
    j[kRW] = wrist_at(moves, kRW, t, j[kRW]);
    return j;
  };
}

TEST(ReachDetector, OneReachAndRestGivesOneEvent) {
  for (double rate : {30.0, 120.0}) {
    SCOPED_TRACE(rate);
    // Right wrist: forward 0.5 m and up 0.3 m in 0.8 s, then held still.
    Move m{kRW, 1.0, 0.8, Vec3(-0.2, 0.8, 0), Vec3(-0.2, 1.1, 0.5)};
    auto in = stream(1, rate, 3.0, body_with({m}));
    auto out = run(in);
    auto ev = events_of(out);
    ASSERT_EQ(ev.size(), 1u);
    const Event& e = ev[0].second;
    double expect = rest_onset(m, 0.1);
    EXPECT_NEAR(ns_to_s(e.t_event), expect, 2.0 / rate) << "expected " << expect;
    EXPECT_EQ(e.action, Action::kPick);
    EXPECT_EQ(e.object, "right_wrist_target");
    EXPECT_EQ(e.key, fmt::format("right@{}", e.t_event));
    EXPECT_EQ(e.source, "reach");
    EXPECT_TRUE(e.has_location);
    EXPECT_FALSE(e.target.has_box);
    EXPECT_LT((e.target.center - m.to).norm(), 0.02) << e.target.center.transpose();
    EXPECT_EQ(eos_count(out, 1), 1);
    // Every input is forwarded, in order, and the event batch carries t_e as its time.
    std::size_t forwarded = 0;
    for (const auto& o : out) {
      if (o.type() == MsgType::kEvent) {
        EXPECT_EQ(o.header.t_capture, e.t_event);
      } else {
        ++forwarded;
      }
    }
    EXPECT_EQ(forwarded, in.size());
    for (std::size_t i = 0, k = 0; i < out.size(); ++i) {
      if (out[i].type() == MsgType::kEvent || out[i].type() == MsgType::kEndOfStream) continue;
      EXPECT_EQ(out[i].payload, in[k].payload);  // unchanged (the very same payload)
      ++k;
    }
  }
}

// The same reach seen as a device stream: head pose and world-frame wrists, no body.
std::vector<Envelope> hands_stream(StreamId id, double rate, double seconds, const std::function<BodyPose(double)>& body) {
  std::vector<Envelope> out;
  StreamInfo info;
  info.dataset = "mps";
  info.recording = fmt::format("hands{}", id);
  info.has_hands = true;
  out.push_back(env(info, id, 0));
  const int n = static_cast<int>(std::lround(seconds * rate));
  for (int k = 0; k < n; ++k) {
    const double t = k / rate;
    const BodyPose j = body(t);
    PoseBatch head;
    head.samples.push_back({s_to_ns(t), Pose{}});
    head.samples.back().world_T_device.t = j[0] + Vec3(0, 0.65, 0);
    out.push_back(env(std::move(head), id, s_to_ns(t)));
    HandBatch h;
    h.samples.push_back({s_to_ns(t), j[kLW], j[kRW], j[kLW], j[kRW], true, true, false});
    out.push_back(env(std::move(h), id, s_to_ns(t)));
  }
  out.push_back(env(EndOfStream{info.recording, false, {}}, id, s_to_ns(seconds)));
  return out;
}

TEST(ReachDetector, BodiesOnlyIgnoresStreamsWithoutABody) {
  Move m{kRW, 1.0, 0.8, Vec3(-0.2, 0.8, 0), Vec3(-0.2, 1.1, 0.5)};
  Params bodies_only;
  bodies_only.set("bodies_only", "true");
  EXPECT_EQ(events_of(run(hands_stream(1, 30, 3.0, body_with({m})))).size(), 1u);  // hands alone: a reach
  EXPECT_EQ(events_of(run(hands_stream(1, 30, 3.0, body_with({m})), bodies_only)).size(), 0u);
  EXPECT_EQ(events_of(run(stream(1, 30, 3.0, body_with({m})), bodies_only)).size(), 1u);  // mocap still counts
}

TEST(ReachDetector, ArmSwingWhileWalkingGivesNoEvent) {
  for (double rate : {30.0, 120.0}) {
    SCOPED_TRACE(rate);
    // Walking at 1.2 m/s along +Z for 4 s with the arms swinging ±0.25 m at 1 Hz in antiphase,
    // then standing with the arms hanging (a rest, but at the body's side).
    auto walk = [](double t) {
      BodyPose j = standing();
      double tw = std::min(t, 4.0);
      double z = 1.2 * tw;
      double swing = t < 4.0 ? 0.25 * std::sin(2 * M_PI * t) : 0.0;
      for (auto& p : j) p.z() += z;
      j[kLW].z() += swing;
      j[kRW].z() -= swing;
      return j;
    };
    auto out = run(stream(1, rate, 6.0, walk));
    EXPECT_TRUE(events_of(out).empty());
    EXPECT_EQ(eos_count(out, 1), 0);
    // Swinging in place, held high enough to pass the body rule: the turning points are slow
    // for ~30 ms only.
    auto in_place = [](double t) {
      BodyPose j = standing();
      j[kLW].z() += 0.3 * std::sin(2 * M_PI * 0.8 * t);
      j[kLW].y() = 1.1;
      return j;
    };
    EXPECT_TRUE(events_of(run(stream(1, rate, 6.0, in_place))).empty());
  }
}

TEST(ReachDetector, SecondReachWithinDebounceIsDropped) {
  // Right wrist reaches, rests 0.27 s, reaches on to a second place: rest onsets 0.55 s apart.
  Vec3 a(-0.2, 0.8, 0), b(-0.2, 1.1, 0.45), c(-0.5, 1.1, 0.45);
  std::vector<Move> close = {{kRW, 1.0, 0.35, a, b}, {kRW, 1.6, 0.3, b, c}};
  auto ev = events_of(run(stream(1, 30, 3.5, body_with(close))));
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_LT((ev[0].second.target.center - b).norm(), 0.03);
  // Control: the same two reaches 1.5 s apart are both kept.
  std::vector<Move> apart = {{kRW, 1.0, 0.4, a, b}, {kRW, 2.6, 0.3, b, c}};
  ev = events_of(run(stream(1, 30, 4.5, body_with(apart))));
  ASSERT_EQ(ev.size(), 2u);
  EXPECT_LT((ev[1].second.target.center - c).norm(), 0.03);
  EXPECT_GT(ev[1].second.t_event - ev[0].second.t_event, s_to_ns(1.0));
  // The debounce is per wrist: the left wrist may reach while the right one just did.
  std::vector<Move> both = {{kRW, 1.0, 0.4, a, b}, {kLW, 1.2, 0.4, Vec3(0.2, 0.8, 0), Vec3(0.3, 1.1, 0.5)}};
  ev = events_of(run(stream(1, 30, 3.0, body_with(both))));
  ASSERT_EQ(ev.size(), 2u);
  EXPECT_EQ(ev[0].second.object, "right_wrist_target");
  EXPECT_EQ(ev[1].second.object, "left_wrist_target");
}

TEST(ReachDetector, ShortOrNearBodyMovesAreRejected) {
  Vec3 a(-0.2, 0.8, 0);
  // Forward-up to beside the hip: 0.21 m, but 0.28 m from the pelvis and below it.
  EXPECT_TRUE(
      events_of(run(stream(1, 30, 3.0, body_with({{kRW, 1.0, 0.4, a, Vec3(-0.2, 0.85, 0.2)}})))).empty());
  // From a held raised pose, 0.15 m further: too short by default, counted with min_reach_m=0.1.
  BodyPose raised = standing();
  raised[kRW] = Vec3(-0.2, 1.1, 0.4);
  auto in =
      stream(1, 30, 3.0, body_with({{kRW, 1.0, 0.3, raised[kRW], raised[kRW] + Vec3(0, 0, 0.15)}}, raised));
  EXPECT_TRUE(events_of(run(in)).empty());
  Params p;
  p.set("min_reach_m", "0.1");
  EXPECT_EQ(events_of(run(in, p)).size(), 1u);
}

TEST(ReachDetector, InterleavedStreamsKeepSeparateState) {
  Move m1{kRW, 1.0, 0.8, Vec3(-0.2, 0.8, 0), Vec3(-0.2, 1.1, 0.5)};
  Move m2{kLW, 2.0, 0.6, Vec3(0.2, 0.8, 0), Vec3(0.5, 1.0, 0.3)};
  auto s1 = stream(1, 30, 3.0, body_with({m1}));
  // Stream 2: the same body 5 m away, so mixing the streams' samples would make huge speeds.
  auto s2 = stream(2, 30, 3.5, [&](double t) {
    BodyPose j = body_with({m2})(t);
    for (auto& p : j) p.x() += 5;
    return j;
  });
  std::vector<Envelope> in;
  for (std::size_t i = 0; i < std::max(s1.size(), s2.size()); ++i) {
    if (i < s1.size()) in.push_back(s1[i]);
    if (i < s2.size()) in.push_back(s2[i]);
  }
  auto out = run(in);
  auto ev = events_of(out);
  ASSERT_EQ(ev.size(), 2u);
  std::sort(ev.begin(), ev.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  EXPECT_EQ(ev[0].first, 1u);
  EXPECT_EQ(ev[0].second.object, "right_wrist_target");
  EXPECT_NEAR(ns_to_s(ev[0].second.t_event), rest_onset(m1, 0.1), 2.0 / 30);
  EXPECT_EQ(ev[1].first, 2u);
  EXPECT_EQ(ev[1].second.object, "left_wrist_target");
  EXPECT_NEAR(ns_to_s(ev[1].second.t_event), rest_onset(m2, 0.1), 2.0 / 30);
  EXPECT_LT((ev[1].second.target.center - (m2.to + Vec3(5, 0, 0))).norm(), 0.02);
  EXPECT_EQ(eos_count(out, 1), 1);
  EXPECT_EQ(eos_count(out, 2), 1);
}

TEST(ReachDetector, EndOfStreamCountsAndDropsUnconfirmedRest) {
  // The stream ends 0.1 s into the rest: not confirmed, no event, counter 0.
  Move m{kRW, 1.0, 0.8, Vec3(-0.2, 0.8, 0), Vec3(-0.2, 1.1, 0.5)};
  auto out = run(stream(7, 30, 1.85, body_with({m})));
  EXPECT_TRUE(events_of(out).empty());
  EXPECT_EQ(eos_count(out, 7), 0);
  const EndOfStream* eos = nullptr;
  for (const auto& e : out)
    if (e.get<EndOfStream>()) eos = e.get<EndOfStream>();
  ASSERT_NE(eos, nullptr);
  EXPECT_EQ(eos->recording, "syn7");
  // A stream that only ever sends EndOfStream still gets the counter.
  out = run({env(EndOfStream{"x", false, {{"other", 3}}}, 9, 0)});
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].get<EndOfStream>()->counters.at("reach_detector.events"), 0);
  EXPECT_EQ(out[0].get<EndOfStream>()->counters.at("other"), 3);
}

TEST(ReachDetector, ZUpWorldUsesItsUpAxis) {
  // A reach up to 0.2 m above the pelvis but only 0.16 m out from it, in a Z-up world
  // ((x, y, z) → (x, −z, y)), with above_pelvis_m=0.1. Read with the stream's up axis it passes the
  // body rule (above the pelvis); read as Y-up it would be below the pelvis and 0.25 m out.
  Params p;
  p.set("above_pelvis_m", "0.1");
  Move m{kRW, 1.0, 0.6, Vec3(-0.2, 0.8, 0), Vec3(-0.15, 1.15, 0.05)};
  auto zup = [&](double t) {
    BodyPose j = body_with({m})(t);
    for (auto& q : j) q = Vec3(q.x(), -q.z(), q.y());
    return j;
  };
  auto ev = events_of(run(stream(1, 30, 3.0, zup, 4, 'z'), p));
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_LT((ev[0].second.target.center - Vec3(-0.15, -0.05, 1.15)).norm(), 0.02);
  EXPECT_TRUE(events_of(run(stream(1, 30, 3.0, zup, 4, 'y'), p)).empty());
  EXPECT_EQ(events_of(run(stream(1, 30, 3.0, body_with({m}), 4, 'y'), p)).size(), 1u);
  // With the default (0.25 m above the pelvis) the same rest counts as hands in front of the belly.
  EXPECT_TRUE(events_of(run(stream(1, 30, 3.0, zup, 4, 'z'))).empty());
}

TEST(ReachDetector, ParametersAreChecked) {
  Params bad;
  bad.set("reach_speeed", "1");
  EXPECT_THROW(ReachDetector{bad}, ConfigError);
  Params order;
  order.set("reach_speed", "0.05");
  EXPECT_THROW(ReachDetector{order}, ConfigError);
  Params frames;
  frames.set("smooth_frames", "1");
  EXPECT_THROW(ReachDetector{frames}, ConfigError);
  ReachDetector d;
  EXPECT_EQ(d.type(), "reach_detector");
  EXPECT_DOUBLE_EQ(d.config().reach_speed, 0.4);
  EXPECT_DOUBLE_EQ(d.config().rest_speed, 0.1);
  EXPECT_DOUBLE_EQ(d.config().rest_hold_s, 0.2);
  EXPECT_DOUBLE_EQ(d.config().debounce_s, 1.0);
  EXPECT_DOUBLE_EQ(d.config().above_pelvis_m, 0.25);
}

TEST(ReachDetector, OutOfOrderSamplesAreSkippedAndCounted) {
  Move m{kRW, 1.0, 0.8, Vec3(-0.2, 0.8, 0), Vec3(-0.2, 1.1, 0.5)};
  auto in = stream(1, 30, 3.0, body_with({m}));
  // Repeat one batch: its samples are not newer than the last one seen.
  Envelope dup = in[4];
  in.insert(in.begin() + 5, dup);
  auto out = run(in);
  EXPECT_EQ(events_of(out).size(), 1u);
  for (const auto& e : out)
    if (const auto* eos = e.get<EndOfStream>()) {
      EXPECT_EQ(eos->counters.at("reach_detector.skipped_samples"), 4);
    }
}

// Real recordings: not annotated with reaches, so this only reports what the detector finds.
TEST(ReachDetectorRealData, RunsOnBandaiAndCmu) {
  if (!test::has_data()) GTEST_SKIP() << "no data at " << test::data_dir();
  std::string bandai = test::data_dir() + "/mocap/bandai/dataset-1/data/dataset-1_";
  std::vector<std::string> files = {bandai + "guide_normal_001.bvh",
                                    bandai + "guide_active_001.bvh",
                                    bandai + "call_normal_001.bvh",
                                    bandai + "respond_normal_001.bvh",
                                    bandai + "bye_normal_001.bvh",
                                    bandai + "punch_normal_001.bvh",
                                    bandai + "walk_normal_001.bvh",
                                    bandai + "bow_normal_001.bvh",
                                    bandai + "dance-short_normal_001.bvh",
                                    bandai + "slash_normal_001.bvh",
                                    test::data_dir() + "/mocap/cmu/131_01.bvh",
                                    test::data_dir() + "/mocap/cmu/131_03.bvh"};
  int total = 0;
  for (const auto& f : files) {
    if (!std::filesystem::exists(f)) {
      std::printf("  (missing %s)\n", f.c_str());
      continue;
    }
    Params p;
    p.set("path", f);
    auto recs = open_bvh(p);
    auto in = test::read_all(recs.at(0));
    std::vector<Envelope> out;
    ASSERT_NO_THROW(out = run(in));
    auto ev = events_of(out);
    EXPECT_EQ(eos_count(out, 1), static_cast<std::int64_t>(ev.size()));
    for (const auto& e : out) EXPECT_NE(e.type(), MsgType::kError) << f;
    // Each event with the wrist's place relative to the pelvis: out in the ground plane, and up.
    auto body = test::samples<BodyBatch>(in);
    std::string times;
    for (const auto& stream_and_event : ev) {
      const Event& e = stream_and_event.second;  // not a structured binding: clang 14 cannot capture one
      auto at = std::find_if(body.begin(), body.end(), [&](const BodySample& b) { return b.t >= e.t_event; });
      Vec3 rel = e.target.center - (at == body.end() ? body.back() : *at).joints[0];
      times += fmt::format(" {}@{:.2f}s({:.2f},{:+.2f})", e.object == "left_wrist_target" ? "L" : "R",
                           ns_to_s(e.t_event), std::hypot(rel.x(), rel.z()), rel.y());
    }
    std::printf("  %-32s %2zu events%s\n", recs[0].info.recording.c_str(), ev.size(), times.c_str());
    total += static_cast<int>(ev.size());
  }
  std::printf("  total %d events\n", total);

  // The whole Bandai set, per content (the part of the name before the style).
  Params p;
  p.set("path", test::data_dir() + "/mocap/bandai/dataset-1/data");
  std::map<std::string, std::pair<int, int>> per_content;  // files, events
  for (auto& rec : open_bvh(p)) {
    auto out = run(test::read_all(rec));
    std::string content = rec.info.recording.substr(10);  // after "dataset-1_"
    content = content.substr(0, content.find('_'));
    auto& [n_files, n_events] = per_content[content];
    ++n_files;
    n_events += static_cast<int>(events_of(out).size());
  }
  std::string line;
  for (const auto& [content, c] : per_content) line += fmt::format(" {} {}/{}", content, c.second, c.first);
  std::printf("  bandai events/files by content:%s\n", line.c_str());
}

}  // namespace reach_detector_test
}  // namespace pr
