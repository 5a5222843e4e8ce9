// joints2bvh: a BVH our reader (and Blender) reads back to the same joints, at the right rate.
#include "nodes/motion/bvh_export.hpp"

#include <gtest/gtest.h>

#include <filesystem>

#include "nodes/bvh_reader.hpp"
#include "nodes/io/npy.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace pr::motion {
namespace bvh_export_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

std::vector<BodySample> read_back(const std::string& path) {
  Params p;
  p.set("path", path);
  auto recs = open_bvh(p);
  EXPECT_EQ(recs[0].info.dataset, "primereach");
  return test::samples<BodyBatch>(test::read_all(recs[0]));
}

TEST(BvhExport, HumanMl3dMotionComesBackExactly) {
  if (!test::has_data()) GTEST_SKIP();
  const Frames f = test::humanml3d_clip();
  const std::string path = test::temp_dir("bvh_export") + "/clip.bvh";
  write_bvh(path, f, 20.0);
  EXPECT_NE(test::read_text(path).find("Frame Time: 0.050000"), std::string::npos);
  const auto back = read_back(path);
  ASSERT_EQ(back.size(), f.size());
  EXPECT_EQ(back[1].t - back[0].t, 50'000'000);  // 20 fps
  double err = 0;
  for (std::size_t t = 0; t < f.size(); ++t)
    for (int j = 0; j < 22; ++j) err = std::max(err, (back[t].joints[j] - f[t][j]).norm());
  EXPECT_LT(err, 1e-4);  // rigid HumanML3D bones: only the 6-decimal printing remains
  std::printf("HumanML3D clip through BVH and back: max joint error %.2e m\n", err);
}

TEST(BvhExport, MocapWithDriftingBonesComesBackWithinMillimetres) {
  if (!test::has_data()) GTEST_SKIP();
  Params p;
  p.set("path", test::data_dir() + "/mocap/cmu/131_01.bvh");
  auto recs = open_bvh(p);
  const auto body = test::samples<BodyBatch>(test::read_all(recs[0]));
  Frames f;
  for (std::size_t i = 0; i < body.size(); i += 6) f.push_back(body[i].joints);
  const std::string path = test::temp_dir("bvh_export_cmu") + "/cmu.bvh";
  write_bvh(path, f, 20.0);
  const auto back = read_back(path);
  ASSERT_EQ(back.size(), f.size());
  double err = 0;
  for (std::size_t t = 0; t < f.size(); ++t)
    for (int j = 0; j < 22; ++j) err = std::max(err, (back[t].joints[j] - f[t][j]).norm());
  EXPECT_LT(err, 0.02);
  std::printf("CMU 131_01 (22 mapped joints) through BVH and back: max joint error %.2e m\n", err);
}

TEST(BvhExport, RefusesNothing) {
  EXPECT_THROW(to_bvh({}), std::invalid_argument);
  EXPECT_THROW(to_bvh(Frames(2), 0), std::invalid_argument);
}

// The four commands on files, through the binary.
TEST(MotionCommands, FeaturesJointsAndBvhFromTheCommandLine) {
  if (!test::has_data()) GTEST_SKIP();
  const std::string d = test::temp_dir("motion_cli");
  const std::string clip = test::data_dir() + "/humanml3d/new_joints/012314.npy";
  ASSERT_EQ(test::run_binary("features " + clip + " " + d + "/f.npy", d + "/1.log"), 0);
  auto f = read_npy(d + "/f.npy");
  EXPECT_EQ(f.shape, (std::vector<std::size_t>{169, 263}));
  ASSERT_EQ(test::run_binary("joints " + d + "/f.npy " + d + "/j.npy", d + "/2.log"), 0);
  auto j = read_npy(d + "/j.npy");
  auto ref = read_npy(clip);
  EXPECT_EQ(j.shape, (std::vector<std::size_t>{169, 22, 3}));
  double err = 0;
  for (std::size_t i = 0; i < j.size(); ++i) err = std::max(err, std::abs(j.data[i] - ref.data[i]));
  EXPECT_LT(err, 1e-4);  // HumanML3D clips are canonical already
  ASSERT_EQ(test::run_binary("joints2bvh " + clip + " " + d + "/c.bvh", d + "/3.log"), 0);
  ASSERT_EQ(test::run_binary("bvh2joints " + d + "/c.bvh " + d + "/c.npy", d + "/4.log"), 0);
  EXPECT_EQ(read_npy(d + "/c.npy").shape, (std::vector<std::size_t>{170, 22, 3}));
  const std::string bandai = test::data_dir() + "/mocap/bandai/dataset-1/data/dataset-1_bow_active_001.bvh";
  ASSERT_EQ(test::run_binary("bvh2joints " + bandai + " " + d + "/b.npy --fps 20", d + "/5.log"), 0);
  EXPECT_EQ(read_npy(d + "/b.npy").shape[1], 22u);
}

TEST(MotionCommands, BadFilesGiveClearErrors) {
  const std::string d = test::temp_dir("motion_cli_bad");
  test::write_text(d + "/bad.npy", "not numpy");
  EXPECT_EQ(test::run_binary("features " + d + "/bad.npy " + d + "/o.npy", d + "/1.log"), 65);
  EXPECT_NE(test::read_text(d + "/1.log").find("bad.npy"), std::string::npos);
  std::vector<float> wrong(10 * 263, 0.f);
  write_npy_f32(d + "/wrong.npy", {10, 263}, wrong.data());
  EXPECT_EQ(test::run_binary("features " + d + "/wrong.npy " + d + "/o.npy", d + "/2.log"), 65);
  EXPECT_NE(test::read_text(d + "/2.log").find("(T, 22, 3)"), std::string::npos);
  std::vector<float> nan(4 * 22 * 3, std::nanf(""));
  write_npy_f32(d + "/nan.npy", {4, 22, 3}, nan.data());
  EXPECT_EQ(test::run_binary("features " + d + "/nan.npy " + d + "/o.npy", d + "/3.log"), 65);
  EXPECT_NE(test::read_text(d + "/3.log").find("not finite"), std::string::npos);
  test::write_text(d + "/bad.bvh", "HIERARCHY\nROOT x\n{\n  OFFSET 0 0\n");
  EXPECT_EQ(test::run_binary("bvh2joints " + d + "/bad.bvh " + d + "/o.npy", d + "/4.log"), 65);
  EXPECT_NE(test::read_text(d + "/4.log").find("bad.bvh"), std::string::npos);
  EXPECT_FALSE(std::filesystem::exists(d + "/o.npy"));
}

TEST(MotionCommands, BandaiSummaryFindsPlausibleBodies) {
  if (!test::has_data()) GTEST_SKIP();
  const std::string d = test::temp_dir("motion_cli_summary");
  ASSERT_EQ(test::run_binary("bvh2joints --summary " + test::data_dir() + "/mocap/bandai/dataset-1/data", d + "/s.log"), 0);
  const std::string log = test::read_text(d + "/s.log");
  EXPECT_NE(log.find("174 files, 174 with left joints on the left"), std::string::npos) << log.substr(log.size() - 300);
}

}  // namespace bvh_export_test
}  // namespace pr::motion
