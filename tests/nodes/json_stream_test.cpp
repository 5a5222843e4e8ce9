// JsonArrayStream (one element of a big top-level array at a time, with its line) and JsonCursor (the
// small in-memory reader the ADT/HD-EPIC readers parse those elements with).
#include "nodes/io/json_stream.hpp"

#include <fmt/format.h>
#include <filesystem>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "util/test_util.hpp"

namespace pr {
namespace json_stream_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

std::string json_file(const std::string& name, const std::string& text) {
  static const std::string dir = test::temp_dir("json_stream");  // temp_dir() empties the folder: once only
  const std::string path = dir + "/" + name;
  test::write_text(path, text);
  return path;
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

std::string trim(const std::string& s) {
  auto b = s.find_first_not_of(" \t\r\n");
  auto e = s.find_last_not_of(" \t\r\n");
  return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
}

struct Element {
  std::string text;
  std::size_t line;
};

std::vector<Element> read_all(const std::string& path, const std::string& key) {
  JsonArrayStream s(path, key);
  std::vector<Element> out;
  std::string e;
  std::size_t line = 0;
  while (s.next(e, line)) out.push_back({trim(e), line});
  EXPECT_FALSE(s.next(e, line));  // stays at the end
  return out;
}

using test::data_error;

// ================================================================== JsonArrayStream

// Elements of every JSON kind, in order, each with the line it starts on.
TEST(JsonArrayStream, ElementsInOrderWithLines) {
  const std::string text =
      "{\"frames\": [\n"                          // 1
      "  {\"t\": 1, \"j\": [1, 2]},\n"            // 2
      "  {\"t\": 2,\n"                            // 3
      "   \"j\": [3,\n"                           // 4
      "           4]},\n"                         // 5
      "  -3.5e2, \"str]ing\", [[], {}], true,\n"  // 6
      "  null\n"                                  // 7
      "  ,\n"                                     // 8
      "  {}\n"                                    // 9
      "]}\n";
  auto els = read_all(json_file("kinds.json", text), "frames");
  const std::vector<Element> want = {{"{\"t\": 1, \"j\": [1, 2]}", 2},
                                     {"{\"t\": 2,\n   \"j\": [3,\n           4]}", 3},
                                     {"-3.5e2", 6},
                                     {"\"str]ing\"", 6},
                                     {"[[], {}]", 6},
                                     {"true", 6},
                                     {"null", 7},
                                     {"{}", 9}};
  ASSERT_EQ(els.size(), want.size());
  for (std::size_t i = 0; i < want.size(); ++i) {
    EXPECT_EQ(els[i].text, want[i].text) << i;
    EXPECT_EQ(els[i].line, want[i].line) << i;
  }
}

TEST(JsonArrayStream, EmptyArray) {
  EXPECT_TRUE(read_all(json_file("empty.json", "{\"frames\":[]}"), "frames").empty());
  EXPECT_TRUE(read_all(json_file("empty_ws.json", "{ \"frames\" :\n[\n\n ]\n}"), "frames").empty());
}

// Keys before the array hold values that look like structure (brackets, braces, commas, quotes and
// the key's own name inside strings, a nested "frames" key); keys after it are never looked at.
TEST(JsonArrayStream, OtherKeysBeforeAndAfter) {
  const std::string text =
      "\n\t{ \"name\" : \"a ] } [ { , \\\" \\\\\" ,\r\n"
      "  \"meta\": {\"frames\": [9, 9], \"s\": \"\\\"frames\\\": [\", \"x\": [{\"y\": \"}\"}]},\n"
      "  \"count\": 12 , \"flag\": false, \"none\": null,\n"
      "  \"esc\\\"key\": 1,\n"
      "  \"frames\" \t:\n"
      "  [ {\"a\": \"]\"}, {\"b\": \"\\\"]\"} ],\n"
      "  \"after\": [\"ignored\", {\"frames\": 0}]\n"
      "}\n";
  const std::string path = json_file("others.json", text);
  auto els = read_all(path, "frames");
  ASSERT_EQ(els.size(), 2u);
  EXPECT_EQ(els[0].text, "{\"a\": \"]\"}");
  EXPECT_EQ(els[1].text, "{\"b\": \"\\\"]\"}");
  EXPECT_EQ(els[0].line, 7u);
  EXPECT_EQ(els[1].line, 7u);
  // The preceding keys are kept as text.
  JsonArrayStream s(path, "frames");
  EXPECT_TRUE(contains(s.prefix_text(), "\"count\":")) << s.prefix_text();
  EXPECT_TRUE(contains(s.prefix_text(), "a ] } [ {")) << s.prefix_text();
  EXPECT_FALSE(contains(s.prefix_text(), "after")) << s.prefix_text();
  // The other arrays can be streamed by their own keys.
  auto after = read_all(path, "after");
  ASSERT_EQ(after.size(), 2u);
  EXPECT_EQ(after[0].text, "\"ignored\"");
  EXPECT_EQ(after[1].text, "{\"frames\": 0}");
}

TEST(JsonArrayStream, MissingKey) {
  // Absent, only nested, or only a string value: all DataError naming the key.
  for (const std::string text : {"{\"a\": 1}", "{\"meta\": {\"frames\": []}}", "{\"x\": \"frames\"}", "{}"}) {
    SCOPED_TRACE(text);
    const auto path = json_file("missing.json", text);
    std::string msg = data_error([&] { JsonArrayStream s(path, "frames"); });
    EXPECT_TRUE(contains(msg, "frames")) << msg;
    EXPECT_TRUE(contains(msg, path)) << msg;
  }
}

TEST(JsonArrayStream, BadTopLevel) {
  for (const std::string text : {"[1, 2]", "", "   ", "{\"frames\": 5}", "{\"frames\": {\"a\": 1}}",
                                 "{frames: []}", "{\"frames\" []}"}) {
    SCOPED_TRACE(text);
    const auto path = json_file("bad.json", text);
    data_error([&] { JsonArrayStream s(path, "frames"); });
  }
  std::string msg =
      data_error([&] { JsonArrayStream s(json_file("notarr.json", "{\"frames\": 5}"), "frames"); });
  EXPECT_TRUE(contains(msg, "not an array")) << msg;
  const std::string nowhere = test::temp_dir("json_missing") + "/none.json";
  msg = data_error([&] { JsonArrayStream s(nowhere, "frames"); });
  EXPECT_TRUE(contains(msg, nowhere)) << msg;
}

// The file cut at every position inside the array: the stream hands out the complete elements before
// the cut and then throws a DataError that says the file is truncated (never a silent end).
TEST(JsonArrayStream, TruncatedAnywhereInsideTheArray) {
  const std::string text =
      "{\"info\": {\"v\": [1]}, \"frames\": [\n"
      "  {\"t\": 1, \"s\": \"a]\\\"b\", \"j\": [[1.5, -2], {}]},\n"
      "  -17.25e-1 , \"x\\\\\", [true, false, null],\n"
      "  {\"t\": 2}\n"
      "], \"tail\": 1}\n";
  const std::size_t open = text.find('[', text.find("\"frames\"")), close = text.rfind(']');
  const auto full = read_all(json_file("full.json", text), "frames");
  ASSERT_EQ(full.size(), 5u);
  for (std::size_t cut = open + 1; cut <= close; ++cut) {
    SCOPED_TRACE(fmt::format("cut at {} of {}", cut, text.size()));
    const auto path = json_file("cut.json", text.substr(0, cut));
    JsonArrayStream s(path, "frames");
    std::string e;
    std::size_t line = 0, n = 0;
    std::string msg = data_error([&] {
      while (s.next(e, line)) {
        ASSERT_LT(n, full.size());
        EXPECT_EQ(trim(e), full[n].text);  // elements before the cut are whole and right
        ++n;
      }
    });
    EXPECT_TRUE(contains(msg, "truncated")) << msg;
    EXPECT_TRUE(contains(msg, path)) << msg;
    if (::testing::Test::HasFailure()) return;
  }
}

// Damage between elements (issue 17: a stray '}' once made the stream hand out the same empty
// element forever): an error naming the file and line, after the elements before it, and the end
// of the stream after it.
TEST(JsonArrayStream, DamageBetweenElementsStopsTheStreamWithANamedError) {
  for (const std::string bad : {"{\"frames\": [{\"t\": 1}, {\"t\": 2}}\n, {\"t\": 3}]}",
                                "{\"frames\": [{\"t\": 1}, {\"t\": 2} {\"t\": 3}]}",
                                "{\"frames\": [{\"t\": 1}, {\"t\": 2}, , {\"t\": 3}]}",
                                "{\"frames\": [{\"t\": 1}, {\"t\": 2}:\"x\", {\"t\": 3}]}",
                                "{\"frames\": [}, {\"t\": 3}]}"}) {
    SCOPED_TRACE(bad);
    const auto path = json_file("damaged.json", bad);
    JsonArrayStream s(path, "frames");
    std::string e;
    std::size_t line = 0, n = 0;
    const std::string msg = data_error([&] {
      while (s.next(e, line)) ASSERT_LT(++n, 3u);
    });
    EXPECT_TRUE(contains(msg, path + ":")) << msg;
    EXPECT_TRUE(contains(msg, "malformed JSON in the array 'frames'")) << msg;
    EXPECT_LE(n, 2u);
    EXPECT_FALSE(s.next(e, line));  // stays at its end
  }
  // A trailing comma is still read as the end.
  EXPECT_EQ(read_all(json_file("trailing.json", "{\"frames\": [1, 2, ]}"), "frames").size(), 2u);
}

// A file cut before the array is reached is still an error (whatever its wording).
TEST(JsonArrayStream, TruncatedBeforeTheArray) {
  const std::string text = "{\"info\": {\"v\": [1, \"]\"]}, \"n\": 5, \"frames\": [1]}";
  const std::size_t open = text.find("[1]");
  for (std::size_t cut = 0; cut <= open; ++cut) {
    SCOPED_TRACE(cut);
    const auto path = json_file("precut.json", text.substr(0, cut));
    data_error([&] { JsonArrayStream s(path, "frames"); });
  }
}

// Tens of thousands of elements over more than the stream's 1 MiB read buffer: elements that straddle
// a buffer refill come back whole, and line numbers keep counting.
TEST(JsonArrayStream, LargerThanReadBuffer) {
  std::string text = "{\"pad\": \"" + std::string(1000, 'p') + "\",\n\"frames\": [\n";
  const int n = 40000;
  for (int i = 0; i < n; ++i)
    text += fmt::format("{{\"i\": {}, \"s\": \"{}\", \"v\": [{}, {}]}}{}\n", i,
                        std::string(i % 50, 'a' + i % 26), i * 0.5, -i, i + 1 < n ? "," : "");
  text += "]}";
  ASSERT_GT(text.size(), 2u << 20);
  JsonArrayStream s(json_file("large.json", text), "frames");
  std::string e;
  std::size_t line = 0;
  for (int i = 0; i < n; ++i) {
    ASSERT_TRUE(s.next(e, line)) << i;
    ASSERT_EQ(line, static_cast<std::size_t>(i + 3));
    JsonCursor c(e, "large.json");
    std::int64_t got_i = -1, got_neg = 0;
    std::string got_s;
    double got_half = -1;
    c.object([&](std::string_view k) {
      if (k == "i")
        got_i = c.integer();
      else if (k == "s")
        got_s = c.string_value();
      else if (k == "v")
        c.array([&](std::size_t j) {
          if (j == 0)
            got_half = c.number();
          else
            got_neg = c.integer();
        });
      else
        c.skip();
    });
    ASSERT_EQ(got_i, i);
    ASSERT_EQ(got_s, std::string(i % 50, 'a' + i % 26));
    ASSERT_EQ(got_half, i * 0.5);
    ASSERT_EQ(got_neg, -i);
  }
  EXPECT_FALSE(s.next(e, line));
}

// Every character of a run of escapes, quotes, brackets and line breaks falls on the last byte of the
// stream's first 1 MiB read in turn: inside an earlier key's value (kept in prefix_text), inside a
// string of an object element, and inside a top-level string element.
TEST(JsonArrayStream, EscapesAndStructureAtReadBufferBoundary) {
  constexpr std::size_t kBuf = 1 << 20;
  const std::string tricky = R"(a\"b\\c\\\"]}{[,\nd)";  // JSON text of a string body
  const std::string decoded = "a\"b\\c\\\"]}{[,\nd";
  for (int where = 0; where < 3; ++where) {
    // The tricky text starts near the boundary; shift it across by varying the padding.
    for (std::size_t shift = 0; shift < tricky.size() + 2; ++shift) {
      SCOPED_TRACE(testing::Message() << "where " << where << " shift " << shift);
      std::string head = "{\"pad\": \"";
      std::string text;
      auto pad_to = [&](std::size_t used_after) {  // padding so the tricky text starts at kBuf - shift
        return std::string(kBuf - shift - head.size() - used_after, 'p');
      };
      if (where == 0) {
        const std::string mid = "\",\n\"meta\": \"";
        text = head + pad_to(mid.size()) + mid + tricky + "\",\n\"frames\": [{\"s\": \"x\"}]}";
      } else if (where == 1) {
        const std::string mid = "\",\n\"frames\": [\n{\"s\": \"";
        text = head + pad_to(mid.size()) + mid + tricky + "\", \"n\": [1]},\n{\"s\": \"x\"}]}";
      } else {
        const std::string mid = "\",\n\"frames\": [\n\"";
        text = head + pad_to(mid.size()) + mid + tricky + "\" ,\n{\"s\": \"x\"}]}";
      }
      ASSERT_EQ(text.find(tricky), kBuf - shift);
      JsonArrayStream s(json_file("boundary.json", text), "frames");
      if (where == 0) {
        EXPECT_TRUE(contains(s.prefix_text(), tricky));
      }
      std::vector<std::string> els;
      std::vector<std::size_t> lines;
      std::string e;
      std::size_t line = 0;
      while (s.next(e, line)) {
        els.push_back(trim(e));
        lines.push_back(line);
      }
      const std::size_t first = where == 0 ? 1 : 2;
      ASSERT_EQ(els.size(), first);
      if (where == 1) {
        JsonCursor c(els[0], "el");
        std::string got;
        c.object([&](std::string_view k) {
          if (k == "s")
            got = c.string_value();
          else
            c.skip();
        });
        EXPECT_EQ(got, decoded);
        EXPECT_EQ(lines[0], 3u);
      } else if (where == 2) {
        JsonCursor c(els[0], "el");
        EXPECT_EQ(c.string_value(), decoded);
        EXPECT_EQ(lines[0], 3u);
      }
      EXPECT_EQ(els.back(), "{\"s\": \"x\"}");
      EXPECT_EQ(lines.back(), where == 0 ? 3u : 4u);
      if (::testing::Test::HasFailure()) return;
    }
  }
}

// ================================================================== JsonCursor

TEST(JsonCursor, ObjectsArraysAndValues) {
  JsonCursor c(" { \"a\" : 1 , \"b\":[1, 2.5 ,-3],\"c\":{\"d\":\"x\",\"e\":[]},\"f\":{} , \"g\": null}\n",
               "t");
  std::map<std::string, std::string> seen;
  std::vector<double> b;
  c.object([&](std::string_view k) {
    seen[std::string(k)] = "";
    if (k == "a") {
      EXPECT_EQ(c.integer(), 1);
    } else if (k == "b") {
      c.array([&](std::size_t i) {
        EXPECT_EQ(i, b.size());
        b.push_back(c.number());
      });
    } else if (k == "c") {
      c.object([&](std::string_view k2) {
        if (k2 == "d") {
          EXPECT_EQ(c.string_value(), "x");
        } else {
          c.array([&](std::size_t) { ADD_FAILURE() << "empty array has elements"; });
        }
      });
    } else if (k == "f") {
      c.object([&](std::string_view) { ADD_FAILURE() << "empty object has members"; });
    } else if (k == "g") {
      EXPECT_TRUE(c.is_null());
    }
  });
  EXPECT_EQ(seen.size(), 5u);
  EXPECT_EQ(b, (std::vector<double>{1, 2.5, -3}));
  EXPECT_TRUE(c.at_end());
}

TEST(JsonCursor, Numbers) {
  struct Case {
    const char* text;
    double want;
  };
  for (const Case& k : std::vector<Case>{{"0", 0},
                                         {"-0", -0.0},
                                         {"42", 42},
                                         {"-17", -17},
                                         {"3.25", 3.25},
                                         {"-0.5", -0.5},
                                         {"1e3", 1000},
                                         {"1E3", 1000},
                                         {"2.5e-3", 2.5e-3},
                                         {"-6.02E+23", -6.02e23},
                                         {"1.7976931348623157e308", 1.7976931348623157e308},
                                         {"12345678901234567890", 12345678901234567890.0}}) {
    SCOPED_TRACE(k.text);
    const std::string text = std::string(" ") + k.text + " ";  // JsonCursor keeps a view: keep the text alive
    JsonCursor c(text, "num");
    EXPECT_EQ(c.number(), k.want);
    EXPECT_TRUE(c.at_end());
  }
  JsonCursor neg0("-0.0", "n");
  EXPECT_TRUE(std::signbit(neg0.number()));
  // Numbers end at the next structural character.
  JsonCursor c("[1.5,-2e1]", "n");
  std::vector<double> v;
  c.array([&](std::size_t) { v.push_back(c.number()); });
  EXPECT_EQ(v, (std::vector<double>{1.5, -20}));
}

TEST(JsonCursor, Integers) {
  struct Case {
    const char* text;
    std::int64_t want;
  };
  for (const Case& k : std::vector<Case>{{"0", 0},
                                         {"-5", -5},
                                         {"9223372036854775807", std::numeric_limits<std::int64_t>::max()},
                                         {"-9223372036854775808", std::numeric_limits<std::int64_t>::min()},
                                         {"1.0e3", 1000},  // integers written as floats
                                         {"1e3", 1000},
                                         {"-2.0E2", -200},
                                         {"7.0", 7},
                                         {"1.5e1", 15},
                                         {"1695737436123456000.0", 1695737436123456000}}) {
    SCOPED_TRACE(k.text);
    JsonCursor c(k.text, "int");
    EXPECT_EQ(c.integer(), k.want);
    EXPECT_TRUE(c.at_end());
  }
  for (const char* bad :
       {"1.5", "-0.25e1", "abc", "", "-", "9223372036854775808", "\"1\"", "true", "1.0e-1"}) {
    SCOPED_TRACE(bad);
    JsonCursor c(bad, "int");
    std::string msg = data_error([&] { c.integer(); });
    EXPECT_TRUE(contains(msg, "int")) << msg;
  }
  // Integers inside structures, the form the readers use.
  JsonCursor c("{\"t\": 1.2e3, \"n\": -4}", "x");
  std::int64_t t = 0, n = 0;
  c.object([&](std::string_view k) { (k == "t" ? t : n) = c.integer(); });
  EXPECT_EQ(t, 1200);
  EXPECT_EQ(n, -4);
}

// Regression (was a bug, now fixed): JsonCursor::integer() accepts an integral value written as a float and converts it with
// static_cast<std::int64_t>(d) without a range check (json_stream.cpp, integer(): `return
// static_cast<std::int64_t>(d)`). "1e19" and "-1e30" are integral but outside int64: the cast is
// undefined behaviour (on x86-64 it yields INT64_MIN) where the plain-digit overflow
// "9223372036854775808" gives a DataError. Expected: DataError for both.
TEST(JsonCursor, IntegralFloatOutOfInt64RangeIsAnError) {
  for (const char* text : {"1e19", "-1e30", "9.3e18"}) {
    SCOPED_TRACE(text);
    JsonCursor c(text, "int");
    std::int64_t got = 0;
    EXPECT_THROW(got = c.integer(), DataError) << "returned " << got;
  }
}

TEST(JsonCursor, StringsWithEscapes) {
  JsonCursor c(R"( "plain" "a\"b" "back\\slash" "sl\/ash" "\n\t\r\b\f" "\u0041z" "" "]},[{" )", "s");
  EXPECT_EQ(c.string_value(), "plain");
  EXPECT_EQ(c.string_value(), "a\"b");
  EXPECT_EQ(c.string_value(), "back\\slash");
  EXPECT_EQ(c.string_value(), "sl/ash");
  EXPECT_EQ(c.string_value(), "\n\t\r\b\f");
  EXPECT_EQ(c.string_value(), "?z");  // \u escapes are replaced by '?', the 4 hex digits consumed
  EXPECT_EQ(c.string_value(), "");
  EXPECT_EQ(c.string_value(), "]},[{");
  EXPECT_TRUE(c.at_end());
  // Keys are returned raw (no unescaping) but the escaped quote does not end them.
  JsonCursor k(R"({"a\"b": 1, "c\\": 2})", "k");
  std::vector<std::string> keys;
  k.object([&](std::string_view key) {
    keys.emplace_back(key);
    k.skip();
  });
  EXPECT_EQ(keys, (std::vector<std::string>{R"(a\"b)", R"(c\\)"}));
}

// skip() consumes exactly one value of any kind, however nested.
TEST(JsonCursor, SkipOverNestedValues) {
  JsonCursor c(R"({"skip1": {"a": [1, {"b": "}]"}, [[[]]], null], "c": {"d": {"e": -1e-5}}},
                  "skip2": [true, false, null, "x\"]", 3.5, {}],
                  "skip3": "str", "skip4": -12.5e3, "skip5": true, "skip6": false, "skip7": null,
                  "keep": 7})",
               "skip");
  std::vector<std::string> keys;
  std::int64_t keep = 0;
  c.object([&](std::string_view k) {
    keys.emplace_back(k);
    if (k == "keep")
      keep = c.integer();
    else
      c.skip();
  });
  EXPECT_EQ(keys.size(), 8u);
  EXPECT_EQ(keep, 7);
  EXPECT_TRUE(c.at_end());
}

TEST(JsonCursor, NullTrueFalse) {
  JsonCursor c("[null, 1, true, false, null]", "lit");
  std::vector<int> kinds;
  c.array([&](std::size_t) {
    if (c.is_null())
      kinds.push_back(0);
    else if (c.peek() == 't' || c.peek() == 'f') {
      kinds.push_back(c.peek() == 't' ? 1 : 2);
      c.skip();
    } else {
      kinds.push_back(3);
      c.number();
    }
  });
  EXPECT_EQ(kinds, (std::vector<int>{0, 3, 1, 2, 0}));
  JsonCursor n("  1", "n");
  EXPECT_FALSE(n.is_null());  // not null: nothing consumed
  EXPECT_EQ(n.integer(), 1);
}

TEST(JsonCursor, ConsumeExpectPeekAtEnd) {
  JsonCursor c("  ,x", "where.json:3");
  EXPECT_FALSE(c.at_end());
  EXPECT_EQ(c.peek(), ',');
  EXPECT_FALSE(c.consume('x'));
  EXPECT_TRUE(c.consume(','));
  std::string msg = data_error([&] { c.expect('y'); });
  EXPECT_TRUE(contains(msg, "where.json:3")) << msg;
  EXPECT_TRUE(contains(msg, "expected 'y', got 'x'")) << msg;
  EXPECT_TRUE(contains(msg, "at byte 3")) << msg;
  c.expect('x');
  EXPECT_TRUE(c.at_end());
  EXPECT_FALSE(c.consume('x'));
  msg = data_error([&] { c.peek(); });
  EXPECT_TRUE(contains(msg, "unexpected end")) << msg;
}

// Malformed text gives a DataError naming the place, never a crash or a silent default.
TEST(JsonCursor, MalformedTextIsDataError) {
  auto parse_all = [](JsonCursor& c) {
    c.skip();
    if (!c.at_end()) c.fail("trailing text");
  };
  for (const char* bad : {"",
                          "{",
                          "[",
                          "{\"a\" 1}",
                          "{\"a\": 1,}",
                          "{\"a\": 1 \"b\": 2}",
                          "{a: 1}",
                          "{\"a\": }",
                          "[1,,2]",
                          "[1 2]",
                          "[1,",
                          "\"unterminated",
                          "\"ends in backslash\\",
                          "\"escaped quote at end\\\"",
                          "{\"unterminated key: 1}",
                          "tru",
                          "nul",
                          "-",
                          "+1",
                          "@",
                          "}",
                          "]"}) {
    SCOPED_TRACE(bad);
    JsonCursor c(bad, "bad.json:9");
    std::string msg = data_error([&] { parse_all(c); });
    EXPECT_TRUE(contains(msg, "bad.json:9")) << msg;
  }
  for (const char* bad : {"nan", "inf", "-Infinity", "1e999", "x", "\"1\""}) {
    SCOPED_TRACE(bad);
    JsonCursor c(bad, "num");
    data_error([&] { c.number(); });
  }
  JsonCursor s("123", "str");
  data_error([&] { s.string_value(); });
  JsonCursor k("{1: 2}", "key");
  data_error([&] { k.object([&](std::string_view) { k.skip(); }); });
}


// Found by fuzz/json_fuzz: JsonCursor (one JSONL line, one element) skipped nested values by
// recursion without a bound, so a line of 100,000 '[' overflowed the stack. Now it is bounded
// like the stream: 64 levels are read, a 65th is a DataError.
TEST(JsonCursor, SkippingIsBoundedInDepth) {
  const auto nested = [](int levels) { return std::string(levels, '[') + "1" + std::string(levels, ']'); };
  const std::string deepest_allowed = nested(kMaxJsonDepth);  // JsonCursor holds a view: keep the text
  JsonCursor ok(deepest_allowed, "ok.jsonl:1");
  EXPECT_NO_THROW(ok.skip());
  EXPECT_TRUE(ok.at_end());
  for (const int levels : {kMaxJsonDepth + 1, 100000}) {
    const std::string text = nested(levels);
    JsonCursor deep(text, "deep.jsonl:1");
    try {
      deep.skip();
      ADD_FAILURE() << levels << " levels were skipped";
    } catch (const DataError& e) {
      EXPECT_NE(std::string(e.what()).find("deep.jsonl:1"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("nested deeper than 64 levels"), std::string::npos) << e.what();
    }
  }
}

// Found by fuzz/json_fuzz: a file whose top level was damaged threw from the constructor, which
// runs no destructor, so every such file stayed open (a FILE and a descriptor each).
TEST(JsonArrayStream, AFileRefusedWhileOpeningIsClosed) {
  const auto open_files = [] {
    return std::distance(std::filesystem::directory_iterator("/proc/self/fd"), std::filesystem::directory_iterator{});
  };
  const auto bad = json_file("bad_top.json", "{\"frames\" [1]}");
  const auto truncated = json_file("truncated_top.json", "{\"other\": 1, \"fra");
  const auto before = open_files();
  for (int i = 0; i < 50; ++i) {
    EXPECT_THROW(JsonArrayStream(bad, "frames"), DataError);
    EXPECT_THROW(JsonArrayStream(truncated, "frames"), DataError);
  }
  EXPECT_EQ(open_files(), before);
}

// Limits: nesting beyond kMaxJsonDepth, or one element over kMaxJsonElementBytes (a stray quote
// that turns the rest of a large file into one string), is named with the element's line, and the
// stream ends there instead of holding the file in memory.
TEST(JsonArrayStream, AnElementTooDeepOrTooLargeIsNamedAndEndsTheStream) {
  const auto nested = [](int levels) { return std::string(levels, '[') + "1" + std::string(levels, ']'); };
  EXPECT_EQ(read_all(json_file("deep_ok.json", "{\"frames\": [" + nested(kMaxJsonDepth) + "]}"), "frames").size(), 1u);
  struct Case {
    std::string name, text, says;
  };
  const std::string big(kMaxJsonElementBytes + (1 << 20), 'x');
  for (const Case& c : {Case{"too_deep.json", "{\"frames\": [{\"t\": 1},\n" + nested(kMaxJsonDepth + 1) + ", {\"t\": 3}]}",
                             "nested deeper than 64 levels"},
                        Case{"too_big.json", "{\"frames\": [{\"t\": 1},\n{\"t\": \"" + big + "\"}, {\"t\": 3}]}",
                             "an element over 64 MiB"}}) {
    SCOPED_TRACE(c.name);
    const auto path = json_file(c.name, c.text);
    JsonArrayStream s(path, "frames");
    std::string e;
    std::size_t line = 0, n = 0;
    const std::string msg = data_error([&] {
      while (s.next(e, line)) ASSERT_LT(++n, 2u);
    });
    EXPECT_EQ(n, 1u);
    EXPECT_TRUE(contains(msg, path + ":2")) << msg.substr(0, 300);
    EXPECT_TRUE(contains(msg, c.says)) << msg.substr(0, 300);
    EXPECT_LT(msg.size(), 1000u);
    EXPECT_FALSE(s.next(e, line));
    std::filesystem::remove(path);
  }
}

}  // namespace json_stream_test
}  // namespace pr
