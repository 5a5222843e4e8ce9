// `primereach view` end to end: a dataset curated from two generated recordings and a prediction
// folder (the ground truth shifted); the page opened in headless Chromium by check_page.mjs
// (playwright-core from viewer/web/node_modules, Debian's /usr/bin/chromium). Asserted: no console
// or page errors and no network request; the canvas is drawn, changes with the frame and with the
// sequence; the page's decoded joints equal the .npy files to half the quantisation step; the
// timeline's prime mark is index.json's prime_frame and each reach mark is first_reach_frame of
// that method's motion; the keys (→ ] o ? space ↓) act; two screenshots are saved
// (test-artefacts/viewer/, or $PR_ARTEFACTS_DIR).
// Without a browser: the page's metrics equal `primereach evaluate`'s, --eval's rows are shown,
// and bad --pred / --eval folders are named, left out, and give exit 65.
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "nodes/eval/dataset_io.hpp"
#include "nodes/eval/motion_metrics.hpp"
#include "nodes/io/npy.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace view_page_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

namespace fs = std::filesystem;
using json = nlohmann::json;

const fs::path kTestsDir = fs::path(PR_TESTDATA_DIR).parent_path();
const fs::path kSourceDir = kTestsDir.parent_path();
constexpr const char* kChromium = "/usr/bin/chromium";

std::vector<float> flat(const eval::Motion& m) {
  std::vector<float> v;
  for (const BodyPose& p : m)
    for (const Vec3& j : p) v.insert(v.end(), {float(j.x()), float(j.y()), float(j.z())});
  return v;
}

void write_motion(const std::string& path, const eval::Motion& m) {
  const std::vector<float> v = flat(m);
  write_npy_f32(path, {m.size(), std::size_t(kBodyJoints), 3}, v.data());
}

struct Data {
  std::string dir, dataset, pred;
  eval::DatasetIndex index;
};

// Two generated recordings curated (one lands in train, one in test) and "Shifted": every
// sequence's ground truth moved by (+5, 0, −3) cm.
const Data& data() {
  static const Data d = [] {
    Data x;
    x.dir = test::temp_dir("view_page");
    x.dataset = x.dir + "/ds";
    const std::string paths = " " + test::scenario("view_rec1", 120, 6, 1) + " " + test::scenario("view_rec2", 120, 6, 2);
    EXPECT_EQ(test::run_binary("curate --format adt" + paths + " --out " + x.dataset, x.dir + "/curate.log"), 0)
        << test::read_text(x.dir + "/curate.log");
    x.index = eval::read_index(x.dataset);
    x.pred = x.dir + "/shifted";
    fs::create_directories(x.pred);
    for (const auto& e : x.index.sequences) {
      if (e.n_frames == 0) continue;
      eval::Motion m = eval::read_motion(x.dataset + "/" + e.joints);
      for (BodyPose& p : m)
        for (Vec3& j : p) j += Vec3(0.05, 0, -0.03);
      write_motion(x.pred + "/" + e.id + ".npy", m);
    }
    return x;
  }();
  return d;
}

const eval::IndexEntry& entry(const std::string& id) {
  for (const auto& e : data().index.sequences)
    if (e.id == id) return e;
  throw std::runtime_error("no sequence " + id);
}

/// The JSON in the page's <script type="application/json" id="pr-data">.
json page_data(const std::string& page) {
  const std::string html = test::read_text(page);
  const std::string open = "<script type=\"application/json\" id=\"pr-data\">";
  const auto a = html.find(open);
  if (a == std::string::npos) throw std::runtime_error(page + ": no pr-data element");
  const auto b = html.find("</script>", a);
  return json::parse(html.substr(a + open.size(), b - a - open.size()));
}

std::string artefacts_dir() {
  if (const char* d = std::getenv("PR_ARTEFACTS_DIR"); d && *d) return (fs::path(d) / "viewer").string();
  return (fs::current_path() / "test-artefacts" / "viewer").string();
}

TEST(ViewPage, HeadlessChromiumShowsWhatTheDataSays) {
  const Data& d = data();
  ASSERT_TRUE(fs::exists(kChromium)) << kChromium << " is missing: the viewer page test needs Debian's chromium "
                                     << "(scripts/install-deps.sh installs it)";
  const fs::path node_modules = kSourceDir / "viewer/web/node_modules";
  ASSERT_TRUE(fs::exists(node_modules / "playwright-core")) << node_modules << ": no playwright-core (run scripts/install-deps.sh)";
  const std::string page = d.dir + "/view.html";
  ASSERT_EQ(test::run_binary("view " + d.dataset + " --pred " + d.pred + " --method Shifted --out " + page, d.dir + "/view.log"), 0)
      << test::read_text(d.dir + "/view.log");
  const std::string art = artefacts_dir();
  fs::remove(art + "/view-first-frame0.png");
  fs::remove(art + "/view-second-middle-overlay.png");
  const std::string report_path = d.dir + "/report.json", driver_log = d.dir + "/driver.log";
  const std::string cmd = "node " + (kTestsDir / "viewer/check_page.mjs").string() + " --page " + page + " --node-modules " +
                          node_modules.string() + " --artefacts " + art + " --chromium " + kChromium + " >" + report_path +
                          " 2>" + driver_log;
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd << "\n" << test::read_text(driver_log);
  const json r = test::read_json(report_path);

  EXPECT_TRUE(r["console_errors"].empty()) << r["console_errors"].dump(1);
  EXPECT_TRUE(r["page_errors"].empty()) << r["page_errors"].dump(1);
  EXPECT_TRUE(r["requests"].empty()) << "the page asked the network: " << r["requests"].dump(1);
  std::size_t with_motion = 0;
  for (const auto& e : d.index.sequences) with_motion += e.n_frames > 0;
  EXPECT_EQ(r["sequences"].size(), with_motion);

  // Drawn, and the drawing follows the frame and the sequence.
  const json& f0 = r["first"]["sig_frame0"];
  EXPECT_GT(f0["colours"].get<int>(), 8) << f0.dump();
  EXPECT_GT(f0["differing"].get<int>(), 2000) << "canvas (nearly) blank: " << f0.dump();
  EXPECT_NE(f0["hash"], r["first"]["sig_last"]["hash"]) << "frame 0 and the last frame look the same";
  EXPECT_NE(f0["hash"], r["second"]["sig_frame0"]["hash"]) << "another sequence looks the same";
  EXPECT_EQ(r["first"]["frame_after_last"].get<int>(), entry(r["first"]["id"]).n_frames - 1);
  EXPECT_NE(r["first"]["id"], r["second"]["id"]);
  EXPECT_EQ(r["second"]["state"]["id"], r["second"]["id"]);

  // Joints to the quantisation step.
  const std::string first_id = r["first"]["id"];
  const eval::IndexEntry& e = entry(first_id);
  std::map<std::string, std::string> file_of = {{"Ground truth", d.dataset + "/" + e.joints},
                                                {"Shifted", d.pred + "/" + first_id + ".npy"}};
  std::map<std::string, json> step_of;
  for (const json& s : r["first"]["steps"]) step_of[s["method"]] = s["step"];
  ASSERT_EQ(step_of.size(), 2u) << r["first"]["steps"].dump();
  ASSERT_EQ(r["joints"].size(), 6u);  // 2 methods × frames 0, middle, last
  for (const json& jr : r["joints"]) {
    const std::string method = jr["method"];
    const eval::Motion m = eval::read_motion(file_of.at(method));
    const int frame = jr["frame"];
    ASSERT_EQ(jr["joints"].size(), std::size_t(kBodyJoints)) << method << " frame " << frame;
    for (int j = 0; j < kBodyJoints; ++j)
      for (int a = 0; a < 3; ++a) {
        const double tol = step_of[method][a].get<double>() / 2 + 1e-6;
        EXPECT_NEAR(jr["joints"][j][a].get<double>(), m[frame][j][a], tol) << method << " frame " << frame << " joint " << j << " axis " << a;
      }
  }

  // The timeline, as the DOM shows it.
  const json& marks = r["first"]["dom_marks"];
  EXPECT_EQ(marks, r["first"]["state"]["marks"]);
  int primes = 0;
  std::set<std::string> reach_methods;
  for (const json& mk : marks) {
    if (mk["kind"] == "prime") {
      ++primes;
      EXPECT_EQ(mk["frame"].get<int>(), e.prime_frame);
    } else {
      ASSERT_EQ(mk["kind"], "reach");
      const std::string method = mk["method"];
      reach_methods.insert(method);
      const int expected = eval::first_reach_frame(eval::read_motion(file_of.at(method)), e.target, eval::MetricParams{});
      EXPECT_EQ(mk["frame"].get<int>(), expected) << method;
    }
  }
  EXPECT_EQ(primes, 1);
  EXPECT_EQ(reach_methods, (std::set<std::string>{"Ground truth", "Shifted"}));

  for (const json& s : r["screenshots"]) {
    const std::string png = s;
    ASSERT_TRUE(fs::exists(png)) << png;
    EXPECT_GT(fs::file_size(png), 10000u) << png;
    EXPECT_EQ(test::read_text(png).substr(1, 3), "PNG") << png;
  }
  EXPECT_EQ(r["screenshots"].size(), 2u);

  // Keyboard: → one frame on, ] faster, o overlay, ? help, space plays (the frame moves on).
  const json& k = r["keys"];
  EXPECT_EQ(k["right"]["frame"], 1);
  EXPECT_EQ(k["faster"]["speed"], 2);
  EXPECT_EQ(k["overlay"]["overlay"], true);
  EXPECT_EQ(k["help"]["help"], true);
  EXPECT_EQ(k["played"]["playing"], true);
  EXPECT_GT(k["played"]["frame"].get<int>(), 1);
  // ↓ chooses another sequence (the list is virtual; select is async) and marks its row
  EXPECT_NE(k["down"]["id"], k["down"]["before"]) << k["down"].dump();
  EXPECT_EQ(k["down"]["frame"], 0);
  EXPECT_EQ(k["down"]["chosen_rows"], json::array({k["down"]["id"]})) << k["down"].dump();
  EXPECT_EQ(r["first_selected"], true);
}

// The page's metrics are evaluate's (same θ₀ fit, same thresholds), and --eval's rows are shown.
TEST(ViewPage, MetricsAreEvaluatesOrFromEval) {
  const Data& d = data();
  const std::string ev = d.dir + "/eval", page = d.dir + "/computed.html", page2 = d.dir + "/from_eval.html";
  ASSERT_EQ(test::run_binary("evaluate --dataset " + d.dataset + " --split all --pred " + d.pred +
                                 " --method Shifted --condition goal-pose --out " + ev,
                             d.dir + "/evaluate.log"),
            0)
      << test::read_text(d.dir + "/evaluate.log");
  ASSERT_EQ(test::run_binary("view " + d.dataset + " --pred " + d.pred + " --method Shifted --out " + page, d.dir + "/v1.log"), 0);
  ASSERT_EQ(test::run_binary("view " + d.dataset + " --pred " + d.pred + " --method Shifted --eval " + ev + " --out " + page2,
                             d.dir + "/v2.log"),
            0)
      << test::read_text(d.dir + "/v2.log");
  std::map<std::pair<std::string, std::string>, json> expected;
  const json metrics = test::read_json(ev + "/metrics.json");
  for (const json& row : metrics["per_sequence"])
    if (row["method"] != "Static") expected[{row["method"].get<std::string>(), row["id"].get<std::string>()}] = row;
  for (const std::string& p : {page, page2}) {
    const json data = page_data(p);
    ASSERT_EQ(data["methods"].size(), 2u);
    std::size_t compared = 0;
    for (const json& s : data["sequences"])
      for (const json& m : s["methods"]) {
        const std::string method = data["methods"][m["m"].get<int>()]["name"];
        const auto it = expected.find({method, s["id"].get<std::string>()});
        ASSERT_NE(it, expected.end()) << p << ": (" << method << ", " << s["id"] << ") not in " << ev << "/metrics.json";
        const json& want = it->second;
        EXPECT_EQ(m["metrics_source"], p == page ? "computed" : "eval");
        for (const char* k : {"prime_success", "reach_success", "loc_err", "foot_skating"}) EXPECT_EQ(m["metrics"][k], want[k]) << p << " " << s["id"] << " " << method << " " << k;
        for (const char* k : {"goal_mpjpe", "mpjpe"})
          EXPECT_NEAR(m["metrics"][k].get<double>(), want[k].get<double>(), 1e-12) << s["id"] << " " << method << " " << k;
        ++compared;
      }
    EXPECT_EQ(compared, expected.size()) << p;
  }
}

TEST(ViewPage, BadPredictionFoldersAreNamedAndLeftOut) {
  const Data& d = data();
  const std::string dir = test::temp_dir("view_page_bad");
  const std::string missing = dir + "/no-such-folder", file = dir + "/a-file.npy", malformed = dir + "/malformed",
                    partial = dir + "/partial";
  test::write_text(file, "not a folder");
  fs::create_directories(malformed);
  fs::create_directories(partial);
  std::string bad_file, wrong_shape;
  for (const auto& e : d.index.sequences) {
    if (e.n_frames == 0) continue;
    eval::Motion m = eval::read_motion(d.dataset + "/" + e.joints);
    // malformed: every file wrong — (N,21,3), or one NaN
    std::vector<float> v = flat(m);
    if (wrong_shape.empty()) {
      wrong_shape = malformed + "/" + e.id + ".npy";
      write_npy_f32(wrong_shape, {m.size(), 21, 3}, v.data());
    } else {
      v[7] = std::nanf("");
      write_npy_f32(malformed + "/" + e.id + ".npy", {m.size(), std::size_t(kBodyJoints), 3}, v.data());
    }
    // partial: all good but one (a NaN)
    if (bad_file.empty()) {
      bad_file = partial + "/" + e.id + ".npy";
      m[1][3].x() = std::nan("");
    }
    write_motion(partial + "/" + e.id + ".npy", m);
  }
  const std::string page = dir + "/page.html", log = dir + "/view.log";
  const int rc = test::run_binary("view " + d.dataset + " --pred " + missing + " --method Missing --pred " + file +
                                      " --method AFile --pred " + malformed + " --method Malformed --pred " + partial +
                                      " --method Partial --out " + page,
                                  log);
  const std::string err = test::read_text(log);
  EXPECT_EQ(rc, 65) << err;
  for (const std::string& named : {missing, file, malformed, wrong_shape, bad_file}) EXPECT_TRUE(test::contains(err, named)) << named << " not named in:\n" << err;
  ASSERT_TRUE(fs::exists(page));
  const json data = page_data(page);
  std::vector<std::string> names;
  for (const json& m : data["methods"]) names.push_back(m["name"]);
  EXPECT_EQ(names, (std::vector<std::string>{"Ground truth", "Partial"}));
  const std::string bad_id = fs::path(bad_file).stem().string();
  for (const json& s : data["sequences"]) {
    const std::size_t n = s["methods"].size();
    EXPECT_EQ(n, s["id"] == bad_id ? 1u : 2u) << s["id"];
  }

  // Only the partial folder: nothing dropped, exit 0. A bad --eval: named, computed instead, 65.
  EXPECT_EQ(test::run_binary("view " + d.dataset + " --pred " + partial + " --out " + dir + "/p2.html", dir + "/p2.log"), 0)
      << test::read_text(dir + "/p2.log");
  EXPECT_EQ(test::run_binary("view " + d.dataset + " --eval " + malformed + " --out " + dir + "/p3.html", dir + "/p3.log"), 65);
  EXPECT_TRUE(test::contains(test::read_text(dir + "/p3.log"), malformed + "/metrics.json")) << test::read_text(dir + "/p3.log");
  const json p3 = page_data(dir + "/p3.html");
  for (const json& s : p3["sequences"]) EXPECT_EQ(s["methods"][0]["metrics_source"], "computed");
}

}  // namespace view_page_test
}  // namespace pr
