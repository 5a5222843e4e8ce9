// metrics.md's test vectors and hand-computed cases for each of the six metrics.
#include "nodes/eval/motion_metrics.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace pr::eval {
namespace motion_metrics_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

constexpr double kDeg = M_PI / 180;

// An upright body at `at` facing +Z: neck→head is +Y, right→left shoulder is +X, so f⁰ = +Z.
BodyPose upright(const Vec3& at = Vec3(0, 0, 0)) {
  BodyPose p;
  for (auto& j : p) j = at + Vec3(0, 1.0, 0);
  p[0] = at + Vec3(0, 0.9, 0);                                        // pelvis
  p[10] = at + Vec3(0.1, 0.02, 0), p[11] = at + Vec3(-0.1, 0.02, 0);  // feet
  p[12] = at + Vec3(0, 1.4, 0), p[15] = at + Vec3(0, 1.6, 0);         // neck, head
  p[16] = at + Vec3(0.2, 1.4, 0), p[17] = at + Vec3(-0.2, 1.4, 0);    // shoulders
  p[20] = at + Vec3(0.3, 1.0, 0), p[21] = at + Vec3(-0.3, 1.0, 0);    // wrists
  return p;
}

// The spec's decision vector: head at (0, 1.5, 0), o = (0, 1.5, 2), f_t = (sin ψ, 0, cos ψ).
HeadRays spec_rays(const std::vector<double>& psi_deg) {
  HeadRays r;
  for (double d : psi_deg) {
    r.origin.emplace_back(0, 1.5, 0);
    r.forward.emplace_back(std::sin(d * kDeg), 0, std::cos(d * kDeg));
  }
  return r;
}

TEST(LargestJointJump, IsTheLargestFrameToFrameDisplacementOfAnyJoint) {
  Motion m(5, upright());
  EXPECT_EQ(largest_joint_jump(m), 0.0);
  EXPECT_EQ(largest_joint_jump(Motion(1, upright())), 0.0);
  // A one-frame flip of the head by 0.6 m and back: the jump is 0.6, whatever else moves less.
  for (std::size_t t = 0; t < m.size(); ++t) m[t] = upright(Vec3(0.05 * static_cast<double>(t), 0, 0));
  EXPECT_NEAR(largest_joint_jump(m), 0.05, 1e-12);
  m[2][15] += Vec3(0, -0.36, 0.48);
  EXPECT_NEAR(largest_joint_jump(m), std::hypot(0.05, 0.36, 0.48) , 1e-9);
  const SequenceMetrics s = evaluate_sequence(m, m, Vec3(0, 1, 2), 2, 0, MetricParams{});
  EXPECT_EQ(s.max_joint_jump, largest_joint_jump(m));
}

TEST(SingleFrameFlips, CountsFramesOutOfPlaceForThatFrameAlone) {
  Motion m(8, upright());
  for (std::size_t t = 0; t < m.size(); ++t) m[t] = upright(Vec3(0.05 * static_cast<double>(t), 0, 0));
  EXPECT_EQ(single_frame_flips(m), 0);  // walking at 1 m/s at 20 fps
  EXPECT_EQ(single_frame_flips(Motion(2, upright())), 0);
  // Frame 2: the left ankle 0.3 m forward and back; frame 5: the head and both wrists at once
  // (one frame, counted once).
  m[2][7] += Vec3(0, 0, 0.3);
  for (int j : {15, 20, 21}) m[5][j] += Vec3(0, -0.4, 0);
  EXPECT_EQ(single_frame_flips(m), 2);
  // A step of 0.3 m that stays (frames 6 and 7 both moved) is a jump, not a flip.
  Motion step = m;
  step[2][7] -= Vec3(0, 0, 0.3);
  for (int j : {15, 20, 21}) step[5][j] -= Vec3(0, -0.4, 0);
  for (std::size_t t = 6; t < step.size(); ++t) step[t][10] += Vec3(0.3, 0, 0);
  EXPECT_EQ(single_frame_flips(step), 0);
  // Under the threshold: 0.2 m out of place is not counted at 0.25, and is at 0.15.
  Motion small(5, upright());
  small[2][11] += Vec3(0.2, 0, 0);
  EXPECT_EQ(single_frame_flips(small), 0);
  EXPECT_EQ(single_frame_flips(small, 0.15), 1);
  EXPECT_EQ(evaluate_sequence(m, m, Vec3(0, 1, 2), 2, 0, MetricParams{}).flip_frames, 2);
}

TEST(PrimeSuccess, SpecTestVector) {
  const std::vector<double> psi = {40, 30, 21, 13, 6, 2, 0, 0, 0};
  const PrimeTrace t = prime_trace(spec_rays(psi), Vec3(0, 1.5, 2), 20);
  const std::vector<double> omega_deg_per_frame = {10, 9, 8, 7, 4, 2, 0, 0};
  for (std::size_t i = 0; i < psi.size(); ++i) {
    EXPECT_NEAR(t.dist[i], 2 * std::sin(psi[i] * kDeg), 1e-12);
    if (i > 0) {
      EXPECT_NEAR(t.omega[i] / 20 / kDeg, omega_deg_per_frame[i - 1], 1e-9) << i;
    }
  }
  EXPECT_TRUE(std::isnan(t.omega[0]));
  for (int i = 0; i < 4; ++i) EXPECT_GT(t.dist[i], 0.25);
  for (int i = 4; i < 9; ++i) EXPECT_LE(t.dist[i], 0.25);
  const MetricParams p;
  for (int tp = -16; tp <= 26; ++tp) EXPECT_TRUE(prime_success(t, tp, p)) << tp;
  EXPECT_FALSE(prime_success(t, 27, p));
  EXPECT_FALSE(prime_success(t, -17, p));
}

TEST(PrimeSuccess, ConstantHeadNeverSucceeds) {
  const PrimeTrace t = prime_trace(spec_rays(std::vector<double>(9, 0.0)), Vec3(0, 1.5, 2), 20);
  for (double d : t.dist) EXPECT_EQ(d, 0.0);
  EXPECT_FALSE(prime_success(t, 4, MetricParams{}));
}

TEST(PrimeSuccess, StaticMotionScoresZeroAndHasNoFootSkating) {
  // Looking straight at the target the whole time: dist = 0, but ω ≡ 0 so Δω never < −ε.
  const Motion still(60, upright());
  const Vec3 o(0, 1.6, 1.5);
  const SequenceMetrics m = evaluate_sequence(still, still, o, 40, 0, MetricParams{});
  EXPECT_FALSE(m.prime_success);
  EXPECT_FALSE(m.foot_skating.has_value());
  EXPECT_EQ(m.mpjpe, 0.0);
  EXPECT_EQ(m.goal_mpjpe, 0.0);
  EXPECT_FALSE(m.loc_err);
}

TEST(PrimeSuccess, WindowIsClippedToValidFrames) {
  // The same vector, but the qualifying frames only at t = 4..6: with σ = 0 only t_p ∈ {4, 5, 6}.
  const PrimeTrace t = prime_trace(spec_rays({40, 30, 21, 13, 6, 2, 0, 0, 0}), Vec3(0, 1.5, 2), 20);
  MetricParams p;
  p.prime_sigma_s = 0;
  for (int tp = 0; tp < 9; ++tp) EXPECT_EQ(prime_success(t, tp, p), tp >= 4 && tp <= 6) << tp;
  // require_onset: only t = 4 follows a frame outside δ.
  p.require_onset = true;
  for (int tp = 0; tp < 9; ++tp) EXPECT_EQ(prime_success(t, tp, p), tp == 4) << tp;
}

TEST(PrimeSuccess, DistanceThresholdIsInclusive) {
  // Ray along +Z from the origin, o = (0.25, 0, 1): perpendicular distance exactly 0.25.
  EXPECT_EQ(point_ray_distance(Vec3::Zero(), Vec3::UnitZ(), Vec3(0.25, 0, 1)), 0.25);
  // Behind the origin the distance is to the origin itself.
  EXPECT_EQ(point_ray_distance(Vec3::Zero(), Vec3::UnitZ(), Vec3(0, 0, -2)), 2.0);
  // A head decelerating onto a target at exactly δ: primed at δ = 0.25, not just below it.
  HeadRays r = spec_rays({40, 30, 21, 13, 6, 2, 0, 0, 0});
  PrimeTrace t = prime_trace(r, Vec3(0, 1.5, 2), 20);
  for (int i = 4; i < 9; ++i) t.dist[i] = 0.25;
  MetricParams p;
  EXPECT_TRUE(prime_success(t, 5, p));
  p.prime_delta_m = std::nextafter(0.25, 0.0);
  EXPECT_FALSE(prime_success(t, 5, p));
}

TEST(HeadRay, UprightHeadLooksAlongPlusZAndThetaPitchesIt) {
  const Motion m = {upright()};
  HeadRays r = head_rays(m, 0);
  EXPECT_TRUE((r.forward[0] - Vec3::UnitZ()).norm() < 1e-12);
  EXPECT_TRUE((r.origin[0] - Vec3(0, 1.6, 0)).norm() < 1e-12);
  // θ₀ < 0 pitches the ray up (a right-handed turn about l = +X).
  r = head_rays(m, -10 * kDeg);
  EXPECT_NEAR(r.forward[0].y(), std::sin(10 * kDeg), 1e-12);
  EXPECT_NEAR(r.forward[0].z(), std::cos(10 * kDeg), 1e-12);
  // The fitted offset is the signed angle from f⁰ to the gaze about l, whatever the gaze's yaw part.
  EXPECT_NEAR(*gaze_pitch_offset(upright(), Vec3(0, std::sin(10 * kDeg), std::cos(10 * kDeg))), -10 * kDeg, 1e-12);
  EXPECT_NEAR(*gaze_pitch_offset(upright(), Vec3(0.3, -std::sin(20 * kDeg), std::cos(20 * kDeg))), 20 * kDeg, 1e-12);
  EXPECT_FALSE(gaze_pitch_offset(upright(), Vec3(NAN, 0, 1)).has_value());
  EXPECT_FALSE(gaze_pitch_offset(upright(), Vec3(1, 0, 0)).has_value());  // along l: no pitch
}

TEST(HeadRay, TurningHeadPrimesTheTargetItSettlesOn) {
  // The body turns its head from +X toward +Z, slowing down, and holds; the target is 2 m ahead.
  Motion m;
  for (int i = 0; i < 60; ++i) {
    const double yaw = (90 - 90 * std::min(1.0, i / 30.0) * (2 - std::min(1.0, i / 30.0))) * kDeg;
    BodyPose p = upright();
    const Eigen::AngleAxisd turn(yaw, Vec3::UnitY());
    for (int j : {16, 17}) p[j] = p[12] + turn * (p[j] - p[12]);
    m.push_back(p);
  }
  const Vec3 o(0, 1.6, 2);
  const PrimeTrace t = prime_trace(head_rays(m, 0), o, 20);
  EXPECT_TRUE(prime_success(t, 30, MetricParams{}));
  EXPECT_FALSE(prime_success(t, 0, MetricParams{}));  // the window [−20, 20] ends before the head settles
}

TEST(ReachSuccess, EitherWristWithinTenCentimetresAtAnyFrame) {
  Motion m(30, upright());
  const Vec3 o(0.3, 1.0, 0.09);  // 9 cm in front of the left wrist at frame 0 only
  for (int i = 1; i < 30; ++i) m[i][20].z() = -1;
  const MetricParams p;
  EXPECT_TRUE(reach_success(m, o, p));
  EXPECT_FALSE(reach_success(m, Vec3(0.3, 1.0, 0.11), p));
  EXPECT_TRUE(reach_success(m, Vec3(-0.3, 1.0, 0.09), p));  // the right wrist
  // Inclusive at exactly 0.10 m, not beyond.
  Motion one = {upright()};
  one[0][21] = Vec3(0, 0, 0.1);
  EXPECT_TRUE(reach_success(one, Vec3::Zero(), p));
  one[0][21] = Vec3(0, 0, std::nextafter(0.1, 1.0));
  EXPECT_FALSE(reach_success(one, Vec3::Zero(), p));
}

TEST(LocationError, FinalPelvisInTheGroundPlaneAtLeastHalfAMetre) {
  const Motion gt(10, upright());
  Motion pred = gt;
  const MetricParams p;
  pred.back()[0] += Vec3(0.5, 0, 0);
  EXPECT_TRUE(location_error(pred, gt, p));  // ≥: exactly 0.5 fails
  pred.back()[0] = gt.back()[0] + Vec3(std::nextafter(0.5, 0.0), 0, 0);
  EXPECT_FALSE(location_error(pred, gt, p));
  pred.back()[0] = gt.back()[0] + Vec3(0, 3.0, 0);  // height does not count
  EXPECT_FALSE(location_error(pred, gt, p));
  pred = gt;
  pred[5][0] += Vec3(5, 0, 0);  // only the final frame counts
  EXPECT_FALSE(location_error(pred, gt, p));
}

TEST(Mpjpe, GoalAndMeanJointErrors) {
  const Motion gt(10, upright());
  Motion pred = gt;
  for (auto& f : pred)
    for (auto& j : f) j += Vec3(0.03, 0.04, 0);  // 5 cm everywhere
  EXPECT_NEAR(goal_mpjpe(pred, gt), 0.05, 1e-12);
  EXPECT_NEAR(mpjpe(pred, gt), 0.05, 1e-12);
  pred = gt;
  for (auto& j : pred.back()) j += Vec3(0, 0, 0.1);  // the last frame only
  EXPECT_NEAR(goal_mpjpe(pred, gt), 0.1, 1e-12);
  EXPECT_NEAR(mpjpe(pred, gt), 0.01, 1e-12);
  EXPECT_THROW(mpjpe(Motion(9, upright()), gt), std::invalid_argument);
}

// Both feet slide along x at `speed` m/s during transitions [from, to), at height y.
Motion sliding(int frames, double speed, int from, int to, double y = 0.0) {
  Motion m(frames, upright());
  double x = 0;
  for (int t = 0; t < frames; ++t) {
    if (t > 0 && t - 1 >= from && t - 1 < to) x += speed / 20;
    m[t][10] = Vec3(x + 0.1, y, 0);
    m[t][11] = Vec3(x - 0.1, y, 0);
  }
  return m;
}

TEST(FootSkating, GmdRatioOverValidTransitions) {
  const MetricParams p;
  EXPECT_DOUBLE_EQ(*foot_skating(sliding(21, 1.0, 0, 20), p), 1.0);       // slides all the time
  EXPECT_DOUBLE_EQ(*foot_skating(sliding(21, 1.0, 0, 20, 0.05), p), 0.0);  // 5 cm is not contact
  EXPECT_DOUBLE_EQ(*foot_skating(sliding(21, 0.4, 0, 20), p), 0.0);       // too slow
  // One fast transition: its 5-frame mean is 0.2 m/s → no skate. Three at 1 m/s: means 0.6 → all
  // three. Four at 0.7 m/s: means 0.42, 0.56, 0.56, 0.42 → the middle two.
  EXPECT_DOUBLE_EQ(*foot_skating(sliding(21, 1.0, 10, 11), p), 0.0);
  EXPECT_DOUBLE_EQ(*foot_skating(sliding(21, 1.0, 9, 12), p), 3.0 / 20);
  EXPECT_DOUBLE_EQ(*foot_skating(sliding(21, 0.7, 9, 13), p), 2.0 / 20);
  // Zero padding at the start: 0.7 m/s over transitions 0..3 gives means 0.42, 0.56, 0.56, 0.42
  // (a mean over the available terms would make transition 0 skate too).
  EXPECT_DOUBLE_EQ(*foot_skating(sliding(21, 0.7, 0, 4), p), 2.0 / 20);
  EXPECT_FALSE(foot_skating(Motion(21, upright()), p).has_value());
  EXPECT_FALSE(foot_skating(Motion(1, upright()), p).has_value());
}

}  // namespace motion_metrics_test
}  // namespace pr::eval
