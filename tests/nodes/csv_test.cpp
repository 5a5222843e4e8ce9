// CsvReader: columns by header name, file:line in every error, recovery after a bad row, the line
// ending / BOM / last-line variants of real files, number parsing, and lines longer than (or crossing)
// the reader's 1 MiB buffer.
#include "nodes/io/csv.hpp"

#include <fmt/format.h>
#include <algorithm>
#include <filesystem>
#include <gtest/gtest.h>

#include <limits>
#include <string>

#include "util/test_util.hpp"

namespace pr {
namespace csv_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

constexpr std::size_t kBuf = 1 << 20;  // CsvReader's internal buffer size

std::string csv_file(const std::string& name, const std::string& text) {
  static const std::string dir = test::temp_dir("csv");  // temp_dir() empties the folder: once only
  const std::string path = dir + "/" + name;
  test::write_text(path, text);
  return path;
}

using test::contains;
using test::data_error;

// Columns are found by name whatever their order; fields are returned by that index.
TEST(Csv, ColumnsByHeaderNameInAnyOrder) {
  const auto path = csv_file("order.csv", "depth_m,t_ns,x\n1.5,100,a\n2.5,200,b\n");
  CsvReader r(path);
  EXPECT_EQ(r.header(), (std::vector<std::string>{"depth_m", "t_ns", "x"}));
  EXPECT_EQ(r.path(), path);
  const int t = r.require("t_ns"), d = r.require("depth_m"), x = r.column("x");
  EXPECT_EQ(t, 1);
  EXPECT_EQ(d, 0);
  EXPECT_EQ(x, 2);
  EXPECT_EQ(r.column("nope"), -1);
  EXPECT_TRUE(r.has("x"));
  EXPECT_FALSE(r.has("X"));  // case-sensitive
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.integer(t), 100);
  EXPECT_EQ(r.real(d), 1.5);
  EXPECT_EQ(r.field(x), "a");
  EXPECT_EQ(r.line(), 2u);
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.integer(t), 200);
  EXPECT_EQ(r.field(x), "b");
  EXPECT_EQ(r.line(), 3u);
  EXPECT_FALSE(r.next());
  EXPECT_FALSE(r.next());  // stays at the end
}

// Same data, columns permuted: identical values come out.
TEST(Csv, PermutedColumnsGiveSameValues) {
  const auto a = csv_file("a.csv", "t,x,y\n1,0.5,-2\n2,0.25,-3\n");
  const auto b = csv_file("b.csv", "y,t,x\n-2,1,0.5\n-3,2,0.25\n");
  CsvReader ra(a), rb(b);
  for (int row = 0; row < 2; ++row) {
    ASSERT_TRUE(ra.next());
    ASSERT_TRUE(rb.next());
    for (const char* c : {"t", "x", "y"}) EXPECT_EQ(ra.real(ra.require(c)), rb.real(rb.require(c))) << c;
  }
}

TEST(Csv, HeaderNamesAreTrimmed) {
  CsvReader r(csv_file("trim.csv", " a , b\t,c \n1,2,3\n"));
  EXPECT_EQ(r.column("a"), 0);
  EXPECT_EQ(r.column("c"), 2);
  // Only spaces are trimmed, so a tab stays part of the name.
  EXPECT_EQ(r.column("b\t"), 1);
}

TEST(Csv, MissingColumnNamesFileLine1) {
  const auto path = csv_file("missing.csv", "a,b\n1,2\n");
  CsvReader r(path);
  std::string msg = data_error([&] { r.require("depth_m"); });
  EXPECT_TRUE(contains(msg, path + ":1")) << msg;
  EXPECT_TRUE(contains(msg, "depth_m")) << msg;
  try {
    r.require("zz");
  } catch (const DataError& e) {
    EXPECT_EQ(e.where(), path + ":1");
  }
}

// A row with too few or too many fields throws naming file:line, and the next row still reads.
TEST(Csv, WrongFieldCountNamesLineAndReaderContinues) {
  const auto path = csv_file("count.csv", "a,b,c\n1,2,3\n4,5\n6,7,8\n9,10,11,12\n13,14,15\n");
  CsvReader r(path);
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.field(0), "1");
  std::string msg = data_error([&] { r.next(); });
  EXPECT_TRUE(contains(msg, path + ":3")) << msg;
  EXPECT_TRUE(contains(msg, "expected 3 fields, got 2")) << msg;
  EXPECT_FALSE(contains(msg, "truncated")) << msg;  // not at the end of the file
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.field(0), "6");
  EXPECT_EQ(r.line(), 4u);
  msg = data_error([&] { r.next(); });
  EXPECT_TRUE(contains(msg, path + ":5")) << msg;
  EXPECT_TRUE(contains(msg, "got 4")) << msg;
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.field(2), "15");
  EXPECT_EQ(r.line(), 6u);
  EXPECT_FALSE(r.next());
}

// After a bad row the previous row's fields are gone: reading them is an error, not stale data.
TEST(Csv, NoStaleFieldsAfterBadRow) {
  CsvReader r(csv_file("stale.csv", "a,b\n1,2\n3\n"));
  ASSERT_TRUE(r.next());
  EXPECT_THROW(r.next(), DataError);
  EXPECT_THROW(r.field(0), DataError);
}

TEST(Csv, EmptyLinesSkippedAndCounted) {
  const auto path = csv_file("empty.csv", "\n\na,b\n\n1,2\n\n\n\n3,4\n\n");
  CsvReader r(path);
  EXPECT_EQ(r.header(), (std::vector<std::string>{"a", "b"}));
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.field(0), "1");
  EXPECT_EQ(r.line(), 5u);
  EXPECT_EQ(r.where(), path + ":5");
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.field(1), "4");
  EXPECT_EQ(r.line(), 9u);
  EXPECT_FALSE(r.next());
}

TEST(Csv, CrlfLineEndings) {
  CsvReader r(csv_file("crlf.csv", "t,depth\r\n1,2.5\r\n\r\n3,\r\n4,7\r\n"));
  EXPECT_EQ(r.header(), (std::vector<std::string>{"t", "depth"}));
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.field(1), "2.5");
  EXPECT_EQ(r.real(1), 2.5);
  ASSERT_TRUE(r.next());  // the CRLF-only line is empty and skipped
  EXPECT_EQ(r.line(), 4u);
  EXPECT_TRUE(r.empty(1));
  EXPECT_EQ(r.real_or(1, -1.0), -1.0);
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.integer(1), 7);
  EXPECT_EQ(r.field(1), "7");
  EXPECT_FALSE(r.next());
}

TEST(Csv, Utf8BomOnHeader) {
  CsvReader r(csv_file("bom.csv", "\xEF\xBB\xBFtimestamp,value\n5,6\n"));
  EXPECT_EQ(r.column("timestamp"), 0);
  EXPECT_EQ(r.column("value"), 1);
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.integer(r.require("timestamp")), 5);
}

TEST(Csv, LastLineWithoutNewline) {
  CsvReader r(csv_file("nonl.csv", "a,b\n1,2\n3,4"));
  ASSERT_TRUE(r.next());
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.field(0), "3");
  EXPECT_EQ(r.field(1), "4");
  EXPECT_EQ(r.line(), 3u);
  EXPECT_FALSE(r.next());
  // CRLF file whose last line lacks the line break.
  CsvReader c(csv_file("nonl_crlf.csv", "a,b\r\n1,2\r\n3,4\r"));
  ASSERT_TRUE(c.next());
  ASSERT_TRUE(c.next());
  EXPECT_EQ(c.field(1), "4");
  EXPECT_FALSE(c.next());
}

TEST(Csv, HeaderOnlyFiles) {
  CsvReader a(csv_file("hdr.csv", "a,b\n"));
  EXPECT_FALSE(a.next());
  CsvReader b(csv_file("hdr_nonl.csv", "a,b"));
  EXPECT_EQ(b.header().size(), 2u);
  EXPECT_FALSE(b.next());
}

// A file cut in the middle of its last row reports the line and hints at truncation.
TEST(Csv, TruncatedLastLineReportsError) {
  const auto path = csv_file("trunc.csv", "a,b,c\n1,2,3\n4,5");
  CsvReader r(path);
  ASSERT_TRUE(r.next());
  std::string msg = data_error([&] { r.next(); });
  EXPECT_TRUE(contains(msg, path + ":3")) << msg;
  EXPECT_TRUE(contains(msg, "truncated")) << msg;
  EXPECT_FALSE(r.next());
}

TEST(Csv, EmptyAndMissingFiles) {
  for (const char* text : {"", "\n", "\n\r\n\n"}) {
    const auto path = csv_file("void.csv", text);
    std::string msg = data_error([&] { CsvReader r(path); });
    EXPECT_TRUE(contains(msg, path + ":1")) << msg;
    EXPECT_TRUE(contains(msg, "empty")) << msg;
  }
  const std::string nowhere = test::temp_dir("csv_missing") + "/nope.csv";
  std::string msg = data_error([&] { CsvReader r(nowhere); });
  EXPECT_TRUE(contains(msg, nowhere)) << msg;
}

// real() accepts finite numbers only and names the column, the file:line and the bad text.
TEST(Csv, RealRejectsNonFiniteAndGarbage) {
  const auto path = csv_file("real.csv",
                             "x,depth_m\n1,nan\n2,inf\n3,abc\n4,-INF\n5,1e999\n6,1.5x\n7,\n8,0x10\n9,NaN\n10,"
                             " 1.5 \n11,+2\n12,-1.25e-3\n");
  CsvReader r(path);
  const int d = r.require("depth_m");
  for (int line = 2; line <= 11; ++line) {
    ASSERT_TRUE(r.next());
    if (line == 11) break;  // " 1.5 ": handled below
    std::string msg = data_error([&] { r.real(d); });
    EXPECT_TRUE(contains(msg, fmt::format("{}:{}", path, line))) << msg;
    EXPECT_TRUE(contains(msg, "column 'depth_m'")) << msg;
    EXPECT_TRUE(contains(msg, fmt::format("'{}'", r.field(d)))) << msg;
  }
  EXPECT_EQ(r.real(d), 1.5);  // surrounding spaces are tolerated
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.real(d), 2.0);  // a leading '+'
  ASSERT_TRUE(r.next());
  EXPECT_DOUBLE_EQ(r.real(d), -1.25e-3);
  EXPECT_FALSE(r.next());
}

// Regression (was a bug, now fixed): parse_double strips one leading '+' and then lets from_chars parse the rest, so "+-1" (not a
// number) reads as -1 instead of failing (csv.cpp parse_double: `if (s.front() == '+') s.remove_prefix(1)`
// is followed by a from_chars that accepts a '-' sign).
TEST(Csv, PlusMinusIsNotANumber) {
  double v = 0;
  EXPECT_FALSE(parse_double("+-1", v)) << "parsed as " << v;
  EXPECT_FALSE(parse_double("+", v));
  EXPECT_FALSE(parse_double("++1", v));
}

TEST(Csv, RealOrOnEmptyField) {
  CsvReader r(csv_file("realor.csv", "a,b,c\n,2.5,\n1,,x\n"));
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.real_or(0, 9.0), 9.0);
  EXPECT_EQ(r.real_or(1, 9.0), 2.5);
  EXPECT_EQ(r.real_or(2, -1.0), -1.0);  // empty last field
  EXPECT_EQ(r.real_or(-1, 4.0), 4.0);   // absent column
  EXPECT_TRUE(r.empty(0));
  EXPECT_FALSE(r.empty(1));
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.real_or(1, 3.0), 3.0);
  EXPECT_THROW(r.real_or(2, 3.0), DataError);  // present but not a number
  EXPECT_THROW(r.real(1), DataError);          // real() does not accept empty
  EXPECT_THROW(r.field(3), DataError);
  EXPECT_THROW(r.field(-1), DataError);
}

TEST(Csv, IntegerParsing) {
  const auto path = csv_file("int.csv",
                             "n\n-42\n9223372036854775807\n-9223372036854775808\n 17 \n"
                             "9223372036854775808\n1.5\n\n1e3\nabc\n+5\n0x1f\n12 3\n");
  CsvReader r(path);
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.integer(0), -42);
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.integer(0), std::numeric_limits<std::int64_t>::max());
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.integer(0), std::numeric_limits<std::int64_t>::min());
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.integer(0), 17);
  // Overflow, fractions, exponents, words, signs and hex are all errors naming the line.
  std::size_t expected_line = 6;
  while (r.next()) {
    std::string msg = data_error([&] { r.integer(0); });
    EXPECT_TRUE(contains(msg, fmt::format("{}:{}", path, r.line()))) << msg;
    EXPECT_TRUE(contains(msg, "column 'n'")) << msg;
    EXPECT_TRUE(contains(msg, "not an integer")) << msg;
    EXPECT_EQ(r.line(), expected_line);
    expected_line += expected_line == 7 ? 2 : 1;  // line 8 is empty and skipped
  }
  EXPECT_EQ(expected_line, 14u);
}

TEST(Csv, UnsignedIntegerParsing) {
  CsvReader r(csv_file("uint.csv", "u\n0\n18446744073709551615\n18446744073709551616\n-1\n2.0\n"));
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.uinteger(0), 0u);
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.uinteger(0), std::numeric_limits<std::uint64_t>::max());
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(r.next());
    std::string msg = data_error([&] { r.uinteger(0); });
    EXPECT_TRUE(contains(msg, "not an unsigned integer")) << msg;
  }
  double d;
  std::int64_t i;
  std::uint64_t u;
  EXPECT_FALSE(parse_double("", d));
  EXPECT_FALSE(parse_int64("", i));
  EXPECT_FALSE(parse_uint64("  ", u));
}

// A 3 MiB field spans several buffer fills; the rows around it and the line numbers stay right.
TEST(Csv, LineLongerThanBuffer) {
  const std::string big(3 * kBuf + 12345, 'x');
  const auto path = csv_file("long.csv", "name,v\n" + big + ",5\n1,2\n" + big + "y,6");
  CsvReader r(path);
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.field(0).size(), big.size());
  EXPECT_EQ(r.field(0), big);
  EXPECT_EQ(r.integer(1), 5);
  EXPECT_EQ(r.line(), 2u);
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.field(0), "1");
  EXPECT_EQ(r.line(), 3u);
  ASSERT_TRUE(r.next());  // long last line without newline
  EXPECT_EQ(r.field(0).size(), big.size() + 1);
  EXPECT_EQ(r.field(0).back(), 'y');
  EXPECT_EQ(r.integer(1), 6);
  EXPECT_EQ(r.line(), 4u);
  EXPECT_FALSE(r.next());
}

// A header longer than the buffer (many columns) still splits into the right names.
TEST(Csv, HeaderLongerThanBuffer) {
  std::string header, row;
  const int n = 150000;  // ~1.1 MiB of header
  for (int i = 0; i < n; ++i) {
    header += fmt::format("{}col{}", i ? "," : "", i);
    row += fmt::format("{}{}", i ? "," : "", i);
  }
  CsvReader r(csv_file("wide.csv", header + "\n" + row + "\n"));
  ASSERT_EQ(r.header().size(), static_cast<std::size_t>(n));
  EXPECT_EQ(r.column("col0"), 0);
  EXPECT_EQ(r.column("col149999"), n - 1);
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.integer(r.require("col123456")), 123456);
}

// Rows of varying length over 2.5 MiB: the buffer boundaries fall at arbitrary places inside rows,
// and every row must still come back whole, with its own line number.
TEST(Csv, RowsCrossingBufferBoundaries) {
  std::string text = "i,sq,tag\n";
  int rows = 0;
  while (text.size() < 5 * kBuf / 2) {
    text += fmt::format("{},{},{}\n", rows, static_cast<long long>(rows) * rows,
                        std::string(rows % 37, 'a' + rows % 26));
    ++rows;
  }
  CsvReader r(csv_file("cross.csv", text));
  const int i = r.require("i"), sq = r.require("sq"), tag = r.require("tag");
  for (int k = 0; k < rows; ++k) {
    ASSERT_TRUE(r.next()) << k;
    ASSERT_EQ(r.integer(i), k);
    ASSERT_EQ(r.integer(sq), static_cast<long long>(k) * k);
    ASSERT_EQ(r.field(tag), std::string(k % 37, 'a' + k % 26));
    ASSERT_EQ(r.line(), static_cast<std::size_t>(k + 2));
  }
  EXPECT_FALSE(r.next());
}

// The exact boundary cases: a newline as the buffer's last byte, a row starting at the boundary,
// CR and LF on either side of it, and a boundary right after a comma.
TEST(Csv, BoundaryExactlyAtLineEnds) {
  // The first row is padded so that the byte at `split` (the first byte of the second buffer) is the
  // character given, for every position of the boundary relative to "...,7\r\n8,9\r\n".
  const std::string head = "a,b\r\n";
  for (std::size_t back = 0; back < 8; ++back) {
    SCOPED_TRACE(back);
    const std::string tail = "7\r\n8,9\r\n10,11";
    // row 1: "<pad>," then the tail; the boundary falls `back` bytes into the tail.
    const std::size_t pad = kBuf - head.size() - 1 - back;
    const std::string text = head + std::string(pad, 'p') + "," + tail;
    CsvReader r(csv_file("edge.csv", text));
    ASSERT_TRUE(r.next());
    EXPECT_EQ(r.field(0).size(), pad);
    EXPECT_EQ(r.field(1), "7");
    EXPECT_EQ(r.line(), 2u);
    ASSERT_TRUE(r.next());
    EXPECT_EQ(r.field(0), "8");
    EXPECT_EQ(r.field(1), "9");
    EXPECT_EQ(r.line(), 3u);
    ASSERT_TRUE(r.next());
    EXPECT_EQ(r.integer(0), 10);
    EXPECT_EQ(r.integer(1), 11);
    EXPECT_EQ(r.line(), 4u);
    EXPECT_FALSE(r.next());
  }
}

// Empty lines and bad rows around a buffer boundary keep the count right as well.
TEST(Csv, LineNumbersAcrossEverything) {
  std::string text = "\xEF\xBB\xBFt,v\r\n";
  std::vector<std::pair<std::size_t, int>> good;  // (line, t)
  std::vector<std::size_t> bad;
  std::size_t line = 1;
  int t = 0;
  while (text.size() < 3 * kBuf / 2) {
    ++line;
    switch (line % 5) {
      case 0:
        text += "\r\n";
        break;  // empty CRLF line
      case 1:
        text += "1,2,3\n";
        bad.push_back(line);
        break;  // too many fields
      case 2:
        text += std::string(line % 1000, 'q') + "\n";
        bad.push_back(line);
        break;  // too few
      default:
        text += fmt::format("{},{}\r\n", t, t * 0.5);
        good.push_back({line, t});
        ++t;
    }
  }
  CsvReader r(csv_file("mix.csv", text));
  std::size_t gi = 0, bi = 0;
  for (;;) {
    try {
      if (!r.next()) break;
      ASSERT_LT(gi, good.size());
      ASSERT_EQ(r.line(), good[gi].first);
      ASSERT_EQ(r.integer(0), good[gi].second);
      ASSERT_EQ(r.real(1), good[gi].second * 0.5);
      ++gi;
    } catch (const DataError& e) {
      ASSERT_LT(bi, bad.size());
      ASSERT_EQ(r.line(), bad[bi]) << e.what();
      ++bi;
    }
  }
  EXPECT_EQ(gi, good.size());
  EXPECT_EQ(bi, bad.size());
}

// Found by fuzz/csv_fuzz: a file without a header line threw from the constructors, which run no
// destructor, so every such file stayed open (a FILE and a descriptor each).
TEST(Csv, AFileRefusedWhileOpeningIsClosed) {
  const auto open_files = [] {
    return std::distance(std::filesystem::directory_iterator("/proc/self/fd"), std::filesystem::directory_iterator{});
  };
  const auto empty = csv_file("no_header.csv", "\n\n");
  const auto before = open_files();
  for (int i = 0; i < 50; ++i) {
    EXPECT_THROW(CsvReader r(empty), DataError);
    EXPECT_THROW(CsvChunker c(empty), DataError);
  }
  EXPECT_EQ(open_files(), before);
}

// A line over 16 MiB (a damaged file with its newlines gone, a field of megabytes) is not held
// whole: the row reader skips it naming its line and goes on; the chunker keeps only its first
// 16 MiB, so the line numbering of what follows is unchanged.
TEST(Csv, ALineOverSixteenMebibytesIsNamedAndSkipped) {
  constexpr std::size_t kLimit = std::size_t{16} << 20;
  const std::string huge(kLimit + (3 << 20), '7');
  for (const bool last : {false, true}) {
    SCOPED_TRACE(last ? "the last line" : "a middle line");
    const auto path = csv_file(last ? "over_limit_last.csv" : "over_limit.csv",
                               "a,b\n1,2\n3," + huge + (last ? std::string() : "\n5,6\n"));
    CsvReader r(path);
    ASSERT_TRUE(r.next());
    const std::string msg = data_error([&] { r.next(); });
    EXPECT_TRUE(contains(msg, path + ":3")) << msg.substr(0, 200);
    EXPECT_TRUE(contains(msg, "a line over 16 MiB; skipped")) << msg.substr(0, 200);
    if (!last) {
      ASSERT_TRUE(r.next());
      EXPECT_EQ(r.field(0), "5");
      EXPECT_EQ(r.line(), 4u);
    }
    EXPECT_FALSE(r.next());

    CsvChunker c(path, 256 << 10);
    std::string text, all;
    bool at_end = false;
    while (c.next(text, at_end)) {
      EXPECT_LE(text.size(), kLimit + (256u << 10) + 1);
      all += text;
    }
    EXPECT_LT(all.size(), kLimit + 100);
    EXPECT_EQ(std::count(all.begin(), all.end(), '\n'), last ? 1 : 3);  // after the header
    if (!last) {
      EXPECT_EQ(all.substr(all.size() - 4), "5,6\n");
    }
    std::filesystem::remove(path);
  }
}

}  // namespace csv_test
}  // namespace pr
