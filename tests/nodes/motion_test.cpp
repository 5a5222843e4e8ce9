// The HumanML3D representation (skeleton-and-features.md): worked examples A-D, the bundled
// HumanML3D clip 012314 both ways, invariance, round trips on real mocap, statistics.
#include "nodes/motion/motion.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fmt/format.h>

#include "nodes/bvh_reader.hpp"
#include "nodes/io/npy.hpp"
#include "util/test_util.hpp"

namespace pr::motion {
namespace motion_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

// The rest pose R of §5 (identity local rotations on the target offsets, floor-shifted).
BodyPose rest_pose() {
  BodyPose p;
  p[0] = Vec3(0, 0, 0);
  for (const auto& chain : kChains)
    for (std::size_t k = 1; k < chain.size(); ++k) p[chain[k]] = p[chain[k - 1]] + kTargetOffsets[chain[k]];
  double floor = 1e9;
  for (const auto& j : p) floor = std::min(floor, j.y());
  for (auto& j : p) j.y() -= floor;
  return p;
}

Features features_from_npy(const NpyArray& a) {
  Features f(static_cast<Eigen::Index>(a.shape[0]), kFeatureDim);
  for (std::size_t r = 0; r < a.shape[0]; ++r)
    for (int d = 0; d < kFeatureDim; ++d) f(static_cast<Eigen::Index>(r), d) = a.data[r * kFeatureDim + d];
  return f;
}

double max_joint_error(const Frames& a, const Frames& b, std::size_t frames) {
  double e = 0;
  for (std::size_t t = 0; t < frames; ++t)
    for (int j = 0; j < kJoints; ++j) e = std::max(e, (a[t][j] - b[t][j]).cwiseAbs().maxCoeff());
  return e;
}

TEST(Motion, RestPoseMatchesTheSpecTable) {
  const BodyPose r = rest_pose();
  // A few entries of the §5 table.
  EXPECT_NEAR(r[0].y(), 0.825804, 1e-6);
  EXPECT_NEAR(r[8].y(), 0.009970, 1e-6);
  EXPECT_NEAR(r[15].z(), 0.103109, 1e-6);
  EXPECT_NEAR(r[21].y(), 0.502080, 1e-6);
  EXPECT_NEAR(r[20].x(), 0.137450, 1e-6);
}

TEST(Motion, ExampleAStatic) {
  const BodyPose r = rest_pose();
  Features f = joints_to_features(Frames(10, r));
  ASSERT_EQ(f.rows(), 9);
  for (Eigen::Index t = 0; t < 9; ++t) {
    EXPECT_DOUBLE_EQ(f(t, 0), 0);
    EXPECT_DOUBLE_EQ(f(t, 1), 0);
    EXPECT_DOUBLE_EQ(f(t, 2), 0);
    EXPECT_NEAR(f(t, 3), 0.825804, 1e-6);
    for (int j = 1; j < kJoints; ++j)
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(f(t, 4 + 3 * (j - 1) + k), r[j][k], 1e-12);
    const double id6[6] = {1, 0, 0, 0, 1, 0};
    for (int j = 1; j < kJoints; ++j)
      for (int k = 0; k < 6; ++k) EXPECT_NEAR(f(t, 67 + 6 * (j - 1) + k), id6[k], 1e-12);
    for (int d = 193; d < 259; ++d) EXPECT_DOUBLE_EQ(f(t, d), 0);
    for (int d = 259; d < 263; ++d) EXPECT_DOUBLE_EQ(f(t, d), 1);
  }
  const Frames back = features_to_joints(f);
  EXPECT_LT(max_joint_error(back, Frames(9, r), 9), 1e-12);
}

TEST(Motion, ExampleBPureTranslation) {
  const BodyPose r = rest_pose();
  for (double step : {0.05, 0.036}) {  // (0.03,0,0.04) → contacts 0; (0.02,0,0.03) → contacts 1
    const Vec3 d = step == 0.05 ? Vec3(0.03, 0, 0.04) : Vec3(0.02, 0, 0.03);
    Frames in(8);
    for (int t = 0; t < 8; ++t)
      for (int j = 0; j < kJoints; ++j) in[t][j] = r[j] + t * d;
    Features f = joints_to_features(in);
    for (Eigen::Index t = 0; t < f.rows(); ++t) {
      EXPECT_NEAR(f(t, 0), 0, 1e-12);
      EXPECT_NEAR(f(t, 1), d.x(), 1e-12);
      EXPECT_NEAR(f(t, 2), d.z(), 1e-12);
      for (int j = 0; j < kJoints; ++j)
        for (int k = 0; k < 3; ++k) EXPECT_NEAR(f(t, 193 + 3 * j + k), d[k], 1e-12);
      for (int c = 259; c < 263; ++c) EXPECT_EQ(f(t, c), step == 0.05 ? 0.0 : 1.0);
    }
    const Frames back = features_to_joints(f);
    EXPECT_LT(max_joint_error(back, Frames(in.begin(), in.end() - 1), 7), 1e-12);
  }
}

TEST(Motion, ExampleCRecoveryOfYaw) {
  const BodyPose r = rest_pose();
  Features f = Features::Zero(4, kFeatureDim);
  for (Eigen::Index n = 0; n < 4; ++n) {
    f(n, 0) = M_PI / 4;
    f(n, 3) = r[0].y();
    for (int j = 1; j < kJoints; ++j) f.row(n).segment<3>(4 + 3 * (j - 1)) = r[j];
  }
  const Frames g = features_to_joints(f);
  // Frame 1: rotated by −90° about Y about the root, (x, y, z) → (−z, y, x).
  for (int j = 0; j < kJoints; ++j) {
    EXPECT_NEAR(g[1][j].x(), -r[j].z(), 1e-12);
    EXPECT_NEAR(g[1][j].y(), r[j].y(), 1e-12);
    EXPECT_NEAR(g[1][j].z(), r[j].x(), 1e-12);
  }
  // Frame 2: −180°.
  for (int j = 0; j < kJoints; ++j) EXPECT_NEAR(g[2][j].x(), -r[j].x(), 1e-12);
}

TEST(Motion, ExampleDRootTranslationWithYaw) {
  Features f = Features::Zero(2, kFeatureDim);
  f(0, 0) = M_PI / 4;
  f(0, 2) = 1;
  const Frames g = features_to_joints(f);
  EXPECT_NEAR(g[1][0].x(), -1, 1e-12);
  EXPECT_NEAR(g[1][0].z(), 0, 1e-12);
}

TEST(Motion, QuaternionConventions) {
  // (cos θ, 0, sin θ, 0) rotates by 2θ about +Y: +Z → (sin 2θ, 0, cos 2θ).
  const double th = 0.3;
  const Vec3 v = qrot(Q{std::cos(th), 0, std::sin(th), 0}, Vec3::UnitZ());
  EXPECT_NEAR(v.x(), std::sin(2 * th), 1e-12);
  EXPECT_NEAR(v.z(), std::cos(2 * th), 1e-12);
  const Q q = qbetween(Vec3(1, 2, 3), Vec3(-2, 0.5, 1));
  EXPECT_TRUE((qrot(q, Vec3(1, 2, 3).normalized()) - Vec3(-2, 0.5, 1).normalized()).norm() < 1e-12);
  const Eigen::Matrix3d m = qmatrix(q);
  EXPECT_TRUE((from_cont6d(cont6d(q)) - m).norm() < 1e-12);
  EXPECT_TRUE((m * Vec3(0.3, -1, 2) - qrot(q, Vec3(0.3, -1, 2))).norm() < 1e-12);
}

TEST(Motion, GReproducesHumanMl3dJoints) {
  PR_NEED_DATA();
  const auto vecs = read_npy(test::data_dir() + "/humanml3d/new_joint_vecs/012314.npy");
  ASSERT_EQ(vecs.shape, (std::vector<std::size_t>{170, 263}));
  const Frames g = features_to_joints(features_from_npy(vecs));
  const Frames ref = test::humanml3d_clip();
  EXPECT_LE(max_joint_error(g, ref, 170), 1e-5);
}

TEST(Motion, InverseReproducesHumanMl3dFeatures) {
  PR_NEED_DATA();
  const auto vecs = read_npy(test::data_dir() + "/humanml3d/new_joint_vecs/012314.npy");
  const Frames joints = test::humanml3d_clip();
  const Features ref = features_from_npy(vecs);
  const Features f = joints_to_features(joints);  // 170 frames → 169 rows
  ASSERT_EQ(f.rows(), 169);
  // Rows 0..88: the σ = 20 facing filter (radius 80) cannot see the clip's end from them; the
  // reference was made from 171 source frames, these 170 end one frame earlier.
  std::array<double, 7> worst{};
  for (Eigen::Index t = 0; t <= 88; ++t)
    for (std::size_t s = 0; s < kSlices.size(); ++s)
      for (int d = kSlices[s].begin; d < kSlices[s].end; ++d)
        worst[s] = std::max(worst[s], std::abs(f(t, d) - ref(t, d)));
  for (std::size_t s = 0; s < kSlices.size(); ++s)
    EXPECT_LE(worst[s], 1e-4) << "slice " << kSlices[s].begin << ".." << kSlices[s].end;
  // Past row 88 the smoothed facing differs (it sees the shorter clip's end): the dims that depend
  // on the per-frame facing r_t differ, the others do not.
  std::array<double, 7> late{};
  for (Eigen::Index t = 89; t < 169; ++t)
    for (std::size_t s = 0; s < kSlices.size(); ++s)
      for (int d = kSlices[s].begin; d < kSlices[s].end; ++d) late[s] = std::max(late[s], std::abs(f(t, d) - ref(t, d)));
  std::printf("rows 89..168, per slice: %.2e %.2e %.2e %.2e %.2e %.2e %.2e\n", late[0], late[1], late[2], late[3], late[4],
              late[5], late[6]);
  EXPECT_LE(late[2], 1e-5);  // root height does not depend on the facing
  EXPECT_LE(late[6], 0.0);   // nor do the foot contacts
  std::printf("max |g⁻¹(new_joints) − new_joint_vecs| over rows 0..88, per slice: %.2e %.2e %.2e %.2e %.2e %.2e %.2e\n",
              worst[0], worst[1], worst[2], worst[3], worst[4], worst[5], worst[6]);
}

// Rotating the input about the vertical and translating it changes nothing (canonicalisation).
TEST(Motion, FeaturesAreInvariantToYawAndTranslation) {
  PR_NEED_DATA();
  const Frames joints = test::humanml3d_clip();
  const Features a = joints_to_features(joints);
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(1.234, Vec3::UnitY()).toRotationMatrix();
  Frames moved = joints;
  for (auto& f : moved)
    for (auto& j : f) j = rot * j + Vec3(3.5, 0.7, -12.0);
  const Features b = joints_to_features(moved);
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(Motion, RoundTripOnBandaiAndCmuClips) {
  PR_NEED_DATA();
  const std::string root = test::data_dir() + "/mocap";
  std::vector<std::string> files = {root + "/cmu/131_01.bvh", root + "/cmu/131_02.bvh", root + "/cmu/131_03.bvh"};
  for (const auto& e : std::filesystem::directory_iterator(root + "/bandai/dataset-1/data"))
    if (e.path().extension() == ".bvh") files.push_back(e.path().string());
  ASSERT_EQ(files.size(), 177u);
  double worst = 0;
  for (const auto& file : files) {
    Params p;
    p.set("path", file);
    auto recs = open_bvh(p);
    const auto body = test::samples<BodyBatch>(test::read_all(recs[0]));
    // Resample to 20 fps (the representation's rate) by linear interpolation.
    Frames f;
    for (double t = 0; t <= ns_to_s(body.back().t); t += 0.05) {
      const TimeNs tn = s_to_ns(t);
      std::size_t i = 1;
      while (i < body.size() && body[i].t < tn) ++i;
      if (i >= body.size()) break;
      const double w = static_cast<double>(tn - body[i - 1].t) / static_cast<double>(body[i].t - body[i - 1].t);
      BodyPose p2;
      for (int j = 0; j < kJoints; ++j) p2[j] = body[i - 1].joints[j] + w * (body[i].joints[j] - body[i - 1].joints[j]);
      f.push_back(p2);
    }
    ASSERT_GT(f.size(), 10u) << file;
    Canonical c;
    const Features feats = joints_to_features(f, {}, &c);
    const Frames back = features_to_joints(feats);
    const Frames canonical = c.frames(f);
    const double e = max_joint_error(back, canonical, back.size());
    worst = std::max(worst, e);
    EXPECT_LE(e, 1e-4) << file;
  }
  std::printf("g(g⁻¹(X)) vs canonical X over 174 Bandai-Namco and 3 CMU clips: max joint error %.2e m\n", worst);
}

// Turning a full circle: the root quaternion's sign is kept continuous (HumanML3D's qfix), or the
// angular velocity would jump where the facing passes ±180°.
Frames full_turn() {
  const BodyPose r = rest_pose();
  Frames f;
  for (int t = 0; t < 80; ++t) {
    const double a = 2 * M_PI * t / 60.0;
    const Eigen::Matrix3d rot = Eigen::AngleAxisd(a, Vec3::UnitY()).toRotationMatrix();
    BodyPose p;
    for (int j = 0; j < kJoints; ++j) p[j] = rot * r[j] + Vec3(std::sin(a), 0, std::cos(a));
    f.push_back(p);
  }
  return f;
}

TEST(Motion, RoundTripThroughAFullTurn) {
  const Frames f = full_turn();
  Canonical c;
  const Features feats = joints_to_features(f, {}, &c);
  EXPECT_TRUE(feats.allFinite());  // frame 30 faces exactly backwards: antiparallel bones
  EXPECT_LT(max_joint_error(features_to_joints(feats), c.frames(f), 79), 1e-9);
  // The 6-D rotations still describe the bones: rotating the rest direction gives the bone.
  const LocalRotations q = inverse_kinematics(c.frames(f), true, false);
  for (int t : {29, 30, 31}) {
    Q r = q[t][0];
    for (int j : {3, 6, 9}) r = qmul(r, q[t][j]);
    const Vec3 bone = (c.frames(f)[t][9] - c.frames(f)[t][6]).normalized();
    EXPECT_LT((qrot(r, kRawOffsets[9]) - bone).norm(), 1e-9) << t;
  }
}

TEST(Motion, CanonicalFrameFacesPlusZFromTheOrigin) {
  PR_NEED_DATA();
  Frames joints = test::humanml3d_clip();
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(-2.0, Vec3::UnitY()).toRotationMatrix();
  for (auto& f : joints)
    for (auto& j : f) j = rot * j + Vec3(1, 0.3, 2);
  const Canonical c = canonical_transform(joints);
  const Frames g = c.frames(joints);
  double floor = 1e9;
  for (const auto& f : g)
    for (const auto& j : f) floor = std::min(floor, j.y());
  EXPECT_NEAR(floor, 0, 1e-12);
  EXPECT_NEAR(g[0][0].x(), 0, 1e-12);
  EXPECT_NEAR(g[0][0].z(), 0, 1e-12);
  const Vec3 across = ((g[0][2] - g[0][1]) + (g[0][17] - g[0][16])).normalized();
  const Vec3 forward = Vec3::UnitY().cross(across).normalized();
  EXPECT_NEAR(forward.z(), 1, 1e-9);
  // Points map back.
  const Vec3 p(0.4, 1.2, -3);
  EXPECT_TRUE((c.inverse_point(c.point(p)) - p).norm() < 1e-12);
}

TEST(Motion, RetargetingUsesTheTargetBoneLengths) {
  PR_NEED_DATA();
  const Frames joints = test::humanml3d_clip();
  const Frames r = retarget_to_target_skeleton(joints);
  for (int j = 1; j < kJoints; ++j)
    EXPECT_NEAR((r[17][j] - r[17][kParents[j]]).norm(), kTargetOffsets[j].norm(), 1e-9) << kJointNames[j];
  // Bone directions are kept; the root is scaled by L_tgt / L_src (largest component of each leg
  // bone at frame 0, as HumanML3D measures it — bent knees make it differ from 1).
  auto leg = [](const Vec3& a, const Vec3& b) { return a.cwiseAbs().maxCoeff() + b.cwiseAbs().maxCoeff(); };
  const double scale = leg(kTargetOffsets[5], kTargetOffsets[8]) / leg(joints[0][5] - joints[0][2], joints[0][8] - joints[0][5]);
  for (std::size_t t = 0; t < joints.size(); t += 13) {
    EXPECT_TRUE((r[t][0] - scale * joints[t][0]).norm() < 1e-9);
    for (int j = 1; j < kJoints; ++j) {
      const Vec3 a = (r[t][j] - r[t][kParents[j]]).normalized(), b = (joints[t][j] - joints[t][kParents[j]]).normalized();
      EXPECT_LT((a - b).norm(), 1e-6) << kJointNames[j];
    }
  }
}

TEST(Motion, FacingFlagChangesOnlyTheRotationFeatures) {
  PR_NEED_DATA();
  const Frames joints = test::humanml3d_clip();
  FeatureOptions fixed;
  fixed.fix_facing_bug = true;
  const Features a = joints_to_features(joints), b = joints_to_features(joints, fixed);
  // The root rotation r_t enters everything after the first frame; g still recovers the motion.
  EXPECT_GT((a - b).cwiseAbs().maxCoeff(), 1e-6);
  Canonical c;
  joints_to_features(joints, fixed, &c);
  EXPECT_LT(max_joint_error(features_to_joints(b), c.frames(joints), 169), 1e-4);
}

TEST(Motion, StatsGroupTheStdPerSlice) {
  Features f(3, kFeatureDim);
  for (int d = 0; d < kFeatureDim; ++d) {
    f(0, d) = d;
    f(1, d) = d + (d % 2 ? 2 : 4);
    f(2, d) = d + (d % 2 ? 4 : 8);
  }
  FeatureStats all, a, b;
  all.add(f);
  a.add(f.topRows(1));
  b.add(f.bottomRows(2));
  a.merge(b);
  const auto m = all.mean(), s = all.std_grouped(), m2 = a.mean(), s2 = a.std_grouped();
  for (int d = 0; d < kFeatureDim; ++d) {
    EXPECT_NEAR(m[d], m2[d], 1e-12);
    EXPECT_NEAR(s[d], s2[d], 1e-12);
  }
  // Slice [4, 67): every dim shares the mean of the per-dim stds.
  EXPECT_DOUBLE_EQ(s[4], s[66]);
  const double odd = std::sqrt(8.0 / 3.0), even = 2 * odd;
  double expect = 0;
  for (int d = 4; d < 67; ++d) expect += d % 2 ? odd : even;
  EXPECT_NEAR(s[4], expect / 63, 1e-12);
  Features g = f;
  normalise(g, m, s);
  denormalise(g, m, s);
  EXPECT_LT((g - f).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(Motion, HumanMl3dMeanAndStdHaveTheDocumentedGroups) {
  PR_NEED_DATA();
  const auto s = read_npy(test::data_dir() + "/humanml3d/Std.npy");
  ASSERT_EQ(s.shape, (std::vector<std::size_t>{263}));
  for (const auto& sl : kSlices)
    for (int d = sl.begin; d < sl.end; ++d) EXPECT_FLOAT_EQ(static_cast<float>(s.data[d]), static_cast<float>(s.data[sl.begin]));
  EXPECT_NEAR(s.data[4], 0.122244, 1e-6);
}

TEST(Motion, BadInputIsRefused) {
  EXPECT_THROW(joints_to_features(Frames(1, rest_pose())), std::invalid_argument);
  Frames nan(3, rest_pose());
  nan[1][5].x() = std::nan("");
  EXPECT_THROW(joints_to_features(nan), std::invalid_argument);
  EXPECT_THROW(features_to_joints(Features::Zero(3, 10)), std::invalid_argument);
}

}  // namespace motion_test
}  // namespace pr::motion
