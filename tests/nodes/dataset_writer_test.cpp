// dataset_writer: a complete folder or none; index.json fields; numpy-loadable joints; splits.
#include "nodes/dataset_writer.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "nodes/io/npy.hpp"
#include "util/test_util.hpp"

namespace fs = std::filesystem;

namespace pr {
namespace dataset_writer_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

Sequence seq(const std::string& rec, int k, int frames) {
  Sequence s;
  s.dataset = "d";
  s.recording = rec;
  s.event.t_event = (10 + k) * 1'000'000'000LL;
  s.event.key = std::to_string(k);
  s.event.object = "mug";
  s.event.target = Target::box(Vec3(0, 0, 0), Vec3(0.1, 0.1, 0.1));
  s.id = "d_" + rec + "_" + std::to_string(k) + "_pick";
  s.t_prime = s.event.t_event - 3'000'000'000LL;
  s.prime_kind = "hit";
  s.first_frame = 100;
  s.prime_frame = 40;
  s.n_frames = frames;
  for (int f = 0; f < frames + 2; ++f) {
    BodyPose p;
    for (int j = 0; j < kBodyJoints; ++j) p[j] = Vec3(0.01 * f, j * 0.05, 0);
    s.joints.push_back(p);
  }
  s.text = "The person moves across and picks an object.";
  return s;
}

StreamInfo info(const std::string& rec) {
  StreamInfo s;
  s.dataset = "d";
  s.recording = rec;
  return s;
}

TEST(DatasetWriter, WritesACompleteFolder) {
  const std::string out = test::temp_dir("writer") + "/ds";
  Params p;
  p.set("out", out);
  p.set("print", "false");
  DatasetWriter w(p);
  SequentialPipeline dummy({});
  struct Null : Emitter { void emit(Envelope) override {} } null;
  w.process(test::env(info("r1"), 1), null);
  w.process(test::env(seq("r1", 1, 50), 1), null);
  w.process(test::env(seq("r1", 2, 0), 1), null);  // no motion
  w.process(test::env(Discard{Event{}, "prime_detector", "not primed"}, 1), null);
  w.process(test::env(ErrorReport{"reader", "f.csv:3", "bad row", false}, 1), null);
  w.process(test::env(EndOfStream{"r1", false, {{"x.count", 3}}}, 1), null);
  EXPECT_FALSE(fs::exists(out));  // nothing appears before the end
  w.finish(null);
  ASSERT_TRUE(fs::exists(out + "/index.json"));
  for (const auto& e : fs::directory_iterator(fs::path(out).parent_path()))
    EXPECT_EQ(e.path().filename().string().find(".partial"), std::string::npos);
  auto index = nlohmann::json::parse(test::read_text(out + "/index.json"));
  ASSERT_EQ(index["sequences"].size(), 2u);
  const auto& s = index["sequences"][0];
  for (const char* k : {"id", "dataset", "recording", "object", "action", "t_event", "t_prime", "prime_frame", "n_frames",
                        "target", "split", "text"})
    EXPECT_TRUE(s.contains(k)) << k;
  EXPECT_EQ(s["n_frames"], 50);
  EXPECT_EQ(s["action"], "pick");
  EXPECT_DOUBLE_EQ(s["t_event"].get<double>(), 11.0);
  EXPECT_DOUBLE_EQ(s["t_prime"].get<double>(), 8.0);
  EXPECT_EQ(s["target"]["min"].size(), 3u);
  EXPECT_EQ(index["sequences"][1]["n_frames"], 0);
  EXPECT_FALSE(index["sequences"][1].contains("joints"));
  EXPECT_EQ(index["discarded"]["not primed"], 1);
  EXPECT_EQ(index["error_count"], 1);
  EXPECT_EQ(index["recordings"][0]["counters"]["x.count"], 3);
  // joints/<id>.npy: frames s..e, (N,22,3) float32.
  auto a = read_npy(out + "/joints/d_r1_1_pick.npy");
  EXPECT_EQ(a.dtype, "<f4");
  ASSERT_EQ(a.shape, (std::vector<std::size_t>{50, 22, 3}));
  EXPECT_NEAR(a.data[0], 0.01, 1e-7);  // frame s = joints[1]
  auto c = read_npy(out + "/context/d_r1_1_pick.npy");
  ASSERT_EQ(c.shape, (std::vector<std::size_t>{2, 22, 3}));
  EXPECT_FALSE(fs::exists(out + "/joints/d_r1_2_pick.npy"));
  auto stats = nlohmann::json::parse(test::read_text(out + "/stats.json"));
  EXPECT_EQ(stats["datasets"]["d"]["sequences"], 2);
  EXPECT_NEAR(stats["datasets"]["d"]["duration_s"]["mean"].get<double>(), 49 / 20.0, 1e-12);
  EXPECT_NEAR(stats["datasets"]["d"]["prime_gap_s"]["mean"].get<double>(), 3.0, 1e-12);
  EXPECT_NE(w.table().find("| d | 2 |"), std::string::npos);
}

TEST(DatasetWriter, AnUnfinishedRunLeavesNoFolder) {
  const std::string root = test::temp_dir("writer_abort");
  {
    Params p;
    p.set("out", root + "/ds");
    DatasetWriter w(p);
    struct Null : Emitter { void emit(Envelope) override {} } null;
    w.process(test::env(info("r1"), 1), null);
    w.process(test::env(seq("r1", 1, 10), 1), null);
  }  // destroyed without finish (a crashed run)
  EXPECT_TRUE(fs::is_empty(root));
}

TEST(DatasetWriter, ReplacesAnOlderDatasetOnlyWhenComplete) {
  const std::string out = test::temp_dir("writer_replace") + "/ds";
  fs::create_directories(out);
  test::write_text(out + "/index.json", "old");
  Params p;
  p.set("out", out);
  p.set("print", "false");
  struct Null : Emitter { void emit(Envelope) override {} } null;
  {
    DatasetWriter w(p);
    w.process(test::env(seq("r1", 1, 10), 1), null);
  }
  EXPECT_EQ(test::read_text(out + "/index.json"), "old");
  DatasetWriter w(p);
  w.process(test::env(seq("r1", 1, 10), 1), null);
  w.finish(null);
  EXPECT_NE(test::read_text(out + "/index.json"), "old");
}

TEST(DatasetWriter, SplitIsSeededAndSeventyThirty) {
  std::vector<std::string> ids;
  for (int i = 0; i < 156; ++i) ids.push_back("video" + std::to_string(i));
  auto a = split_recordings(ids, 0, 0.7), b = split_recordings(ids, 0, 0.7), c = split_recordings(ids, 1, 0.7);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  int train = 0;
  for (const auto& [k, v] : a) train += v == "train";
  EXPECT_EQ(train, 109);  // HD-EPIC: 109 of 156 videos train
  std::reverse(ids.begin(), ids.end());
  EXPECT_EQ(split_recordings(ids, 0, 0.7), a);  // order of arrival does not matter
}

TEST(DatasetWriter, TableOneQuantities) {
  Sequence s = seq("r", 1, 21);
  s.joints[5][0] = Vec3(0.3, 0, 0.4);  // pelvis 0.5 m from the first frame (joints[1])
  s.joints[7][21] = s.joints[1][21] + Vec3(0, 0.6, 0);
  auto st = sequence_stats(s);
  EXPECT_NEAR(st.duration_s, 1.0, 1e-12);
  EXPECT_NEAR(st.prime_gap_s, 3.0, 1e-12);
  EXPECT_NEAR(st.body_movement_m, (Vec3(0.3, 0, 0.4) - s.joints[1][0]).norm(), 1e-12);
  EXPECT_NEAR(st.hand_movement_m, 0.6, 1e-12);
}

}  // namespace dataset_writer_test
}  // namespace pr
