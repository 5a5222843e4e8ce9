// Evaluation: aggregation, table order and files, θ₀ fitting, the dataset checksum; and the
// `primereach evaluate` command end to end on a dataset curated from generated recordings.
#include "nodes/eval/evaluation.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "nodes/eval/dataset_io.hpp"
#include "nodes/io/csv.hpp"
#include "nodes/io/npy.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr::eval {
namespace evaluation_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

constexpr double kDeg = M_PI / 180;

BodyPose upright(double x = 0) {
  BodyPose p;
  for (auto& j : p) j = Vec3(x, 1.0, 0);
  p[0] = Vec3(x, 0.9, 0);
  p[10] = Vec3(x + 0.1, 0.02, 0), p[11] = Vec3(x - 0.1, 0.02, 0);
  p[12] = Vec3(x, 1.4, 0), p[15] = Vec3(x, 1.6, 0);
  p[16] = Vec3(x + 0.2, 1.4, 0), p[17] = Vec3(x - 0.2, 1.4, 0);
  p[20] = Vec3(x + 0.3, 1.0, 0), p[21] = Vec3(x - 0.3, 1.0, 0);
  return p;
}

GroundTruth truth(const std::string& id, const std::string& dataset, int frames = 30) {
  GroundTruth g;
  g.id = id;
  g.dataset = dataset;
  g.action = "pick";
  g.prime_frame = 10;
  g.target = Vec3(0.3, 1.0, 0.05);  // 5 cm from the left wrist
  g.joints = Motion(frames, upright());
  return g;
}

TEST(Evaluation, AggregatesPerDatasetAndPooled) {
  Evaluation ev;
  const GroundTruth a = truth("a", "d1"), b = truth("b", "d1"), c = truth("c", "d2");
  Motion far = a.joints;
  for (auto& f : far)
    for (auto& j : f) j += Vec3(0, 0, 0.6);  // 0.6 m ahead: loc err, no reach, MPJPE 0.6
  ev.add("M", "goal-pose", a, far);
  ev.add("M", "goal-pose", b, b.joints);
  ev.skip("M", "goal-pose", c, "missing");
  ev.add(kGroundTruth, "ground-truth", c, c.joints);
  ev.set_theta0({}, Theta0{});
  ev.finalize();
  const Evaluation::Aggregate* m = ev.aggregate({"M", "goal-pose"}, "d1");
  ASSERT_NE(m, nullptr);
  EXPECT_EQ(m->n, 2u);
  EXPECT_DOUBLE_EQ(m->loc_err, 50.0);
  EXPECT_DOUBLE_EQ(m->reach_success, 50.0);
  EXPECT_NEAR(m->mpjpe, 0.3, 1e-12);
  EXPECT_NEAR(m->goal_mpjpe, 0.3, 1e-12);
  EXPECT_FALSE(m->foot_skating.has_value());  // neither moves its feet
  EXPECT_EQ(ev.aggregate({"M", "goal-pose"}, "d2")->skipped, 1u);
  EXPECT_EQ(ev.aggregate({"M", "goal-pose"}, "d2")->n, 0u);
  const Evaluation::Aggregate* all = ev.aggregate({"M", "goal-pose"}, "all");
  ASSERT_NE(all, nullptr);
  EXPECT_EQ(all->n, 2u);
  EXPECT_EQ(all->skipped, 1u);
  // The per-sequence rows carry 0/1 flags and metres; the skipped one is listed, not averaged.
  const json rows = ev.per_sequence_json();
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_EQ(rows[0]["method"], kGroundTruth);  // table order, then dataset and id
  EXPECT_EQ(rows[1]["id"], "a");
  EXPECT_EQ(rows[1]["loc_err"], 1);
  EXPECT_EQ(rows[1]["foot_skating"], nullptr);
  EXPECT_EQ(ev.skipped_json().size(), 1u);
  // The Markdown table shows "--" for undefined foot skating and the skipped count.
  const std::string md = ev.table_markdown();
  EXPECT_NE(md.find("| + Initial State & Goal Pose | M | 0.00 | 50.00 | 0.30 | 50.00 | 0.30 | -- | 0.00 | 0.00 | 2 |"), std::string::npos) << md;
  EXPECT_NE(md.find("Max Jump (ours) ↓ | Flips (ours) ↓ | n |"), std::string::npos) << md;
  EXPECT_NE(md.find("M (1 skipped)"), std::string::npos) << md;
}

TEST(Evaluation, ThresholdsRoundTripThroughMetricsJson) {
  MetricParams p;
  p.fps = 30, p.prime_delta_m = 0.3, p.prime_tau_s = 0.2, p.prime_sigma_s = 0.5, p.decel_epsilon = 1e-3;
  p.require_onset = true, p.reach_m = 0.12, p.loc_err_m = 0.4, p.contact_height_m = 0.06, p.skate_speed_mps = 0.6;
  const MetricParams q = thresholds_from_json(thresholds_to_json(p));
  EXPECT_EQ(thresholds_to_json(q), thresholds_to_json(p));
  EXPECT_EQ(q.reach_m, 0.12);
  EXPECT_TRUE(q.require_onset);
  // Missing keys keep the defaults; a wrong type is an error.
  EXPECT_EQ(thresholds_from_json(nlohmann::json::object()).reach_m, MetricParams{}.reach_m);
  EXPECT_THROW(thresholds_from_json(nlohmann::json{{"reach_m", "far"}}), nlohmann::json::exception);
}

TEST(Evaluation, MethodsInThePapersBlockOrder) {
  Evaluation ev;
  const GroundTruth g = truth("a", "d");
  ev.add("Mine", "custom", g, g.joints);
  ev.add("P&R", "object-location", g, g.joints);
  ev.add("MDM", "text", g, g.joints);
  ev.add("P&R", "goal-pose", g, g.joints);
  ev.add(kStatic, "none", g, g.joints);
  ev.add(kGroundTruth, "ground-truth", g, g.joints);
  ev.add("DNO", "object-location", g, g.joints);
  ev.finalize();
  std::vector<std::string> order;
  for (const auto& k : ev.methods()) order.push_back(k.method + "/" + k.condition);
  EXPECT_EQ(order, (std::vector<std::string>{"Ground truth/ground-truth", "Static/none", "MDM/text", "P&R/goal-pose",
                                             "P&R/object-location", "DNO/object-location", "Mine/custom"}));
  const std::string tex = ev.table_latex();
  EXPECT_NE(tex.find("\\toprule"), std::string::npos);
  EXPECT_NE(tex.find("\\multirow{2}{*}{+ Initial State \\& Object Loc.} & P\\&R"), std::string::npos) << tex;
  EXPECT_NE(tex.find("\\bottomrule"), std::string::npos);
}

TEST(Evaluation, ThetaChangesOnlyPrimeSuccess) {
  // A head that pitches down 20° toward a floor target over the first frames, then holds:
  // with θ₀ = 0 the (level) ray misses; calibrated by the offset it primes.
  GroundTruth g = truth("a", "d", 40);
  g.target = Vec3(0, 1.6 - 2 * std::tan(30 * kDeg), 2);  // 30° below the head, 2 m ahead
  for (int i = 0; i < 40; ++i) {
    const double pitch = 20 * kDeg * std::min(1.0, i / 15.0) * (2 - std::min(1.0, i / 15.0));
    const Eigen::AngleAxisd down(pitch, Vec3::UnitX());  // about +X (left): +Y tilts toward +Z
    g.joints[i][15] = g.joints[i][12] + down * Vec3(0, 0.2, 0);
  }
  for (double theta : {0.0, 10 * kDeg}) {
    Evaluation ev;
    ev.add(kGroundTruth, "ground-truth", g, g.joints);
    ev.set_theta0({{"d", Theta0{theta, "option", 0}}}, Theta0{});
    ev.finalize();
    EXPECT_EQ(ev.per_sequence_json()[0]["prime_success"], theta != 0 ? 1 : 0) << theta;
  }
}

TEST(Evaluation, Sha256AndDatasetChecksum) {
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  const std::string d = test::temp_dir("checksum");
  fs::create_directories(d + "/joints");
  std::ofstream(d + "/index.json") << "{}";
  std::ofstream(d + "/joints/b.npy") << "B";
  std::ofstream(d + "/joints/a.npy") << "A";
  // What `LC_ALL=C sha256sum index.json joints/*.npy | sha256sum` hashes.
  const std::string listing = sha256_hex("{}") + "  index.json\n" + sha256_hex("A") + "  joints/a.npy\n" +
                              sha256_hex("B") + "  joints/b.npy\n";
  EXPECT_EQ(dataset_checksum(d), sha256_hex(listing));
  std::ofstream(d + "/joints/a.npy") << "changed";
  EXPECT_NE(dataset_checksum(d), sha256_hex(listing));
}

// A hand-written dataset: one train and one test sequence, the train gaze 12° above f⁰.
std::string small_dataset(const std::string& name, bool with_gaze = true) {
  const std::string d = test::temp_dir(name);
  fs::create_directories(d + "/joints");
  fs::create_directories(d + "/gaze");
  json seqs = json::array();
  for (const std::string split : {"train", "test"}) {
    const std::string id = "s_" + split;
    std::vector<float> j, g;
    for (int f = 0; f < 20; ++f) {
      for (const auto& v : upright(0.01 * f))
        for (int k = 0; k < 3; ++k) j.push_back(static_cast<float>(v[k]));
      for (double v : {0.0, std::sin(12 * kDeg), std::cos(12 * kDeg)}) g.push_back(static_cast<float>(v));
    }
    write_npy_f32(d + "/joints/" + id + ".npy", {20, 22, 3}, j.data());
    json e = {{"id", id}, {"dataset", "hand"}, {"recording", split}, {"action", "pick"}, {"split", split},
              {"frame", "canonical"}, {"n_frames", 20}, {"prime_frame", 5},
              {"target", {{"center", {0.0, 1.0, 1.0}}}}, {"joints", "joints/" + id + ".npy"}};
    if (with_gaze) {
      write_npy_f32(d + "/gaze/" + id + ".npy", {20, 3}, g.data());
      e["gaze"] = "gaze/" + id + ".npy";
    }
    seqs.push_back(e);
  }
  seqs.push_back({{"id", "no_body"}, {"dataset", "hand"}, {"recording", "test"}, {"split", "test"}, {"n_frames", 0},
                  {"prime_frame", 40}, {"target", {{"center", {0.0, 1.0, 1.0}}}}});
  std::ofstream(d + "/index.json") << json{{"sequences", seqs}, {"split_seed", 0}}.dump();
  return d;
}

TEST(DatasetIo, FitsThetaOnTheTrainingGazeAndAveragesTheStaticPose) {
  const DatasetIndex idx = read_index(small_dataset("theta"));
  ASSERT_EQ(idx.sequences.size(), 3u);
  auto [per, fallback] = fit_theta0(idx, "train");
  ASSERT_EQ(per.count("hand"), 1u);
  EXPECT_NEAR(per["hand"].rad, -12 * kDeg, 1e-6);  // float32 storage
  EXPECT_EQ(per["hand"].frames, 20u);
  EXPECT_EQ(per["hand"].source, "fitted");
  EXPECT_EQ(fallback.source, "pooled");
  auto pose = mean_pose(idx, "train");
  ASSERT_TRUE(pose.has_value());
  EXPECT_EQ(pose->second, 20u);
  EXPECT_NEAR(pose->first[0].x(), 0.01 * 9.5, 1e-6);  // mean of x = 0.01·f over f = 0..19
  EXPECT_FALSE(mean_pose(idx, "nope").has_value());
  auto [none, zero] = fit_theta0(read_index(small_dataset("theta_nogaze", false)), "train");
  EXPECT_TRUE(none.empty());
  EXPECT_EQ(zero.source, "none");
  EXPECT_EQ(zero.rad, 0.0);
}

TEST(DatasetIo, MalformedIndexAndMotionFilesNameTheFile) {
  const std::string d = test::temp_dir("bad_index");
  std::ofstream(d + "/index.json") << "{\"sequences\": [{\"id\": 3}]}";
  try {
    read_index(d);
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("index.json: sequences[0]"), std::string::npos) << e.what();
  }
  std::ofstream(d + "/index.json") << "{\"sequences\": [";
  EXPECT_THROW(read_index(d), DataError);
  EXPECT_THROW(read_index(d + "/missing"), DataError);
  const std::vector<float> v(10 * 22 * 3, 0.5f);
  write_npy_f32(d + "/ok.npy", {10, 22, 3}, v.data());
  EXPECT_EQ(read_motion(d + "/ok.npy", 10).size(), 10u);
  try {
    read_motion(d + "/ok.npy", 12);
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("ok.npy: 10 frames, the sequence has 12"), std::string::npos) << e.what();
  }
  write_npy_f32(d + "/flat.npy", {10, 66}, v.data());
  EXPECT_THROW(read_motion(d + "/flat.npy"), DataError);
}

// ------------------------------------------------------------------ the command, end to end

struct Curated {
  std::string dir;
  json index;
};

// Four generated recordings (3 train, 1 test after the seeded split), curated once.
const Curated& curated() {
  static const Curated c = [] {
    std::string paths;
    for (int s = 1; s <= 4; ++s) paths += " " + test::scenario("eval_rec" + std::to_string(s), 120, 6, s);
    Curated r;
    r.dir = test::temp_dir("eval_dataset") + "/ds";
    const int rc = test::run_binary("curate --format adt" + paths + " --out " + r.dir, r.dir + ".log");
    EXPECT_EQ(rc, 0) << test::read_text(r.dir + ".log");
    std::ifstream in(r.dir + "/index.json");
    r.index = json::parse(in);
    return r;
  }();
  return c;
}

const json* row(const json& metrics, const std::string& method, const std::string& dataset = "generated") {
  for (const json& a : metrics["aggregate"])
    if (a["method"] == method && a["dataset"] == dataset) return &a;
  return nullptr;
}

TEST(EvaluateCommand, GroundTruthAndStaticRowsOnCuratedGeneratedData) {
  const Curated& c = curated();
  const std::string out = test::temp_dir("eval_gt") + "/res";
  ASSERT_EQ(test::run_binary("evaluate --dataset " + c.dir + " --out " + out, out + ".log"), 0)
      << test::read_text(out + ".log");
  const json m = test::read_json(out + "/metrics.json");
  std::size_t test_with_motion = 0;
  for (const json& s : c.index["sequences"]) test_with_motion += s["split"] == "test" && s["n_frames"] > 0;
  ASSERT_GT(test_with_motion, 0u);

  const json* gt = row(m, "Ground truth");
  ASSERT_NE(gt, nullptr);
  EXPECT_EQ((*gt)["n"], test_with_motion);
  EXPECT_EQ((*gt)["mpjpe"], 0.0);
  EXPECT_EQ((*gt)["goal_mpjpe"], 0.0);
  EXPECT_EQ((*gt)["loc_err"], 0.0);
  EXPECT_EQ((*gt)["reach_success"], 100.0);  // the generated hands grasp each object

  const json* st = row(m, "Static");
  ASSERT_NE(st, nullptr);
  EXPECT_EQ((*st)["prime_success"], 0.0);
  EXPECT_EQ((*st)["foot_skating"], nullptr);
  EXPECT_GT((*st)["mpjpe"].get<double>(), 0.1);
  EXPECT_EQ(m["methods"][1]["pose"].size(), 22u);

  // Reproducibility fields.
  EXPECT_EQ(m["dataset"]["checksum_sha256"], dataset_checksum(c.dir));
  EXPECT_EQ(m["theta0"]["generated"]["source"], "fitted");
  EXPECT_LT(m["theta0"]["generated"]["deg"].get<double>(), 0.0);  // f⁰ points low: calibrated upward
  EXPECT_EQ(m["thresholds"]["prime_delta_m"], 0.25);
  EXPECT_EQ(m["per_sequence"].size(), 2 * test_with_motion);

  // The table files.
  for (const char* f : {"table.md", "table.csv", "table.json", "table.tex", "per_sequence.csv", "sensitivity.csv",
                        "sensitivity.json", "sensitivity.svg"})
    EXPECT_TRUE(fs::exists(out + "/" + f)) << f;
  EXPECT_NE(test::read_text(out + "/table.md").find("| No condition | Static | 0.00 | "), std::string::npos);
  EXPECT_NE(test::read_text(out + "/table.tex").find("\\multicolumn{7}{c}{generated}"), std::string::npos);
  const std::string svg = test::read_text(out + "/sensitivity.svg");
  EXPECT_EQ(svg.rfind("<svg", 0), 0u);
  EXPECT_EQ(std::count(svg.begin(), svg.end(), '\n') > 6, true);
  EXPECT_NE(svg.find("<polyline"), std::string::npos);
  // The sweep: Prime Success never falls as δ grows (σ fixed), and at the defaults it is the table's.
  const json sweep = test::read_json(out + "/sensitivity.json");
  for (const json& curve : sweep["curves"])
    for (const json& per_sigma : curve["prime_success"])
      for (std::size_t i = 1; i < per_sigma.size(); ++i) EXPECT_GE(per_sigma[i].get<double>(), per_sigma[i - 1].get<double>());
  const json& gt_curve = sweep["curves"][0];
  EXPECT_EQ(gt_curve["method"], "Ground truth");
  EXPECT_DOUBLE_EQ(gt_curve["prime_success"][4][25].get<double>(), (*gt)["prime_success"].get<double>());  // σ 1, δ 0.25
}

TEST(EvaluateCommand, BadPredictionsAreSkippedAndCountedNeverAveraged) {
  const Curated& c = curated();
  const std::string d = test::temp_dir("eval_bad");
  const std::string pred = d + "/pred";
  fs::create_directories(pred);
  std::vector<std::string> ids;
  for (const json& s : c.index["sequences"])
    if (s["split"] == "test" && s["n_frames"] > 0) ids.push_back(s["id"]);
  ASSERT_GE(ids.size(), 4u);
  for (std::size_t i = 3; i < ids.size(); ++i)  // perfect predictions: copies of the ground truth
    fs::copy_file(c.dir + "/joints/" + ids[i] + ".npy", pred + "/" + ids[i] + ".npy");
  const NpyArray a = read_npy(c.dir + "/joints/" + ids[0] + ".npy");
  std::vector<float> v(a.data.begin(), a.data.end());
  write_npy_f32(pred + "/" + ids[0] + ".npy", {a.shape[0] - 1, 22, 3}, v.data());  // one frame short
  v[7] = NAN;
  write_npy_f32(pred + "/" + ids[1] + ".npy", {a.shape[0], 22, 3}, v.data());  // NaN (and perhaps wrong N)
  // ids[2] is missing; one extra id that is not in the test split:
  write_npy_f32(pred + "/not_a_sequence.npy", {a.shape[0], 22, 3}, v.data());

  const std::string out = d + "/res";
  ASSERT_EQ(test::run_binary("evaluate --dataset " + c.dir + " --pred " + pred +
                                 " --method Copy --condition goal-pose --seed 7 --out " + out,
                             out + ".log"),
            0)
      << test::read_text(out + ".log");
  const json m = test::read_json(out + "/metrics.json");
  const json* r = row(m, "Copy");
  ASSERT_NE(r, nullptr);
  EXPECT_EQ((*r)["n"], ids.size() - 3);
  EXPECT_EQ((*r)["skipped"], 3u);
  EXPECT_EQ((*r)["mpjpe"], 0.0);  // the bad ones did not enter the average
  EXPECT_EQ((*r)["loc_err"], 0.0);
  EXPECT_EQ(m["skipped"].size(), 3u);
  const json& method = m["methods"].back();
  EXPECT_EQ(method["extra"], 1u);
  EXPECT_EQ(method["seed"], 7);
  const std::string log = test::read_text(out + ".log");
  EXPECT_NE(log.find(ids[0] + ".npy"), std::string::npos) << log;
  EXPECT_NE(log.find("missing"), std::string::npos) << log;
  EXPECT_NE(log.find("not_a_sequence.npy"), std::string::npos) << log;
  EXPECT_NE(test::read_text(out + "/table.md").find("Copy (3 skipped)"), std::string::npos);
  // --strict turns any of it into a failing exit code.
  EXPECT_EQ(test::run_binary("evaluate --strict --dataset " + c.dir + " --pred " + pred + " --out " + d + "/strict",
                             d + "/strict.log"),
            65);
}

TEST(EvaluateCommand, RefusesWhatItCannotEvaluate) {
  const std::string d = test::temp_dir("eval_refuse");
  EXPECT_EQ(test::run_binary("evaluate --dataset " + d + "/nothing --out " + d + "/r", d + "/1.log"), 65);
  EXPECT_NE(test::read_text(d + "/1.log").find("index.json"), std::string::npos);
  EXPECT_FALSE(fs::exists(d + "/r"));
  const std::string ds = small_dataset("eval_refuse_ds");
  EXPECT_EQ(test::run_binary("evaluate --dataset " + ds + " --split train --pred " + d + "/none --out " + d + "/r",
                             d + "/2.log"),
            64);  // no such predictions folder
  EXPECT_EQ(test::run_binary("evaluate --dataset " + ds + " --out " + d + "/r", d + "/3.log"), 0)
      << test::read_text(d + "/3.log");
  const json m = test::read_json(d + "/r/metrics.json");
  EXPECT_EQ(m["dataset"]["without_motion"], 1u);  // the body-less sequence is counted, not evaluated
  EXPECT_EQ(m["dataset"]["evaluated"], 1u);
}

}  // namespace evaluation_test
}  // namespace pr::eval
