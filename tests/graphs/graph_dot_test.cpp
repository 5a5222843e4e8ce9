// Graphviz output (graphs/graph_dot.hpp): labels, edges and their kinds, rendering with `dot`,
// and the `primereach graph` / `--print-graph=dot` commands.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fmt/format.h>
#include <regex>
#include <set>
#include <sys/wait.h>

#include "graphs/graph_dot.hpp"
#include "graphs/graph_spec.hpp"
#include "graphs/registry.hpp"
#include "util/test_util.hpp"

namespace fs = std::filesystem;

namespace pr {
namespace graph_dot_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

/// Runs the primereach binary; its exit code, stdout in `out`, stderr in `err`.
int run_cli(const std::string& args, std::string* out = nullptr, std::string* err = nullptr) {
  const std::string d = test::temp_dir("graph_dot_cli");
  const std::string cmd = fmt::format("{} {} >{}/out 2>{}/err", PR_BINARY, args, d, d);
  const int rc = std::system(cmd.c_str());
  if (out) *out = test::read_text(d + "/out");
  if (err) *err = test::read_text(d + "/err");
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

/// "n0 -> n1" pairs of a dot text.
std::set<std::pair<int, int>> edges_of(const std::string& dot) {
  std::set<std::pair<int, int>> e;
  const std::regex re(R"(n(\d+) -> n(\d+))");
  for (auto it = std::sregex_iterator(dot.begin(), dot.end(), re); it != std::sregex_iterator(); ++it)
    e.insert({std::stoi((*it)[1]), std::stoi((*it)[2])});
  return e;
}

/// The attribute list of node i.
std::string node_line(const std::string& dot, int i) {
  const std::string key = fmt::format("  n{} [", i);
  const auto at = dot.find(key);
  if (at == std::string::npos) return {};
  return dot.substr(at, dot.find('\n', at) - at);
}

/// The label of edge a -> b ("" when it has none).
std::string edge_line(const std::string& dot, int a, int b) {
  const std::string key = fmt::format("  n{} -> n{}", a, b);
  const auto at = dot.find(key);
  if (at == std::string::npos) return {};
  return dot.substr(at, dot.find('\n', at) - at);
}

const char* kDefault = "adt_reader path=rec ! gaze_projector ! in_hand_detector ! prime_detector window_s=10 "
                       "near_miss_m=0.05 ! sequence_cutter min_movement_m=0.2 ! feature_encoder ! "
                       "dataset_writer out=ds split_seed=0";

TEST(GraphDot, LabelsHaveTypesParamsAndPlacement) {
  const std::string dot = to_dot(parse_graph_line(kDefault));
  EXPECT_EQ(dot.rfind("digraph primereach {", 0), 0u);
  EXPECT_TRUE(test::contains(node_line(dot, 0), "<B>adt_reader</B>"));
  EXPECT_TRUE(test::contains(node_line(dot, 0), "path=rec"));
  EXPECT_TRUE(test::contains(node_line(dot, 0), "shape=invhouse"));  // a source
  EXPECT_TRUE(test::contains(node_line(dot, 3), "<B>prime_detector</B>"));
  EXPECT_TRUE(test::contains(node_line(dot, 3), "window_s=10"));
  EXPECT_TRUE(test::contains(node_line(dot, 3), "near_miss_m=0.05"));
  EXPECT_TRUE(test::contains(node_line(dot, 3), "per stream"));
  EXPECT_FALSE(test::contains(node_line(dot, 3), "peripheries"));
  EXPECT_TRUE(test::contains(node_line(dot, 6), "<B>dataset_writer</B>"));
  EXPECT_TRUE(test::contains(node_line(dot, 6), "out=ds"));
  EXPECT_TRUE(test::contains(node_line(dot, 6), "shared by all streams"));
  EXPECT_TRUE(test::contains(node_line(dot, 6), "peripheries=2"));
  // Edges carry the kinds, the ones added just above in bold; control kinds are left out.
  const std::set<std::pair<int, int>> chain = {{0, 1}, {1, 2}, {2, 3}, {3, 4}, {4, 5}, {5, 6}};
  EXPECT_EQ(edges_of(dot), chain);
  EXPECT_TRUE(test::contains(edge_line(dot, 0, 1), "GazeSampleBatch"));
  EXPECT_TRUE(test::contains(edge_line(dot, 1, 2), "<B>GazeRayBatch</B>"));
  EXPECT_FALSE(test::contains(edge_line(dot, 1, 2), "GazeSampleBatch"));
  EXPECT_TRUE(test::contains(edge_line(dot, 2, 3), "<B>EventBatch</B>"));
  EXPECT_TRUE(test::contains(edge_line(dot, 3, 4), "<B>Prime</B>"));
  EXPECT_TRUE(test::contains(edge_line(dot, 4, 5), "<B>Sequence</B>"));
  EXPECT_FALSE(test::contains(edge_line(dot, 4, 5), "StreamInfo"));
  // Characters that mean something in dot's HTML labels are escaped; long values are shortened.
  GraphSpec odd = parse_graph_line("adt_reader path=\"a<b>&c\" ! event_log");
  odd.nodes[0].params.set("dataset", std::string(100, 'x') + "END");
  const std::string o = to_dot(odd);
  EXPECT_TRUE(test::contains(o, "path=a&lt;b&gt;&amp;c")) << o;
  EXPECT_TRUE(test::contains(o, "...")) << o;
  EXPECT_TRUE(test::contains(o, "END")) << o;
}

TEST(GraphDot, DagWithTeeHasItsEdges) {
  // adt_reader ! gaze_projector ! t: tee ! gaze_csv_writer     t. ! in_hand_detector ! prime_detector
  GraphSpec g;
  for (const char* t : {"adt_reader", "gaze_projector", "tee", "gaze_csv_writer", "in_hand_detector", "prime_detector",
                        "dataset_writer"})
    {
    NodeSpec n;
    n.type = t;
    g.nodes.push_back(n);
  }
  g.nodes[2].name = "t";
  g.nodes[3].params.set("file", "g.csv");
  g.nodes[6].params.set("out", "ds");
  g.edges = {{0, 1}, {1, 2}, {2, 3}, {2, 4}, {4, 5}, {5, 6}};
  const std::string dot = to_dot(g);
  const std::set<std::pair<int, int>> expected = {{0, 1}, {1, 2}, {2, 3}, {2, 4}, {4, 5}, {5, 6}};
  EXPECT_EQ(edges_of(dot), expected);
  EXPECT_TRUE(test::contains(node_line(dot, 2), "t: <B>tee</B>"));
  // Both branches get what the tee got; the csv branch has no events.
  EXPECT_TRUE(test::contains(edge_line(dot, 2, 3), "GazeRayBatch"));
  EXPECT_TRUE(test::contains(edge_line(dot, 2, 4), "GazeRayBatch"));
  EXPECT_FALSE(test::contains(edge_line(dot, 2, 3), "EventBatch"));
  EXPECT_FALSE(test::contains(dot, "#dc2626"));  // no element fails its check

  // The same graph written in the graph language.
  const GraphSpec parsed = parse_graph_line(
      "adt_reader path=rec ! gaze_projector ! t: tee ! gaze_csv_writer file=g.csv "
      "t. ! in_hand_detector ! prime_detector ! dataset_writer out=ds");
  std::set<std::pair<std::string, std::string>> typed;
  for (const auto& e : parsed.all_edges()) typed.insert({parsed.nodes[e.from].type, parsed.nodes[e.to].type});
  const std::set<std::pair<std::string, std::string>> want = {
      {"adt_reader", "gaze_projector"}, {"gaze_projector", "tee"},         {"tee", "gaze_csv_writer"},
      {"tee", "in_hand_detector"},      {"in_hand_detector", "prime_detector"}, {"prime_detector", "dataset_writer"}};
  EXPECT_EQ(typed, want);
  EXPECT_EQ(edges_of(to_dot(parsed)).size(), 6u);
}

TEST(GraphDot, TypeErrorsAreDrawnInRed) {
  const std::string dot = to_dot(parse_graph_line("adt_reader path=x ! gaze_projector ! prime_detector ! dataset_writer out=o"));
  EXPECT_TRUE(test::contains(node_line(dot, 2), "#dc2626")) << dot;
  EXPECT_TRUE(test::contains(node_line(dot, 2), "tooltip=\"line 1, column 38: prime_detector needs EventBatch")) << dot;
  EXPECT_FALSE(test::contains(node_line(dot, 1), "#dc2626"));
  // Unknown and unchecked types are drawn too (dashed: no port info).
  const std::string u = to_dot(parse_graph_line("adt_reader path=x ! no_such_type ! event_log"));
  EXPECT_TRUE(test::contains(node_line(u, 1), "dashed"));
  EXPECT_TRUE(test::contains(edge_line(u, 1, 2), "any"));
}

TEST(GraphDot, DefaultCurationGraphRendersWithGraphviz) {
  if (!have_graphviz()) GTEST_SKIP() << "Graphviz `dot` is not installed (Debian package graphviz)";
  const std::string d = test::temp_dir("graph_dot_render");
  std::string dot, err;
  ASSERT_EQ(run_cli("curate --format adt REC --out ds --print-graph=dot", &dot, &err), 0) << err;
  EXPECT_EQ(dot.rfind("digraph", 0), 0u) << dot;
  test::write_text(d + "/g.dot", dot);
  const std::string cmd = fmt::format("dot -Tsvg {0}/g.dot -o {0}/g.svg 2>{0}/dot.err", d);
  const int rc = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(rc) && WEXITSTATUS(rc) == 0) << test::read_text(d + "/dot.err");
  EXPECT_TRUE(test::contains(test::read_text(d + "/g.svg"), "<svg"));
  EXPECT_TRUE(test::read_text(d + "/dot.err").empty()) << test::read_text(d + "/dot.err");  // no warnings

  // write_svg: the same through the library, nothing left beside it.
  write_svg(dot, d + "/lib.svg");
  EXPECT_TRUE(test::contains(test::read_text(d + "/lib.svg"), "<svg"));
  int files = 0;
  for (const auto& e : fs::directory_iterator(d)) files += e.path().filename().string().find(".tmp-") != std::string::npos;
  EXPECT_EQ(files, 0);
  // Bad dot text: dot's own message, and no file.
  try {
    write_svg("digraph { a -> }", d + "/bad.svg");
    ADD_FAILURE() << "no error";
  } catch (const DataError& e) {
    EXPECT_TRUE(test::contains(e.what(), "dot -Tsvg failed")) << e.what();
  }
  EXPECT_FALSE(fs::exists(d + "/bad.svg"));
}

TEST(GraphDot, MissingGraphvizIsAClearError) {
  const std::string empty = test::temp_dir("graph_dot_nopath");
  const char* old = std::getenv("PATH");
  const std::string saved = old ? old : "";
  setenv("PATH", empty.c_str(), 1);
  EXPECT_FALSE(have_graphviz());
  try {
    write_svg("digraph { a }", empty + "/g.svg");
    ADD_FAILURE() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_TRUE(test::contains(e.what(), "graphviz")) << e.what();
  }
  setenv("PATH", saved.c_str(), 1);
  EXPECT_FALSE(fs::exists(empty + "/g.svg"));
}

TEST(GraphDot, GraphCommand) {
  const std::string d = test::temp_dir("graph_cmd");
  const std::string line = "adt_reader path=x ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter ! "
                           "dataset_writer out=o";
  std::string out, err;
  ASSERT_EQ(run_cli("graph --dot \"" + line + "\"", &out, &err), 0) << err;
  EXPECT_EQ(out, to_dot(parse_graph_line(line)));
  if (have_graphviz()) {
    ASSERT_EQ(run_cli("graph --dot \"" + line + "\" --svg " + d + "/g.svg", &out, &err), 0) << err;
    EXPECT_TRUE(out.empty());
    EXPECT_TRUE(test::contains(test::read_text(d + "/g.svg"), "<svg"));
  }
  // A graph file.
  test::write_text(d + "/g.graph", "# the curation graph\nadt_reader path=x ! gaze_projector !\n  in_hand_detector ! "
                                   "prime_detector ! sequence_cutter ! dataset_writer out=o\n");
  ASSERT_EQ(run_cli("graph -f " + d + "/g.graph", &out, &err), 0) << err;
  EXPECT_EQ(edges_of(out).size(), 5u);
  // A type error: named on stderr, still drawn, exit 64.
  EXPECT_EQ(run_cli("graph --dot \"adt_reader path=x ! gaze_projector ! prime_detector ! dataset_writer out=o\"", &out, &err), 64);
  EXPECT_TRUE(test::contains(err, "prime_detector needs EventBatch")) << err;
  EXPECT_TRUE(test::contains(out, "#dc2626"));
  // A structural error or no graph: exit 64, nothing drawn.
  EXPECT_EQ(run_cli("graph --dot \"adt_reader path=x ! no_such_node\"", &out, &err), 64);
  EXPECT_TRUE(out.empty());
  EXPECT_EQ(run_cli("graph", &out, &err), 64);
  // MPS: warnings, not errors.
  EXPECT_EQ(run_cli("graph --dot \"mps_reader path=m ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter ! "
                    "dataset_writer out=o\"",
                    &out, &err),
            0);
  EXPECT_TRUE(test::contains(err, "no ObjectStateBatch reaches it")) << err;
}

TEST(GraphDot, PrintGraphFlags) {
  std::string out, err;
  ASSERT_EQ(run_cli("curate --format adt REC --out ds --print-graph", &out, &err), 0) << err;
  EXPECT_EQ(out.rfind("adt_reader path=REC ! gaze_projector", 0), 0u) << out;  // today's line
  ASSERT_EQ(run_cli("curate --format adt REC --out ds --print-graph=dot", &out, &err), 0) << err;
  EXPECT_EQ(out.rfind("digraph", 0), 0u) << out;
  EXPECT_EQ(run_cli("curate --format adt REC --out ds --print-graph=png", &out, &err), 64);
  const std::string line = "adt_reader path=x ! gaze_projector ! event_log";
  ASSERT_EQ(run_cli("run \"" + line + "\" --print-graph", &out, &err), 0) << err;
  EXPECT_EQ(out, line + "\n");
  ASSERT_EQ(run_cli("run \"" + line + "\" --print-graph=dot", &out, &err), 0) << err;
  EXPECT_EQ(out, to_dot(parse_graph_line(line)));
  const std::string live_dir = test::temp_dir("graph_dot_live") + "/out";
  ASSERT_EQ(run_cli("live --listen tcp://127.0.0.1:1 --out " + live_dir + " --print-graph=dot", &out, &err), 0) << err;
  EXPECT_TRUE(test::contains(out, "<B>live_source</B>"));
  EXPECT_FALSE(fs::exists(live_dir));  // printing creates nothing
  ASSERT_EQ(run_cli("live --listen tcp://127.0.0.1:1 --out " + live_dir + " --print-graph", &out, &err), 0) << err;
  EXPECT_EQ(out.rfind("live_source ", 0), 0u) << out;
  EXPECT_TRUE(test::contains(out, " listen=tcp://127.0.0.1:1 ")) << out;
}

}  // namespace graph_dot_test
}  // namespace pr
