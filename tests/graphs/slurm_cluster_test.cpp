// The real single-node Slurm cluster of scripts/slurm-cluster.sh (issue 13 runs curation shards as
// a Slurm job array on it): an array job whose tasks write files, an afterok job that runs only
// after every task succeeded, and a running task killed with scancel --signal=KILL, then requeued
// (the facts the Slurm wrapper relies on; the script's header lists them).
// The test starts the cluster when it is not up (idempotent, serialised by the script's lock) and
// leaves it running for other tests; scripts/test.sh stops it. Skips when slurm-wlm is missing.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fmt/format.h>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include "util/test_util.hpp"

namespace fs = std::filesystem;

namespace pr {
namespace slurm_cluster_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

const std::string kScript = std::string(PR_TESTDATA_DIR) + "/../../scripts/slurm-cluster.sh";

/// Runs a shell command; returns its exit status and, in out, what it printed on stdout.
int sh(const std::string& cmd, std::string* out = nullptr) {
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return -1;
  std::string text;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) text.append(buf, n);
  const int st = ::pclose(p);
  if (out) *out = text;
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

std::string trim(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s;
}

bool slurm_installed() {
  // The daemons are in /usr/sbin, which a CI PATH may lack (the script adds it too).
  return sh("{ PATH=$PATH:/usr/sbin:/sbin; command -v munged && command -v slurmctld && command -v slurmd && "
            "command -v sbatch; } >/dev/null 2>&1") == 0;
}

/// sbatch --parsable ARGS; returns the job id (fails the test and returns "" if sbatch failed).
std::string sbatch(const std::string& args) {
  std::string out;
  const int rc = sh("sbatch --parsable " + args + " 2>&1", &out);
  out = trim(out);
  EXPECT_EQ(rc, 0) << "sbatch " << args << ": " << out;
  return rc == 0 ? out : "";
}

/// State of each job / array task of the given ids ("7_1" -> "COMPLETED"), finished ones too.
std::map<std::string, std::string> states(const std::string& ids) {
  std::string out;
  sh(fmt::format("squeue -h -r -t all -j {} -o '%i %T' 2>/dev/null", ids), &out);
  std::map<std::string, std::string> m;
  std::istringstream in(out);
  std::string id, st;
  while (in >> id >> st) m[id] = st;
  return m;
}

bool finished(const std::string& st) {
  static const std::set<std::string> done = {"COMPLETED", "FAILED",    "CANCELLED",     "TIMEOUT",  "NODE_FAIL",
                                             "PREEMPTED", "BOOT_FAIL", "OUT_OF_MEMORY", "DEADLINE"};
  return done.count(st) > 0;
}

/// Waits until `want` of the ids' jobs/tasks are known and all finished; returns their states.
std::map<std::string, std::string> wait_finished(const std::string& ids, std::size_t want, double seconds) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  std::map<std::string, std::string> m;
  while (std::chrono::steady_clock::now() < end) {
    m = states(ids);
    bool all = m.size() >= want;
    for (const auto& [id, st] : m) all = all && finished(st);
    if (all) return m;
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  }
  ADD_FAILURE() << "jobs " << ids << " not finished after " << seconds << " s";
  return m;
}

bool wait_state(const std::string& id, const std::string& want, double seconds) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    auto m = states(id);
    if (m.count(id) && m[id] == want) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  return false;
}

/// One field of `scontrol -o show job ID` (e.g. "ExitCode" -> "0:9").
std::string job_field(const std::string& id, const std::string& field) {
  std::string out;
  sh(fmt::format("scontrol -o show job {} 2>/dev/null", id), &out);
  std::istringstream in(out);
  std::string kv;
  while (in >> kv)
    if (kv.rfind(field + "=", 0) == 0) return kv.substr(field.size() + 1);
  return "";
}

class SlurmCluster : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!slurm_installed()) return;
    std::string out;
    // stdout: the `export SLURM_CONF=...` line; stderr (start's progress and errors) to a log.
    const std::string log = test::temp_dir("slurm_start") + "/start.log";
    start_rc_ = sh(fmt::format("bash {} start 2>{}", kScript, log), &out);
    start_log_ = test::read_text(log);
    const std::string key = "export SLURM_CONF=";
    const auto at = out.find(key);
    if (start_rc_ == 0 && at != std::string::npos)
      ::setenv("SLURM_CONF", trim(out.substr(at + key.size())).c_str(), 1);
  }

  void SetUp() override {
    if (!slurm_installed()) GTEST_SKIP() << "slurm-wlm/munge not installed (scripts/install-deps.sh installs them)";
    ASSERT_EQ(start_rc_, 0) << kScript << " start failed:\n" << start_log_;
    ASSERT_NE(std::getenv("SLURM_CONF"), nullptr) << "start printed no SLURM_CONF:\n" << start_log_;
  }

  void TearDown() override {
    if (!jobs_.empty()) sh("scancel " + jobs_ + " 2>/dev/null");
  }

  std::string submit(const std::string& args) {
    std::string id = sbatch(args);
    jobs_ += " " + id;
    return id;
  }

  static inline int start_rc_ = -1;
  static inline std::string start_log_;
  std::string jobs_;
};

TEST_F(SlurmCluster, ArrayTasksWriteFilesAndAfterokJobRunsAfterAll) {
  const std::string dir = test::temp_dir("slurm_array");
  // Each task writes its index; the dependent job counts the task files it sees.
  const std::string a = submit(fmt::format(
      "--array=0-3 --requeue -J pr-array -o {0}/slurm_%a.out "
      "--wrap 'sleep 0.5; echo $SLURM_ARRAY_TASK_ID > {0}/task_$SLURM_ARRAY_TASK_ID'",
      dir));
  ASSERT_FALSE(a.empty());
  const std::string d = submit(fmt::format(
      "--dependency=afterok:{1} --kill-on-invalid-dep=yes -J pr-after -o {0}/after.out "
      "--wrap 'ls {0} | grep -c ^task_ > {0}/after'",
      dir, a));
  ASSERT_FALSE(d.empty());

  const auto st = wait_finished(a + "," + d, 5, 45);
  for (int i = 0; i < 4; ++i) {
    const std::string task = fmt::format("{}_{}", a, i);
    EXPECT_EQ(st.count(task) ? st.at(task) : "", "COMPLETED") << task;
    const std::string f = fmt::format("{}/task_{}", dir, i);
    ASSERT_TRUE(fs::exists(f)) << f;
    EXPECT_EQ(trim(test::read_text(f)), std::to_string(i));
  }
  EXPECT_EQ(st.count(d) ? st.at(d) : "", "COMPLETED");
  ASSERT_TRUE(fs::exists(dir + "/after")) << "afterok job did not run";
  EXPECT_EQ(trim(test::read_text(dir + "/after")), "4") << "afterok job ran before all tasks had written";
}

TEST_F(SlurmCluster, KilledTaskIsCancelledFailsAfterokAndRequeueRunsItAgain) {
  const std::string dir = test::temp_dir("slurm_kill");
  // Task 1 hangs on its first run; on a rerun (SLURM_RESTART_COUNT=1) it succeeds.
  const std::string a = submit(fmt::format(
      "--array=0-1 --requeue -J pr-kill -o {0}/slurm_%a.out "
      "--wrap 'echo run >> {0}/runs_$SLURM_ARRAY_TASK_ID; "
      "[ $SLURM_ARRAY_TASK_ID = 1 ] && [ ${{SLURM_RESTART_COUNT:-0}} = 0 ] && sleep 120; true'",
      dir));
  ASSERT_FALSE(a.empty());
  const std::string d = submit(fmt::format(
      "--dependency=afterok:{1} --kill-on-invalid-dep=yes -J pr-after -o /dev/null --wrap 'touch {0}/after'", dir, a));
  ASSERT_FALSE(d.empty());

  const std::string t1 = a + "_1";
  ASSERT_TRUE(wait_state(t1, "RUNNING", 30)) << t1 << " never ran";
  // RUNNING comes before the script starts: kill it only once it has written its line.
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (!fs::exists(dir + "/runs_1") && std::chrono::steady_clock::now() < end)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  ASSERT_TRUE(fs::exists(dir + "/runs_1")) << t1 << " RUNNING but its script did not start";
  ASSERT_EQ(sh("scancel --signal=KILL " + t1), 0);
  ASSERT_TRUE(wait_state(t1, "CANCELLED", 20)) << t1 << " not CANCELLED: " << states(t1)[t1];
  EXPECT_EQ(job_field(t1, "JobState"), "CANCELLED");
  // The dependent job can never run now; --kill-on-invalid-dep cancels it.
  EXPECT_TRUE(wait_state(d, "CANCELLED", 20)) << "afterok job: " << states(d)[d];
  EXPECT_FALSE(fs::exists(dir + "/after"));
  EXPECT_EQ(states(a + "_0")[a + "_0"], "COMPLETED");

  // Requeue the killed task: it runs again (after AuthInfo cred_expire=20 s) and completes.
  ASSERT_EQ(sh("scontrol requeue " + t1), 0);
  ASSERT_TRUE(wait_state(t1, "COMPLETED", 45)) << t1 << " after requeue: " << states(t1)[t1];
  EXPECT_EQ(job_field(t1, "Restarts"), "1");
  EXPECT_EQ(test::read_text(dir + "/runs_1"), "run\nrun\n");

  // afterok:ARRAYID stays failed for good once a task failed; a dependency on each task works.
  const std::string d2 = submit(fmt::format(
      "--dependency=afterok:{1}_0:{1}_1 --kill-on-invalid-dep=yes -J pr-after -o /dev/null --wrap 'touch {0}/after2'",
      dir, a));
  ASSERT_FALSE(d2.empty());
  EXPECT_TRUE(wait_state(d2, "COMPLETED", 30)) << "per-task afterok job: " << states(d2)[d2];
  EXPECT_TRUE(fs::exists(dir + "/after2"));
}

}  // namespace slurm_cluster_test
}  // namespace pr
