// primereach slurm curate on the real single-node Slurm cluster of scripts/slurm-cluster.sh, and
// with --local: the dataset equals one curate byte for byte; a shard task killed with SIGKILL is
// resubmitted and redoes only its unfinished recordings; a rerun only verifies.
// The cluster is started when not up (the script is idempotent) and left running; scripts/test.sh
// stops it. Skips when slurm-wlm is not installed.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fmt/format.h>
#include <signal.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace fs = std::filesystem;

namespace pr {
namespace {

const std::string kScript = std::string(PR_TESTDATA_DIR) + "/../../scripts/slurm-cluster.sh";

std::string capture(const std::string& cmd, int* rc = nullptr) {
  std::string out;
  FILE* p = ::popen(cmd.c_str(), "r");
  char buf[4096];
  while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) out.append(buf, n);
  const int st = ::pclose(p);
  if (rc) *rc = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return out;
}

/// Starts the cluster (or finds it up) and sets SLURM_CONF for the commands the test runs.
bool cluster_up() {
  static const bool up = [] {
    if (std::system("command -v slurmctld >/dev/null 2>&1 && command -v sbatch >/dev/null 2>&1") != 0) return false;
    int rc = 0;
    const std::string out = capture(kScript + " start 2>/dev/null", &rc);
    const auto at = out.find("SLURM_CONF=");
    if (rc != 0 || at == std::string::npos) return false;
    std::string conf = out.substr(at + 11);
    conf = conf.substr(0, conf.find_first_of("\n "));
    ::setenv("SLURM_CONF", conf.c_str(), 1);
    return true;
  }();
  return up;
}

/// Six generated recordings; `long_ones` are long enough (4 min) that a task can be killed while
/// it works on them.
const std::vector<std::string>& recordings(bool long_ones = false) {
  static const auto make = [](bool l) {
    std::vector<std::string> r;
    for (int i = 0; i < 6; ++i)
      r.push_back(test::scenario(fmt::format("slurm-rec{}{}", l ? "-long" : "", i), l ? 240 : 40, 4, 80 + i));
    return r;
  };
  static const std::vector<std::string> short_recs = make(false), long_recs = make(true);
  return long_ones ? long_recs : short_recs;
}

std::string paths(bool long_ones = false) {
  std::string s;
  for (const auto& r : recordings(long_ones)) s += " " + r;
  return s;
}

std::string one_process(const std::string& dir, bool long_ones = false) {
  const std::string out = dir + "/one";
  EXPECT_EQ(test::run_binary(fmt::format("curate --format adt{} --out {}", paths(long_ones), out), dir + "/one.log"), 0);
  return out;
}

TEST(SlurmCurate, LocalProcessesGiveTheOneProcessDataset) {
  const std::string dir = test::temp_dir("slurm-local");
  const std::string one = one_process(dir);
  ASSERT_EQ(test::run_binary(fmt::format("slurm curate --format adt{} --shards 3 --local 2 --out {}/ds", paths(), dir),
                             dir + "/local.log"),
            0)
      << test::read_text(dir + "/local.log");
  test::expect_same_folder(one, dir + "/ds");
}

TEST(SlurmCurate, AnArrayOnTheClusterGivesTheOneProcessDatasetAndARerunOnlyVerifies) {
  if (!cluster_up()) GTEST_SKIP() << "no Slurm here (slurm-wlm, munge; scripts/slurm-cluster.sh start)";
  const std::string dir = test::temp_dir("slurm-array");
  const std::string one = one_process(dir);
  const std::string cmd = fmt::format("slurm curate --format adt{} --shards 4 --poll-s 0.5 --out {}/ds", paths(), dir);
  ASSERT_EQ(test::run_binary(cmd, dir + "/slurm.log"), 0) << test::read_text(dir + "/slurm.log");
  test::expect_same_folder(one, dir + "/ds");
  EXPECT_NE(test::read_text(dir + "/slurm.log").find("| all |"), std::string::npos);  // Table 1
  // Again: every task only verifies its units.
  ASSERT_EQ(test::run_binary(cmd, dir + "/slurm2.log"), 0) << test::read_text(dir + "/slurm2.log");
  test::expect_same_folder(one, dir + "/ds");
  for (int i = 0; i < 4; ++i) {
    const std::string log = test::read_text(fmt::format("{}/ds.work/logs/shard-{}.log", dir, i));
    const auto last_run = log.rfind("of 6 recordings");
    ASSERT_NE(last_run, std::string::npos) << log;
    EXPECT_EQ(log.find(" curated (", last_run), std::string::npos) << "shard " << i << " curated again:\n" << log;
  }
}

TEST(SlurmCurate, AKilledTaskIsResubmittedAndRedoesOnlyItsUnfinishedRecordings) {
  if (!cluster_up()) GTEST_SKIP() << "no Slurm here (slurm-wlm, munge; scripts/slurm-cluster.sh start)";
  const std::string dir = test::temp_dir("slurm-kill");
  const std::string one = one_process(dir, true);
  // One shard holds all six recordings; its task is killed once one of them is complete.
  const std::string cmd = fmt::format("exec {} slurm curate --format adt{} --shards 1 --poll-s 0.5 --out {}/ds > {}/slurm.log 2>&1",
                                      PR_BINARY, paths(true), dir, dir);
  pid_t pid = ::fork();
  if (pid == 0) {
    ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  const std::string units = dir + "/ds.work/shards/0/units";
  auto complete = [&] {
    int n = 0;
    if (fs::is_directory(units))
      for (const auto& e : fs::directory_iterator(units)) n += fs::exists(e.path() / "unit.json");
    return n;
  };
  const auto t0 = std::chrono::steady_clock::now();
  while (complete() < 1 && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(120))
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  // This run's array job (other tests may have tasks on the cluster too).
  const std::string wrapper_log = test::read_text(dir + "/slurm.log");
  const auto at = wrapper_log.find("array job ");
  ASSERT_NE(at, std::string::npos) << wrapper_log;
  const std::string job = wrapper_log.substr(at + 10, wrapper_log.find(' ', at + 10) - at - 10);
  const std::string task = job + "_0";
  ASSERT_LT(complete(), 6) << "the task finished before it could be killed";
  EXPECT_EQ(std::system(("scancel --signal=KILL " + task).c_str()), 0);
  int st = 0;
  for (int i = 0; i < 1200 && ::waitpid(pid, &st, WNOHANG) == 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  ASSERT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << test::read_text(dir + "/slurm.log");
  const std::string log = test::read_text(dir + "/slurm.log");
  EXPECT_NE(log.find("resubmitted as"), std::string::npos) << log;
  const std::string shard_log = test::read_text(dir + "/ds.work/logs/shard-0.log");
  EXPECT_NE(shard_log.find("already complete (same binary and options); skipped"), std::string::npos) << shard_log;
  test::expect_same_folder(one, dir + "/ds");
}

}  // namespace
}  // namespace pr
