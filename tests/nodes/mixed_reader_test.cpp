// mixed_reader: FORMAT:PATH entries opened by each format's own reader, and the curation graph
// that curate builds for one format or for several.
#include <gtest/gtest.h>

#include "nodes/adt_reader.hpp"
#include "nodes/bvh_reader.hpp"
#include "nodes/mixed_reader.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace mixed_reader_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

TEST(MixedReader, SplitsAKnownFormatPrefixOnly) {
  EXPECT_EQ(split_format_prefix("hot3d:/data/P0003"), std::make_pair(std::string("hot3d"), std::string("/data/P0003")));
  EXPECT_EQ(split_format_prefix("bvh:a:b.bvh"), std::make_pair(std::string("bvh"), std::string("a:b.bvh")));
  EXPECT_EQ(split_format_prefix("/data/a:b"), std::make_pair(std::string(), std::string("/data/a:b")));
  EXPECT_EQ(split_format_prefix("video:x"), std::make_pair(std::string(), std::string("video:x")));
  EXPECT_EQ(split_format_prefix("plain"), std::make_pair(std::string(), std::string("plain")));
}

TEST(MixedReader, OpensEachPathWithItsFormatsReaderGroupedByFormat) {
  if (!test::has_data()) GTEST_SKIP() << "needs the CMU BVH of " << test::data_dir();
  const std::string a = test::scenario("mixed-a", 20, 3, 11), b = test::scenario("mixed-b", 20, 3, 12);
  const std::string bvh = test::data_dir() + "/mocap/cmu/131_01.bvh";
  Params p;
  p.set("path", "adt:" + a + ",bvh:" + bvh + ",adt:" + b);
  const auto recs = open_mixed(p);
  ASSERT_EQ(recs.size(), 3u);
  EXPECT_EQ(recs[0].info.recording, "mixed-a");
  EXPECT_EQ(recs[1].info.recording, "mixed-b");  // adt's paths open together, in their order
  EXPECT_EQ(recs[2].info.recording, "131_01");
  EXPECT_EQ(recs[2].info.dataset, "cmu");
  // The same StreamInfo as the format's reader alone.
  Params ap;
  ap.set("path", a);
  const auto alone = open_adt(ap);
  EXPECT_EQ(recs[0].info.dataset, alone[0].info.dataset);
  EXPECT_EQ(recs[0].info.has_objects, alone[0].info.has_objects);
  EXPECT_EQ(recs[0].sources.size(), alone[0].sources.size());
}

TEST(MixedReader, APathWithoutAFormatIsAConfigErrorNamingIt) {
  Params p;
  p.set("path", "adt:x,/data/rec7");
  try {
    open_mixed(p);
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("/data/rec7"), std::string::npos) << e.what();
  }
}

/// `primereach curate ARGS --print-graph --out OUT`: the graph line, or "" when it exits non-zero.
std::string graph_of(const std::string& args) {
  const std::string log = test::temp_dir("mixed-graph") + "/log";
  if (test::run_binary(args + " --print-graph --out OUT", log) != 0) return "";
  const std::string text = test::read_text(log);
  const auto at = text.rfind("dataset_writer");
  return at == std::string::npos ? text : text.substr(0, text.find('\n', at));
}

TEST(MixedCurationGraph, OneFormatByPrefixIsThatFormatsPreset) {
  EXPECT_EQ(graph_of("curate hot3d:A hot3d:B"), graph_of("curate --format hot3d A B"));
  EXPECT_EQ(graph_of("curate adt:A B --format adt"), graph_of("curate --format adt A B"));
  EXPECT_NE(graph_of("curate --format adt A B"), "");
}

TEST(MixedCurationGraph, SeveralFormatsGiveMixedReaderAndBothDetectors) {
  const std::string line = graph_of("curate --format hot3d adt:A bvh:B.bvh C");
  EXPECT_NE(line.find("mixed_reader path=adt:A,bvh:B.bvh,hot3d:C"), std::string::npos) << line;
  EXPECT_NE(line.find("in_hand_detector !"), std::string::npos) << line;
  EXPECT_NE(line.find("reach_detector bodies_only=true"), std::string::npos) << line;
  // Without mocap there is no reach detector.
  const std::string no_bvh = graph_of("curate adt:A hdepic:H");
  EXPECT_NE(no_bvh.find("mixed_reader"), std::string::npos) << no_bvh;
  EXPECT_EQ(no_bvh.find("reach_detector"), std::string::npos) << no_bvh;
  EXPECT_EQ(graph_of("curate A"), "");                                  // no format at all
  EXPECT_EQ(graph_of("curate adt:A mps:M --gaze eye_gaze/x.csv"), "");  // --gaze names one format's file
}

}  // namespace mixed_reader_test
}  // namespace pr
