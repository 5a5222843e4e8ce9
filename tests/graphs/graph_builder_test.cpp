// GraphBuilder (graphs/graph_builder.hpp): the same GraphSpec as the line and file forms of a
// graph; check_structure (graphs/graph_check.hpp) on good and bad graphs, with positions; a run
// through the builder.
#include "graphs/graph_builder.hpp"

#include <gtest/gtest.h>

#include <fmt/format.h>
#include <string>
#include <vector>

#include "graphs/graph_check.hpp"
#include "graphs/graph_spec.hpp"
#include "graphs/runner.hpp"
#include "nodes/node.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace graph_builder_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

using test::contains;

using test::config_error;

std::string edges_str(const GraphSpec& g) {
  std::string s;
  for (const auto& e : g.all_edges()) s += fmt::format("{}->{} ", e.from, e.to);
  return s;
}

#define EXPECT_SAME_GRAPH(a, b) \
  EXPECT_TRUE(same_graph(a, b)) << (a).to_line() << "\n" << (b).to_line() << "\n" << edges_str(a) << "\n" << edges_str(b)

// ================================================================== builder = line = file

TEST(GraphBuilder, ChainIsTheChainForm) {
  GraphBuilder g;
  auto r = g.add("adt_reader", {{"path", "rec"}});
  auto p = g.add("gaze_projector");
  auto d = g.add("prime_detector", {{"window_s", "10"}});
  auto w = g.add("dataset_writer", {{"out", "ds"}}, "writer");
  g.link(r, p).link(p, d).link(d, w);
  const GraphSpec s = g.spec();
  EXPECT_TRUE(s.edges.empty());
  EXPECT_TRUE(s.is_chain());
  const std::string line = "adt_reader path=rec ! gaze_projector ! prime_detector window_s=10 ! writer: dataset_writer out=ds";
  EXPECT_SAME_GRAPH(s, parse_graph_line(line));
  EXPECT_EQ(s.to_line(), line);
  EXPECT_EQ(s.nodes[3].name, "writer");
  EXPECT_EQ(s.nodes[3].pos.line, 0);  // built in code: no position
  EXPECT_EQ(g.size(), 4u);
  EXPECT_EQ(g.node(d).params.str("window_s"), "10");
  // Params as a Params object.
  GraphBuilder h;
  Params pp;
  pp.set("path", "rec");
  auto hr = h.add("adt_reader", pp);  // (two add() calls as link()'s arguments run in either order)
  h.link(hr, h.add("event_log"));
  EXPECT_SAME_GRAPH(h.spec(), parse_graph_line("adt_reader path=rec ! event_log"));
  // Linked out of the order added: not the chain form, still a chain of links.
  GraphBuilder o;
  auto ow = o.add("event_log");
  auto orr = o.add("adt_reader", {{"path", "rec"}});
  o.link(orr, ow);
  EXPECT_FALSE(o.spec().edges.empty());
  EXPECT_SAME_GRAPH(o.spec(), parse_graph_line(o.spec().to_line()));
}

const char* kTeeLine =
    "adt_reader path=rec ! gaze_projector ! t: tee ! writer: dataset_writer out=ds  t. ! gaze_csv_writer file=g.csv";
const char* kTeeFile = R"(# the tee example of graph_builder.hpp
adt_reader path=rec !
    gaze_projector !
    t: tee !
    writer: dataset_writer out=ds

t. ! gaze_csv_writer file=g.csv   # the side branch
)";

TEST(GraphBuilder, TeeGraphEqualsLineAndFile) {
  GraphBuilder g;
  auto r = g.add("adt_reader", {{"path", "rec"}});
  auto p = g.add("gaze_projector");
  g.link(r, p);
  auto t = g.tee(p, "t");
  auto w = g.add("dataset_writer", {{"out", "ds"}}, "writer");
  auto c = g.add("gaze_csv_writer", {{"file", "g.csv"}});
  g.link(t, w).link(t, c);
  const GraphSpec s = g.spec();
  EXPECT_EQ(s.edges.size(), 4u);
  EXPECT_EQ(g.node(t).type, "tee");
  const GraphSpec line = parse_graph_line(kTeeLine);
  const GraphSpec file = parse_graph_text(kTeeFile, "tee.graph");
  EXPECT_SAME_GRAPH(s, line);
  EXPECT_SAME_GRAPH(file, line);
  EXPECT_EQ(s.to_line(), kTeeLine);
  EXPECT_EQ(file.nodes[2].pos.str(), "tee.graph:4:8");
  EXPECT_NO_THROW(check_structure(s));
  EXPECT_NO_THROW(check_structure(file));

  // An unnamed tee: to_line() labels it for the branch, and it parses back unnamed.
  GraphBuilder u;
  auto ur = u.add("adt_reader", {{"path", "rec"}});
  auto ut = u.tee(ur);
  u.link(ut, u.add("event_log"));
  u.link(ut, u.add("gaze_csv_writer", {{"file", "g.csv"}}));
  const GraphSpec us = u.spec();
  EXPECT_EQ(us.to_line(), "adt_reader path=rec ! @tee1: tee ! event_log  @tee1. ! gaze_csv_writer file=g.csv");
  EXPECT_SAME_GRAPH(parse_graph_line(us.to_line()), us);
}

// Two readers joined, the join named and defined after the chains that use it.
TEST(GraphBuilder, JoinOfTwoReadersEqualsLineAndFile) {
  GraphBuilder g;
  auto a = g.add("adt_reader", {{"path", "a"}});
  auto b = g.add("bvh_reader", {{"path", "b.bvh"}});
  auto j = g.add("gaze_projector", {}, "j");
  g.link(a, j).link(b, j);
  auto d = g.add("reach_detector");
  g.link(j, d);
  g.link(d, g.add("event_log"));
  const GraphSpec line = parse_graph_line("adt_reader path=a ! j.  bvh_reader path=b.bvh ! j.  j: gaze_projector ! "
                                          "reach_detector ! event_log");
  const GraphSpec file = parse_graph_text("adt_reader path=a ! j.\nbvh_reader path=b.bvh !\n  j.\n\n"
                                          "j: gaze_projector ! reach_detector !  # forward references above\n"
                                          "  event_log\n",
                                          "join.graph");
  EXPECT_SAME_GRAPH(g.spec(), line);
  EXPECT_SAME_GRAPH(file, line);
  EXPECT_SAME_GRAPH(parse_graph_line(g.spec().to_line()), line);
  EXPECT_NO_THROW(check_structure(line));
  EXPECT_EQ(file.nodes[2].pos.str(), "join.graph:5:4");
}

TEST(GraphBuilder, BadUse) {
  GraphBuilder g;
  std::string msg = config_error([&] { g.add("adt_reader", {}, "bad name"); });
  EXPECT_TRUE(contains(msg, "'bad name'")) << msg;
  msg = config_error([&] { g.add("adt_reader", {}, "@anon"); });
  EXPECT_TRUE(contains(msg, "'@anon'")) << msg;
  auto r = g.add("adt_reader", {{"path", "x"}});
  msg = config_error([&] { g.link(r, NodeRef{5}); });
  EXPECT_TRUE(contains(msg, "element 6 does not exist")) << msg;
  g.add("event_log");
  msg = config_error([&] { g.spec(); });  // two elements, no link: not a chain
  EXPECT_TRUE(contains(msg, "no link")) << msg;
  EXPECT_TRUE(contains(msg, "adt_reader, event_log")) << msg;
}

// ================================================================== check_structure

struct BadGraph {
  std::string text;
  std::vector<std::string> expect;  // the first is the message's start
};

void expect_structure_error(const GraphSpec& g, const std::vector<std::string>& expect) {
  const std::string msg = config_error([&] { check_structure(g); });
  EXPECT_EQ(msg.rfind(expect[0], 0), 0u) << msg;
  for (const auto& part : expect) EXPECT_TRUE(contains(msg, part)) << "'" << part << "' in: " << msg;
}

TEST(GraphCheck, AcceptsChainsTeesAndJoins) {
  for (const char* line :
       {"adt_reader path=rec ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter ! dataset_writer out=ds",
        kTeeLine, "adt_reader path=a ! j.  bvh_reader path=b ! j.  j: gaze_projector ! reach_detector ! event_log",
        "adt_reader path=a ! event_log  bvh_reader path=b ! gaze_projector ! event_log",
        "zmq_source endpoint=tcp://127.0.0.1:5555 ! p: gaze_projector ! event_log  p. ! gaze_csv_writer file=g.csv"}) {
    SCOPED_TRACE(line);
    EXPECT_NO_THROW(check_structure(parse_graph_line(line)));
  }
}

TEST(GraphCheck, StructureErrorsNameElementAndPosition) {
  const std::vector<BadGraph> cases = {
      // unknown element: its position, the type, the known names
      {"adt_reader path=a ! gaze_projektor ! event_log",
       {"line 1, column 21: ", "unknown node 'gaze_projektor'", "gaze_projector", "adt_reader", "dataset_writer"}},
      {"adt_reader path=a ! gp: gaze_projektor", {"line 1, column 25: ", "'gaze_projektor'", "named 'gp'"}},
      // cycle: every element on it, with positions
      {"adt_reader path=a ! j: gaze_projector ! in_hand_detector ! prime_detector ! j.",
       {"line 1, column 24: j: gaze_projector: a cycle", "j: gaze_projector (line 1, column 24)",
        "in_hand_detector (line 1, column 41)", "prime_detector (line 1, column 60)", "-> j: gaze_projector"}},
      // dangling branches
      {"gaze_projector ! dataset_writer out=x", {"line 1, column 1: gaze_projector: no input", "dangling", "no source"}},
      {"adt_reader path=a ! event_log  w: dataset_writer out=x  w. ! gaze_csv_writer file=g.csv",
       {"line 1, column 35: w: dataset_writer: no input", "dangling"}},
      {"adt_reader path=a ! t: tee ! event_log  g: gaze_projector ! t.",
       {"line 1, column 44: g: gaze_projector: no input", "dangling"}},
      // a source with an input
      {"adt_reader path=a ! gaze_projector ! bvh_reader path=b ! event_log",
       {"line 1, column 38: bvh_reader: a source has an input", "gaze_projector (line 1, column 21)"}},
      {"adt_reader path=a ! z: zmq_source endpoint=tcp://x:1 ! event_log", {"line 1, column 24: z: zmq_source", "source has an input"}},
      // a source into nothing
      {"adt_reader path=a  bvh_reader path=b ! event_log", {"line 1, column 1: adt_reader: reads into nothing"}},
      {"adt_reader path=a", {"line 1, column 1: adt_reader: reads into nothing"}},
      // no source at all (every element has an input: a cycle)
      {"j: gaze_projector ! event_log ! j.", {"line 1, column 4: j: gaze_projector: the graph has no source"}},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.text);
    expect_structure_error(parse_graph_line(c.text), c.expect);
  }
  // The same in a file: file:line:column.
  expect_structure_error(parse_graph_text("adt_reader path=a !\n  gaze_projector !\n  evnt_log\n", "bad.graph"),
                         {"bad.graph:3:3: ", "unknown node 'evnt_log'"});
  expect_structure_error(
      parse_graph_text("adt_reader path=a ! t: tee ! event_log\n\n# a branch that starts nowhere\ngaze_csv_writer file=g.csv\n",
                       "bad.graph"),
      {"bad.graph:4:1: gaze_csv_writer: no input", "dangling"});
}

// What only code can write: a name twice, an edge to nowhere, positions unknown ("element N").
TEST(GraphCheck, BuilderMadeErrors) {
  GraphBuilder g;
  auto r = g.add("adt_reader", {{"path", "a"}});
  auto t = g.tee(r, "w");
  g.link(t, g.add("event_log", {}, "w"));
  expect_structure_error(g.spec(), {"element 3: w: event_log: name 'w' used twice", "w: tee (element 2)",
                                    "w: event_log (element 3)"});

  GraphBuilder u;
  auto ur = u.add("adt_reader", {{"path", "a"}});
  u.link(ur, u.add("evnt_log"));
  expect_structure_error(u.spec(), {"element 2: unknown node 'evnt_log'"});

  GraphBuilder c;
  auto cr = c.add("adt_reader", {{"path", "a"}});
  auto cp = c.add("gaze_projector");
  auto cd = c.add("reach_detector");
  c.link(cr, cp).link(cp, cd).link(cd, cp);
  expect_structure_error(c.spec(), {"element 2: gaze_projector: a cycle", "gaze_projector (element 2) -> reach_detector (element 3) -> gaze_projector"});

  GraphBuilder d;
  auto dr = d.add("adt_reader", {{"path", "a"}});
  d.link(dr, d.add("event_log"));
  auto lone = d.add("gaze_csv_writer", {{"file", "g.csv"}});
  (void)lone;
  expect_structure_error(d.spec(), {"element 3: gaze_csv_writer: no input", "dangling"});

  GraphSpec s = parse_graph_line("adt_reader path=a ! event_log");
  s.edges = {{0, 1}, {1, 7}};
  expect_structure_error(s, {"graph: edge 2", "event_log (line 1, column 21)", "element 8", "does not exist"});

  EXPECT_TRUE(contains(config_error([] { check_structure(GraphSpec{}); }), "no elements"));
}

TEST(GraphCheck, CheckGraphChecksStructureFirst) {
  EXPECT_NO_THROW(check_graph(parse_graph_line(
      "adt_reader path=rec ! gaze_projector ! t: tee ! in_hand_detector ! prime_detector ! sequence_cutter ! "
      "dataset_writer out=ds  t. ! gaze_csv_writer file=g.csv")));
  const std::string msg = config_error([] { check_graph(parse_graph_line("gaze_projector ! event_log")); });
  EXPECT_TRUE(contains(msg, "no input")) << msg;
}

// ================================================================== running

TEST(GraphBuilder, RunsTheGraph) {
  const std::string rec = test::scenario("builder_run", 90, 6, 5);
  const std::string dir = test::temp_dir("builder_run");
  const std::string line = fmt::format(
      "adt_reader path={} ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter ! dataset_writer out={} "
      "print=false",
      rec, dir + "/line");
  const RunStats by_line = run_graph(parse_graph_line(line));

  GraphBuilder g;
  auto r = g.add("adt_reader", {{"path", rec}});
  auto p = g.add("gaze_projector");
  auto h = g.add("in_hand_detector");
  auto d = g.add("prime_detector");
  auto c = g.add("sequence_cutter");
  auto w = g.add("dataset_writer", {{"out", dir + "/builder"}, {"print", "false"}});
  g.link(r, p).link(p, h).link(h, d).link(d, c).link(c, w);
  const RunStats by_builder = g.run();
  EXPECT_EQ(by_builder.errors, 0);
  EXPECT_EQ(by_builder.envelopes, by_line.envelopes);
  EXPECT_EQ(by_builder.sequences, by_line.sequences);
  EXPECT_GT(by_builder.sequences, 0);
  test::expect_same_folder(dir + "/line", dir + "/builder");

  // A DAG: a tee with the gaze table on a side branch; the dataset is the chain's.
  GraphBuilder t;
  auto tr = t.add("adt_reader", {{"path", rec}});
  auto tp = t.add("gaze_projector");
  t.link(tr, tp);
  auto tt = t.tee(tp, "t");
  auto th = t.add("in_hand_detector");
  auto td = t.add("prime_detector");
  auto tc = t.add("sequence_cutter");
  auto tw = t.add("dataset_writer", {{"out", dir + "/tee"}, {"print", "false"}});
  auto tg = t.add("gaze_csv_writer", {{"file", dir + "/gaze.csv"}});
  t.link(tt, th).link(th, td).link(td, tc).link(tc, tw).link(tt, tg);
  EXPECT_FALSE(t.spec().is_chain());
  const RunStats by_tee = t.run();
  EXPECT_EQ(by_tee.errors, 0);
  EXPECT_EQ(by_tee.sequences, by_line.sequences);
  test::expect_same_folder(dir + "/line", dir + "/tee");
  EXPECT_GT(test::read_text(dir + "/gaze.csv").size(), 100u);

  // An invalid graph is refused before anything runs.
  GraphBuilder bad;
  auto bp = bad.add("gaze_projector");
  bad.link(bp, bad.add("dataset_writer", {{"out", dir + "/bad"}}));
  const std::string msg = config_error([&] { bad.run(); });
  EXPECT_TRUE(contains(msg, "element 1: gaze_projector: no input")) << msg;
}

}  // namespace graph_builder_test
}  // namespace pr
