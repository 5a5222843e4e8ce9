// in_hand_detector: pick = last stationary frame before the object moves near an in-hand segment
// start; put = first stationary frame after it stops near the segment end.
#include "nodes/in_hand_detector.hpp"

#include <gtest/gtest.h>

#include "util/test_util.hpp"

namespace pr {
namespace {

constexpr double kHz = 30;
TimeNs frame_t(int k) { return static_cast<TimeNs>(k * 1e9 / kHz); }

StreamInfo info() {
  StreamInfo s;
  s.dataset = "t";
  s.recording = "r";
  s.has_body = true;
  return s;
}

ObjectInfoBatch catalogue() {
  ObjectInfo o{7, "mug", "", true, true, Vec3(-0.04, 0, -0.04), Vec3(0.04, 0.1, 0.04)};
  ObjectInfo table{8, "table", "", false, true, Vec3(-1, 0, -1), Vec3(1, 0.8, 1)};
  return {{o, table}};
}

// Object at rest at A until frame `lift` (last stationary frame), carried to B, at rest from
// frame `land`. The right wrist arrives 10 frames before the lift and leaves 10 after landing.
struct Script {
  int frames = 300, lift = 100, land = 200;
  bool with_hand = true;
  int pause_at = -1;  // frame where the carried object pauses for 15 frames (still in hand)
};

std::vector<Envelope> make(const Script& s) {
  const Vec3 a(0, 0.8, 1), b(1.5, 0.8, 1);
  ObjectStateBatch obj;
  BodyBatch body;
  for (int k = 0; k < s.frames; ++k) {
    Vec3 p = a;
    if (k > s.lift && k < s.land) {
      double u = static_cast<double>(k - s.lift) / (s.land - s.lift);
      if (s.pause_at >= 0 && k >= s.pause_at && k < s.pause_at + 15) u = static_cast<double>(s.pause_at - s.lift) / (s.land - s.lift);
      p = a + (b - a) * u + Vec3(0, 0.2 * std::sin(M_PI * u), 0);
    } else if (k >= s.land) {
      p = b;
    }
    obj.samples.push_back({frame_t(k), 7, {p, Quat::Identity()}});
    BodySample bs;
    bs.t = frame_t(k) + 1000;
    for (auto& j : bs.joints) j = Vec3(0.7, 1.0, 0);
    const bool holding = k >= s.lift - 10 && k <= s.land + 10;
    bs.joints[21] = s.with_hand && holding ? p + Vec3(0, 0.08, 0) : Vec3(0.7, 0.9, 0);
    body.samples.push_back(bs);
  }
  return {test::env(info()), test::env(catalogue()), test::env(obj), test::env(body), test::env(EndOfStream{})};
}

std::vector<Event> events_of(const std::vector<Envelope>& in) {
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<InHandDetector>());
  std::vector<Event> out;
  const auto emitted = test::run_nodes(in, std::move(nodes));
  for (const auto* b : test::payloads<EventBatch>(emitted))
    out.insert(out.end(), b->events.begin(), b->events.end());
  return out;
}

TEST(InHandDetector, FindsPickAndPutAtTheRestBoundaries) {
  auto ev = events_of(make({}));
  ASSERT_EQ(ev.size(), 2u);
  EXPECT_EQ(ev[0].action, Action::kPick);
  EXPECT_EQ(ev[0].t_event, frame_t(100));
  EXPECT_EQ(ev[1].action, Action::kPut);
  EXPECT_EQ(ev[1].t_event, frame_t(200));
  // Targets: the object's world box where it rests before the pick and after the put.
  EXPECT_TRUE(ev[0].target.has_box);
  EXPECT_TRUE((ev[0].target.center - Vec3(0, 0.85, 1)).norm() < 1e-9);
  EXPECT_TRUE((ev[1].target.center - Vec3(1.5, 0.85, 1)).norm() < 1e-9);
  EXPECT_EQ(ev[0].object, "mug");
  EXPECT_EQ(ev[0].source, "in_hand");
}

TEST(InHandDetector, NoHandNoEvent) {
  Script s;
  s.with_hand = false;
  EXPECT_TRUE(events_of(make(s)).empty());
}

TEST(InHandDetector, APauseWhileHeldIsNotAPutAndPick) {
  Script s;
  s.pause_at = 150;
  auto ev = events_of(make(s));
  ASSERT_EQ(ev.size(), 2u);
  EXPECT_EQ(ev[0].t_event, frame_t(100));
  EXPECT_EQ(ev[1].t_event, frame_t(200));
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

}  // namespace
}  // namespace pr
