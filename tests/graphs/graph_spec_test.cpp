// Graph lines ("a k=v ! b ! c x=1 y=\"two words\""): parsing, the to_line round trip, the syntax errors,
// and the typed Params getters the nodes read their parameters with. Then graphs that are not one
// chain (names, branches, joins, forward references), graph files, positions in errors.
#include "graphs/graph_spec.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <limits>
#include <string>
#include <vector>

#include "nodes/node.hpp"  // ConfigError
#include "nodes/params.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace graph_spec_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

using KV = std::map<std::string, std::string>;

using test::config_error;

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

void expect_same(const GraphSpec& a, const GraphSpec& b) {
  ASSERT_EQ(a.nodes.size(), b.nodes.size());
  for (std::size_t i = 0; i < a.nodes.size(); ++i) {
    EXPECT_EQ(a.nodes[i].type, b.nodes[i].type) << i;
    EXPECT_EQ(a.nodes[i].params.values(), b.nodes[i].params.values()) << i;
  }
}

// ================================================================== parsing

TEST(GraphSpec, ParsesNodesAndParams) {
  GraphSpec g = parse_graph_line("a k=v ! b ! c x=1 y=\"two words\"");
  ASSERT_EQ(g.nodes.size(), 3u);
  EXPECT_EQ(g.nodes[0].type, "a");
  EXPECT_EQ(g.nodes[0].params.values(), (KV{{"k", "v"}}));
  EXPECT_EQ(g.nodes[1].type, "b");
  EXPECT_TRUE(g.nodes[1].params.values().empty());
  EXPECT_EQ(g.nodes[2].type, "c");
  EXPECT_EQ(g.nodes[2].params.values(), (KV{{"x", "1"}, {"y", "two words"}}));
}

// Whitespace of any kind and amount, '!' with or without spaces around it.
TEST(GraphSpec, WhitespaceAndBangSpacing) {
  GraphSpec g =
      parse_graph_line("  \tadt_reader  path=/data/rec\t!gaze_projector!  prime_detector window_s=10\n ");
  ASSERT_EQ(g.nodes.size(), 3u);
  EXPECT_EQ(g.nodes[0].type, "adt_reader");
  EXPECT_EQ(g.nodes[0].params.str("path"), "/data/rec");
  EXPECT_EQ(g.nodes[1].type, "gaze_projector");
  EXPECT_EQ(g.nodes[2].type, "prime_detector");
  EXPECT_EQ(g.nodes[2].params.real("window_s", 0), 10.0);
  GraphSpec one = parse_graph_line("single");
  ASSERT_EQ(one.nodes.size(), 1u);
  EXPECT_EQ(one.nodes[0].type, "single");
}

// Quoted values keep spaces, '!' and '=' literally, \" and \\ are escapes, "" is an empty value, and the
// first '=' splits key from value.
TEST(GraphSpec, QuotedValuesAndEscapes) {
  GraphSpec g = parse_graph_line(
      R"(n a="x ! y" b="say \"hi\"" c="back\\slash" d="" e=k=v f=pre"mid dle"post g="tab	here")");
  ASSERT_EQ(g.nodes.size(), 1u);
  const auto& p = g.nodes[0].params;
  EXPECT_EQ(p.str("a"), "x ! y");
  EXPECT_EQ(p.str("b"), "say \"hi\"");
  EXPECT_EQ(p.str("c"), "back\\slash");
  EXPECT_TRUE(p.has("d"));
  EXPECT_EQ(p.str("d", "default"), "");
  EXPECT_EQ(p.str("e"), "k=v");
  EXPECT_EQ(p.str("f"), "premid dlepost");
  EXPECT_EQ(p.str("g"), "tab\there");
}

// parse(to_line(g)) gives the same nodes and parameters, including values that need quoting.
TEST(GraphSpec, ToLineRoundTrip) {
  for (const char* line :
       {"a k=v ! b ! c x=1 y=\"two words\"",
        "adt_reader path=/data/adt/rec1 ! gaze_projector ! prime_detector window_s=10 near_miss_m=0.05",
        R"(n a="x ! y" b="say \"hi\"" c="back\\slash" d="" e=k=v g="tab	here" h=plain\back)",
        "x ! y ! z"}) {
    SCOPED_TRACE(line);
    GraphSpec g = parse_graph_line(line);
    const std::string again = g.to_line();
    GraphSpec g2 = parse_graph_line(again);
    expect_same(g, g2);
    EXPECT_EQ(g2.to_line(), again);  // the line form is a fixed point
  }
  // Built in code rather than parsed.
  GraphSpec g;
  g.nodes.push_back({"zmq_source", Params(KV{{"url", "tcp://*:5555"}, {"note", "a \"b\" c!"}})});
  g.nodes.push_back({"dataset_writer", Params(KV{{"out", "/tmp/out dir"}, {"empty", ""}, {"q", "\\\""}})});
  expect_same(parse_graph_line(g.to_line()), g);
  EXPECT_EQ(parse_graph_line("a k=v ! b").to_line(), "a k=v ! b");
}

// Regression (was a bug, now fixed): needs_quotes() (graph_spec.cpp) only quotes values containing ' ', '\t', '"' or '!', and
// tokenize() splits unquoted text on '\n' and '\r' too. A value with a line break is therefore written
// unquoted by to_line() and does not survive parse(to_line(g)): "n v=line1\nline2" re-parses as
// parameter v=line1 followed by the bare token "line2" -> ConfigError ("expected key=value").
// Expected: the value is quoted and the round trip gives v = "line1\nline2" (quoted newlines are kept).
TEST(GraphSpec, ToLineRoundTripWithLineBreakInValue) {
  GraphSpec g;
  g.nodes.push_back({"n", Params(KV{{"v", "line1\nline2"}, {"w", "cr\rhere"}})});
  GraphSpec back;
  ASSERT_NO_THROW(back = parse_graph_line(g.to_line())) << g.to_line();
  expect_same(back, g);
}

// A quoted newline is part of the value (what the fix above would rely on).
TEST(GraphSpec, QuotedNewlineIsKept) {
  GraphSpec g = parse_graph_line("n v=\"line1\nline2\"");
  EXPECT_EQ(g.nodes.at(0).params.str("v"), "line1\nline2");
}

TEST(GraphSpec, SyntaxErrors) {
  struct Case {
    const char* line;
    const char* expect;
  };
  for (const Case& c : std::vector<Case>{{"", "no nodes"},
                                         {"   \t ", "no nodes"},
                                         {"! a", "'!'"},
                                         {"a !", "ends with '!'"},
                                         {"a ! b !", "ends with '!'"},
                                         {"a ! ! b", "'!'"},
                                         {"!", "'!'"},
                                         {"k=v a", "k=v"},
                                         {"a ! k=v", "k=v"},
                                         {"a key", "'key'"},
                                         {"a k=v novalue", "'novalue'"},
                                         {"a =value", "'=value'"},
                                         {"a k=1 k=2", "'k' given twice"},
                                         {"a k=1 ! b k=2 j=3 j=4", "'j' given twice"},
                                         {"a k=\"unterminated", "unterminated quote"},
                                         {"a k=\"x\\\"", "unterminated quote"}}) {
    SCOPED_TRACE(c.line);
    std::string msg = config_error([&] { parse_graph_line(c.line); });
    EXPECT_TRUE(contains(msg, c.expect)) << msg;
  }
  // The same key on different nodes is fine.
  EXPECT_NO_THROW(parse_graph_line("a k=1 ! b k=2"));
}

// Errors name the element they are in.
TEST(GraphSpec, ErrorsNameTheElement) {
  std::string msg = config_error([] { parse_graph_line("a ! b oops"); });
  EXPECT_TRUE(contains(msg, "b: expected key=value")) << msg;
  msg = config_error([] { parse_graph_line("a ! b ! x=1"); });
  EXPECT_TRUE(contains(msg, "element 3")) << msg;
}

// ================================================================== Params

TEST(Params, TypedGettersAndDefaults) {
  Params p(KV{{"s", "text"},
              {"r", "-1.5e-3"},
              {"i", "-42"},
              {"big", "9223372036854775807"},
              {"t", "true"},
              {"f", "off"},
              {"one", "1"},
              {"zero", "0"},
              {"yes", "yes"},
              {"no", "no"},
              {"on", "on"},
              {"false", "false"},
              {"int_as_real", "10"}});
  EXPECT_EQ(p.str("s"), "text");
  EXPECT_EQ(p.str("absent", "dflt"), "dflt");
  EXPECT_EQ(p.str("absent"), "");
  EXPECT_DOUBLE_EQ(p.real("r", 0), -1.5e-3);
  EXPECT_EQ(p.real("int_as_real", 0), 10.0);
  EXPECT_EQ(p.real("absent", 2.5), 2.5);
  EXPECT_EQ(p.integer("i", 0), -42);
  EXPECT_EQ(p.integer("big", 0), std::numeric_limits<long long>::max());
  EXPECT_EQ(p.integer("absent", 7), 7);
  EXPECT_TRUE(p.flag("t", false));
  EXPECT_FALSE(p.flag("f", true));
  EXPECT_TRUE(p.flag("one", false));
  EXPECT_FALSE(p.flag("zero", true));
  EXPECT_TRUE(p.flag("yes", false));
  EXPECT_FALSE(p.flag("no", true));
  EXPECT_TRUE(p.flag("on", false));
  EXPECT_FALSE(p.flag("false", true));
  EXPECT_TRUE(p.flag("absent", true));
  EXPECT_FALSE(p.flag("absent", false));
  EXPECT_TRUE(p.has("s"));
  EXPECT_FALSE(p.has("absent"));
  EXPECT_EQ(p.required("s"), "text");
  std::string msg = config_error([&] { p.required("needed"); });
  EXPECT_TRUE(contains(msg, "'needed'")) << msg;
}

// Bad numbers and flags are ConfigErrors naming the parameter and its value.
TEST(Params, BadValuesAreConfigErrors) {
  Params p(KV{{"a", "abc"},
              {"b", "1.5x"},
              {"c", ""},
              {"d", "nan"},
              {"e", "inf"},
              {"g", "1e999"},
              {"h", " 1"},
              {"i", "1.5"},
              {"j", "9223372036854775808"},
              {"k", "12abc"},
              {"l", "maybe"},
              {"m", "TRUE"},
              {"n", "0x10"}});
  for (const char* k : {"a", "b", "c", "d", "e", "g", "h", "n"}) {
    SCOPED_TRACE(k);
    std::string msg = config_error([&] { p.real(k, 0); });
    EXPECT_TRUE(contains(msg, std::string(k) + "=")) << msg;
  }
  for (const char* k : {"a", "c", "i", "j", "k", "n", "e"}) {
    SCOPED_TRACE(k);
    std::string msg = config_error([&] { p.integer(k, 0); });
    EXPECT_TRUE(contains(msg, "not an integer")) << msg;
  }
  for (const char* k : {"l", "m", "c", "a"}) {
    SCOPED_TRACE(k);
    std::string msg = config_error([&] { p.flag(k, false); });
    EXPECT_TRUE(contains(msg, std::string(k) + "=")) << msg;
  }
}

TEST(Params, List) {
  Params p(KV{{"l", "a,b,,c"}, {"one", "x"}, {"empty", ""}, {"edges", ",a,b,"}, {"spaces", "a b, c"}});
  EXPECT_EQ(p.list("l"), (std::vector<std::string>{"a", "b", "c"}));  // empty items dropped
  EXPECT_EQ(p.list("one"), (std::vector<std::string>{"x"}));
  EXPECT_TRUE(p.list("empty").empty());
  EXPECT_TRUE(p.list("absent").empty());
  EXPECT_EQ(p.list("edges"), (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(p.list("spaces"), (std::vector<std::string>{"a b", " c"}));  // no trimming
}

// check_all_used() catches a parameter that no getter read (a typo in a graph line), and only then.
TEST(Params, CheckAllUsedCatchesUnknownParameter) {
  Params p(KV{{"window_s", "10"}, {"widnow", "5"}});
  EXPECT_EQ(p.real("window_s", 0), 10.0);
  std::string msg = config_error([&] { p.check_all_used("prime_detector"); });
  EXPECT_TRUE(contains(msg, "prime_detector")) << msg;
  EXPECT_TRUE(contains(msg, "'widnow'")) << msg;

  // Reading through any getter counts as use; has() alone does not.
  Params q(KV{{"a", "1"}, {"b", "x"}, {"c", "true"}, {"d", "1,2"}, {"e", "z"}, {"f", "2"}});
  q.integer("a", 0);
  q.str("b");
  q.flag("c", false);
  q.list("d");
  q.required("e");
  EXPECT_TRUE(q.has("f"));
  msg = config_error([&] { q.check_all_used("n"); });
  EXPECT_TRUE(contains(msg, "'f'")) << msg;
  q.real("f", 0);
  EXPECT_NO_THROW(q.check_all_used("n"));

  // Defaults for absent keys do not create parameters to complain about.
  Params empty;
  empty.real("x", 1);
  empty.integer("y", 2);
  empty.flag("z", true);
  EXPECT_NO_THROW(empty.check_all_used("n"));
  EXPECT_TRUE(empty.values().empty());
}

// Parameters parsed from a graph line feed the same getters.
TEST(Params, FromGraphLine) {
  GraphSpec g =
      parse_graph_line("prime_detector window_s=7.5 datasets=adt,hot3d exclude_initial_fixation=yes");
  const Params& p = g.nodes.at(0).params;
  EXPECT_EQ(p.real("window_s", 10), 7.5);
  EXPECT_EQ(p.list("datasets"), (std::vector<std::string>{"adt", "hot3d"}));
  EXPECT_TRUE(p.flag("exclude_initial_fixation", false));
  EXPECT_NO_THROW(p.check_all_used("prime_detector"));
}


// ================================================================== graphs (chains, branches, joins)

std::vector<EdgeSpec> E(std::initializer_list<std::pair<std::size_t, std::size_t>> l) {
  std::vector<EdgeSpec> out;
  for (auto [a, b] : l) out.push_back({a, b});
  return out;
}

std::string edges_str(const GraphSpec& g) {
  std::string s;
  for (const auto& e : g.all_edges()) s += fmt::format("{}->{} ", e.from, e.to);
  return s;
}

// line -> spec -> line -> spec: the same graph both times, and the line form is a fixed point.
void expect_round_trip(const GraphSpec& g) {
  const std::string line = g.to_line();
  GraphSpec back;
  ASSERT_NO_THROW(back = parse_graph_line(line)) << line;
  EXPECT_TRUE(same_graph(g, back)) << line << "\n  edges " << edges_str(g) << "\n  back  " << edges_str(back);
  EXPECT_EQ(back.to_line(), line);
  EXPECT_EQ(back.is_chain(), g.is_chain()) << line;
}

// Every chain line parses to the chain form (edges empty), names or not.
TEST(GraphLanguage, ChainsKeepTheChainForm) {
  for (const char* line : {"a k=v ! b ! c x=1 y=\"two words\"", "single", "x ! y ! z",
                           "adt_reader path=/data/rec ! gaze_projector ! prime_detector window_s=10"}) {
    SCOPED_TRACE(line);
    GraphSpec g = parse_graph_line(line);
    EXPECT_TRUE(g.edges.empty());
    EXPECT_TRUE(g.is_chain());
    for (const auto& n : g.nodes) EXPECT_TRUE(n.name.empty());
    EXPECT_EQ(g.to_line(), parse_graph_line(g.to_line()).to_line());
  }
  GraphSpec named = parse_graph_line("a: adt_reader path=x ! b: gaze_projector ! dataset_writer out=ds");
  EXPECT_TRUE(named.edges.empty());
  ASSERT_EQ(named.nodes.size(), 3u);
  EXPECT_EQ(named.nodes[0].name, "a");
  EXPECT_EQ(named.nodes[1].name, "b");
  EXPECT_EQ(named.nodes[2].name, "");
  EXPECT_EQ(named.to_line(), "a: adt_reader path=x ! b: gaze_projector ! dataset_writer out=ds");
  expect_round_trip(named);
  // A chain written with a reference is still the chain form when its order is the chain's.
  GraphSpec via_ref = parse_graph_line("r: adt_reader path=x  r. ! gaze_projector");
  EXPECT_TRUE(via_ref.edges.empty());
  EXPECT_TRUE(same_graph(via_ref, parse_graph_line("r: adt_reader path=x ! gaze_projector")));
  // NAME:TYPE in one word is the same as NAME: TYPE.
  EXPECT_TRUE(same_graph(parse_graph_line("a:adt_reader path=x ! b:gaze_projector"),
                         parse_graph_line("a: adt_reader path=x ! b: gaze_projector")));
}

// Each element's position is its type token's line and column (1-based), file empty.
TEST(GraphLanguage, PositionsInALine) {
  GraphSpec g = parse_graph_line("adt_reader path=x ! t: tee ! gaze_csv_writer file=g.csv  t. ! w:dataset_writer out=d");
  ASSERT_EQ(g.nodes.size(), 4u);
  EXPECT_EQ(g.nodes[0].pos.column, 1);
  EXPECT_EQ(g.nodes[1].pos.column, 24);
  EXPECT_EQ(g.nodes[2].pos.column, 30);
  EXPECT_EQ(g.nodes[3].pos.column, 65);  // after "w:"
  for (const auto& n : g.nodes) {
    EXPECT_EQ(n.pos.line, 1);
    EXPECT_EQ(n.pos.file, "");
  }
  EXPECT_EQ(g.nodes[1].pos.str(), "line 1, column 24");
}

TEST(GraphLanguage, TeeAndBranch) {
  GraphSpec g = parse_graph_line(
      "adt_reader path=rec ! gaze_projector ! t: tee ! dataset_writer out=ds  t. ! gaze_csv_writer file=g.csv");
  ASSERT_EQ(g.nodes.size(), 5u);
  EXPECT_EQ(g.nodes[2].type, "tee");
  EXPECT_EQ(g.nodes[2].name, "t");
  EXPECT_EQ(g.nodes[4].type, "gaze_csv_writer");
  EXPECT_EQ(g.nodes[4].params.str("file"), "g.csv");
  EXPECT_EQ(g.edges, E({{0, 1}, {1, 2}, {2, 3}, {2, 4}}));
  EXPECT_FALSE(g.is_chain());
  expect_round_trip(g);
  EXPECT_EQ(g.to_line(),
            "adt_reader path=rec ! gaze_projector ! t: tee ! dataset_writer out=ds  t. ! gaze_csv_writer file=g.csv");
  // A branch from any named element, no tee.
  GraphSpec b = parse_graph_line("adt_reader path=rec ! p: gaze_projector ! event_log  p. ! gaze_csv_writer file=g.csv");
  EXPECT_EQ(b.edges, E({{0, 1}, {1, 2}, {1, 3}}));
  expect_round_trip(b);
}

// Two readers joined into one element, named after the chains that use it (forward references).
TEST(GraphLanguage, JoinOfTwoReadersWithForwardReferences) {
  const std::string line =
      "adt_reader path=a ! j.   bvh_reader path=b.bvh ! j.   "
      "j: gaze_projector ! t: tee ! dataset_writer out=ds   t. ! gaze_csv_writer file=g.csv";
  GraphSpec g = parse_graph_line(line);
  ASSERT_EQ(g.nodes.size(), 6u);
  EXPECT_EQ(g.nodes[0].type, "adt_reader");
  EXPECT_EQ(g.nodes[1].type, "bvh_reader");
  EXPECT_EQ(g.nodes[1].params.str("path"), "b.bvh");
  EXPECT_EQ(g.nodes[2].name, "j");
  EXPECT_EQ(g.edges, E({{0, 2}, {1, 2}, {2, 3}, {3, 4}, {3, 5}}));
  expect_round_trip(g);
  // The same graph with the join written after its definition.
  GraphSpec g2 = parse_graph_line(
      "adt_reader path=a ! j: gaze_projector ! t: tee ! dataset_writer out=ds  bvh_reader path=b.bvh ! j.  "
      "t. ! gaze_csv_writer file=g.csv");
  EXPECT_EQ(g2.edges, E({{0, 1}, {1, 2}, {2, 3}, {4, 1}, {2, 5}}));
  expect_round_trip(g2);
}

// Specs made in code (no names): to_line invents anonymous '@' labels where it must refer to an
// element, and they parse back to unnamed elements.
TEST(GraphLanguage, ToLineInventsAnonymousLabels) {
  GraphSpec g;
  for (const char* t : {"adt_reader", "gaze_projector", "tee", "dataset_writer", "tee", "gaze_csv_writer", "event_log"})
    g.nodes.push_back({t, {}});
  g.nodes[0].params.set("path", "rec");
  g.edges = E({{0, 1}, {1, 2}, {2, 3}, {2, 4}, {4, 5}, {4, 6}});
  const std::string line = g.to_line();
  EXPECT_EQ(line, "adt_reader path=rec ! gaze_projector ! @tee1: tee ! dataset_writer  @tee1. ! @tee2: tee ! "
                  "gaze_csv_writer  @tee2. ! event_log");
  GraphSpec back = parse_graph_line(line);
  for (const auto& n : back.nodes) EXPECT_EQ(n.name, "");
  expect_round_trip(g);

  // Edges in any order, from and to elements written later, an element linked to nothing.
  GraphSpec h;
  for (const char* t : {"dataset_writer", "gaze_projector", "adt_reader", "bvh_reader", "event_log", "in_hand_detector"})
    h.nodes.push_back({t, {}});
  h.nodes[5].name = "lonely";
  h.edges = E({{2, 1}, {1, 0}, {3, 1}, {1, 4}});
  expect_round_trip(h);
  h.nodes[5].name = "";
  expect_round_trip(h);
  h.edges = E({{3, 1}, {2, 1}, {1, 4}, {1, 0}, {5, 5}});
  expect_round_trip(h);
  // A named element keeps its name as its label; invented labels do not clash with names.
  h.nodes[1].name = "gaze_projector1";
  expect_round_trip(h);
}

const char* kTeeFile = R"(# curation with a gaze table on the side
adt_reader path=rec !   # the recording
  gaze_projector !

  t: tee ! dataset_writer out=ds
# the branch
t. ! gaze_csv_writer file="g#1.csv"   # '#' in quotes is not a comment
)";

TEST(GraphLanguage, FileFormEqualsLineForm) {
  GraphSpec file = parse_graph_text(kTeeFile, "tee.graph");
  GraphSpec line = parse_graph_line(
      "adt_reader path=rec ! gaze_projector ! t: tee ! dataset_writer out=ds  t. ! gaze_csv_writer file=g#1.csv");
  EXPECT_TRUE(same_graph(file, line)) << edges_str(file);
  EXPECT_EQ(file.nodes[4].params.str("file"), "g#1.csv");
  // Positions: file, line, column of the type token.
  EXPECT_EQ(file.nodes[0].pos.str(), "tee.graph:2:1");
  EXPECT_EQ(file.nodes[1].pos.str(), "tee.graph:3:3");
  EXPECT_EQ(file.nodes[2].pos.str(), "tee.graph:5:6");
  EXPECT_EQ(file.nodes[4].pos.str(), "tee.graph:7:6");
  // CRLF line ends, no final newline.
  GraphSpec crlf = parse_graph_text("adt_reader path=rec ! gaze_projector !\r\n t: tee ! dataset_writer out=ds\r\n"
                                    "t. ! gaze_csv_writer file=\"g#1.csv\"",
                                    "crlf.graph");
  EXPECT_TRUE(same_graph(crlf, line));
  // A chain file is the chain form.
  GraphSpec chain = parse_graph_text("adt_reader path=rec !\n  gaze_projector !\n  # note\n\n  event_log\n", "c.graph");
  EXPECT_TRUE(chain.edges.empty());
  EXPECT_TRUE(same_graph(chain, parse_graph_line("adt_reader path=rec ! gaze_projector ! event_log")));
  // In a line '#' is an ordinary character.
  EXPECT_EQ(parse_graph_line("n a=x#y").nodes[0].params.str("a"), "x#y");
  // to_line() quotes '#', so its output is also a valid file.
  EXPECT_TRUE(same_graph(parse_graph_text(line.to_line(), "again.graph"), line));
}

TEST(GraphLanguage, ParseGraphFile) {
  const std::string dir = test::temp_dir("graph_spec_file");
  test::write_text(dir + "/tee.graph", kTeeFile);
  GraphSpec g = parse_graph_file(dir + "/tee.graph");
  EXPECT_TRUE(same_graph(g, parse_graph_text(kTeeFile, "x")));
  EXPECT_EQ(g.nodes[2].pos.str(), dir + "/tee.graph:5:6");
  std::string msg = test::data_error([&] { parse_graph_file(dir + "/missing.graph"); });
  EXPECT_TRUE(contains(msg, dir + "/missing.graph")) << msg;
  test::write_text(dir + "/bad.graph", "adt_reader path=rec !\n  gaze_projector ! !\n");
  msg = config_error([&] { parse_graph_file(dir + "/bad.graph"); });
  EXPECT_TRUE(contains(msg, dir + "/bad.graph:2:20: ")) << msg;
}

// Every malformed graph: the message starts with the position and names the element and the token.
TEST(GraphLanguage, ErrorsNamePositionElementAndToken) {
  struct Case {
    std::string text;
    std::vector<std::string> expect;  // the first is the message's start
  };
  const std::vector<Case> line_cases = {
      {"! a", {"line 1, column 1: ", "'!'"}},
      {"adt_reader ! ! gaze_projector", {"line 1, column 14: ", "'!'", "adt_reader"}},
      {"adt_reader ! gaze_projector !", {"line 1, column 29: ", "ends with '!'", "gaze_projector"}},
      {"path=x adt_reader", {"line 1, column 1: ", "element 1", "'path=x'"}},
      {"adt_reader ! t: tee ! gaze_csv_writer file=a file=b",
       {"line 1, column 46: ", "gaze_csv_writer", "'file' given twice", "'file=a'", "'file=b'"}},
      {"adt_reader ! p: gaze_projector k=1 k=2", {"line 1, column 36: ", "p: gaze_projector", "'k' given twice"}},
      {"adt_reader path=\"rec", {"line 1, column 12: ", "adt_reader", "unterminated quote", "path=\"rec"}},
      {"adt_reader ! t: tee ! event_log  t: gaze_csv_writer",
       {"line 1, column 34: ", "name 't' used twice", "t: tee at line 1, column 17",
        "t: gaze_csv_writer at line 1, column 37"}},
      {"adt_reader ! j.", {"line 1, column 14: ", "'j.'", "undefined name"}},
      {"adt_reader ! t: tee ! event_log  t. ! x.", {"line 1, column 39: ", "'x.'", "undefined name", "names: t"}},
      {"adt_reader ! t: tee ! event_log  t. x=1 ! gaze_csv_writer", {"line 1, column 37: ", "'t.'", "'x=1'"}},
      {"adt_reader ! t: tee  adt_reader ! t. x=1", {"line 1, column 38: ", "'t.'", "'x=1'"}},
      {"adt_reader ! t: tee  t. gaze_csv_writer", {"line 1, column 25: ", "'t.'", "'!'", "'gaze_csv_writer'"}},
      {"adt_reader ! t: tee  t.", {"line 1, column 22: ", "'t.'", "'!'"}},
      {"adt_reader ! t: ! event_log", {"line 1, column 14: ", "label 't:'", "no element type"}},
      {"adt_reader ! t:", {"line 1, column 14: ", "label 't:'", "no element type"}},
      {"adt_reader ! t: k=v", {"line 1, column 14: ", "label 't:'", "'k=v'"}},
      {"", {"line 1, column 1: ", "no nodes"}},
      {"adt_reader ! j.  j: tee ! j. ! event_log", {"line 1, column 30: ", "'!' after the join 'j.'"}},
      {"adt_reader ! gaze_projector dataset_writer out=x",
       {"line 1, column 29: ", "gaze_projector: expected key=value", "'dataset_writer'"}},
      {"adt_reader ! 1x: tee", {"line 1, column 14: ", "bad label '1x:'"}},
      {"a: adt_reader  b: event_log", {"line 1, column 19: ", "b: event_log", "linked to nothing"}},
  };
  for (const Case& c : line_cases) {
    SCOPED_TRACE(c.text);
    const std::string msg = config_error([&] { parse_graph_line(c.text); });
    EXPECT_EQ(msg.rfind(c.expect[0], 0), 0u) << msg;
    for (const auto& part : c.expect) EXPECT_TRUE(contains(msg, part)) << "'" << part << "' in: " << msg;
  }
  const std::vector<Case> file_cases = {
      {"adt_reader path=rec\n! gaze_projector\n", {"g.graph:2:1: ", "'!'", "ends in '!'"}},
      {"adt_reader path=rec !\n\n# end\n", {"g.graph:1:21: ", "adt_reader", "ends with '!'"}},
      {"adt_reader path=rec ! t: tee ! event_log\n\nt. ! w: gaze_csv_writer file=\"a\n",
       {"g.graph:3:25: ", "w: gaze_csv_writer", "unterminated quote"}},
      {"adt_reader ! t: tee ! event_log\n t: dataset_writer\n",
       {"g.graph:2:2: ", "name 't' used twice", "g.graph:1:17", "g.graph:2:5"}},
      {"adt_reader ! t: tee ! event_log\nu. ! dataset_writer\n", {"g.graph:2:1: ", "'u.'", "undefined name"}},
      {"adt_reader ! t: tee ! event_log\n  t.\n! dataset_writer\n", {"g.graph:2:3: ", "'t.'", "line ends"}},
      {"adt_reader ! t:\n tee\n", {"g.graph:1:14: ", "label 't:'", "line ends"}},
      {"# nothing\n\n   # here\n", {"g.graph:1:1: ", "no nodes"}},
      {"adt_reader path=rec\ngaze_projector\n", {"g.graph:2:1: ", "gaze_projector", "linked to nothing"}},
      {"adt_reader ! gaze_projector x=1 y=2 z=3 x=4\n", {"g.graph:1:41: ", "gaze_projector", "'x' given twice", "'x=1' at g.graph:1:29"}},
      {"\n\nadt_reader ! event_log\n  k=v ! event_log\n", {"g.graph:4:3: ", "element 3", "'k=v'"}},
  };
  for (const Case& c : file_cases) {
    SCOPED_TRACE(c.text);
    const std::string msg = config_error([&] { parse_graph_text(c.text, "g.graph"); });
    EXPECT_EQ(msg.rfind(c.expect[0], 0), 0u) << msg;
    for (const auto& part : c.expect) EXPECT_TRUE(contains(msg, part)) << "'" << part << "' in: " << msg;
  }
}

// A word after an element's parameters starts a new chain (gst-launch style) when something links
// it; a lone one is reported as the parameter it probably was.
TEST(GraphLanguage, BareWordStartsANewChain) {
  GraphSpec g = parse_graph_line("adt_reader path=a ! j: gaze_projector ! event_log bvh_reader path=b ! j.");
  ASSERT_EQ(g.nodes.size(), 4u);
  EXPECT_EQ(g.nodes[3].type, "bvh_reader");
  EXPECT_EQ(g.edges, E({{0, 1}, {1, 2}, {3, 1}}));
  // Two independent pipelines in one graph.
  GraphSpec two = parse_graph_line("adt_reader path=a ! event_log  bvh_reader path=b ! event_log");
  EXPECT_EQ(two.edges, E({{0, 1}, {2, 3}}));
  expect_round_trip(two);
  std::string msg = config_error([] { parse_graph_line("adt_reader path=a ! event_log oops"); });
  EXPECT_TRUE(contains(msg, "line 1, column 31: event_log: expected key=value")) << msg;
}

}  // namespace graph_spec_test
}  // namespace pr
