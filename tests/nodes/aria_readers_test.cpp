// The bundled Aria samples are read and projected without error, with their quirks handled:
// gaze starting before the trajectory, empty depth columns, w-first vs w-last quaternions, the
// vergence schema (also under a legacy-looking name in HOT3D), HOT3D ground truth on its own clock.
#include <gtest/gtest.h>

#include <filesystem>

#include "nodes/adt_reader.hpp"
#include "nodes/gaze_projector.hpp"
#include "nodes/hot3d_reader.hpp"
#include "nodes/mps_reader.hpp"
#include "nodes/readers/aria_csv.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace aria_readers_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

Params path_params(const std::string& p) {
  Params params;
  params.set("path", p);
  return params;
}

std::vector<Envelope> project(std::vector<Envelope> in) {
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<GazeProjector>());
  return test::run_nodes(in, std::move(nodes));
}

const std::map<std::string, std::int64_t>& counters(const std::vector<Envelope>& out) {
  static std::map<std::string, std::int64_t> empty;
  auto eos = test::payloads<EndOfStream>(out);
  return eos.empty() ? empty : eos.back()->counters;
}

TEST(AdtReader, ReadsTheSampleAndProjectsEveryGazeSample) {
  PR_NEED_DATA();
  auto recs = open_adt(path_params(test::data_dir() + "/aria/adt_test"));
  ASSERT_EQ(recs.size(), 1u);
  EXPECT_EQ(recs[0].info.dataset, "adt");
  EXPECT_TRUE(recs[0].info.has_body && recs[0].info.has_objects && recs[0].info.has_gaze);
  auto in = test::read_all(recs[0]);
  EXPECT_TRUE(test::payloads<ErrorReport>(in).empty());
  EXPECT_EQ(test::samples<PoseBatch>(in).size(), 6u);
  EXPECT_EQ(test::samples<GazeSampleBatch>(in).size(), 6u);
  EXPECT_EQ(test::samples<BodyBatch>(in).size(), 20u);
  EXPECT_EQ(test::samples<ObjectStateBatch>(in).size(), 574u);  // 304 static rows + 45 × 6
  // ADT gaze sits 3 µs before each trajectory row: all six are projected (none extrapolated).
  auto out = project(in);
  EXPECT_EQ(test::samples<GazeRayBatch>(out).size(), 6u);
  EXPECT_EQ(counters(out).at("gaze_projector.gaze_dropped_before_trajectory"), 0);
  // depth 0 in the first row means unknown.
  EXPECT_TRUE(std::isnan(test::samples<GazeSampleBatch>(in)[0].depth_m));
  EXPECT_NEAR(test::samples<GazeSampleBatch>(in)[1].depth_m, 0.511755, 1e-9);
  // Gaze points down and forward in the Y-up scene (pitch −0.6 rad).
  EXPECT_LT(test::samples<GazeRayBatch>(out)[0].dir.y(), -0.5);
}

TEST(AdtReader, ObjectsBoxesAndWFirstQuaternions) {
  PR_NEED_DATA();
  auto recs = open_adt(path_params(test::data_dir() + "/aria/adt_test"));
  auto in = test::read_all(recs[0]);
  auto catalogue = test::payloads<ObjectInfoBatch>(in);
  ASSERT_EQ(catalogue.size(), 1u);
  int dynamic = 0, boxed = 0;
  for (const auto& o : catalogue[0]->objects) {
    dynamic += o.is_dynamic;
    boxed += o.has_box;
    if (o.has_box) {
      EXPECT_TRUE((o.box_max - o.box_min).minCoeff() >= 0);
    }
  }
  EXPECT_EQ(dynamic, 45);
  EXPECT_GT(boxed, 300);
  // First row of scene_objects.csv: q_wo_w = 0.7233 is the real part (w first).
  auto states = test::samples<ObjectStateBatch>(in);
  auto it = std::find_if(states.begin(), states.end(), [](const ObjectState& s) { return s.uid == 5691266090916432ull; });
  ASSERT_NE(it, states.end());
  EXPECT_NEAR(it->world_T_object.q.w(), 0.72332507116672, 1e-6);
  EXPECT_NEAR(it->world_T_object.q.z(), -0.69050653356677, 1e-6);
}

TEST(AdtReader, BodyMapsToTwentyTwoPlausibleJoints) {
  PR_NEED_DATA();
  auto recs = open_adt(path_params(test::data_dir() + "/aria/adt_test"));
  auto body = test::samples<BodyBatch>(test::read_all(recs[0]));
  ASSERT_FALSE(body.empty());
  const BodyPose& b = body[0].joints;
  const double height = b[15].y() - std::min(b[10].y(), b[11].y());
  EXPECT_GT(height, 1.3);
  EXPECT_LT(height, 2.0);
  EXPECT_GT(b[15].y(), b[12].y());  // head above neck
  EXPECT_GT(b[12].y(), b[0].y());   // neck above pelvis
  EXPECT_TRUE(((b[3] + b[9]) * 0.5 - b[6]).norm() < 1e-12);  // spine2 = mid(Ab, Chest)
}

TEST(MpsReader, GazeBeforeTheTrajectoryIsDroppedAndCounted) {
  PR_NEED_DATA();
  auto recs = open_mps(path_params(test::data_dir() + "/aria/mps_sample"));
  ASSERT_EQ(recs.size(), 1u);
  EXPECT_EQ(recs[0].info.world_up, 'z');
  auto in = test::read_all(recs[0]);
  EXPECT_TRUE(test::payloads<ErrorReport>(in).empty());
  auto gaze = test::samples<GazeSampleBatch>(in);
  ASSERT_EQ(gaze.size(), 123u);
  EXPECT_TRUE(std::isnan(gaze[0].depth_m));  // legacy file: empty depth column
  auto out = project(in);
  // Gaze starts 0.7 s (7 samples at 10 Hz) before the 1 kHz trajectory; 2 are after its end.
  EXPECT_EQ(counters(out).at("gaze_projector.gaze_dropped_before_trajectory"), 7);
  EXPECT_EQ(counters(out).at("gaze_projector.gaze_dropped_after_trajectory"), 2);
  EXPECT_EQ(test::samples<GazeRayBatch>(out).size(), 114u);
  for (const auto& r : test::samples<GazeRayBatch>(out)) EXPECT_NEAR(r.dir.norm(), 1.0, 1e-12);
  // Wrist/palm poses: untracked rows (confidence −1) are marked invalid.
  auto hands = test::samples<HandBatch>(in);
  ASSERT_FALSE(hands.empty());
  EXPECT_FALSE(hands[0].left_valid);
}

TEST(MpsReader, VergenceAndGen2Schemas) {
  PR_NEED_DATA();
  std::string schema;
  auto v = open_eye_gaze(test::data_dir() + "/aria/mps_sample/eye_gaze_vergence/generalized_gaze.csv", &schema);
  EXPECT_EQ(schema, "vergence");
  Envelope e;
  ASSERT_TRUE(v->next(e));
  const auto& s = e.get<GazeSampleBatch>()->samples[0];
  // Combined yaw = atan((tan l + tan r)/2) from the first row; depth from the file.
  const double yaw = std::atan(0.5 * (std::tan(0.801510214805603) + std::tan(0.7736955881118774)));
  EXPECT_NEAR(std::atan(s.dir.x() / s.dir.z()), yaw, 1e-12);
  EXPECT_NEAR(s.depth_m, 1.598123690675182, 1e-12);
  auto g2 = open_eye_gaze(test::data_dir() + "/aria/gen2_mps_sample/eye_gaze/general_eye_gaze.csv", &schema);
  EXPECT_EQ(schema, "gen2");
  ASSERT_TRUE(g2->next(e));
  EXPECT_EQ(e.get<GazeSampleBatch>()->samples.size(), 5u);
  EXPECT_NEAR(std::atan(e.get<GazeSampleBatch>()->samples[0].dir.x() / e.get<GazeSampleBatch>()->samples[0].dir.z()),
              0.07778378224032466, 1e-12);
}

TEST(MpsReader, AnotherGazeFileByOption) {
  PR_NEED_DATA();
  Params p = path_params(test::data_dir() + "/aria/mps_sample");
  p.set("gaze", "eye_gaze_vergence/generalized_gaze.csv");
  auto recs = open_mps(p);
  auto gaze = test::samples<GazeSampleBatch>(test::read_all(recs[0]));
  ASSERT_FALSE(gaze.empty());
  EXPECT_FALSE(std::isnan(gaze[0].depth_m));  // the vergence file has depth
}

TEST(Hot3dReader, AlignsTheGroundTruthClockAndProjects) {
  PR_NEED_DATA();
  const std::string dir = test::data_dir() + "/hot3d/P0003_c701bd11";
  double residual = 1;
  const TimeNs offset = estimate_timecode_offset(dir + "/headset_trajectory.csv", dir + "/mps/slam/closed_loop_trajectory.csv",
                                                 &residual);
  // The first headset row is the closed-loop pose at 113585169151 µs; both clocks tick together.
  EXPECT_NEAR(static_cast<double>(offset), 113585169151000.0 - 56752108188860.0, 2e6);
  EXPECT_LT(residual, 1e-3);
  auto recs = open_hot3d(path_params(dir));
  ASSERT_EQ(recs.size(), 1u);
  auto in = test::read_all(recs[0]);
  EXPECT_TRUE(test::payloads<ErrorReport>(in).empty());
  auto objects = test::samples<ObjectStateBatch>(in);
  ASSERT_FALSE(objects.empty());
  // Object and hand times land inside the device-clock trajectory.
  auto poses = test::samples<PoseBatch>(in);
  EXPECT_GE(objects.front().t, poses.front().t - 1'000'000'000);
  EXPECT_LE(objects.back().t, poses.back().t + 1'000'000'000);
  auto hands = test::samples<HandBatch>(in);
  ASSERT_FALSE(hands.empty());
  EXPECT_TRUE(hands[0].left_valid && hands[0].right_valid);
  auto out = project(in);
  EXPECT_EQ(test::samples<GazeRayBatch>(out).size(), test::samples<GazeSampleBatch>(in).size());
  auto catalogue = test::payloads<ObjectInfoBatch>(in);
  ASSERT_EQ(catalogue.size(), 1u);
  bool named = false;
  for (const auto& o : catalogue[0]->objects) named |= o.name == "mug_white";
  EXPECT_TRUE(named);
}

TEST(AriaCsv, BadRowsAreReportedWithFileAndLineAndSkipped) {
  const std::string dir = test::temp_dir("aria_csv_bad");
  test::write_text(dir + "/eye.csv",
                   "tracking_timestamp_us,yaw_rads_cpf,pitch_rads_cpf,depth_m\n"
                   "100,0.1,0.1,1\n"
                   "200,nan,0.1,1\n"     // NaN
                   "300,0.1\n"           // too few fields
                   "50,0.1,0.1,1\n"      // backwards
                   "400,0.1,0.1,1\n"
                   "400,0.1,0.1,1\n"     // duplicate
                   "500,abc,0.1,1\n"     // not a number
                   "600,0.1,0.1,1\n"
                   "700,0.1");          // truncated last line
  auto src = open_eye_gaze(dir + "/eye.csv");
  std::vector<GazeSample> good;
  std::vector<std::string> errors;
  Envelope e;
  while (src->next(e)) {
    if (auto* b = e.get<GazeSampleBatch>()) good.insert(good.end(), b->samples.begin(), b->samples.end());
    if (auto* r = e.get<ErrorReport>()) errors.push_back(r->where + " " + r->message);
  }
  ASSERT_EQ(good.size(), 3u);
  EXPECT_EQ(good[2].t, 600'000);
  ASSERT_EQ(errors.size(), 6u);
  EXPECT_NE(errors[0].find("eye.csv:3"), std::string::npos);
  EXPECT_NE(errors[1].find("eye.csv:4"), std::string::npos);
  EXPECT_NE(errors[2].find("backwards"), std::string::npos);
  EXPECT_NE(errors[3].find("duplicate"), std::string::npos);
  EXPECT_NE(errors[4].find("eye.csv:8"), std::string::npos);
  EXPECT_NE(errors[5].find("eye.csv:10"), std::string::npos);
}

TEST(AdtReader, TruncatedSkeletonKeepsWhatWasRead) {
  PR_NEED_DATA();
  const std::string dir = test::temp_dir("adt_truncated");
  for (const auto& f : std::filesystem::directory_iterator(test::data_dir() + "/aria/adt_test"))
    if (f.is_regular_file()) std::filesystem::copy(f.path(), dir + "/" + f.path().filename().string());
  std::string skel = test::read_text(dir + "/Skeleton_T.json");
  test::write_text(dir + "/Skeleton_T.json", skel.substr(0, skel.size() / 2));
  auto recs = open_adt(path_params(dir));
  auto in = test::read_all(recs[0]);
  auto body = test::samples<BodyBatch>(in);
  EXPECT_GT(body.size(), 5u);
  EXPECT_LT(body.size(), 20u);
  auto errors = test::payloads<ErrorReport>(in);
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_NE(errors[0]->message.find("truncated"), std::string::npos);
  EXPECT_NE(errors[0]->where.find("Skeleton_T.json:"), std::string::npos);
}

// Issue 17's finding: one space inside a frame's joint arrays turned into '}' closed the frame
// early, and the stream then handed out the same empty element forever. Now the frames before the
// damage are kept, the error names the file and line, and the reader ends.
TEST(AdtReader, AStrayBraceInTheSkeletonEndsItWithANamedError) {
  PR_NEED_DATA();
  const std::string dir = test::temp_dir("adt_stray_brace");
  for (const auto& f : std::filesystem::directory_iterator(test::data_dir() + "/aria/adt_test"))
    if (f.is_regular_file()) std::filesystem::copy(f.path(), dir + "/" + f.path().filename().string());
  std::string skel = test::read_text(dir + "/Skeleton_T.json");
  const std::size_t at = skel.find("],\n        [\n          ", skel.size() / 5);  // inside a frame's arrays
  ASSERT_NE(at, std::string::npos);
  skel[at + 3] = '}';
  test::write_text(dir + "/Skeleton_T.json", skel);
  auto recs = open_adt(path_params(dir));
  auto in = test::read_all(recs[0]);
  auto body = test::samples<BodyBatch>(in);
  EXPECT_GT(body.size(), 0u);
  EXPECT_LT(body.size(), 20u);
  auto errors = test::payloads<ErrorReport>(in);
  ASSERT_GE(errors.size(), 1u);
  ASSERT_LE(errors.size(), 4u);  // the cut frame's own errors and the stream's: a few, not endless
  bool named = false;
  for (const auto& e : errors) named |= e->message.find("malformed JSON in the array 'frames'") != std::string::npos &&
                                        e->where.find("Skeleton_T.json:") != std::string::npos;
  EXPECT_TRUE(named);
}

}  // namespace aria_readers_test
}  // namespace pr
