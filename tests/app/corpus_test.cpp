// `primereach corpus`: generated recordings curated into one dataset of at least --sequences
// sequences with motion, with its test split and a corpus.json that says how it was made.
#include <filesystem>
#include <fstream>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <set>

#include "nodes/eval/evaluation.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace corpus_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

namespace fs = std::filesystem;
using json = nlohmann::json;

const std::string kSmall = " --minutes 1 --objects 6 --no-mocap --jobs 2 --threads 2";

TEST(Corpus, ReachesItsSequencesWithATestSplitAndSaysHowItWasMade) {
  const std::string d = test::temp_dir("corpus") + "/c";
  ASSERT_EQ(test::run_binary("corpus --out " + d + " --sequences 40 --seed 3" + kSmall, d + ".log"), 0)
      << test::read_text(d + ".log");
  const json c = test::read_json(d + "/corpus.json");
  EXPECT_GE(c["sequences"].get<int>(), 40);
  EXPECT_EQ(c["train"].get<int>() + c["test"].get<int>(), c["sequences"].get<int>());
  EXPECT_GT(c["test"].get<int>(), 0);
  EXPECT_GT(c["train"].get<int>(), c["test"].get<int>());
  EXPECT_EQ(c["dataset_sha256"], eval::dataset_checksum(d + "/dataset"));
  // What corpus.json counts is what the dataset holds.
  const json index = test::read_json(d + "/dataset/index.json");
  int with_motion = 0;
  std::set<std::string> recordings;
  for (const auto& s : index["sequences"]) {
    with_motion += s["n_frames"].get<int>() > 0;
    recordings.insert(s["recording"].get<std::string>());
  }
  EXPECT_EQ(with_motion, c["sequences"].get<int>());
  EXPECT_EQ(c["recordings"].size(), static_cast<std::size_t>(std::distance(fs::directory_iterator(d + "/recordings"),
                                                                           fs::directory_iterator())));
  EXPECT_GT(recordings.size(), 1u);

  // A rerun keeps the recordings and gives the same dataset, byte for byte.
  const auto stamp = fs::last_write_time(d + "/recordings/scene-3-0/ground_truth.json");
  ASSERT_EQ(test::run_binary("corpus --out " + d + " --sequences 40 --seed 3" + kSmall, d + "-2.log"), 0)
      << test::read_text(d + "-2.log");
  EXPECT_EQ(fs::last_write_time(d + "/recordings/scene-3-0/ground_truth.json"), stamp);
  EXPECT_EQ(test::read_json(d + "/corpus.json")["dataset_sha256"], c["dataset_sha256"]);

  // Another seed: recordings with other seeds, another dataset.
  const std::string e = test::temp_dir("corpus") + "/other";
  ASSERT_EQ(test::run_binary("corpus --out " + e + " --sequences 10 --seed 4" + kSmall, e + ".log"), 0)
      << test::read_text(e + ".log");
  const json o = test::read_json(e + "/corpus.json");
  std::set<std::uint64_t> seeds;
  for (const auto& r : c["recordings"]) seeds.insert(r["seed"].get<std::uint64_t>());
  for (const auto& r : o["recordings"]) EXPECT_EQ(seeds.count(r["seed"].get<std::uint64_t>()), 0u) << r.dump();
  EXPECT_NE(o["dataset_sha256"], c["dataset_sha256"]);
}

TEST(Corpus, ShelvesAndTheSituationsOfRealRecordingsReachEveryRecording) {
  const std::string d = test::temp_dir("corpus_variety") + "/c";
  ASSERT_EQ(test::run_binary("corpus --out " + d + " --sequences 20 --seed 5 --shelves --hover 0.5 --regrasp 0.5" + kSmall,
                             d + ".log"),
            0)
      << test::read_text(d + ".log");
  const json c = test::read_json(d + "/corpus.json");
  EXPECT_EQ(c["shelves"], true);
  EXPECT_EQ(c["hover"], 0.5);
  EXPECT_EQ(c["early_glance"], 0.0);
  int shelf_places = 0, hovers = 0, regrasps = 0;
  for (const auto& r : c["recordings"]) {
    const json truth = test::read_json(d + "/recordings/" + r["name"].get<std::string>() + "/ground_truth.json");
    EXPECT_EQ(truth["shelves"], true);
    EXPECT_EQ(truth["hover_fraction"], 0.5);
    for (const auto& e : truth["events"]) {
      const double y = e["target_min"][1].get<double>();
      shelf_places += y > 1.2 || y < 0.4;
      hovers += e["hover"].get<bool>();
      regrasps += e["regrasp"].get<bool>();
    }
  }
  EXPECT_GT(shelf_places, 0);
  EXPECT_GT(hovers, 0);
  EXPECT_GT(regrasps, 0);
  EXPECT_EQ(test::run_binary("corpus --out " + d + "-bad --hover 2" + kSmall, d + "-bad.log"), 64);
}

TEST(Corpus, ATargetItCannotReachIsAnErrorThatSaysSo) {
  const std::string d = test::temp_dir("corpus_short") + "/c";
  EXPECT_EQ(test::run_binary("corpus --out " + d + " --sequences 100000 --max-recordings 2" + kSmall, d + ".log"), 65);
  const std::string log = test::read_text(d + ".log");
  EXPECT_TRUE(test::contains(log, "short of --sequences 100000")) << log;
  EXPECT_TRUE(fs::exists(d + "/corpus.json"));  // what it made is still described
  EXPECT_EQ(test::run_binary("corpus --out " + d + " --sequences 0" + kSmall, d + "-0.log"), 64);
}

}  // namespace corpus_test
}  // namespace pr
