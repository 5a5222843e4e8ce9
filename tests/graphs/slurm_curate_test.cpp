// primereach slurm curate on the real single-node Slurm cluster of scripts/slurm-cluster.sh, and
// with --local, on twelve generated recordings of three formats (ADT, HOT3D, BVH): the dataset
// equals one curate byte for byte, and so do the shards merged by hand; a shard task killed with SIGKILL is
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
namespace slurm_curate_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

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

/// Twelve generated recordings of three formats, FORMAT:PATH: six ADT folders, four HOT3D folders
/// and two BVH files (40 s each).
const std::string& mixed_paths() {
  static const std::string paths = [] {
    const std::string folder = test::temp_dir("slurm-mixed-recordings");
    std::string s;
    for (int i = 0; i < 12; ++i) {
      sim::ScenarioOptions o;
      o.duration_s = 40;
      o.objects = 4;
      o.seed = 80 + i;
      o.layout = i < 6 ? sim::ScenarioLayout::kAdt : i < 10 ? sim::ScenarioLayout::kHot3d : sim::ScenarioLayout::kBvh;
      s += fmt::format(" {}:{}", sim::layout_name(o.layout), test::scenario_in(folder, fmt::format("slurm-rec{}", i), o));
    }
    return s;
  }();
  return paths;
}

/// Six ADT recordings of 4 min: long enough that a task can be killed while it works on them.
const std::string& long_paths() {
  static const std::string paths = [] {
    std::string s;
    for (int i = 0; i < 6; ++i) s += " adt:" + test::scenario(fmt::format("slurm-rec-long{}", i), 240, 4, 80 + i);
    return s;
  }();
  return paths;
}

std::string one_process(const std::string& dir, const std::string& paths) {
  const std::string out = dir + "/one";
  EXPECT_EQ(test::run_binary(fmt::format("curate{} --out {}", paths, out), dir + "/one.log"), 0)
      << test::read_text(dir + "/one.log");
  return out;
}

TEST(SlurmCurate, LocalProcessesGiveTheOneProcessDataset) {
  const std::string dir = test::temp_dir("slurm-local");
  const std::string one = one_process(dir, mixed_paths());
  ASSERT_EQ(test::run_binary(fmt::format("slurm curate{} --shards 3 --local 2 --out {}/ds", mixed_paths(), dir),
                             dir + "/local.log"),
            0)
      << test::read_text(dir + "/local.log");
  test::expect_same_folder(one, dir + "/ds");
}

TEST(SlurmCurate, AnArrayOnTheClusterGivesTheOneProcessDatasetAndARerunOnlyVerifies) {
  if (!cluster_up()) GTEST_SKIP() << "no Slurm here (slurm-wlm, munge; scripts/slurm-cluster.sh start)";
  const std::string dir = test::temp_dir("slurm-array");
  const std::string one = one_process(dir, mixed_paths());
  const std::string cmd = fmt::format("slurm curate{} --shards 4 --poll-s 0.5 --out {}/ds", mixed_paths(), dir);
  ASSERT_EQ(test::run_binary(cmd, dir + "/slurm.log"), 0) << test::read_text(dir + "/slurm.log");
  test::expect_same_folder(one, dir + "/ds");
  const std::string table = test::read_text(dir + "/slurm.log");
  for (const char* row : {"| all |", "| generated |", "| hot3d |", "| primereach |"})  // Table 1, three formats
    EXPECT_NE(table.find(row), std::string::npos) << row << "\n" << table;
  // The array's shard folders merged by hand, in another order, give the same bytes.
  const std::string shards = dir + "/ds.work/shards";
  ASSERT_EQ(test::run_binary(fmt::format("merge {0}/3 {0}/1 {0}/0 {0}/2 --out {1}/by-hand", shards, dir), dir + "/merge.log"),
            0)
      << test::read_text(dir + "/merge.log");
  test::expect_same_folder(one, dir + "/by-hand");
  // Again: every task only verifies its units.
  ASSERT_EQ(test::run_binary(cmd, dir + "/slurm2.log"), 0) << test::read_text(dir + "/slurm2.log");
  test::expect_same_folder(one, dir + "/ds");
  for (int i = 0; i < 4; ++i) {
    const std::string log = test::read_text(fmt::format("{}/ds.work/logs/shard-{}.log", dir, i));
    const auto last_run = log.rfind("of 12 recordings");
    ASSERT_NE(last_run, std::string::npos) << log;
    EXPECT_EQ(log.find(" curated (", last_run), std::string::npos) << "shard " << i << " curated again:\n" << log;
  }
}

TEST(SlurmCurate, AKilledTaskIsResubmittedAndRedoesOnlyItsUnfinishedRecordings) {
  if (!cluster_up()) GTEST_SKIP() << "no Slurm here (slurm-wlm, munge; scripts/slurm-cluster.sh start)";
  const std::string dir = test::temp_dir("slurm-kill");
  const std::string one = one_process(dir, long_paths());
  // One shard holds all six recordings; its task is killed once one of them is complete.
  const std::string cmd = fmt::format("exec {} slurm curate{} --shards 1 --poll-s 0.5 --out {}/ds > {}/slurm.log 2>&1",
                                      PR_BINARY, long_paths(), dir, dir);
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

}  // namespace slurm_curate_test
}  // namespace pr
