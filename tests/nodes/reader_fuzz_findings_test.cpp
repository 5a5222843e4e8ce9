// What fuzzing the readers found (fuzz/adt_fuzz, fuzz/mps_fuzz; docs/reliability.md), each on a
// generated recording with one file damaged as the fuzzer's input did: the error names the file
// (and line), and the rest of the recording is still read.
#include <gtest/gtest.h>

#include <filesystem>

#include "nodes/adt_reader.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace reader_fuzz_findings_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

namespace fs = std::filesystem;

std::string damaged_copy(const std::string& name) {
  const std::string from = test::scenario("fuzz_findings_recording", 6, 2, 3);
  const std::string dir = test::temp_dir(name);
  fs::remove_all(dir);
  fs::copy(from, dir, fs::copy_options::recursive);
  return dir;
}

Params path_params(const std::string& p) {
  Params params;
  params.set("path", p);
  return params;
}

std::string data_error(const std::function<void()>& f) {
  try {
    f();
  } catch (const DataError& e) {
    return e.what();
  }
  return "";
}

// A value of the wrong type in metadata.json, instances.json or skeleton_aria_association.json
// escaped as nlohmann's type_error ("cannot use value() with number"), and a number no double
// holds as its out_of_range, naming no file.
TEST(ReaderFuzzFindings, AdtJsonOfTheWrongTypeIsADataErrorNamingTheFile) {
  struct Case {
    std::string file, text;
  };
  for (const Case& c : {Case{"metadata.json", R"({"dataset_name": 5})"}, Case{"metadata.json", "[1, 2]"},
                        Case{"metadata.json", R"({"dataset_name": "x", "n": 7e7777777})"},  // no double holds it
                        Case{"instances.json", R"({"1": {"instance_name": 7}})"},
                        Case{"skeleton_aria_association.json", R"({"SkeletonMetadata": [{"SkeletonName": 3}]})"}}) {
    SCOPED_TRACE(c.file + ": " + c.text);
    const std::string dir = damaged_copy("fuzz_findings_adt_json");
    test::write_text(dir + "/" + c.file, c.text);
    const std::string msg = data_error([&] {
      auto recs = open_adt(path_params(dir));
      test::read_all(recs.at(0));
    });
    EXPECT_NE(msg.find(dir + "/" + c.file), std::string::npos) << msg;
  }
}

// The skeleton named by skeleton_aria_association.json becomes part of a file name: a name of
// thousands of bytes made std::filesystem throw "File name too long" out of the reader (adt
// harness, 1.7 M executions into its long run); a name with a separator would have looked outside
// the recording. Both are now a DataError naming the association file.
TEST(ReaderFuzzFindings, AnAdtSkeletonNameThatIsNoPlainFileNameIsADataErrorNamingTheFile) {
  for (const std::string& name : {std::string(5000, '7'), std::string(247, 'a'), std::string("../../elsewhere/T")}) {
    SCOPED_TRACE(name.substr(0, 40));
    const std::string dir = damaged_copy("fuzz_findings_adt_skeleton_name");
    test::write_text(dir + "/skeleton_aria_association.json",
                     R"({"SkeletonMetadata": [{"AssociatedDeviceSerial": "X", "SkeletonName": ")" + name + R"("}]})");
    const std::string msg = data_error([&] {
      auto recs = open_adt(path_params(dir));
      test::read_all(recs.at(0));
    });
    EXPECT_NE(msg.find(dir + "/skeleton_aria_association.json"), std::string::npos) << msg;
    EXPECT_NE(msg.find("not a plain file name"), std::string::npos) << msg;
  }
  // The longest name that still fits (Skeleton_ + 241 bytes + .json = 255) is looked up as before.
  const std::string dir = damaged_copy("fuzz_findings_adt_skeleton_name");
  test::write_text(dir + "/skeleton_aria_association.json",
                   R"({"SkeletonMetadata": [{"SkeletonName": ")" + std::string(241, 'b') + R"("}]})");
  EXPECT_EQ(data_error([&] {
              auto recs = open_adt(path_params(dir));
              test::read_all(recs.at(0));
            }),
            "");
}

// A microsecond timestamp whose ns value overflows int64 (signed overflow, undefined behaviour,
// under UBSan an abort): now the row is refused, named, and the others are read.
TEST(ReaderFuzzFindings, ATimestampBeyondTheNanosecondRangeIsARowErrorNamingTheLine) {
  const std::string dir = damaged_copy("fuzz_findings_adt_time");
  std::string traj = test::read_text(dir + "/aria_trajectory.csv");
  std::size_t at = 0;
  for (int k = 0; k < 3; ++k) at = traj.find('\n', at) + 1;  // line 4, the third row
  at = traj.find(',', at) + 1;                               // its tracking_timestamp_us
  traj.insert(at, "149402528");                              // µs that fit int64, ×1000 they do not
  test::write_text(dir + "/aria_trajectory.csv", traj);
  auto recs = open_adt(path_params(dir));
  auto envs = test::read_all(recs.at(0));
  auto errors = test::payloads<ErrorReport>(envs);
  bool named = false;
  for (const auto* e : errors)
    named |= e->where == dir + "/aria_trajectory.csv:4" && e->message.find("out of range") != std::string::npos;
  EXPECT_TRUE(named);
  EXPECT_GT(test::samples<PoseBatch>(envs).size(), 100u);
}

}  // namespace reader_fuzz_findings_test
}  // namespace pr
