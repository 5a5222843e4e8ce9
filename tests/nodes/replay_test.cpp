// primereach replay (nodes/live/replay.hpp): the message plan of a recording (order, seq, batching,
// every sample once, the gen2 profile, drop, jitter, loop), stream ids, and a real send over ipc://.
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>
#include <thread>
#include <fmt/format.h>
#include <zmq.hpp>

#include "graphs/registry.hpp"
#include "nodes/algo/interpolate.hpp"
#include "nodes/live/replay.hpp"
#include "util/sanitizer.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace replay_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

using live::PlannedMessage;
using live::ReplayOptions;

live::RecordingOpener opener(const std::string& reader, const std::string& path) {
  return [=] {
    Params p;
    p.set("path", path);
    auto recs = Registry::instance().open(reader, p);
    return std::move(recs.at(0));
  };
}

/// The reader's own envelopes of a recording, merged (what `curate` sees).
std::vector<Envelope> offline(const std::string& reader, const std::string& path) {
  Recording rec = opener(reader, path)();
  return test::read_all(rec);
}

const std::string& small_scenario() {
  static const std::string dir = test::scenario("replay-small", 20, 4, 3);
  return dir;
}

template <class T>
std::vector<const T*> bodies(const std::vector<PlannedMessage>& ms, bool include_dropped = true) {
  std::vector<const T*> out;
  for (const auto& m : ms)
    if (const T* b = std::get_if<T>(&m.msg.body); b && (include_dropped || !m.dropped)) out.push_back(b);
  return out;
}

template <class Batch>
auto planned_samples(const std::vector<PlannedMessage>& ms) {
  std::vector<typename decltype(Batch::samples)::value_type> out;
  for (const auto* b : bodies<Batch>(ms)) out.insert(out.end(), b->samples.begin(), b->samples.end());
  return out;
}

template <class S>
void expect_non_decreasing(const std::vector<S>& v, const char* what) {
  for (std::size_t i = 1; i < v.size(); ++i) ASSERT_LE(v[i - 1].t, v[i].t) << what << " sample " << i;
}

/// Sample rate from the first to the last sample.
template <class S>
double rate_hz(const std::vector<S>& v) {
  if (v.size() < 2) return 0;
  return static_cast<double>(v.size() - 1) / ns_to_s(v.back().t - v.front().t);
}

TEST(Replay, PlanOrderAndEverySampleOnce) {
  const auto& dir = small_scenario();
  const auto ms = live::plan_messages(opener("adt_reader", dir), "rec-1", {});
  ASSERT_GT(ms.size(), 10u);

  // hello first (seq 0), bye last, seq +1 per message, every message of this stream.
  const auto* hello = std::get_if<live::Hello>(&ms.front().msg.body);
  ASSERT_NE(hello, nullptr);
  EXPECT_EQ(hello->device, "replay");
  EXPECT_EQ(hello->dataset, "generated");
  EXPECT_EQ(hello->world_up, 'y');
  EXPECT_TRUE(hello->has_device_T_cpf);
  EXPECT_EQ(hello->has, (std::vector<std::string>{"pose", "gaze", "object_info", "objects", "body"}));
  EXPECT_TRUE(std::holds_alternative<live::Bye>(ms.back().msg.body));
  for (std::size_t i = 0; i < ms.size(); ++i) {
    EXPECT_EQ(ms[i].msg.seq, i);
    EXPECT_EQ(ms[i].msg.stream, "rec-1");
    EXPECT_FALSE(ms[i].dropped);
  }

  // The catalogue, each object once, before any objects row.
  const auto env = offline("adt_reader", dir);
  const auto catalogue = test::payloads<ObjectInfoBatch>(env);
  ASSERT_EQ(catalogue.size(), 1u);
  std::size_t first_objects = ms.size(), last_info = 0, infos = 0;
  for (std::size_t i = 0; i < ms.size(); ++i) {
    if (std::holds_alternative<ObjectInfo>(ms[i].msg.body)) {
      last_info = i;
      ++infos;
    }
    if (std::holds_alternative<ObjectStateBatch>(ms[i].msg.body)) first_objects = std::min(first_objects, i);
  }
  EXPECT_EQ(infos, catalogue[0]->objects.size());
  EXPECT_LT(last_info, first_objects);

  // Every sample exactly once, unchanged, in time order per type.
  const auto pose = planned_samples<PoseBatch>(ms);
  const auto gaze = planned_samples<GazeSampleBatch>(ms);
  const auto objects = planned_samples<ObjectStateBatch>(ms);
  const auto body = planned_samples<BodyBatch>(ms);
  EXPECT_EQ(pose, test::samples<PoseBatch>(env));
  EXPECT_EQ(gaze, test::samples<GazeSampleBatch>(env));
  EXPECT_EQ(objects, test::samples<ObjectStateBatch>(env));
  EXPECT_EQ(body, test::samples<BodyBatch>(env));
  EXPECT_GT(pose.size(), 500u);
  EXPECT_TRUE(planned_samples<HandBatch>(ms).empty());
  expect_non_decreasing(pose, "pose");
  expect_non_decreasing(gaze, "gaze");
  expect_non_decreasing(objects, "objects");
  expect_non_decreasing(body, "body");

  // Batches cover at most 100 ms of device time; messages go in order of their last sample,
  // paced by it; each one encodes and decodes.
  TimeNs prev_last = kNoTime;
  double prev_pace = 0;
  for (const auto& m : ms) {
    if (!m.is_sample()) continue;
    std::visit(
        [&](const auto& b) {
          if constexpr (requires { b.samples; }) {
            ASSERT_FALSE(b.samples.empty());
            EXPECT_LT(b.samples.back().t - b.samples.front().t, 100'000'000);
            EXPECT_EQ(b.samples.back().t, m.t_last);
            EXPECT_EQ(b.samples.size(), m.samples);
          }
        },
        m.msg.body);
    if (prev_last != kNoTime) {
      EXPECT_LE(prev_last, m.t_last);
    }
    EXPECT_GE(m.pace_s, prev_pace);
    prev_last = m.t_last;
    prev_pace = m.pace_s;
  }
  for (const auto& m : ms) {
    const auto d = live::decode(live::encode(m.msg));
    EXPECT_EQ(d.seq, m.msg.seq);
    EXPECT_EQ(d.body.index(), m.msg.body.index());
  }
  // Pace follows device time (20 s recording, no long gaps).
  EXPECT_NEAR(ms.back().pace_s, ns_to_s(pose.back().t - std::min(pose.front().t, objects.front().t)), 0.2);
}

TEST(Replay, BatchPeriodIsAnOption) {
  ReplayOptions o;
  o.batch_ms = 500;
  const auto ms = live::plan_messages(opener("adt_reader", small_scenario()), "s", o);
  std::size_t pose_messages = 0;
  for (const auto* b : bodies<PoseBatch>(ms)) {
    EXPECT_LT(b->samples.back().t - b->samples.front().t, 500'000'000);
    ++pose_messages;
  }
  EXPECT_NEAR(static_cast<double>(pose_messages), 20 / 0.5, 2);
}

TEST(Replay, Gen2ProfileRatesAndDeviceFrameHands) {
  sim::ScenarioOptions so;
  so.duration_s = 20;
  so.objects = 4;
  so.seed = 4;
  so.traj_hz = so.gaze_hz = so.body_hz = 60;  // above the Gen 2 rates, so resampling has work to do
  const std::string dir = test::scenario("replay-60hz", so);
  ReplayOptions o;
  o.profile = "gen2";
  o.batch_ms = 500;  // ignored: the profile's batch period is 100 ms
  const auto ms = live::plan_messages(opener("adt_reader", dir), "g", o);

  const auto* hello = std::get_if<live::Hello>(&ms.front().msg.body);
  ASSERT_NE(hello, nullptr);
  EXPECT_EQ(hello->device, "aria-gen2");
  EXPECT_EQ(hello->has, (std::vector<std::string>{"pose", "gaze", "hands"}));
  EXPECT_TRUE(bodies<ObjectInfo>(ms).empty());
  EXPECT_TRUE(bodies<ObjectStateBatch>(ms).empty());
  EXPECT_TRUE(bodies<BodyBatch>(ms).empty());
  EXPECT_TRUE(bodies<Event>(ms).empty());

  const auto pose = planned_samples<PoseBatch>(ms);
  const auto gaze = planned_samples<GazeSampleBatch>(ms);
  const auto hands = planned_samples<HandBatch>(ms);
  EXPECT_NEAR(rate_hz(pose), 10, 0.2);
  EXPECT_NEAR(rate_hz(gaze), 30, 0.6);
  EXPECT_NEAR(rate_hz(hands), 10, 0.2);
  expect_non_decreasing(pose, "pose");
  expect_non_decreasing(gaze, "gaze");
  expect_non_decreasing(hands, "hands");
  for (const auto* b : bodies<HandBatch>(ms)) EXPECT_LT(b->samples.back().t - b->samples.front().t, 100'000'000);

  // Resampled samples are recorded ones (nearest to each tick), values unchanged.
  const auto env = offline("adt_reader", dir);
  const auto all_pose = test::samples<PoseBatch>(env);
  const auto all_gaze = test::samples<GazeSampleBatch>(env);
  const auto all_body = test::samples<BodyBatch>(env);
  std::map<TimeNs, PoseSample> pose_at;
  for (const auto& p : all_pose) pose_at[p.t] = p;
  std::map<TimeNs, GazeSample> gaze_at;
  for (const auto& g : all_gaze) gaze_at[g.t] = g;
  std::map<TimeNs, BodySample> body_at;
  for (const auto& b : all_body) body_at[b.t] = b;
  for (const auto& p : pose) {
    ASSERT_TRUE(pose_at.count(p.t));
    EXPECT_EQ(p, pose_at[p.t]);
  }
  for (const auto& g : gaze) {
    ASSERT_TRUE(gaze_at.count(g.t));
    EXPECT_EQ(g, gaze_at[g.t]);
  }

  // Hands: the body's wrists in the device frame of the full-rate pose at their time.
  ASSERT_GT(hands.size(), 150u);
  for (const auto& h : hands) {
    EXPECT_TRUE(h.in_device_frame);
    EXPECT_TRUE(h.left_valid && h.right_valid);
    ASSERT_TRUE(body_at.count(h.t)) << h.t;
    const BodySample& b = body_at[h.t];
    auto it = pose_at.lower_bound(h.t);
    ASSERT_NE(it, pose_at.end());
    Pose world_T_device = it->second.world_T_device;
    if (it->first != h.t) {
      ASSERT_NE(it, pose_at.begin());
      auto a = std::prev(it);
      world_T_device = interpolate(a->second.world_T_device, it->second.world_T_device, weight(a->first, it->first, h.t));
    }
    EXPECT_LT((world_T_device.apply(h.left_wrist) - b.joints[20]).norm(), 1e-9);
    EXPECT_LT((world_T_device.apply(h.right_wrist) - b.joints[21]).norm(), 1e-9);
    EXPECT_EQ(h.left_palm, h.left_wrist);
    EXPECT_GT((h.left_wrist - b.joints[20]).norm(), 1e-3);  // really moved out of the world frame
  }
}

TEST(Replay, DropLeavesSeqGapsAndIsSeeded) {
  ReplayOptions o;
  o.drop = 0.3;
  o.seed = 5;
  const auto a = live::plan_messages(opener("adt_reader", small_scenario()), "d", o);
  const auto b = live::plan_messages(opener("adt_reader", small_scenario()), "d", o);
  o.seed = 6;
  const auto c = live::plan_messages(opener("adt_reader", small_scenario()), "d", o);
  ASSERT_EQ(a.size(), b.size());
  std::size_t samples = 0, dropped = 0, differ = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].msg.seq, i);  // the seq of a dropped message is still used
    EXPECT_EQ(a[i].dropped, b[i].dropped);
    if (!a[i].is_sample()) {
      EXPECT_FALSE(a[i].dropped);  // hello, object_info and bye always go
      continue;
    }
    ++samples;
    dropped += a[i].dropped;
    if (i < c.size()) differ += a[i].dropped != c[i].dropped;
  }
  EXPECT_NEAR(static_cast<double>(dropped) / samples, 0.3, 0.05);
  EXPECT_GT(differ, 0u);
  // What the receiver sees: gaps in seq.
  std::vector<std::uint64_t> seen;
  for (const auto& m : a)
    if (!m.dropped) seen.push_back(m.msg.seq);
  std::size_t gaps = 0;
  for (std::size_t i = 1; i < seen.size(); ++i) gaps += seen[i] - seen[i - 1] - 1;
  EXPECT_EQ(gaps, dropped);
}

TEST(Replay, JitterDelaysWithinBound) {
  ReplayOptions o;
  o.jitter_ms = 40;
  const auto ms = live::plan_messages(opener("adt_reader", small_scenario()), "j", o);
  double max_j = 0;
  for (const auto& m : ms) {
    EXPECT_GE(m.jitter_s, 0);
    EXPECT_LE(m.jitter_s, 0.040);
    if (!m.is_sample()) {
      EXPECT_EQ(m.jitter_s, 0);
    }
    max_j = std::max(max_j, m.jitter_s);
  }
  EXPECT_GT(max_j, 0.030);
  // Send order = pace + jitter: later seq can go first, so the receiver sees late samples.
  std::size_t reordered = 0;
  for (std::size_t i = 1; i < ms.size(); ++i)
    reordered += ms[i].pace_s + ms[i].jitter_s < ms[i - 1].pace_s + ms[i - 1].jitter_s;
  EXPECT_GT(reordered, 0u);
}

TEST(Replay, LoopShiftsTimesInOneStream) {
  ReplayOptions o;
  o.loop = 3;
  const auto one = live::plan_messages(opener("adt_reader", small_scenario()), "l", {});
  const auto ms = live::plan_messages(opener("adt_reader", small_scenario()), "l", o);
  EXPECT_EQ(bodies<live::Hello>(ms).size(), 1u);
  EXPECT_EQ(bodies<live::Bye>(ms).size(), 1u);
  EXPECT_EQ(bodies<ObjectInfo>(ms).size(), bodies<ObjectInfo>(one).size());
  for (std::size_t i = 0; i < ms.size(); ++i) EXPECT_EQ(ms[i].msg.seq, i);
  const auto p1 = planned_samples<PoseBatch>(one);
  const auto p3 = planned_samples<PoseBatch>(ms);
  ASSERT_EQ(p3.size(), 3 * p1.size());
  expect_non_decreasing(p3, "pose");
  expect_non_decreasing(planned_samples<ObjectStateBatch>(ms), "objects");
  expect_non_decreasing(planned_samples<BodyBatch>(ms), "body");
  // Each loop starts 1 s after the previous one's last sample (of any type).
  TimeNs first_sensor = p1.front().t, last_any = kNoTime;
  for (const auto* b : bodies<GazeSampleBatch>(one)) first_sensor = std::min(first_sensor, b->samples.front().t);
  for (const auto* b : bodies<BodyBatch>(one)) first_sensor = std::min(first_sensor, b->samples.front().t);
  for (const auto& m : one)
    if (m.is_sample()) last_any = std::max(last_any, m.t_last);
  const TimeNs period = last_any - first_sensor + 1'000'000'000;
  for (std::size_t i = 0; i < p1.size(); ++i) {
    EXPECT_EQ(p3[p1.size() + i].t, p1[i].t + period);
    EXPECT_EQ(p3[2 * p1.size() + i].t, p1[i].t + 2 * period);
    EXPECT_EQ(p3[p1.size() + i].world_T_device, p1[i].world_T_device);
  }
}

TEST(Replay, StreamIds) {
  EXPECT_EQ(live::sanitise_stream_id("P0003_c701bd11"), "P0003_c701bd11");
  EXPECT_EQ(live::sanitise_stream_id("rec one/2:ü"), "rec_one_2___");
  EXPECT_EQ(live::sanitise_stream_id(""), "stream");
  EXPECT_EQ(live::sanitise_stream_id(std::string(300, 'a')).size(), 128u);
  EXPECT_TRUE(live::valid_stream_id(live::sanitise_stream_id("x y z")));
  EXPECT_EQ(live::stream_ids({"a b", "a_b", "c"}), (std::vector<std::string>{"a_b", "a_b-2", "c"}));
  EXPECT_EQ(live::stream_ids({"r1", "r2"}, "head"), (std::vector<std::string>{"head-1", "head-2"}));
  EXPECT_EQ(live::stream_ids({"r1"}, "head"), (std::vector<std::string>{"head"}));
  EXPECT_THROW(live::stream_ids({"r1"}, "bad id"), ConfigError);
  EXPECT_THROW(live::stream_ids({"r1", "r2"}, std::string(127, 'h')), ConfigError);
}

TEST(Replay, OptionsAreChecked) {
  ReplayOptions o;
  o.profile = "gen3";
  EXPECT_THROW(live::check(o), ConfigError);
  o = {};
  o.drop = 1.5;
  EXPECT_THROW(live::check(o), ConfigError);
  o = {};
  o.loop = 0;
  EXPECT_THROW(live::check(o), ConfigError);
  auto open_reader = [](const std::string& r, const Params& p) { return Registry::instance().open(r, p); };
  EXPECT_THROW(live::replay_sources(open_reader, "hdepic", {"x"}), ConfigError);
}

/// A source that yields prepared envelopes (one file of a made-up recording).
class ListSource : public Source {
 public:
  explicit ListSource(std::vector<Envelope> e) : envs_(std::move(e)) {}
  std::string name() const override { return "list"; }
  bool next(Envelope& out) override {
    if (i_ == envs_.size()) return false;
    out = envs_[i_++];
    return true;
  }

 private:
  std::vector<Envelope> envs_;
  std::size_t i_ = 0;
};

Pose pose_at_time(double s) {
  Pose p;
  p.t = Vec3(s, 0.5 * s, 1.6);
  p.q = Quat(Eigen::AngleAxisd(0.4 * s, Vec3::UnitZ()));
  return p;
}

/// Poses at 10 Hz over [1, 2] s, world-frame hands and events, in the shape a reader gives them.
live::RecordingOpener made_up_recording(std::vector<TimeNs> hand_times) {
  return [hand_times] {
    Recording rec;
    rec.info.dataset = "made-up";
    rec.info.recording = "made up";
    rec.info.world_up = 'z';
    rec.info.has_pose = rec.info.has_hands = rec.info.has_events = true;
    PoseBatch poses;
    for (int k = 0; k <= 10; ++k) poses.samples.push_back({s_to_ns(1 + 0.1 * k), pose_at_time(1 + 0.1 * k)});
    HandBatch hands;
    for (TimeNs t : hand_times) {
      HandSample h;
      h.t = t;
      h.left_wrist = h.left_palm = Vec3(1, 2, 1);
      h.right_wrist = Vec3(2, 1, 1);
      h.right_palm = Vec3(2, 1, 1.1);
      h.left_valid = h.right_valid = true;
      hands.samples.push_back(h);
    }
    EventBatch events;
    for (double t : {1.25, 1.75}) {
      Event e;
      e.t_event = s_to_ns(t);
      e.action = t < 1.5 ? Action::kPick : Action::kPut;
      e.object = "cup";
      e.key = fmt::format("cup@{}", t);
      e.target = Target::point(Vec3(1, 1, 1));
      events.events.push_back(e);
    }
    rec.sources.push_back(std::make_unique<ListSource>(std::vector<Envelope>{test::env(poses, 0, poses.samples[0].t)}));
    rec.sources.push_back(std::make_unique<ListSource>(std::vector<Envelope>{test::env(hands, 0, hand_times[0])}));
    rec.sources.push_back(std::make_unique<ListSource>(std::vector<Envelope>{test::env(events, 0, events.events[0].t_event)}));
    return rec;
  };
}

TEST(Replay, WorldHandsAndEvents) {
  const std::vector<TimeNs> hand_times = {s_to_ns(0.5), s_to_ns(0.95), s_to_ns(1.05), s_to_ns(1.5), s_to_ns(2.05),
                                          s_to_ns(3.0)};
  live::ReplayPlan plan(made_up_recording(hand_times), "made_up", {});
  std::vector<PlannedMessage> ms;
  PlannedMessage m;
  while (plan.next(m)) ms.push_back(m);
  EXPECT_EQ(live::sanitise_stream_id("made up"), "made_up");

  const auto* hello = std::get_if<live::Hello>(&ms.front().msg.body);
  ASSERT_NE(hello, nullptr);
  EXPECT_EQ(hello->has, (std::vector<std::string>{"pose", "hands", "event"}));

  // 0.5 s (before the trajectory by more than its period) and 3 s (after it) have no pose;
  // 0.95 s takes the first pose (within one period), 2.05 s the last, the others are interpolated.
  const auto hands = planned_samples<HandBatch>(ms);
  ASSERT_EQ(hands.size(), 4u);
  EXPECT_EQ(plan.counts().hands_without_pose, 2);
  const std::vector<double> expect_t = {0.95, 1.05, 1.5, 2.05};
  const std::vector<double> pose_t = {1.0, 1.05, 1.5, 2.0};
  for (std::size_t i = 0; i < hands.size(); ++i) {
    EXPECT_EQ(hands[i].t, s_to_ns(expect_t[i]));
    EXPECT_TRUE(hands[i].in_device_frame);
    const Pose p = pose_at_time(pose_t[i]);
    EXPECT_LT((p.apply(hands[i].left_wrist) - Vec3(1, 2, 1)).norm(), 1e-9) << i;
    EXPECT_LT((p.apply(hands[i].right_palm) - Vec3(2, 1, 1.1)).norm(), 1e-9) << i;
  }

  // One event per message, at its time, in order with the samples.
  const auto events = bodies<Event>(ms);
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[0]->action, Action::kPick);
  EXPECT_EQ(events[1]->key, "cup@1.75");
  TimeNs prev = kNoTime;
  for (const auto& x : ms) {
    if (!x.is_sample()) continue;
    if (std::holds_alternative<Event>(x.msg.body)) {
      EXPECT_EQ(x.t_last, std::get<Event>(x.msg.body).t_event);
    }
    if (prev != kNoTime) {
      EXPECT_LE(prev, x.t_last);
    }
    prev = x.t_last;
  }
  const auto d = live::decode(live::encode(ms[1].msg));
  EXPECT_EQ(d.seq, 1u);
}

/// Receives until bye (or timeout); every message must decode.
std::vector<live::Message> receive_all(zmq::socket_t& pull, double timeout_s) {
  std::vector<live::Message> got;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (std::chrono::steady_clock::now() < deadline) {
    zmq::message_t z;
    if (!pull.recv(z, zmq::recv_flags::none)) continue;  // rcvtimeo
    got.push_back(live::decode(std::string_view(static_cast<const char*>(z.data()), z.size())));
    if (std::holds_alternative<live::Bye>(got.back().body)) break;
  }
  return got;
}

TEST(Replay, SendsOverIpcInOrderAndByeLast) {
  const std::string ep = "ipc://" + test::temp_dir("replay-ipc") + "/live.sock";
  ReplayOptions o;
  o.speed = 10;  // 20 s of recording in about 2 s
  o.progress_s = 0;
  live::ReplayStream stream(opener("adt_reader", small_scenario()), "ipc-1", ep, o);
  std::atomic<bool> stop{false};
  live::ReplayCounts counts;
  const auto t0 = std::chrono::steady_clock::now();
  std::thread client([&] { counts = stream.run(stop); });

  // The client starts first: what it sends before the receiver is up is queued, not lost.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  zmq::context_t ctx(1);
  zmq::socket_t pull(ctx, zmq::socket_type::pull);
  pull.set(zmq::sockopt::rcvtimeo, 200);
  pull.bind(ep);
  const auto got = receive_all(pull, 30);
  client.join();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  ASSERT_FALSE(got.empty());
  EXPECT_TRUE(std::holds_alternative<live::Hello>(got.front().body));
  EXPECT_TRUE(std::holds_alternative<live::Bye>(got.back().body));
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].seq, i);
    EXPECT_EQ(got[i].stream, "ipc-1");
  }
  EXPECT_EQ(static_cast<std::int64_t>(got.size()), counts.messages_sent);
  EXPECT_EQ(counts.messages_sent, counts.messages_planned);
  EXPECT_EQ(counts.could_not_send, 0);
  EXPECT_EQ(counts.dropped, 0);
  EXPECT_FALSE(counts.stopped);
  EXPECT_TRUE(counts.error.empty());
  EXPECT_GT(wall, 1.5);  // paced: ~20 s of device time at speed 10
  EXPECT_LT(wall, 10);

  // Same samples as offline.
  std::size_t poses = 0;
  for (const auto& m : got)
    if (const auto* b = std::get_if<PoseBatch>(&m.body)) poses += b->samples.size();
  EXPECT_EQ(poses, test::samples<PoseBatch>(offline("adt_reader", small_scenario())).size());
  EXPECT_EQ(counts.samples_sent.at("pose"), static_cast<std::int64_t>(poses));
  const auto j = live::to_json(counts);
  EXPECT_EQ(j.at("messages_sent").get<std::int64_t>(), counts.messages_sent);
}

TEST(Replay, StopSendsByeEarly) {
  const std::string ep = "ipc://" + test::temp_dir("replay-stop") + "/live.sock";
  zmq::context_t ctx(1);
  zmq::socket_t pull(ctx, zmq::socket_type::pull);
  pull.set(zmq::sockopt::rcvtimeo, 200);
  pull.bind(ep);
  ReplayOptions o;
  o.progress_s = 0;
  live::ReplayStream stream(opener("adt_reader", small_scenario()), "stop-1", ep, o);  // real time: 20 s
  std::atomic<bool> stop{false};
  live::ReplayCounts counts;
  std::thread client([&] { counts = stream.run(stop); });
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  stop = true;
  const auto got = receive_all(pull, 10);
  client.join();
  EXPECT_TRUE(counts.stopped);
  ASSERT_GE(got.size(), 2u);
  EXPECT_TRUE(std::holds_alternative<live::Hello>(got.front().body));
  EXPECT_TRUE(std::holds_alternative<live::Bye>(got.back().body));
  EXPECT_LT(counts.messages_sent, 200);  // far from the whole recording
  EXPECT_EQ(static_cast<std::int64_t>(got.size()), counts.messages_sent);
}

TEST(Replay, DroppedAndJitteredOverIpc) {
  const std::string ep = "ipc://" + test::temp_dir("replay-drop") + "/live.sock";
  zmq::context_t ctx(1);
  zmq::socket_t pull(ctx, zmq::socket_type::pull);
  pull.set(zmq::sockopt::rcvtimeo, 200);
  pull.bind(ep);
  ReplayOptions o;
  // As fast as possible; under a sanitizer this test's receiver is slower than the sender, whose
  // full queue then refuses messages (counted as could-not-send, as designed), so it is paced.
  o.speed = test::under_sanitizer() ? 4 : 0;
  o.drop = 0.2;
  o.jitter_ms = 30;
  o.progress_s = 0;
  live::ReplayStream stream(opener("adt_reader", small_scenario()), "dj", ep, o);
  std::atomic<bool> stop{false};
  live::ReplayCounts counts;
  std::thread client([&] { counts = stream.run(stop); });
  const auto got = receive_all(pull, 30);
  client.join();
  ASSERT_FALSE(got.empty());
  EXPECT_TRUE(std::holds_alternative<live::Bye>(got.back().body));
  EXPECT_GT(counts.dropped, 0);
  EXPECT_EQ(static_cast<std::int64_t>(got.size()) + counts.dropped, counts.messages_planned);
  std::set<std::uint64_t> seqs;
  std::size_t late = 0;
  for (std::size_t i = 0; i < got.size(); ++i) {
    seqs.insert(got[i].seq);
    if (i > 0 && got[i].seq < got[i - 1].seq) ++late;
  }
  EXPECT_EQ(seqs.size(), got.size());  // each seq once
  EXPECT_GT(late, 0u);                 // jitter reorders
}

TEST(Replay, Hot3dWorldHandsGoToTheDeviceFrame) {
  if (!test::has_data()) GTEST_SKIP() << "no data path";
  const std::string dir = test::data_dir() + "/hot3d/P0003_c701bd11";
  const auto ms = live::plan_messages(opener("hot3d_reader", dir), "h", {});
  const auto env = offline("hot3d_reader", dir);
  const auto world = test::samples<HandBatch>(env);
  const auto poses = test::samples<PoseBatch>(env);
  const auto hands = planned_samples<HandBatch>(ms);
  ASSERT_FALSE(world.empty());
  ASSERT_FALSE(hands.empty());
  std::map<TimeNs, HandSample> world_at;
  for (const auto& h : world) world_at[h.t] = h;
  std::size_t checked = 0;
  for (const auto& h : hands) {
    EXPECT_TRUE(h.in_device_frame);
    ASSERT_TRUE(world_at.count(h.t));
    const HandSample& w = world_at[h.t];
    EXPECT_EQ(h.left_valid, w.left_valid);
    // The pose at h.t from the 1 kHz trajectory, as the receiver's gaze projector finds it.
    auto it = std::lower_bound(poses.begin(), poses.end(), h.t, [](const PoseSample& p, TimeNs t) { return p.t < t; });
    if (it == poses.end() || it == poses.begin()) continue;
    const Pose p = it->t == h.t ? it->world_T_device
                                : interpolate((it - 1)->world_T_device, it->world_T_device, weight((it - 1)->t, it->t, h.t));
    if (w.right_valid) {
      EXPECT_LT((p.apply(h.right_wrist) - w.right_wrist).norm(), 1e-9);
    }
    if (w.left_valid) {
      EXPECT_LT((p.apply(h.left_wrist) - w.left_wrist).norm(), 1e-9);
    }
    ++checked;
  }
  EXPECT_GT(checked, 0u);
  // Every hand sample is sent or counted as having no pose to map it with.
  live::ReplayPlan plan(opener("hot3d_reader", dir), "h", {});
  PlannedMessage m;
  while (plan.next(m)) {
  }
  EXPECT_EQ(static_cast<std::int64_t>(hands.size()) + plan.counts().hands_without_pose,
            static_cast<std::int64_t>(world.size()));
}

TEST(Replay, MpsSampleSendsEveryReaderSample) {
  if (!test::has_data()) GTEST_SKIP() << "no data path";
  const std::string dir = test::data_dir() + "/aria/mps_sample";
  const auto ms = live::plan_messages(opener("mps_reader", dir), "mps_sample", {});
  const auto env = offline("mps_reader", dir);
  EXPECT_EQ(planned_samples<PoseBatch>(ms), test::samples<PoseBatch>(env));
  EXPECT_EQ(planned_samples<HandBatch>(ms), test::samples<HandBatch>(env));
  const auto g = planned_samples<GazeSampleBatch>(ms);
  const auto g0 = test::samples<GazeSampleBatch>(env);
  ASSERT_EQ(g.size(), g0.size());
  for (std::size_t i = 0; i < g.size(); ++i) {
    EXPECT_EQ(g[i].t, g0[i].t);
    EXPECT_EQ(g[i].dir, g0[i].dir);
    EXPECT_TRUE(std::isnan(g[i].depth_m) && std::isnan(g0[i].depth_m));
  }
  const auto* hello = std::get_if<live::Hello>(&ms.front().msg.body);
  ASSERT_NE(hello, nullptr);
  EXPECT_EQ(hello->has, (std::vector<std::string>{"pose", "gaze", "hands"}));
  EXPECT_EQ(hello->world_up, 'z');
}

}  // namespace replay_test
}  // namespace pr

namespace pr {
namespace replay_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

/// A python3 with pyzmq and msgpack (Debian python3-zmq python3-msgpack), or "".
std::string python_with_zmq() {
  for (const char* py : {"/usr/bin/python3", "python3"})
    if (std::system(fmt::format("{} -c 'import zmq, msgpack' >/dev/null 2>&1", py).c_str()) == 0) return py;
  return {};
}

TEST(Replay, PythonMpsClientSendsTheSameBytes) {
  if (!test::has_data()) GTEST_SKIP() << "no data path";
  const std::string py = python_with_zmq();
  if (py.empty()) GTEST_SKIP() << "no python3 with zmq and msgpack";
  const std::string client = std::string(PR_TESTDATA_DIR) + "/../../examples/live_client_mps.py";
  const std::string dir = test::data_dir() + "/aria/mps_sample";
  for (const std::string gaze : {"", "eye_gaze_vergence/generalized_gaze.csv"}) {
    const std::string tmp = test::temp_dir("replay-py");
    const std::string ep = "ipc://" + tmp + "/live.sock";
    zmq::context_t ctx(1);
    zmq::socket_t pull(ctx, zmq::socket_type::pull);
    pull.set(zmq::sockopt::rcvtimeo, 200);
    pull.bind(ep);
    int rc = -1;
    std::thread run([&] {
      rc = std::system(fmt::format("{} {} {} --to {} --speed 0 {} 2>{}/client.log", py, client, dir, ep,
                                   gaze.empty() ? "" : "--gaze " + gaze, tmp)
                           .c_str());
    });
    std::vector<std::string> got;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (std::chrono::steady_clock::now() < deadline) {
      zmq::message_t z;
      if (!pull.recv(z, zmq::recv_flags::none)) continue;
      got.emplace_back(static_cast<const char*>(z.data()), z.size());
      if (std::holds_alternative<live::Bye>(live::decode(got.back()).body)) break;
    }
    run.join();
    EXPECT_EQ(rc, 0) << test::read_text(tmp + "/client.log");

    live::RecordingOpener open = [&] {
      Params p;
      p.set("path", dir);
      if (!gaze.empty()) p.set("gaze", gaze);
      return std::move(Registry::instance().open("mps_reader", p).at(0));
    };
    const auto ms = live::plan_messages(open, "mps_sample", {});
    ASSERT_EQ(got.size(), ms.size()) << gaze;
    std::size_t differ = 0;
    for (std::size_t i = 0; i < ms.size(); ++i) differ += got[i] != live::encode(ms[i].msg);
    EXPECT_EQ(differ, 0u) << gaze;  // same samples, values, batches and seq, byte for byte
  }
}

}  // namespace replay_test
}  // namespace pr
