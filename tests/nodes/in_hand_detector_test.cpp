// in_hand_detector: pick = last stationary frame before the object moves near an in-hand segment
// start; put = first stationary frame after it stops near the segment end; one of each per carry,
// whatever the hand and the tracker do in between (a stop in the air, a regrasp, pose jitter).
#include "nodes/in_hand_detector.hpp"

#include <gtest/gtest.h>

#include <random>

#include "util/test_util.hpp"

namespace pr {
namespace in_hand_detector_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

constexpr double kHz = 30;
TimeNs frame_t(int k) { return static_cast<TimeNs>(k * 1e9 / kHz); }

StreamInfo info(bool hands = false) {
  StreamInfo s;
  s.dataset = "t";
  s.recording = "r";
  s.has_body = !hands;
  s.has_hands = hands;
  return s;
}

ObjectInfoBatch catalogue() {
  ObjectInfo o{7, "mug", "", true, true, Vec3(-0.04, 0, -0.04), Vec3(0.04, 0.1, 0.04)};
  ObjectInfo table{8, "table", "", false, true, Vec3(-1, 0, -1), Vec3(1, 0.8, 1)};
  return {{o, table}};
}

const Vec3 kA(0, 0.8, 1), kB(1.5, 0.8, 1);

// Object at rest at A until frame `lift` (last stationary frame), carried to B, at rest from
// frame `land`. The right wrist arrives 10 frames before the lift and leaves 10 after landing.
struct Script {
  int frames = 300, lift = 100, land = 200;
  bool with_hand = true;
  int pause_at = -1;     // frame where the carried object pauses for 15 frames (still in hand)
  int hover_hold = -1;   // ≥ 0: the object comes to a full stop 6 cm above B, stays there this
                         // many frames, and is set down in 9 frames (0.3 s), arriving at `land`
  bool regrasp = false;  // the wrist leaves for 0.5 s and returns, before the lift and after landing
  double jitter_m = 0, jitter_deg = 0;  // tracker noise on every written pose
  bool worst_jitter = false;            // the noise flips between its extremes every frame
  bool double_rows = false;             // every pose also written 90 µs later (HOT3D)
  bool touches = false;                 // instead: the hand rests beside A 2 s of every 6
  bool hand_tracking = false;           // world HandBatch (wrist and palm, as HOT3D), not a body
};

Vec3 carried(const Script& s, int k) {
  if (k <= s.lift) return kA;
  if (k >= s.land) return kB;
  if (s.hover_hold >= 0) {
    // Smoothly to a stop above B (zero speed there), hold, then an accelerating set-down.
    const Vec3 above = kB + Vec3(0, 0.06, 0);
    const int stop = s.land - 9 - s.hover_hold, down = s.land - 9;
    if (k >= down) {
      const double u = static_cast<double>(k - down) / 9;
      return above + (kB - above) * (u * u * u);
    }
    if (k >= stop) return above;
    const double u = static_cast<double>(k - s.lift) / (stop - s.lift);
    return kA + (above - kA) * (u * u * (3 - 2 * u)) + Vec3(0, 0.2 * std::sin(M_PI * u), 0);
  }
  double u = static_cast<double>(k - s.lift) / (s.land - s.lift);
  if (s.pause_at >= 0 && k >= s.pause_at && k < s.pause_at + 15) u = static_cast<double>(s.pause_at - s.lift) / (s.land - s.lift);
  return kA + (kB - kA) * u + Vec3(0, 0.2 * std::sin(M_PI * u), 0);
}

std::vector<Envelope> make(const Script& s) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  ObjectStateBatch obj;
  BodyBatch body;
  HandBatch hands;
  const int hand_from = s.regrasp ? s.lift - 40 : s.lift - 10, hand_to = s.regrasp ? s.land + 40 : s.land + 10;
  for (int k = 0; k < s.frames; ++k) {
    const Vec3 p = carried(s, k);
    Pose written{p, Quat::Identity()};
    if (s.jitter_m > 0 || s.jitter_deg > 0) {
      Vec3 d, axis;
      double angle;
      if (s.worst_jitter) {
        d = Vec3(k % 2 ? s.jitter_m : -s.jitter_m, 0, 0);
        axis = Vec3::UnitY();
        angle = (k % 2 ? 1 : -1) * s.jitter_deg * M_PI / 180;
      } else {
        do d = Vec3(u(rng), u(rng), u(rng));
        while (d.norm() > 1);
        d *= s.jitter_m;
        axis = Vec3(u(rng), u(rng), u(rng)).normalized();
        angle = 0.5 * (u(rng) + 1) * s.jitter_deg * M_PI / 180;
      }
      written = {p + d, Quat(Eigen::AngleAxisd(angle, axis))};
    }
    obj.samples.push_back({frame_t(k), 7, written});
    if (s.double_rows) {
      Pose second = written;
      second.t += Vec3(1e-5, 0, 0);
      second.q = (second.q * Quat(Eigen::AngleAxisd(2e-4, Vec3::UnitZ()))).normalized();
      obj.samples.push_back({frame_t(k) + 90'000, 7, second});
    }
    BodySample bs;
    bs.t = frame_t(k) + 1000;
    for (auto& j : bs.joints) j = Vec3(0.7, 1.0, 0);
    bool near = s.with_hand && k >= hand_from && k <= hand_to;
    // A regrasp: the hand leaves the resting object for 15 frames (0.5 s) and takes it again.
    if (s.regrasp && ((k >= s.lift - 30 && k < s.lift - 15) || (k > s.land + 15 && k <= s.land + 30))) near = false;
    if (s.touches) near = (k / 60) % 3 == 1;
    bs.joints[21] = near ? p + Vec3(0, 0.08, 0) : Vec3(0.7, 0.9, 0);
    body.samples.push_back(bs);
    HandSample h;
    h.t = bs.t;
    h.right_valid = true;
    h.right_wrist = bs.joints[21];
    h.right_palm = bs.joints[21] + Vec3(0, -0.04, 0.03);
    hands.samples.push_back(h);
  }
  if (s.hand_tracking)
    return {test::env(info(true)), test::env(catalogue()), test::env(obj), test::env(hands), test::env(EndOfStream{})};
  return {test::env(info()), test::env(catalogue()), test::env(obj), test::env(body), test::env(EndOfStream{})};
}

struct Result {
  std::vector<Event> events;
  std::map<std::string, std::int64_t> counters;
};

Result detect(const std::vector<Envelope>& in) {
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<InHandDetector>());
  Result r;
  const auto emitted = test::run_nodes(in, std::move(nodes));
  for (const auto* b : test::payloads<EventBatch>(emitted)) r.events.insert(r.events.end(), b->events.begin(), b->events.end());
  for (const auto* e : test::payloads<EndOfStream>(emitted))
    for (const auto& [k, v] : e->counters) r.counters[k] += v;
  return r;
}
std::vector<Event> events_of(const std::vector<Envelope>& in) { return detect(in).events; }

// Exactly one pick at frame `lift` and one put at frame `land`, within `tolerance` frames.
void expect_one_carry(const std::vector<Event>& ev, const Script& s, int tolerance = 0) {
  ASSERT_EQ(ev.size(), 2u);
  EXPECT_EQ(ev[0].action, Action::kPick);
  EXPECT_EQ(ev[1].action, Action::kPut);
  const TimeNs frame = frame_t(1) + 1;
  EXPECT_LE(std::llabs(ev[0].t_event - frame_t(s.lift)), tolerance * frame) << ns_to_s(ev[0].t_event) * kHz;
  EXPECT_LE(std::llabs(ev[1].t_event - frame_t(s.land)), tolerance * frame) << ns_to_s(ev[1].t_event) * kHz;
}

TEST(InHandDetector, FindsPickAndPutAtTheRestBoundaries) {
  auto ev = events_of(make({}));
  expect_one_carry(ev, {});
  // Targets: the object's world box where it rests before the pick and after the put.
  EXPECT_TRUE(ev[0].target.has_box);
  EXPECT_TRUE((ev[0].target.center - Vec3(0, 0.85, 1)).norm() < 1e-9);
  EXPECT_TRUE((ev[1].target.center - Vec3(1.5, 0.85, 1)).norm() < 1e-9);
  EXPECT_EQ(ev[0].object, "mug");
  EXPECT_EQ(ev[0].source, "in_hand");
}

TEST(InHandDetector, APutsWindowStartsAtItsLift) {
  // curation.md §4: a put-down's window is [max(t_e − 10 s, lift), t_e]; the lift is the pick.
  auto ev = events_of(make({}));
  ASSERT_EQ(ev.size(), 2u);
  EXPECT_EQ(ev[0].window_start, kNoTime);
  EXPECT_EQ(ev[1].window_start, ev[0].t_event);
}

TEST(InHandDetector, NoHandNoEvent) {
  Script s;
  s.with_hand = false;
  EXPECT_TRUE(events_of(make(s)).empty());
}

TEST(InHandDetector, APauseWhileHeldIsNotAPutAndPick) {
  Script s;
  s.pause_at = 150;
  expect_one_carry(events_of(make(s)), s);
}

TEST(InHandDetector, AStopInTheAirBeforeTheSetDownIsNotAPut) {
  // The hand decelerates to a full stop 6 cm above the place, then lowers the object onto it in
  // 0.3 s: one put, where the object comes to rest, and its window still starts at the lift.
  for (int hold : {0, 2, 5}) {
    SCOPED_TRACE(hold);
    Script s;
    s.hover_hold = hold;
    const Result r = detect(make(s));
    expect_one_carry(r.events, s);
    if (r.events.size() == 2) {
      EXPECT_EQ(r.events[1].window_start, r.events[0].t_event);
    }
    // Held still for a moment, the object is seen to stop in the air — and it is not a put.
    if (hold >= 2) {
      EXPECT_EQ(r.counters.at("in_hand_detector.stops_not_puts"), 1);
    }
  }
}

TEST(InHandDetector, ARegraspAddsNoEvent) {
  // The hand lets go of the resting object and takes it again 0.5 s later, before the lift and
  // after the set-down: four in-hand segments, one carry.
  Script s;
  s.regrasp = true;
  expect_one_carry(events_of(make(s)), s);
}

TEST(InHandDetector, HandTrackingGetsTheSameCarries) {
  // HOT3D's input: world wrists and palms from hand tracking instead of a body.
  for (int situation = 0; situation < 3; ++situation) {
    SCOPED_TRACE(situation);
    Script s;
    s.hand_tracking = true;
    s.hover_hold = situation == 0 ? 3 : -1;
    s.regrasp = situation == 1;
    s.jitter_m = situation == 2 ? 0.002 : 0;
    s.jitter_deg = situation == 2 ? 0.2 : 0;
    s.double_rows = true;
    expect_one_carry(events_of(make(s)), s, situation == 2 ? 1 : 0);
  }
}

TEST(InHandDetector, RestingJitterMakesNoEvent) {
  // Up to 2 mm and 0.2° of tracker noise per frame while the object rests for 60 s, with the hand
  // beside it (touching without moving it) or away: nothing is picked or put.
  for (bool worst : {false, true}) {
    for (bool hand : {false, true}) {
      SCOPED_TRACE(::testing::Message() << "worst " << worst << " hand " << hand);
      Script s;
      s.frames = 1800;
      s.lift = 5000;  // never: the object stays at A
      s.land = 6000;
      s.jitter_m = 0.002;
      s.jitter_deg = 0.2;
      s.worst_jitter = worst;
      s.with_hand = hand;
      s.touches = hand;
      const Result r = detect(make(s));
      EXPECT_TRUE(r.events.empty()) << r.events.size() << " events";
      EXPECT_EQ(r.counters.at("in_hand_detector.starts_not_picks"), 0);
      EXPECT_EQ(r.counters.at("in_hand_detector.stops_not_puts"), 0);
    }
  }
}

TEST(InHandDetector, JitterKeepsACarryOnePickAndOnePutWithinAFrame) {
  for (bool worst : {false, true}) {
    SCOPED_TRACE(worst);
    Script s;
    s.jitter_m = 0.002;
    s.jitter_deg = 0.2;
    s.worst_jitter = worst;
    s.regrasp = true;
    expect_one_carry(events_of(make(s)), s, 1);
    s.regrasp = false;
    s.hover_hold = 3;
    expect_one_carry(events_of(make(s)), s, 1);
  }
}

TEST(InHandDetector, TwoTimestampsOfOneFrameAreOneFrame) {
  // HOT3D writes each object frame at two camera timestamps ~90 µs apart; the pair is one frame.
  Script s;
  s.double_rows = true;
  const Result r = detect(make(s));
  expect_one_carry(r.events, s);
  EXPECT_EQ(r.counters.at("in_hand_detector.same_frame_rows"), s.frames);
}

TEST(InHandDetector, StaticObjectsAreIgnored) {
  auto in = make({});
  ObjectStateBatch table;
  for (int k = 0; k < 300; ++k) table.samples.push_back({frame_t(k), 8, {Vec3(k * 0.01, 0, 0), Quat::Identity()}});
  in.insert(in.begin() + 3, test::env(table));
  EXPECT_EQ(events_of(in).size(), 2u);
}

TEST(InHandDetector, HandsArrivingLateStillDecide) {
  // Object batches first, body afterwards (streams of one recording are not interleaved finely).
  auto in = make({});
  std::swap(in[2], in[3]);
  EXPECT_EQ(events_of(in).size(), 2u);
}

}  // namespace in_hand_detector_test
}  // namespace pr
