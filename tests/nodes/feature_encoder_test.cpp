// feature_encoder: canonical frame, features that g maps back onto the stored joints, the
// condition vectors of diffusion-model.md §4, invariance to where the recording happened.
#include "nodes/feature_encoder.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "nodes/dataset_writer.hpp"
#include "nodes/io/npy.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace feature_encoder_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

// A sequence of frames s−1 .. e+1 taken from the clip, placed somewhere in a world.
Sequence sequence_from(const motion::Frames& clip, double yaw, const Vec3& shift, bool box) {
  const Eigen::Matrix3d r = Eigen::AngleAxisd(yaw, Vec3::UnitY()).toRotationMatrix();
  Sequence s;
  s.id = "x";
  s.dataset = "d";
  s.recording = "r";
  s.n_frames = 100;
  for (int t = 10; t < 10 + s.n_frames + 2; ++t) {
    BodyPose p;
    for (int j = 0; j < 22; ++j) p[j] = r * clip[t][j] + shift;
    s.joints.push_back(p);
  }
  const Vec3 o = r * Vec3(0.4, 0.9, 1.2) + shift;
  s.event.target = box ? Target::box(o - Vec3::Constant(0.05), o + Vec3::Constant(0.05)) : Target::point(o);
  return s;
}

TEST(FeatureEncoder, FeaturesRecoverTheStoredCanonicalJoints) {
  PR_NEED_DATA();
  Sequence s = sequence_from(test::humanml3d_clip(), 0.8, Vec3(3, 0.2, -5), false);
  const Sequence world = s;
  FeatureEncoder().encode(s);
  ASSERT_TRUE(s.canonical);
  ASSERT_EQ(s.features.size(), 100u * 263);
  motion::Features f = Eigen::Map<motion::Features>(s.features.data(), 100, 263);
  const motion::Frames back = motion::features_to_joints(f);
  double err = 0;
  for (int t = 0; t < 100; ++t)
    for (int j = 0; j < 22; ++j) err = std::max(err, (back[t][j] - s.joints[t + 1][j]).norm());
  EXPECT_LT(err, 1e-9);
  // Canonical: frame s at the xz origin facing +Z, floor of frames s..e+1 at y = 0.
  EXPECT_NEAR(s.joints[1][0].x(), 0, 1e-12);
  EXPECT_NEAR(s.joints[1][0].z(), 0, 1e-12);
  double floor = 1e9;
  for (std::size_t t = 1; t < s.joints.size(); ++t)
    for (const auto& j : s.joints[t]) floor = std::min(floor, j.y());
  EXPECT_NEAR(floor, 0, 1e-12);
  // The transform maps the world target and frames.
  motion::Canonical c{s.canonical_transform[0], s.canonical_transform[1], s.canonical_transform[2],
                      {s.canonical_transform[3], s.canonical_transform[4], s.canonical_transform[5], s.canonical_transform[6]}};
  EXPECT_LT((c.point(world.event.target.center) - s.event.target.center).norm(), 1e-12);
  EXPECT_LT((c.point(world.joints[0][20]) - s.joints[0][20]).norm(), 1e-12);
}

TEST(FeatureEncoder, ConditionsFollowTheLayout) {
  PR_NEED_DATA();
  Sequence s = sequence_from(test::humanml3d_clip(), -0.3, Vec3(1, 0, 1), false);
  FeatureEncoder().encode(s);
  ASSERT_EQ(s.conditions.size(), 201u);
  for (int j = 0; j < 22; ++j)
    for (int k = 0; k < 3; ++k) {
      EXPECT_DOUBLE_EQ(s.conditions[3 * j + k], s.joints[1][j][k]);                        // x¹
      EXPECT_DOUBLE_EQ(s.conditions[66 + 3 * j + k], s.joints[1][j][k] - s.joints[0][j][k]);  // x¹ − x⁰
      EXPECT_DOUBLE_EQ(s.conditions[132 + 3 * j + k], s.joints[100][j][k]);                 // x^N
    }
  for (int k = 0; k < 3; ++k) EXPECT_DOUBLE_EQ(s.conditions[198 + k], s.event.target.center[k]);
}

TEST(FeatureEncoder, InvariantToWhereAndWhichWayTheRecordingWas) {
  PR_NEED_DATA();
  Sequence a = sequence_from(test::humanml3d_clip(), 0.0, Vec3::Zero(), true), b = sequence_from(test::humanml3d_clip(), 2.5, Vec3(-7, 1.5, 4), true);
  FeatureEncoder enc;
  enc.encode(a);
  enc.encode(b);
  double df = 0, dc = 0;
  for (std::size_t i = 0; i < a.features.size(); ++i) df = std::max(df, std::abs(a.features[i] - b.features[i]));
  for (std::size_t i = 0; i < a.conditions.size(); ++i) dc = std::max(dc, std::abs(a.conditions[i] - b.conditions[i]));
  EXPECT_LT(df, 1e-9);
  EXPECT_LT(dc, 1e-9);
  // The box target stays a box around the mapped corners.
  EXPECT_TRUE(b.event.target.has_box);
  EXPECT_TRUE((b.event.target.center - a.event.target.center).norm() < 1e-9);
}

TEST(FeatureEncoder, PassesOtherMessagesAndMotionlessSequences) {
  Sequence none;
  none.id = "n";
  none.n_frames = 0;
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<FeatureEncoder>());
  auto out = test::run_nodes({test::env(StreamInfo{}), test::env(none), test::env(EndOfStream{})}, std::move(nodes));
  ASSERT_EQ(out.size(), 3u);
  EXPECT_FALSE(out[1].get<Sequence>()->canonical);
  EXPECT_EQ(out[2].get<EndOfStream>()->counters.at("feature_encoder.encoded"), 0);
}

TEST(FeatureEncoder, WriterStoresFeaturesConditionsAndStats) {
  PR_NEED_DATA();
  const std::string out = test::temp_dir("encoder_writer") + "/ds";
  Params p;
  p.set("out", out);
  p.set("print", "false");
  DatasetWriter w(p);
  struct Null : Emitter {
    void emit(Envelope) override {}
  } null;
  StreamInfo info;
  info.dataset = "d";
  info.recording = "r";
  w.process(test::env(info), null);
  Sequence s = sequence_from(test::humanml3d_clip(), 0.5, Vec3(2, 0, 3), true);
  FeatureEncoder().encode(s);
  w.process(test::env(s), null);
  w.finish(null);
  auto f = read_npy(out + "/features/x.npy");
  ASSERT_EQ(f.shape, (std::vector<std::size_t>{100, 263}));
  EXPECT_NEAR(f.data[3], s.features[3], 1e-6);
  auto c = read_npy(out + "/conditions/x.npy");
  ASSERT_EQ(c.shape, (std::vector<std::size_t>{201}));
  auto mean = read_npy(out + "/Mean.npy"), sd = read_npy(out + "/Std.npy");
  ASSERT_EQ(mean.shape, (std::vector<std::size_t>{263}));
  double m3 = 0;
  for (int r = 0; r < 100; ++r) m3 += s.features[r * 263 + 3];
  EXPECT_NEAR(mean.data[3], m3 / 100, 1e-5);
  EXPECT_FLOAT_EQ(static_cast<float>(sd.data[4]), static_cast<float>(sd.data[66]));  // grouped
  auto index = nlohmann::json::parse(test::read_text(out + "/index.json"));
  EXPECT_EQ(index["sequences"][0]["frame"], "canonical");
  EXPECT_EQ(index["conditions_layout"]["goal_pose"][0], 132);
  // The stored joints are the canonical frames s..e.
  auto j = read_npy(out + "/joints/x.npy");
  EXPECT_NEAR(j.data[0], 0.0, 1e-6);  // pelvis x of frame s
}

}  // namespace feature_encoder_test
}  // namespace pr
