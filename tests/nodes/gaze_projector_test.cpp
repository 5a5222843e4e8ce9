// gaze_projector: paper Eq. 1 with pose interpolation at gaze times; samples outside the
// trajectory are counted and dropped, never extrapolated.
#include "nodes/gaze_projector.hpp"

#include <gtest/gtest.h>

#include "nodes/algo/aria.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace gaze_projector_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

constexpr TimeNs kMs = 1'000'000;

StreamInfo info_with(const Pose& device_T_gaze) {
  StreamInfo s;
  s.dataset = "t";
  s.recording = "r";
  s.device_T_gaze = device_T_gaze;
  s.has_pose = s.has_gaze = true;
  return s;
}

Pose yaw_pose(double yaw, const Vec3& t) { return {t, Quat(Eigen::AngleAxisd(yaw, Vec3::UnitY()))}; }

std::vector<Envelope> run(const std::vector<Envelope>& in, const Params& p = {}) {
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<GazeProjector>(p));
  return test::run_nodes(in, std::move(nodes));
}

EndOfStream eos_of(const std::vector<Envelope>& out) {
  auto e = test::payloads<EndOfStream>(out);
  EXPECT_EQ(e.size(), 1u);
  return e.empty() ? EndOfStream{} : *e.front();
}

TEST(GazeProjector, InterpolatesPoseAtGazeTime) {
  // Device moves 1 m along x and turns 90° about y between t = 0 and t = 100 ms.
  PoseBatch poses{{{0, yaw_pose(0, Vec3(0, 1, 0))}, {100 * kMs, yaw_pose(M_PI / 2, Vec3(1, 1, 0))}}};
  GazeSampleBatch gaze{{{50 * kMs, Vec3::UnitZ(), 2.0}}};
  auto out = run({test::env(info_with(Pose{})), test::env(poses, 1, 0), test::env(gaze, 1, 50 * kMs),
                  test::env(EndOfStream{"r", false, {}})});
  auto rays = test::samples<GazeRayBatch>(out);
  ASSERT_EQ(rays.size(), 1u);
  EXPECT_NEAR(rays[0].origin.x(), 0.5, 1e-12);  // translation linear
  EXPECT_NEAR(rays[0].origin.y(), 1.0, 1e-12);
  // Rotation slerp: 45° about y takes +z to (sin 45°, 0, cos 45°).
  EXPECT_NEAR(rays[0].dir.x(), std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(rays[0].dir.z(), std::sqrt(0.5), 1e-12);
  EXPECT_DOUBLE_EQ(rays[0].depth_m, 2.0);
  EXPECT_EQ(eos_of(out).counters.at("gaze_projector.rays"), 1);
}

TEST(GazeProjector, AppliesDeviceToGazeTransform) {
  // Eq. 1 in point form: the ray leaves the gaze origin (CPF), not the device origin.
  const Pose cpf = aria::default_device_T_cpf();
  PoseBatch poses{{{0, Pose{}}, {10 * kMs, Pose{}}}};
  GazeSampleBatch gaze{{{5 * kMs, Vec3::UnitZ(), std::nan("")}}};
  auto out = run({test::env(info_with(cpf)), test::env(poses), test::env(gaze, 1, 5 * kMs),
                  test::env(EndOfStream{"r", false, {}})});
  auto rays = test::samples<GazeRayBatch>(out);
  ASSERT_EQ(rays.size(), 1u);
  EXPECT_TRUE((rays[0].origin - cpf.t).norm() < 1e-12);
  EXPECT_TRUE((rays[0].dir - cpf.q * Vec3::UnitZ()).norm() < 1e-12);
  EXPECT_TRUE(std::isnan(rays[0].depth_m));
}

TEST(GazeProjector, DefaultCpfMatchesTheSpecQuaternion) {
  // input-formats.md §0: q_wxyz = (0.663401, 0.209687, -0.244742, 0.675301).
  Quat q = aria::default_device_T_cpf().q;
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  EXPECT_NEAR(q.w(), 0.663401, 2e-5);
  EXPECT_NEAR(q.x(), 0.209687, 2e-5);
  EXPECT_NEAR(q.y(), -0.244742, 2e-5);
  EXPECT_NEAR(q.z(), 0.675301, 2e-5);
}

TEST(GazeProjector, DropsAndCountsGazeOutsideTheTrajectory) {
  // Trajectory 1.000 .. 1.100 s at 10 ms. Gaze from 0.3 s (MPS: gaze starts before poses).
  PoseBatch poses;
  for (int i = 0; i <= 10; ++i) poses.samples.push_back({1000 * kMs + i * 10 * kMs, Pose{}});
  GazeSampleBatch early{{{300 * kMs, Vec3::UnitZ(), 1}, {995 * kMs, Vec3::UnitZ(), 1}}};
  GazeSampleBatch late{{{1050 * kMs, Vec3::UnitZ(), 1}, {1105 * kMs, Vec3::UnitZ(), 1}, {1500 * kMs, Vec3::UnitZ(), 1}}};
  auto out = run({test::env(info_with(Pose{})), test::env(early, 1, 300 * kMs), test::env(poses, 1, 1000 * kMs),
                  test::env(late, 1, 1050 * kMs), test::env(EndOfStream{"r", false, {}})});
  auto rays = test::samples<GazeRayBatch>(out);
  // 0.995 (within one period before the first pose), 1.050, and 1.105 (within one period after).
  ASSERT_EQ(rays.size(), 3u);
  EXPECT_EQ(rays[0].t, 995 * kMs);
  EXPECT_EQ(rays[1].t, 1050 * kMs);
  EXPECT_EQ(rays[2].t, 1105 * kMs);
  auto c = eos_of(out).counters;
  EXPECT_EQ(c.at("gaze_projector.gaze_dropped_before_trajectory"), 1);
  EXPECT_EQ(c.at("gaze_projector.gaze_dropped_after_trajectory"), 1);
}

TEST(GazeProjector, GazeArrivingAfterItsPosesStillInterpolates) {
  // Batches of different kinds overlap in time: the gaze of 0..90 ms may arrive after poses to 100 ms.
  PoseBatch poses;
  for (int i = 0; i <= 10; ++i) poses.samples.push_back({i * 10 * kMs, yaw_pose(0, Vec3(i * 0.1, 0, 0))});
  GazeSampleBatch gaze;
  for (int i = 0; i < 10; ++i) gaze.samples.push_back({i * 10 * kMs + 5 * kMs, Vec3::UnitZ(), 1});
  auto out = run({test::env(info_with(Pose{})), test::env(poses), test::env(gaze, 1, 5 * kMs),
                  test::env(EndOfStream{"r", false, {}})});
  auto rays = test::samples<GazeRayBatch>(out);
  ASSERT_EQ(rays.size(), 10u);
  for (int i = 0; i < 10; ++i) EXPECT_NEAR(rays[i].origin.x(), i * 0.1 + 0.05, 1e-12);
}

TEST(GazeProjector, DoesNotInterpolateAcrossAGap) {
  PoseBatch poses{{{0, Pose{}}, {10 * kMs, Pose{}}, {2000 * kMs, Pose{}}}};
  GazeSampleBatch gaze{{{1000 * kMs, Vec3::UnitZ(), 1}}};
  auto out = run({test::env(info_with(Pose{})), test::env(poses), test::env(gaze, 1, 1000 * kMs),
                  test::env(EndOfStream{"r", false, {}})});
  EXPECT_TRUE(test::samples<GazeRayBatch>(out).empty());
  EXPECT_EQ(eos_of(out).counters.at("gaze_projector.gaze_dropped_in_gap"), 1);
}

TEST(GazeProjector, WaitsForTheBracketingPoseThenEmitsInOrder) {
  PoseBatch first{{{0, Pose{}}, {10 * kMs, Pose{}}}};
  PoseBatch second{{{20 * kMs, Pose{}}, {30 * kMs, Pose{}}}};
  GazeSampleBatch gaze{{{15 * kMs, Vec3::UnitZ(), 1}, {25 * kMs, Vec3::UnitZ(), 1}}};
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<GazeProjector>());
  SequentialPipeline p(std::move(nodes));
  p.push(test::env(info_with(Pose{})));
  p.push(test::env(first));
  p.push(test::env(gaze, 1, 15 * kMs));
  EXPECT_TRUE(test::samples<GazeRayBatch>(p.output()).empty());  // 15 ms needs the pose at 20 ms
  p.push(test::env(second, 1, 20 * kMs));
  auto rays = test::samples<GazeRayBatch>(p.output());
  ASSERT_EQ(rays.size(), 2u);
  EXPECT_LT(rays[0].t, rays[1].t);
}

TEST(GazeProjector, MapsDeviceFrameHandsToWorld) {
  PoseBatch poses{{{0, yaw_pose(0, Vec3(1, 2, 3))}, {10 * kMs, yaw_pose(0, Vec3(1, 2, 3))}}};
  HandSample h;
  h.t = 5 * kMs;
  h.left_wrist = Vec3(0.1, 0, 0);
  h.left_valid = true;
  h.in_device_frame = true;
  auto out = run({test::env(info_with(Pose{})), test::env(poses), test::env(HandBatch{{h}}, 1, 5 * kMs),
                  test::env(EndOfStream{"r", false, {}})});
  auto hands = test::samples<HandBatch>(out);
  ASSERT_EQ(hands.size(), 1u);
  EXPECT_FALSE(hands[0].in_device_frame);
  EXPECT_TRUE((hands[0].left_wrist - Vec3(1.1, 2, 3)).norm() < 1e-12);
}

TEST(GazeProjector, KeepsStreamsApart) {
  std::vector<Envelope> in;
  for (StreamId s : {1, 2}) {
    in.push_back(test::env(info_with(Pose{}), s));
    in.push_back(test::env(PoseBatch{{{0, yaw_pose(0, Vec3(s, 0, 0))}, {10 * kMs, yaw_pose(0, Vec3(s, 0, 0))}}}, s));
  }
  for (StreamId s : {1, 2}) in.push_back(test::env(GazeSampleBatch{{{5 * kMs, Vec3::UnitZ(), 1}}}, s, 5 * kMs));
  for (StreamId s : {1, 2}) in.push_back(test::env(EndOfStream{"r", false, {}}, s));
  auto out = run(in);
  for (const auto& e : out)
    if (const auto* b = e.get<GazeRayBatch>()) {
      EXPECT_DOUBLE_EQ(b->samples[0].origin.x(), static_cast<double>(e.header.stream));
    }
}

}  // namespace gaze_projector_test
}  // namespace pr
