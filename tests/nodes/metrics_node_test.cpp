// metrics node: evaluates the test split of the stream (the dataset_writer's split), fits θ₀ on
// the training recordings' gaze, forwards everything; and agrees with `primereach evaluate`.
#include "nodes/metrics.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "nodes/dataset_writer.hpp"
#include "nodes/io/npy.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr {
namespace metrics_node_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

constexpr double kDeg = M_PI / 180;

// A canonical sequence of 20 frames (plus s−1 and e+1) walking along +Z, gaze 12° above f⁰.
Sequence sequence(const std::string& recording, int index) {
  Sequence s;
  s.id = recording + "_" + std::to_string(index);
  s.dataset = "d";
  s.recording = recording;
  s.n_frames = 20;
  s.prime_frame = 5;
  s.canonical = true;
  s.event.action = Action::kPick;
  s.event.target = Target::point(Vec3(0.3, 1.0, 1.0));
  for (int f = -1; f <= 20; ++f) {
    BodyPose p;
    const double z = 0.05 * f;
    for (auto& j : p) j = Vec3(0, 1.0, z);
    p[0] = Vec3(0, 0.9, z);
    p[12] = Vec3(0, 1.4, z), p[15] = Vec3(0, 1.6, z);
    p[16] = Vec3(0.2, 1.4, z), p[17] = Vec3(-0.2, 1.4, z);
    p[20] = Vec3(0.3, 1.0, z), p[21] = Vec3(-0.3, 1.0, z);
    s.joints.push_back(p);
  }
  for (int f = 0; f < 20; ++f)
    for (double v : {0.0, std::sin(12 * kDeg), std::cos(12 * kDeg)}) s.gaze.push_back(v);
  return s;
}

StreamInfo info(const std::string& recording) {
  StreamInfo i;
  i.dataset = "d";
  i.recording = recording;
  return i;
}

TEST(MetricsNode, EvaluatesTheTestSplitWithThetaFromTheTrainingGaze) {
  const std::string d = test::temp_dir("metrics_node");
  const auto split = split_recordings({"r1", "r2"}, 0, 0.5);
  const std::string train = split.at("r1") == "train" ? "r1" : "r2", test = train == "r1" ? "r2" : "r1";
  // Predictions: an exact copy for one test sequence, a wrong shape for the other.
  fs::create_directories(d + "/pred");
  auto write_pred = [&](const Sequence& s, std::size_t frames) {
    std::vector<float> v;
    for (std::size_t f = 1; f <= frames; ++f)
      for (const auto& j : s.joints[f])
        for (int k = 0; k < 3; ++k) v.push_back(static_cast<float>(j[k]));
    write_npy_f32(d + "/pred/" + s.id + ".npy", {frames, 22, 3}, v.data());
  };
  write_pred(sequence(test, 0), 20);
  write_pred(sequence(test, 1), 19);

  Params p;
  p.set("out", d + "/res");
  p.set("pred", d + "/pred");
  p.set("condition", "goal-pose");
  p.set("train_fraction", "0.5");
  p.set("print", "false");
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<MetricsNode>(p));
  std::vector<Envelope> in = {test::env(info("r1"), 1), test::env(info("r2"), 2)};
  for (int i = 0; i < 2; ++i) {
    in.push_back(test::env(sequence("r1", i), 1));
    in.push_back(test::env(sequence("r2", i), 2));
  }
  in.push_back(test::env(EndOfStream{}, 1));
  in.push_back(test::env(EndOfStream{}, 2));
  const auto out = test::run_nodes(in, std::move(nodes));
  EXPECT_EQ(test::payloads<Sequence>(out).size(), 4u);  // forwarded

  const json m = test::read_json(d + "/res/metrics.json");
  EXPECT_EQ(m["theta0"]["d"]["source"], "fitted");
  EXPECT_NEAR(m["theta0"]["d"]["deg"].get<double>(), -12.0, 1e-9);
  EXPECT_EQ(m["theta0"]["d"]["gaze_frames"], 40u);  // the training recording's two sequences
  ASSERT_EQ(m["per_sequence"].size(), 3u);          // 2 ground truth + 1 prediction, test split only
  for (const json& r : m["per_sequence"]) EXPECT_EQ(r["id"].get<std::string>().substr(0, 2), test);
  json pred_row;
  for (const json& a : m["aggregate"])
    if (a["method"] == "pred") pred_row = a;
  ASSERT_FALSE(pred_row.is_null());
  EXPECT_EQ(pred_row["n"], 1u);
  EXPECT_EQ(pred_row["skipped"], 1u);
  EXPECT_NEAR(pred_row["mpjpe"].get<double>(), 0.0, 1e-6);  // float32 copy
  EXPECT_EQ(pred_row["condition"], "goal-pose");
  EXPECT_EQ(m["skipped"][0]["reason"].get<std::string>().find("19 frames") != std::string::npos, true);
}

// A generator node upstream: its GeneratedSequences are scored as the method's rows, whether they
// come before or after their sequence; bad ones are skipped with the reason; the split applies.
TEST(MetricsNode, ScoresGeneratedSequencesFromTheStream) {
  const std::string d = test::temp_dir("metrics_node_generated");
  const auto split = split_recordings({"r1", "r2"}, 0, 0.5);
  const std::string train = split.at("r1") == "train" ? "r1" : "r2", test = train == "r1" ? "r2" : "r1";
  auto generated = [](const Sequence& s, std::size_t frames) {
    GeneratedSequence g;
    g.id = s.id;
    g.dataset = s.dataset;
    g.recording = s.recording;
    g.method = "gen";
    g.condition = "object-location";
    g.joints.assign(s.joints.begin() + 1, s.joints.begin() + 1 + static_cast<std::ptrdiff_t>(frames));
    return g;
  };
  Params p;
  p.set("out", d + "/res");
  p.set("train_fraction", "0.5");
  p.set("print", "false");
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<MetricsNode>(p));
  const StreamId ts = test == "r1" ? 1 : 2, tr = test == "r1" ? 2 : 1;
  GeneratedSequence unknown = generated(sequence(test, 0), 20);
  unknown.id = "nobody";
  std::vector<Envelope> in = {test::env(info("r1"), 1), test::env(info("r2"), 2),
                              test::env(generated(sequence(test, 0), 20), ts),  // before its sequence
                              test::env(sequence(test, 0), ts),
                              test::env(sequence(test, 1), ts),
                              test::env(generated(sequence(test, 1), 19), ts),  // a frame short
                              test::env(sequence(train, 0), tr),
                              test::env(generated(sequence(train, 0), 20), tr),  // the training split
                              test::env(unknown, ts),
                              test::env(EndOfStream{}, 1),
                              test::env(EndOfStream{}, 2)};
  const auto out = test::run_nodes(in, std::move(nodes));
  EXPECT_EQ(test::payloads<GeneratedSequence>(out).size(), 4u);  // forwarded

  const json m = test::read_json(d + "/res/metrics.json");
  json row;
  for (const json& a : m["aggregate"])
    if (a["method"] == "gen" && a["dataset"] == "d") row = a;
  ASSERT_FALSE(row.is_null()) << m["aggregate"].dump();
  EXPECT_EQ(row["n"], 1u);
  EXPECT_EQ(row["skipped"], 1u);
  EXPECT_NEAR(row["mpjpe"].get<double>(), 0.0, 1e-12);
  EXPECT_EQ(row["condition"], "object-location");
  bool listed = false;
  for (const json& k : m["methods"]) listed |= k["method"] == "gen" && k["pred"] == "generator node" && k["skipped"] == 1;
  EXPECT_TRUE(listed) << m["methods"].dump();
}

TEST(MetricsNode, RejectsBadParameters) {
  Params p;
  p.set("out", "x");
  p.set("theta0", "up");
  EXPECT_THROW(MetricsNode{p}, ConfigError);
  Params q;
  q.set("out", "x");
  q.set("pred", "/nonexistent/pred");
  EXPECT_THROW(MetricsNode{q}, ConfigError);
}

TEST(MetricsNode, InTheCurationGraphMatchesTheEvaluateCommand) {
  std::string paths;
  for (int s = 1; s <= 4; ++s) paths += " " + test::scenario("metrics_rec" + std::to_string(s), 90, 5, 10 + s);
  const std::string d = test::temp_dir("metrics_graph");
  ASSERT_EQ(test::run_binary("curate --format adt" + paths + " --out " + d + "/ds --eval " + d + "/node", d + "/1.log"), 0)
      << test::read_text(d + "/1.log");
  ASSERT_EQ(test::run_binary("evaluate --dataset " + d + "/ds --out " + d + "/cmd", d + "/2.log"), 0)
      << test::read_text(d + "/2.log");
  const json node = test::read_json(d + "/node/metrics.json"), cmd = test::read_json(d + "/cmd/metrics.json");
  EXPECT_NEAR(node["theta0"]["generated"]["rad"].get<double>(), cmd["theta0"]["generated"]["rad"].get<double>(), 1e-6);
  // The same ground-truth rows, sequence by sequence (the command adds Static after them).
  std::vector<json> node_rows, cmd_rows;
  for (const json& r : node["per_sequence"]) node_rows.push_back(r);
  for (const json& r : cmd["per_sequence"])
    if (r["method"] == "Ground truth") cmd_rows.push_back(r);
  ASSERT_EQ(node_rows.size(), cmd_rows.size());
  ASSERT_GT(node_rows.size(), 0u);
  for (std::size_t i = 0; i < node_rows.size(); ++i) {
    EXPECT_EQ(node_rows[i]["id"], cmd_rows[i]["id"]);
    for (const char* k : {"prime_success", "reach_success", "loc_err"}) EXPECT_EQ(node_rows[i][k], cmd_rows[i][k]) << k;
    if (!cmd_rows[i]["foot_skating"].is_null()) {
      EXPECT_NEAR(node_rows[i]["foot_skating"].get<double>(), cmd_rows[i]["foot_skating"].get<double>(), 1e-9);
    }
  }
}

}  // namespace metrics_node_test
}  // namespace pr
