// Graph lines ("a k=v ! b ! c x=1 y=\"two words\""): parsing, the to_line round trip, the syntax errors,
// and the typed Params getters the nodes read their parameters with.
#include "graphs/graph_spec.hpp"

#include <gtest/gtest.h>

#include <limits>
#include <string>
#include <vector>

#include "nodes/node.hpp"  // ConfigError
#include "nodes/params.hpp"

namespace pr {
namespace {

using KV = std::map<std::string, std::string>;

template <class F>
std::string config_error(F&& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a ConfigError: " << e.what();
    return {};
  }
  ADD_FAILURE() << "no ConfigError thrown";
  return {};
}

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

}  // namespace
}  // namespace pr
