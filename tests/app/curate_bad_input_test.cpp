// `primereach curate` on damaged input, as a user runs it (issue 17's two findings): the damage is
// named with its file and line, the other recordings are still curated and written, and the exit
// status is 65, soon (the damaged run once looped forever or aborted).
#include <filesystem>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <set>
#include <sys/wait.h>

#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace curate_bad_input_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

namespace fs = std::filesystem;

sim::ScenarioOptions small(std::uint64_t seed) {
  sim::ScenarioOptions o;
  o.duration_s = 60;
  o.objects = 6;
  o.seed = seed;
  return o;
}

std::set<std::string> recordings_with_sequences(const std::string& dataset) {
  std::set<std::string> r;
  const auto index = test::read_json(dataset + "/index.json");  // kept: a loop over a temporary's member would dangle
  for (const auto& s : index["sequences"]) r.insert(s["recording"].get<std::string>());
  return r;
}

// A few damaged bytes in Skeleton_T.json (a ',' turned into '"', the issue's example) once made the
// streaming JSON reader print the same warning forever.
TEST(CurateBadInput, ADamagedSkeletonIsNamedTheOtherRecordingIsCuratedAndTheExitIs65) {
  const std::string root = test::temp_dir("curate_bad_skeleton");
  const std::string good = test::scenario_in(root, "good", small(41));
  const std::string bad = test::scenario_in(root, "bad", small(42));
  std::string skel = test::read_text(bad + "/Skeleton_T.json");
  const std::size_t at = skel.find(',', skel.size() / 3);
  ASSERT_NE(at, std::string::npos);
  skel[at] = '"';
  test::write_text(bad + "/Skeleton_T.json", skel);

  const std::string out = root + "/dataset";
  const int rc = test::run_binary(fmt::format("curate --format adt {} {} --out {}", good, bad, out), out + ".log");
  const std::string log = test::read_text(out + ".log");
  EXPECT_EQ(rc, 65) << log;
  EXPECT_NE(log.find("Skeleton_T.json:"), std::string::npos) << log;  // file:line
  EXPECT_NE(log.find("input error(s)"), std::string::npos) << log;
  EXPECT_LT(log.size(), 200'000u);  // a few named errors, not the same one without end
  // The good recording's sequences are all there, and the dataset is whole.
  ASSERT_TRUE(fs::exists(out + "/index.json"));
  EXPECT_TRUE(recordings_with_sequences(out).count("good")) << log;
  const auto index = test::read_json(out + "/index.json");
  for (const auto& s : index["sequences"]) {
    if (s["n_frames"].get<int>() > 0) {
      EXPECT_TRUE(fs::exists(out + "/" + s["joints"].get<std::string>()));
    }
  }

  // The same recordings undamaged exit 0: 65 is the damage, not the command.
  const std::string clean = test::scenario_in(root, "bad2", small(42));
  EXPECT_EQ(test::run_binary(fmt::format("curate --format adt {} {} --out {}/clean", good, clean, root), root + "/clean.log"),
            0)
      << test::read_text(root + "/clean.log");
}

// A megabytes-long video id in HD-EPIC's assoc_info.json once became part of a file name, and
// std::filesystem's "File name too long" aborted the run.
TEST(CurateBadInput, AnHdEpicVideoIdTooLongForAFileNameIsNamedAndTheExitIs65) {
  const std::string root = test::temp_dir("curate_long_video_id");
  const std::string id = "P01-" + std::string(2'000'000, 'x');
  test::write_text(root + "/assoc_info.json", "{\"" + id + R"(": {"a": {"name": "mug", "tracks": [
      {"track_id": "t", "time_segment": [1, 2], "masks": []}]}}, "P02-101": {"b": {"name": "cup", "tracks": [
      {"track_id": "u", "time_segment": [3, 4], "masks": []}]}}})");
  const std::string out = root + "/dataset";
  const int rc = test::run_binary(fmt::format("curate --format hdepic {}/assoc_info.json --out {}", root, out), out + ".log");
  const std::string log = test::read_text(out + ".log");
  EXPECT_EQ(rc, 65) << log.substr(0, 4000);
  EXPECT_NE(log.find("not a plain file name"), std::string::npos) << log.substr(0, 4000);
  EXPECT_NE(log.find("assoc_info.json"), std::string::npos);
  EXPECT_LT(log.size(), 100'000u);  // the id is named cut short, not copied whole
  EXPECT_TRUE(fs::exists(out + "/index.json")) << log.substr(0, 4000);
}


// Out of room: a file over RLIMIT_FSIZE (as a full disk or a quota) fails its write; the error names
// the file, the exit is 70, and neither the dataset nor its staging folder is left half-written. An
// earlier dataset at --out stays as it was.
TEST(CurateBadInput, AWriteThatFailsNamesTheFileExits70AndLeavesNoHalfWrittenDataset) {
  const std::string root = test::temp_dir("curate_out_of_room");
  const std::string rec = test::scenario_in(root, "rec", small(43));
  const std::string out = root + "/dataset";
  ASSERT_EQ(test::run_binary(fmt::format("curate --format adt {} --out {}", rec, out), root + "/first.log"), 0);
  const auto before = test::folder_contents(out);
  // 8 KiB per file: the small .npy files fit, the features and index do not.
  const std::string cmd =
      fmt::format("ulimit -f 8; exec {} curate --format adt {} --out {} >{}/full.log 2>&1", PR_BINARY, rec, out, root);
  const int status = std::system(("bash -c '" + cmd + "'").c_str());
  ASSERT_TRUE(WIFEXITED(status)) << "killed by a signal: " << (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
  EXPECT_EQ(WEXITSTATUS(status), 70);
  const std::string log = test::read_text(root + "/full.log");
  EXPECT_NE(log.find("File too large"), std::string::npos) << log;
  EXPECT_NE(log.find(".npy"), std::string::npos) << log;  // the file is named
  EXPECT_EQ(test::folder_contents(out), before);          // the earlier dataset is untouched
  for (const auto& e : fs::directory_iterator(root))
    EXPECT_EQ(e.path().filename().string().find("dataset.partial"), std::string::npos) << e.path();
}

}  // namespace curate_bad_input_test
}  // namespace pr
