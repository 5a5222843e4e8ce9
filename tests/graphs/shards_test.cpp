// Sharded curation (graphs/shards.hpp, app/shard_cmds.cpp) with real processes: shards curate
// their recordings as atomic units, reruns skip what is complete, a killed shard loses nothing
// finished, and merge gives the bytes of one curate — or refuses, naming what is wrong.
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fmt/format.h>
#include <signal.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

#include "graphs/shards.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace fs = std::filesystem;

namespace pr {
namespace shards_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

const std::vector<std::string>& recordings() {
  static const std::vector<std::string> recs = [] {
    std::vector<std::string> r;
    for (int i = 0; i < 6; ++i) r.push_back(test::scenario(fmt::format("shard-rec{}", i), 40, 4, 60 + i));
    return r;
  }();
  return recs;
}

std::string paths() {
  std::string s;
  for (const auto& r : recordings()) s += " " + r;
  return s;
}

struct Sharded {
  std::string dir;
  explicit Sharded(const std::string& name) : dir(test::temp_dir(name)) {}
  std::string shard(int i) const { return fmt::format("{}/shard{}", dir, i); }
  int curate_shard(int i, int n, const std::string& extra = "") const {
    return test::run_binary(fmt::format("curate --format adt{} --shard {}/{} --out {} {}", paths(), i, n, shard(i), extra),
                            fmt::format("{}/shard{}.log", dir, i));
  }
  std::string log(int i) const { return test::read_text(fmt::format("{}/shard{}.log", dir, i)); }
  int merge(const std::vector<int>& order, const std::string& out) const {
    std::string args = "merge";
    for (int i : order) args += " " + shard(i);
    return test::run_binary(args + " --out " + out, dir + "/merge.log");
  }
};

std::string one_process(const std::string& dir) {
  const std::string out = dir + "/one";
  EXPECT_EQ(test::run_binary(fmt::format("curate --format adt{} --out {}", paths(), out), dir + "/one.log"), 0);
  return out;
}

TEST(Shards, TheAssignmentIsStableAndCoversEveryRecordingOnce) {
  EXPECT_EQ(shard_of("rec-17", 4), shard_of("rec-17", 4));
  std::vector<int> counts(4, 0);
  for (int i = 0; i < 400; ++i) ++counts[static_cast<std::size_t>(shard_of(fmt::format("recording_{}", i), 4))];
  for (int c : counts) EXPECT_GT(c, 60);  // a hash, not one shard for everything
  EXPECT_EQ(parse_shard("2/4"), std::make_pair(2, 4));
  EXPECT_THROW(parse_shard("4/4"), ConfigError);
  EXPECT_THROW(parse_shard("1-4"), ConfigError);
}

TEST(Shards, MergedShardsEqualOneCurateInAnyOrderAndRerunsOnlyVerify) {
  Sharded s("shards-merge");
  const std::string one = one_process(s.dir);
  for (int i = 0; i < 3; ++i) ASSERT_EQ(s.curate_shard(i, 3), 0) << s.log(i);
  ASSERT_EQ(s.merge({0, 1, 2}, s.dir + "/merged"), 0) << test::read_text(s.dir + "/merge.log");
  test::expect_same_folder(one, s.dir + "/merged");
  ASSERT_EQ(s.merge({2, 0, 1}, s.dir + "/merged2"), 0);
  test::expect_same_folder(one, s.dir + "/merged2");
  // A rerun curates nothing again.
  for (int i = 0; i < 3; ++i) {
    ASSERT_EQ(s.curate_shard(i, 3), 0);
    EXPECT_EQ(s.log(i).find(" curated ("), std::string::npos) << s.log(i);
    EXPECT_NE(s.log(i).find("0 curated"), std::string::npos) << s.log(i);
  }
}

TEST(Shards, AKilledShardKeepsItsFinishedUnitsAndARerunDoesOnlyTheRest) {
  Sharded s("shards-kill");
  const std::string one = one_process(s.dir);
  // Shard 0 of 1 holds all six recordings; kill it once its second unit is complete.
  const std::string cmd = fmt::format("exec {} curate --format adt{} --shard 0/1 --out {} --threads 1 > {}/kill.log 2>&1",
                                      PR_BINARY, paths(), s.shard(0), s.dir);
  pid_t pid = ::fork();
  if (pid == 0) {
    ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  auto complete = [&] {
    int n = 0;
    if (fs::is_directory(s.shard(0) + "/units"))
      for (const auto& e : fs::directory_iterator(s.shard(0) + "/units")) n += fs::exists(e.path() / "unit.json");
    return n;
  };
  const auto t0 = std::chrono::steady_clock::now();
  while (complete() < 2 && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60))
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ::kill(pid, SIGKILL);
  ::waitpid(pid, nullptr, 0);
  const int before = complete();
  ASSERT_GE(before, 2);
  ASSERT_LT(before, 6) << "the shard finished before it could be killed";
  ASSERT_EQ(s.curate_shard(0, 1), 0) << s.log(0);
  const std::string log = s.log(0);
  EXPECT_NE(log.find(fmt::format("{} curated, {} already complete", 6 - before, before)), std::string::npos) << log;
  ASSERT_EQ(s.merge({0}, s.dir + "/merged"), 0) << test::read_text(s.dir + "/merge.log");
  test::expect_same_folder(one, s.dir + "/merged");
  for (const auto& e : fs::directory_iterator(s.shard(0) + "/units"))
    EXPECT_EQ(e.path().filename().string().find(".partial-"), std::string::npos) << e.path();
}

TEST(Shards, MergeRefusesMissingDuplicatedOrMismatchedShardsAndWritesNothing) {
  Sharded s("shards-bad");
  for (int i = 0; i < 2; ++i) ASSERT_EQ(s.curate_shard(i, 2), 0) << s.log(i);
  const std::string out = s.dir + "/merged";
  // A shard missing.
  EXPECT_EQ(s.merge({0}, out), 65);
  EXPECT_NE(test::read_text(s.dir + "/merge.log").find("is missing"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  // A recording in two shards.
  const auto units0 = fs::directory_iterator(s.shard(0) + "/units")->path();
  fs::copy(units0, s.shard(1) + "/units/" + units0.filename().string(), fs::copy_options::recursive);
  EXPECT_EQ(s.merge({0, 1}, out), 65);
  EXPECT_NE(test::read_text(s.dir + "/merge.log").find("is in two shards"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  fs::remove_all(s.shard(1) + "/units/" + units0.filename().string());
  // A shard made with other options.
  fs::remove_all(s.shard(1));
  ASSERT_EQ(s.curate_shard(1, 2, "--window 8"), 0);
  EXPECT_EQ(s.merge({0, 1}, out), 65);
  EXPECT_NE(test::read_text(s.dir + "/merge.log").find("other options"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  // Made again alike, they merge.
  fs::remove_all(s.shard(1));
  ASSERT_EQ(s.curate_shard(1, 2), 0);
  EXPECT_EQ(s.merge({1, 0}, out), 0) << test::read_text(s.dir + "/merge.log");
}

}  // namespace shards_test
}  // namespace pr
