// The curation graph end to end on generated recordings with known ground truth, on the bundled
// HD-EPIC annotations, across processes, and on broken input.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <thread>
#include <unistd.h>

#include "graphs/graph_spec.hpp"
#include "graphs/registry.hpp"
#include "graphs/runner.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr {
namespace curation_graph_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

std::string curation_line(const std::string& rec, const std::string& out) {
  return fmt::format("adt_reader path={} ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter ! "
                     "dataset_writer out={} print=false",
                     rec, out);
}

json index_of(const std::string& out) { return json::parse(test::read_text(out + "/index.json")); }

struct Scenes {
  std::vector<std::string> dirs;
  Scenes() {
    for (int i = 0; i < 3; ++i) dirs.push_back(test::scenario(fmt::format("gt{}", i), 150 + 60 * i, 10, 11 + i));
  }
};
const Scenes& scenes() {
  static Scenes s;
  return s;
}

TEST(CurationGraph, FindsEveryGroundTruthEventWithItsPrimeTime) {
  std::map<std::string, int> cases, as_planned;
  for (const auto& rec : scenes().dirs) {
    const std::string out = test::temp_dir("gt_out") + "/ds";
    RunStats stats = run_graph(parse_graph_line(curation_line(rec, out)));
    EXPECT_EQ(stats.errors, 0);
    auto truth = sim::read_ground_truth(rec);
    auto index = index_of(out);
    std::vector<std::pair<std::string, double>> discarded;  // key, t_event
    for (const auto& f : test::discarded_rows(out)) discarded.push_back({f[2] + "/" + f[3], std::stod(f[4])});
    const double gaze_period = 1.0 / 30;
    for (const auto& e : truth) {
      ++cases[e.gaze_case];
      const double te = ns_to_s(e.t_event);
      const json* found = nullptr;
      for (const auto& s : index["sequences"])
        if (s["object_uid"] == e.object_uid && s["action"] == to_string(e.action) && std::abs(s["t_event"].get<double>() - te) < 0.1)
          found = &s;
      bool dropped = false;
      for (const auto& [k, t] : discarded)
        dropped |= k.rfind(std::to_string(e.object_uid) + "@", 0) == 0 && k.find(to_string(e.action)) != std::string::npos &&
                   std::abs(t - te) < 0.1;
      SCOPED_TRACE(fmt::format("{} {} at {:.3f} ({})", e.object, to_string(e.action), te, e.gaze_case));
      if (e.primed) {
        ASSERT_NE(found, nullptr) << "primed event not curated";
        EXPECT_LE(std::abs((*found)["t_prime"].get<double>() - ns_to_s(e.t_prime)), gaze_period + 1e-6);
        EXPECT_EQ((*found)["prime_kind"], e.hit ? "hit" : "near_miss");
        EXPECT_EQ((*found)["prime_frame"], 40);
      } else {
        EXPECT_EQ(found, nullptr) << "unprimed event was kept";
        EXPECT_TRUE(dropped) << "unprimed event not reported as discarded";
      }
      // The generator aims at these cases; other gaze can occasionally prime an event anyway (the
      // truth then says so and the checks above hold), but most must come out as planned.
      const bool planned = e.gaze_case == "near_in" ? e.primed && !e.hit
                           : e.gaze_case == "hit"   ? e.primed
                                                    : !e.primed;
      as_planned[e.gaze_case] += planned;
      if (planned && e.gaze_case == "near_in") {
        EXPECT_LE(e.min_gap_m, 0.05);
      }
    }
  }
  // Near misses at 2-4 cm counted, at 8-12 cm not, events never looked at dropped: each case
  // occurs several times and almost always as planned.
  for (const char* c : {"hit", "near_in", "near_out", "unprimed"}) {
    EXPECT_GE(as_planned[c], 3) << c;
    EXPECT_GE(as_planned[c], 0.9 * cases[c]) << c;
  }
}

// Every event a curated folder reports: kept (index.json) or dropped (discarded.csv).
struct Reported {
  std::uint64_t uid = 0;
  std::string action, reason;
  double t_event = 0, t_prime = 0, window_start = std::nan("");
  bool kept = false;
};

std::vector<Reported> reported_events(const std::string& out) {
  std::vector<Reported> all;
  const json index = index_of(out);
  for (const auto& s : index["sequences"])
    all.push_back({s["object_uid"].get<std::uint64_t>(), s["action"].get<std::string>(), "",
                   s["t_event"].get<double>(), s["t_prime"].get<double>(), s["window_start"].get<double>(), true});
  for (const auto& f : test::discarded_rows(out)) {
    Reported r;
    r.uid = std::stoull(f.at(2).substr(0, f[2].find('@')));
    r.action = f.at(3);
    r.t_event = std::stod(f.at(4));
    r.reason = f.at(6);
    if (f.size() > 7) r.window_start = std::stod(f[7]);
    all.push_back(r);
  }
  return all;
}

TEST(CurationGraph, OnePickAndOnePutPerCarryThroughHoversRegraspsGlancesAndJitter) {
  // Generated recordings with what trips naive in-hand detection: set-downs after a stop 6 cm in
  // the air, regrasps of the resting object, glances at the future place before the lift, and
  // 2 mm / 0.2° of pose jitter on every object row. Every ground-truth event is reported exactly
  // once, with its prime time; nothing else is.
  std::map<std::string, int> seen;
  const double frame = 1.0 / 30, gaze_period = 1.0 / 30;
  for (int i = 0; i < 2; ++i) {
    sim::ScenarioOptions o;
    o.duration_s = 300;
    o.objects = 10;
    o.seed = 21 + i;
    o.hover_fraction = 0.4;
    o.regrasp_fraction = 0.4;
    o.early_glance_fraction = 0.5;
    o.jitter_m = 0.002;
    o.jitter_deg = 0.2;
    const std::string rec = test::scenario(fmt::format("situations{}", i), o);
    const std::string out = test::temp_dir("situations_out") + "/ds";
    RunStats stats = run_graph(parse_graph_line(curation_line(rec, out)));
    EXPECT_EQ(stats.errors, 0);
    const auto truth = sim::read_ground_truth(rec);
    const auto reported = reported_events(out);
    int primed = 0, picks = 0;
    for (const auto& e : truth) {
      const double te = ns_to_s(e.t_event);
      SCOPED_TRACE(fmt::format("seed {}: {} {} at {:.3f} ({})", o.seed, e.object, to_string(e.action), te, e.gaze_case));
      std::vector<const Reported*> found;
      for (const auto& r : reported)
        if (r.uid == e.object_uid && r.action == to_string(e.action) && std::abs(r.t_event - te) < 0.1) found.push_back(&r);
      ASSERT_EQ(found.size(), 1u) << "one pick and one put per carry";
      const Reported& r = *found[0];
      EXPECT_LE(std::abs(r.t_event - te), frame + 1e-6);
      // The window: t_e − 10 s for a pick, from the lift (the pick's t_e, within its frame) for a put.
      EXPECT_NEAR(r.window_start, ns_to_s(e.window_start), frame + 1e-6);
      if (e.primed) {
        ++primed;
        EXPECT_TRUE(r.kept) << r.reason;
        EXPECT_LE(std::abs(r.t_prime - ns_to_s(e.t_prime)), gaze_period + 1e-6);
      } else {
        EXPECT_FALSE(r.kept) << "unprimed event was kept";
        EXPECT_EQ(r.reason, "not primed");
      }
      picks += e.action == Action::kPick;
      seen["hover"] += e.hover;
      seen["regrasp"] += e.regrasp;
      seen["glance"] += e.t_glance > 0;
      if (e.primed_before_lift && !e.primed) ++seen["place seen only before the lift"];
    }
    EXPECT_EQ(reported.size(), truth.size()) << "events that are not in the ground truth";
    auto index = index_of(out);
    EXPECT_EQ(index["sequences"].size(), static_cast<std::size_t>(primed)) << "no extra sequences";
    const auto& counters = index["recordings"][0]["counters"];
    EXPECT_EQ(counters["in_hand_detector.picks"], picks);
    EXPECT_EQ(counters["in_hand_detector.puts"], static_cast<int>(truth.size()) - picks);
  }
  for (const char* c : {"hover", "regrasp", "glance", "place seen only before the lift"}) EXPECT_GE(seen[c], 5) << c;
}

TEST(CurationGraph, SameBytesOnOneThreadTwoThreadsAndWithoutTheGraph) {
  const std::string rec = scenes().dirs[0];
  const std::string root = test::temp_dir("determinism");
  RunOptions one, two, bare;
  one.threads = 1;
  two.threads = 2;
  bare.sequential = true;
  run_graph(parse_graph_line(curation_line(rec, root + "/one")), one);
  run_graph(parse_graph_line(curation_line(rec, root + "/two")), two);
  run_graph(parse_graph_line(curation_line(rec, root + "/bare")), bare);
  auto a = test::folder_contents(root + "/one");
  EXPECT_GT(a.size(), 10u);
  EXPECT_EQ(a, test::folder_contents(root + "/two"));
  EXPECT_EQ(a, test::folder_contents(root + "/bare"));
}

TEST(CurationGraph, SeveralRecordingsInOneRun) {
  const std::string out = test::temp_dir("several") + "/ds";
  const auto& d = scenes().dirs;
  RunStats stats = run_graph(parse_graph_line(curation_line(d[0] + "," + d[1] + "," + d[2], out)));
  EXPECT_EQ(stats.recordings, 3);
  auto index = index_of(out);
  EXPECT_EQ(index["recordings"].size(), 3u);
  std::set<std::string> sides;
  for (const auto& r : index["recordings"]) sides.insert(r["split"].get<std::string>());
  EXPECT_EQ(sides, (std::set<std::string>{"train", "test"}));  // round(0.7·3) = 2 train, 1 test
  for (const auto& s : index["sequences"]) {
    for (const auto& r : index["recordings"])
      if (r["recording"] == s["recording"]) {
        EXPECT_EQ(r["split"], s["split"]);
      }
  }
}

TEST(CurationGraph, TwoProcessesGiveTheSameBytesAsOne) {
  const std::string rec = scenes().dirs[1];
  const std::string root = test::temp_dir("two_process");
  const std::string ep = fmt::format("tcp://127.0.0.1:{}", 26000 + ::getpid() % 3000);
  ASSERT_EQ(test::run_binary(fmt::format("curate --format adt {} --out {}/one", rec, root), root + "/one.log"), 0);
  std::thread receiver([&] {
    EXPECT_EQ(test::run_binary(fmt::format("curate --receive {} --out {}/two", ep, root), root + "/recv.log"), 0);
  });
  EXPECT_EQ(test::run_binary(fmt::format("curate --format adt {} --send {}", rec, ep), root + "/send.log"), 0);
  receiver.join();
  auto a = test::folder_contents(root + "/one");
  EXPECT_GT(a.size(), 10u);
  EXPECT_EQ(a, test::folder_contents(root + "/two"));
  // Split elsewhere: after the gaze projector.
  std::thread r2([&] {
    EXPECT_EQ(test::run_binary(fmt::format("curate --format adt --receive {} --split-after gaze_projector --out {}/three", ep, root),
                               root + "/recv3.log"), 0);
  });
  EXPECT_EQ(test::run_binary(fmt::format("curate --format adt {} --send {} --split-after gaze_projector", rec, ep), root + "/send3.log"), 0);
  r2.join();
  EXPECT_EQ(a, test::folder_contents(root + "/three"));
}

TEST(CurationGraph, BrokenFilesAreReportedAndTheRunGoesOn) {
  // A generated recording with damage in every file kind.
  const std::string rec = test::temp_dir("broken") + "/rec";
  fs::copy(scenes().dirs[0], rec);
  auto damage = [&](const std::string& file, auto&& edit) {
    std::string text = test::read_text(rec + "/" + file);
    edit(text);
    test::write_text(rec + "/" + file, text);
  };
  auto nth_line = [](std::string& t, int n) -> std::pair<std::size_t, std::size_t> {
    std::size_t b = 0;
    for (int i = 1; i < n; ++i) b = t.find('\n', b) + 1;
    return {b, t.find('\n', b)};
  };
  damage("eyegaze.csv", [&](std::string& t) {
    auto [b, e] = nth_line(t, 101);
    t.replace(b, e - b, "oops,not,a,row");  // malformed row (line 101)
    auto [b2, e2] = nth_line(t, 201);
    t.replace(b2, e2 - b2, "1000000000000,nan,0.1,1,0,0,0,0");  // NaN and backwards time
  });
  damage("aria_trajectory.csv", [&](std::string& t) {
    auto [b, e] = nth_line(t, 50);
    t.replace(b, e - b, t.substr(nth_line(t, 49).first, nth_line(t, 49).second - nth_line(t, 49).first));  // duplicate
  });
  damage("scene_objects.csv", [&](std::string& t) { t.resize(t.size() * 3 / 4); });  // truncated mid-row
  damage("Skeleton_T.json", [&](std::string& t) { t.resize(t.size() * 9 / 10); });     // truncated JSON
  const std::string out = test::temp_dir("broken_out") + "/ds";
  RunStats stats = run_graph(parse_graph_line(curation_line(rec, out)));
  EXPECT_GE(stats.errors, 5);
  EXPECT_EQ(stats.fatal_errors, 0);
  auto index = index_of(out);
  EXPECT_GE(index["error_count"].get<int>(), 5);
  std::string all;
  for (const auto& e : index["errors"]) all += e["where"].get<std::string>() + " " + e["message"].get<std::string>() + "\n";
  EXPECT_NE(all.find("eyegaze.csv:101"), std::string::npos) << all;
  EXPECT_NE(all.find("eyegaze.csv:201"), std::string::npos) << all;
  EXPECT_NE(all.find("aria_trajectory.csv:50"), std::string::npos) << all;
  EXPECT_NE(all.find("duplicate"), std::string::npos) << all;
  EXPECT_NE(all.find("scene_objects.csv:"), std::string::npos) << all;
  EXPECT_NE(all.find("Skeleton_T.json:"), std::string::npos) << all;
  EXPECT_NE(all.find("truncated"), std::string::npos) << all;
  // What could be read was curated, and the folder is complete.
  EXPECT_GT(index["sequences"].size(), 5u);
  EXPECT_TRUE(fs::exists(out + "/stats.json"));
}

TEST(CurationGraph, AKilledRunLeavesNoHalfWrittenFolder) {
  const std::string rec = test::scenario("long", 900, 20, 5);
  const std::string root = test::temp_dir("killed");
  const std::string cmd = fmt::format("{} curate --format adt {} --out {}/ds --threads 1", PR_BINARY, rec, root);
  pid_t pid = fork();
  if (pid == 0) {
    execl("/bin/sh", "sh", "-c", ("exec " + cmd + " >/dev/null 2>&1").c_str(), nullptr);
    _exit(127);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  EXPECT_FALSE(fs::exists(root + "/ds"));  // only a .partial folder may remain
}

TEST(CurationGraph, AnUnreachablePeerFailsClearly) {
  const std::string root = test::temp_dir("unreachable");
  int rc = test::run_binary(fmt::format("run \"adt_reader path={} ! gaze_projector ! zmq_sink endpoint=tcp://127.0.0.1:{} timeout_s=1\"",
                                        scenes().dirs[0], 29990),
                            root + "/log");
  EXPECT_EQ(rc, 70);
  EXPECT_NE(test::read_text(root + "/log").find("unreachable"), std::string::npos);
}

TEST(CurationGraph, HdEpicAnnotationsAreCountedOnePickAndOnePutPerTrack) {
  if (!test::has_data()) GTEST_SKIP();
  const std::string out = test::temp_dir("hdepic") + "/ds";
  RunStats stats = run_graph(parse_graph_line(fmt::format(
      "hdepic_reader path={}/hd-epic ! gaze_projector ! prime_detector ! sequence_cutter ! dataset_writer out={} print=false",
      test::data_dir(), out)));
  EXPECT_EQ(stats.recordings, 156);
  auto index = index_of(out);
  EXPECT_EQ(index["discarded"]["no location"], 2 * 19812);
  EXPECT_EQ(index["recordings"].size(), 156u);
}

TEST(CurationGraph, ConfigurationErrorsNameTheElement) {
  try {
    run_graph(parse_graph_line("adt_reader path=x ! no_such_node"));
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("element 2"), std::string::npos) << e.what();
  }
  try {
    run_graph(parse_graph_line("adt_reader path=x ! prime_detector window_s=ten"));
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("prime_detector"), std::string::npos) << e.what();
  }
  try {
    run_graph(parse_graph_line("gaze_projector ! prime_detector"));
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("gaze_projector: no input"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("no source"), std::string::npos) << e.what();
  }
}

}  // namespace curation_graph_test
}  // namespace pr

namespace pr {
namespace curation_graph_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

// A user node registered from C++ runs in a graph line like a built-in one.
class CountRays : public Node {
 public:
  explicit CountRays(const Params& p) { p.check_all_used(type()); }
  std::string type() const override { return "count_rays_test"; }
  void process(const Envelope& in, Emitter& out) override {
    if (const auto* b = in.get<GazeRayBatch>()) rays += static_cast<std::int64_t>(b->samples.size());
    out.emit(in);
  }
  static inline std::atomic<std::int64_t> rays{0};
};

TEST(CurationGraph, UserNodesJoinTheRegistry) {
  Registry::register_node({"count_rays_test", "", "test", "", "", {}},
                          [](const Params& p) { return std::make_unique<CountRays>(p); });
  EXPECT_THROW(Registry::register_node({"prime_detector", "", "", "", "", {}}, nullptr), ConfigError);
  run_graph(parse_graph_line("adt_reader path=" + scenes().dirs[0] + " ! gaze_projector ! count_rays_test"));
  auto truth_gaze = 150 * 30;  // 150 s at 30 Hz
  EXPECT_EQ(CountRays::rays.load(), truth_gaze);
}

}  // namespace curation_graph_test
}  // namespace pr
