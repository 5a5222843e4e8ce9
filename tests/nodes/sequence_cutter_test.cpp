// sequence_cutter: [t_p − 2 s, t_e] on the 20-fps grid, frames s−1..e+1, movement filter, Y-up.
#include "nodes/sequence_cutter.hpp"

#include <gtest/gtest.h>

#include "util/test_util.hpp"

namespace pr {
namespace sequence_cutter_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

constexpr TimeNs kS = 1'000'000'000;

StreamInfo info(bool body = true, char up = 'y') {
  StreamInfo s;
  s.dataset = "t";
  s.recording = "r";
  s.has_body = body;
  s.world_up = up;
  return s;
}

// Body at 30 Hz from 0 to `seconds`; every joint at (x(t), j/10, 0) with x moving 0.1 m/s.
BodyBatch body(double seconds, double speed = 0.1) {
  BodyBatch b;
  for (int i = 0; i <= static_cast<int>(seconds * 30); ++i) {
    BodySample s;
    s.t = static_cast<TimeNs>(i * 1e9 / 30);
    for (int j = 0; j < kBodyJoints; ++j) s.joints[j] = Vec3(speed * ns_to_s(s.t), j / 10.0, 0.3);
    b.samples.push_back(s);
  }
  return b;
}

Prime prime(double tp, double te) {
  Prime p;
  p.event.t_event = s_to_ns(te);
  p.event.key = "k";
  p.event.target = Target::point(Vec3(1, 2, 3));
  p.t_prime = s_to_ns(tp);
  p.kind = "hit";
  return p;
}

std::vector<Envelope> run(const std::vector<Envelope>& in, const Params& p = {}) {
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<SequenceCutter>(p));
  return test::run_nodes(in, std::move(nodes));
}

TEST(SequenceCutter, CutsTheWindowOnThe20FpsGrid) {
  auto out = run({test::env(info()), test::env(body(20)), test::env(prime(6.0, 9.0)), test::env(EndOfStream{})});
  auto seqs = test::payloads<Sequence>(out);
  ASSERT_EQ(seqs.size(), 1u);
  const Sequence& s = *seqs[0];
  EXPECT_EQ(s.first_frame, 80);    // round((6 − 2)·20)
  EXPECT_EQ(s.n_frames, 180 - 80 + 1);
  EXPECT_EQ(s.prime_frame, 40);
  ASSERT_EQ(s.joints.size(), static_cast<std::size_t>(s.n_frames) + 2);  // frames s−1 .. e+1
  // Linear interpolation: frame k is at t = k/20 s.
  for (std::size_t f = 0; f < s.joints.size(); ++f)
    EXPECT_NEAR(s.joints[f][3].x(), 0.1 * (79 + static_cast<double>(f)) / 20.0, 1e-12);
  EXPECT_EQ(s.text, "The person moves across and picks an object.");
}

TEST(SequenceCutter, ClipsToTheBodyAndKeepsOneFrameEachSide) {
  // Prime at 1 s: s would be −20; the body starts at 0, so s = 1 and the prime frame is 19.
  auto out = run({test::env(info()), test::env(body(5)), test::env(prime(1.0, 4.99)), test::env(EndOfStream{})});
  auto seqs = test::payloads<Sequence>(out);
  ASSERT_EQ(seqs.size(), 1u);
  EXPECT_EQ(seqs[0]->first_frame, 1);
  EXPECT_EQ(seqs[0]->prime_frame, 19);
  EXPECT_EQ(seqs[0]->first_frame + seqs[0]->n_frames, 100);  // e = 99: frame 100 (5.0 s) must exist
}

TEST(SequenceCutter, DropsMinimalMovement) {
  auto out = run({test::env(info()), test::env(body(20, 0.01)), test::env(prime(6, 9)), test::env(EndOfStream{})});
  EXPECT_TRUE(test::payloads<Sequence>(out).empty());
  ASSERT_EQ(test::payloads<Discard>(out).size(), 1u);
  EXPECT_EQ(test::payloads<Discard>(out)[0]->reason, "minimal movement");
}

TEST(SequenceCutter, ConvertsZUpToYUpWithAProperRotation) {
  auto out = run({test::env(info(true, 'z')), test::env(body(20)), test::env(prime(6, 9)), test::env(EndOfStream{})});
  auto seqs = test::payloads<Sequence>(out);
  ASSERT_EQ(seqs.size(), 1u);
  // (x, y, z) → (x, z, −y): joint 5 at (x, 0.5, 0.3) → (x, 0.3, −0.5); the point target likewise.
  EXPECT_NEAR(seqs[0]->joints[0][5].y(), 0.3, 1e-12);
  EXPECT_NEAR(seqs[0]->joints[0][5].z(), -0.5, 1e-12);
  EXPECT_TRUE((seqs[0]->event.target.center - Vec3(1, 3, -2)).norm() < 1e-12);
  const Target box = to_y_up(Target::box(Vec3(0, 1, 2), Vec3(1, 2, 3)), 'z');
  EXPECT_TRUE((box.min - Vec3(0, 2, -2)).norm() < 1e-12);
  EXPECT_TRUE((box.max - Vec3(1, 3, -1)).norm() < 1e-12);
}

TEST(SequenceCutter, WithoutABodyEmitsANoMotionSequence) {
  auto out = run({test::env(info(false)), test::env(prime(6, 9)), test::env(EndOfStream{})});
  auto seqs = test::payloads<Sequence>(out);
  ASSERT_EQ(seqs.size(), 1u);
  EXPECT_EQ(seqs[0]->n_frames, 0);
  EXPECT_TRUE(seqs[0]->joints.empty());
  EXPECT_EQ(seqs[0]->prime_frame, 40);
}

TEST(SequenceCutter, CarriesTheNearestGazePerFrameInTheYUpFrame) {
  // Gaze at 30 Hz from 0 to 12 s, direction +x before 7 s and world +y (Z-up: +z) after; none
  // within 0.1 s of frames after 12.2 s.
  GazeRayBatch g;
  for (int i = 0; i <= 12 * 30; ++i) {
    GazeRay r;
    r.t = static_cast<TimeNs>(i * 1e9 / 30);
    r.dir = r.t < 7 * kS ? Vec3(1, 0, 0) : Vec3(0, 0, 1);
    g.samples.push_back(r);
  }
  auto out = run({test::env(info(true, 'z')), test::env(g), test::env(body(20)), test::env(prime(6, 14)),
                  test::env(EndOfStream{})});
  auto seqs = test::payloads<Sequence>(out);
  ASSERT_EQ(seqs.size(), 1u);
  const Sequence& s = *seqs[0];
  ASSERT_EQ(s.gaze.size(), static_cast<std::size_t>(s.n_frames) * 3);
  auto dir = [&](std::int64_t frame) {  // absolute 20-fps frame → direction
    const std::size_t i = static_cast<std::size_t>(frame - s.first_frame) * 3;
    return Vec3(s.gaze[i], s.gaze[i + 1], s.gaze[i + 2]);
  };
  EXPECT_TRUE((dir(100) - Vec3(1, 0, 0)).norm() < 1e-12);   // 5 s
  EXPECT_TRUE((dir(160) - Vec3(0, 1, 0)).norm() < 1e-12);   // 8 s, Z-up +z → Y-up +y
  EXPECT_TRUE(std::isnan(dir(250).x()));                    // 12.5 s: no gaze near
  EXPECT_EQ(test::payloads<GazeRayBatch>(out).size(), 1u);  // forwarded
}

TEST(SequenceCutter, WaitsForBodyFramesPastTheEvent) {
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<SequenceCutter>());
  SequentialPipeline p(std::move(nodes));
  p.push(test::env(info()));
  BodyBatch all = body(20);
  BodyBatch first, second;
  for (const auto& s : all.samples) (s.t <= 8 * kS ? first : second).samples.push_back(s);
  p.push(test::env(first));
  p.push(test::env(prime(6, 9)));
  EXPECT_TRUE(test::payloads<Sequence>(p.output()).empty());
  p.push(test::env(second, 1, 8 * kS));
  EXPECT_EQ(test::payloads<Sequence>(p.output()).size(), 1u);  // before the end of the stream
}

TEST(SequenceCutter, SequenceIdsAreFileSafe) {
  Event e;
  e.key = "a/b c@1";
  e.action = Action::kPut;
  EXPECT_EQ(sequence_id("hd epic", "P01", e), "hd-epic_P01_a-b-c-1_put");
  // A name from input of any length (issue 17: a megabyte-long video id) gives an id that can
  // name a file; two long names that differ only at their end stay different.
  const std::string long_a = std::string(300000, 'x') + "a", long_b = std::string(300000, 'x') + "b";
  const std::string a = sequence_id("hdepic", long_a, e), b = sequence_id("hdepic", long_b, e);
  EXPECT_EQ(a.size(), kMaxSequenceIdBytes);
  EXPECT_NE(a, b);
  EXPECT_EQ(a.rfind("hdepic_xxx", 0), 0u);
  EXPECT_EQ(a, sequence_id("hdepic", long_a, e));  // deterministic
  EXPECT_EQ(sequence_id("hdepic", std::string(100, 'y'), e).size(), 6 + 1 + 100 + 1 + 7 + 1 + 3);  // short ids unchanged
}

}  // namespace sequence_cutter_test
}  // namespace pr
