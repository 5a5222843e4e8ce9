// Graphs that are not one chain, run by the flow-graph runner: a tee's branches each write what
// the corresponding line graph writes, byte for byte, on 1 and 2 threads; a join of an ADT reader
// and a BVH reader gives the union of the two line graphs' datasets (and the dataset of a mixed
// curate); joins that would interleave one stream's messages, cycles and dangling branches are
// refused before anything runs.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <set>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "graphs/runner.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr {
namespace dag_graph_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

NodeSpec node(const std::string& type, std::map<std::string, std::string> params = {}, const std::string& name = {}) {
  NodeSpec n;
  n.type = type;
  n.params = Params(std::move(params));
  n.name = name;
  return n;
}

/// Appends `chain` to g as a chain (each into the next); returns the indices.
std::vector<std::size_t> add_chain(GraphSpec& g, const std::vector<NodeSpec>& chain) {
  std::vector<std::size_t> idx;
  for (const auto& n : chain) {
    idx.push_back(g.nodes.size());
    g.nodes.push_back(n);
    if (idx.size() > 1) g.edges.push_back({idx[idx.size() - 2], idx.back()});
  }
  return idx;
}

GraphSpec chain(const std::vector<NodeSpec>& nodes) {
  GraphSpec g;
  g.nodes = nodes;  // edges empty: the chain form
  return g;
}

std::vector<NodeSpec> curation_tail(const std::string& out) {
  return {node("in_hand_detector"), node("prime_detector"), node("sequence_cutter"), node("feature_encoder"),
          node("dataset_writer", {{"out", out}, {"print", "false"}})};
}

const std::string& two_adt() {
  static const std::string paths = [] {
    const std::string folder = test::temp_dir("dag-recordings");
    sim::ScenarioOptions o;
    o.duration_s = 40;
    o.objects = 4;
    std::string s;
    for (int i = 0; i < 2; ++i) {
      o.seed = 30 + i;
      s += (s.empty() ? "" : ",") + test::scenario_in(folder, fmt::format("dag-adt{}", i), o);
    }
    return s;
  }();
  return paths;
}

std::string one_bvh() {
  static const std::string path = [] {
    sim::ScenarioOptions o;
    o.duration_s = 40;
    o.objects = 4;
    o.seed = 6;  // a seed whose head-forward gaze proxy primes some reaches
    o.layout = sim::ScenarioLayout::kBvh;
    return test::scenario_in(test::temp_dir("dag-bvh"), "dag-bvh", o);
  }();
  return path;
}

RunStats run(const GraphSpec& g, int threads) {
  RunOptions o;
  o.threads = threads;
  return run_graph(g, o);
}

TEST(DagGraph, ATeesBranchesEachWriteWhatTheirLineGraphWrites) {
  for (int threads : {1, 2}) {
    SCOPED_TRACE(threads);
    const std::string dir = test::temp_dir(fmt::format("dag-tee-{}", threads));
    // reader ! gaze_projector ! t: tee ! gaze_csv_writer      (branch 1)
    //                           t. ! in_hand ... ! dataset_writer (branch 2)
    GraphSpec tee;
    const auto head = add_chain(tee, {node("adt_reader", {{"path", two_adt()}}), node("gaze_projector"),
                                      node("tee", {}, "t"), node("gaze_csv_writer", {{"file", dir + "/tee/gaze-{recording}.csv"}})});
    const std::size_t first = tee.nodes.size();
    add_chain(tee, curation_tail(dir + "/tee/ds"));
    tee.edges.push_back({head[2], first});
    fs::create_directories(dir + "/tee");
    const RunStats s = run(tee, threads);
    EXPECT_EQ(s.errors, 0);
    EXPECT_GT(s.sequences, 0);

    fs::create_directories(dir + "/line");
    run(chain({node("adt_reader", {{"path", two_adt()}}), node("gaze_projector"),
               node("gaze_csv_writer", {{"file", dir + "/line/gaze-{recording}.csv"}})}),
        threads);
    std::vector<NodeSpec> line2 = {node("adt_reader", {{"path", two_adt()}}), node("gaze_projector")};
    for (auto& n : curation_tail(dir + "/line/ds")) line2.push_back(n);
    const RunStats l = run(chain(line2), threads);
    // Both branches deliver every stream's end, the dataset branch its sequences: counted once.
    EXPECT_EQ(l.sequences, s.sequences);
    EXPECT_EQ(l.discarded, s.discarded);
    EXPECT_EQ(s.emitted.at(to_string(MsgType::kEndOfStream)), 2);
    test::expect_same_folder(dir + "/line", dir + "/tee");  // both gaze CSVs and the dataset
  }
}

TEST(DagGraph, AJoinOfAnAdtAndABvhReaderGivesTheUnionOfTheirDatasets) {
  const std::string dir = test::temp_dir("dag-join");
  auto detectors = [](const std::string& out) {
    std::vector<NodeSpec> t = {node("gaze_projector"), node("in_hand_detector"), node("reach_detector", {{"bodies_only", "true"}})};
    for (auto& n : curation_tail(out)) {
      if (n.type != "in_hand_detector") t.push_back(n);
    }
    return t;
  };
  for (int threads : {1, 2}) {
    SCOPED_TRACE(threads);
    const std::string out = fmt::format("{}/join{}", dir, threads);
    GraphSpec join;
    join.nodes = {node("adt_reader", {{"path", two_adt()}}), node("bvh_reader", {{"path", one_bvh()}})};
    const auto tail = add_chain(join, detectors(out));
    join.edges.push_back({0, tail.front()});
    join.edges.push_back({1, tail.front()});
    const RunStats s = run(join, threads);
    EXPECT_EQ(s.errors, 0);
    EXPECT_EQ(s.recordings, 3);
  }
  test::expect_same_folder(dir + "/join1", dir + "/join2");

  // The two line graphs, as curate builds them for one format.
  std::vector<NodeSpec> adt = {node("adt_reader", {{"path", two_adt()}}), node("gaze_projector")};
  for (auto& n : curation_tail(dir + "/adt")) adt.push_back(n);
  run(chain(adt), 2);
  run(chain({node("bvh_reader", {{"path", one_bvh()}}), node("gaze_projector"), node("reach_detector"),
             node("prime_detector"), node("sequence_cutter"), node("feature_encoder"),
             node("dataset_writer", {{"out", dir + "/bvh"}, {"print", "false"}})}),
      2);
  // Every sequence file of the join is the line graph's, and there are no others.
  const auto joined = test::folder_contents(dir + "/join1");
  const auto from_adt = test::folder_contents(dir + "/adt"), from_bvh = test::folder_contents(dir + "/bvh");
  std::size_t npy = 0, bvh_npy = 0;
  for (const auto& [name, bytes] : joined) {
    if (name.find(".npy") == std::string::npos || name == "Mean.npy" || name == "Std.npy") continue;
    ++npy;
    const auto* line = from_adt.count(name) ? &from_adt : from_bvh.count(name) ? &from_bvh : nullptr;
    ASSERT_NE(line, nullptr) << name << " is in neither line dataset";
    bvh_npy += line == &from_bvh;
    EXPECT_TRUE(line->at(name) == bytes) << name;
  }
  std::size_t line_npy = 0;
  for (const auto* d : {&from_adt, &from_bvh})
    for (const auto& [name, bytes] : *d)
      line_npy += name.find(".npy") != std::string::npos && name != "Mean.npy" && name != "Std.npy";
  EXPECT_EQ(npy, line_npy);
  EXPECT_GT(bvh_npy, 0u) << "the BVH recording gave no sequence; the join test needs one";
  // Index entries (with their split: the split is per dataset) and discard rows are the union;
  // each dataset's statistics are its line graph's.
  const json j = json::parse(test::read_text(dir + "/join1/index.json"));
  std::multiset<std::string> union_entries, joined_entries;
  for (const std::string d : {"adt", "bvh"}) {
    const json line = json::parse(test::read_text(dir + "/" + d + "/index.json"));  // kept: at() of a temporary dangles
    for (const auto& s : line.at("sequences")) union_entries.insert(s.dump());
  }
  for (const auto& s : j.at("sequences")) joined_entries.insert(s.dump());
  EXPECT_EQ(joined_entries, union_entries);
  auto rows = test::discarded_rows(dir + "/adt");
  for (auto& r : test::discarded_rows(dir + "/bvh")) rows.push_back(r);
  std::sort(rows.begin(), rows.end());
  EXPECT_EQ(test::discarded_rows(dir + "/join1"), rows);
  const json stats = json::parse(test::read_text(dir + "/join1/stats.json")).at("datasets");
  EXPECT_EQ(stats.at("generated"), json::parse(test::read_text(dir + "/adt/stats.json")).at("datasets").at("generated"));
  EXPECT_EQ(stats.at("primereach"), json::parse(test::read_text(dir + "/bvh/stats.json")).at("datasets").at("primereach"));

  // And it is the dataset of `curate adt:A bvh:B` (mixed_reader), byte for byte.
  std::string mixed;
  for (const auto& p : Params({{"p", two_adt()}}).list("p")) mixed += " adt:" + p;
  ASSERT_EQ(test::run_binary(fmt::format("curate{} bvh:{} --out {}/mixed", mixed, one_bvh(), dir), dir + "/mixed.log"), 0)
      << test::read_text(dir + "/mixed.log");
  std::error_code ec;
  fs::remove(dir + "/mixed.log", ec);
  test::expect_same_folder(dir + "/mixed", dir + "/join1");
}

TEST(DagGraph, AJoinOfTwoBranchesOfOneStreamIsRefused) {
  // reader ! t: tee ! gaze_projector ! j: event_log    t. ! j.   — j would get one stream's
  // messages twice, in no fixed order.
  GraphSpec g;
  g.nodes = {node("adt_reader", {{"path", two_adt()}}), node("tee", {}, "t"), node("gaze_projector"),
             node("event_log", {{"file", test::temp_dir("dag-refused") + "/e.jsonl"}}, "j")};
  g.edges = {{0, 1}, {1, 2}, {2, 3}, {1, 3}};
  try {
    run(g, 1);
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("j: event_log"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("joins two branches of one stream"), std::string::npos) << e.what();
  }
}

TEST(DagGraph, CyclesAndBranchesFromNowhereAreRefusedBeforeAnythingRuns) {
  GraphSpec cycle;
  cycle.nodes = {node("adt_reader", {{"path", two_adt()}}), node("gaze_projector"), node("tee", {}, "t")};
  cycle.edges = {{0, 1}, {1, 2}, {2, 1}};
  try {
    run(cycle, 1);
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("cycle"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("t: tee"), std::string::npos) << e.what();
  }
  GraphSpec dangling;
  dangling.nodes = {node("adt_reader", {{"path", two_adt()}}), node("gaze_projector"), node("event_log")};
  dangling.edges = {{0, 1}};
  try {
    run(dangling, 1);
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("event_log: no input"), std::string::npos) << e.what();
  }
}

TEST(DagGraph, RunDashFOfAGraphFileWritesWhatTheSameGraphLineWrites) {
  const std::string dir = test::temp_dir("dag-file");
  const std::string rec = Params({{"p", two_adt()}}).list("p").front();
  auto graph = [&](const std::string& out, const char* sep) {
    return fmt::format("adt_reader path={0} ! gaze_projector ! t: tee !{2}"
                       "  in_hand_detector ! prime_detector ! sequence_cutter ! feature_encoder ! dataset_writer out={1}/ds"
                       "{3}t. ! gaze_csv_writer file={1}/gaze.csv",
                       rec, out, sep[0] == '\n' ? "   # the dataset branch\n" : " ", sep);
  };
  test::write_text(dir + "/g.graph", "# a tee: the dataset and every gaze ray\n\n" + graph(dir + "/file", "\n") + "\n");
  fs::create_directories(dir + "/file");
  fs::create_directories(dir + "/line");
  ASSERT_EQ(test::run_binary(fmt::format("run -f {}/g.graph", dir), dir + "/file.log"), 0) << test::read_text(dir + "/file.log");
  ASSERT_EQ(test::run_binary(fmt::format("run \"{}\"", graph(dir + "/line", "  ")), dir + "/line.log"), 0)
      << test::read_text(dir + "/line.log");
  test::expect_same_folder(dir + "/line", dir + "/file");
  EXPECT_EQ(test::folder_contents(dir + "/file").count("gaze.csv"), 1u);
  // A bad element in the file is named with file:line:column.
  test::write_text(dir + "/bad.graph", "adt_reader path=x !\n  gaze_projektor\n");
  EXPECT_EQ(test::run_binary(fmt::format("run -f {}/bad.graph", dir), dir + "/bad.log"), 64);
  EXPECT_NE(test::read_text(dir + "/bad.log").find("bad.graph:2:3"), std::string::npos) << test::read_text(dir + "/bad.log");
  // So is a bad parameter, found when the element is built, before anything runs.
  test::write_text(dir + "/param.graph", fmt::format("adt_reader path={} !\n  gaze_projector max_gap_s=ten\n", rec));
  EXPECT_EQ(test::run_binary(fmt::format("run -f {}/param.graph", dir), dir + "/param.log"), 64);
  const std::string log = test::read_text(dir + "/param.log");
  EXPECT_NE(log.find("gaze_projector at " + dir + "/param.graph:2:3"), std::string::npos) << log;
  EXPECT_NE(log.find("max_gap_s"), std::string::npos) << log;
}

#ifdef PR_EXAMPLE_CUSTOM_GRAPH
TEST(DagGraph, TheCustomGraphExampleBuildsItsGraphInCodeWithAUserNode) {
  const std::string dir = test::temp_dir("dag-example");
  const std::string rec = Params({{"p", two_adt()}}).list("p").front();
  const std::string cmd = fmt::format("{} {} {}/ds > {}/out.txt 2> {}/err.txt", PR_EXAMPLE_CUSTOM_GRAPH, rec, dir, dir, dir);
  ASSERT_EQ(std::system(cmd.c_str()), 0) << test::read_text(dir + "/err.txt");
  const std::string out = test::read_text(dir + "/out.txt"), err = test::read_text(dir + "/err.txt");
  EXPECT_NE(out.find("mean prime gap"), std::string::npos) << out;     // the user node's report
  EXPECT_NE(err.find("t: tee ! sequence_cutter"), std::string::npos) << err;  // the builder's graph, as a line
  // Its dataset branch writes what the line graph without the report writes.
  std::vector<NodeSpec> line = {node("adt_reader", {{"path", rec}}), node("gaze_projector")};
  for (auto& n : curation_tail(dir + "/line")) line.push_back(n);
  run(chain(line), 2);
  test::expect_same_folder(dir + "/line", dir + "/ds");
}
#endif

}  // namespace dag_graph_test
}  // namespace pr
