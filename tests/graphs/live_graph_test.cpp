// The live curation graph end to end, with real processes: `primereach live` in one, clients
// (`primereach replay`, the Python example client) in others, over ZeroMQ.
// Live must equal offline: a recording replayed live gives the same events, primes and sequences
// as `primereach curate` on its files; faults (a vanished client, a killed receiver, a client that
// starts first) lose nothing that was complete.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <iostream>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

#include "nodes/io/npy.hpp"
#include "util/sanitizer.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr {
namespace live_graph_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

/// A primereach process in the background (exec'd through sh, so its pid is primereach's).
struct Process {
  pid_t pid = -1;
  struct rusage usage {};
  int status = -1;

  Process(const std::string& args, const std::string& log, const std::string& program = PR_BINARY) {
    const std::string cmd = "exec " + program + " " + args + " >" + log + " 2>&1";
    pid = ::fork();
    if (pid == 0) {
      ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
  }
  ~Process() {
    if (pid > 0 && status < 0) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, nullptr, 0);
    }
  }
  /// The exit code, or -1 if it did not end within timeout_s (then it is killed).
  int wait(double timeout_s) {
    const auto t0 = std::chrono::steady_clock::now();
    for (;;) {
      int st = 0;
      pid_t r = ::wait4(pid, &st, WNOHANG, &usage);
      if (r == pid) {
        status = st;
        return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
      }
      if (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > timeout_s) {
        ::kill(pid, SIGKILL);
        ::wait4(pid, &st, 0, &usage);
        status = st;
        return -1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
  void signal(int sig) const { ::kill(pid, sig); }
  long peak_rss_kb() const { return usage.ru_maxrss; }
};

std::string endpoint(const std::string& name) {
  return fmt::format("ipc:///tmp/pr-live-graph-{}-{}", ::getpid(), name);
}

std::vector<json> read_jsonl(const std::string& path) {
  std::vector<json> out;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line))
    if (!line.empty()) out.push_back(json::parse(line));
  return out;
}

/// What live must reproduce: per stream, events (key, action, t_e) and primes/discards with t_p.
std::multiset<std::string> decisions(const std::vector<json>& items) {
  std::multiset<std::string> out;
  for (const auto& j : items) {
    std::string s = fmt::format("{} {} {} {} {}", j["type"].get<std::string>(), j["stream"].get<std::string>(),
                                j["key"].get<std::string>(), j["action"].get<std::string>(),
                                j["t_event_ns"].get<std::int64_t>());
    if (j.contains("t_prime_ns")) s += fmt::format(" t_p={}", j["t_prime_ns"].get<std::int64_t>());
    if (j.contains("reason")) s += " " + j["reason"].get<std::string>();
    if (j["type"] == "sequence") s += " " + j["id"].get<std::string>() + fmt::format(" n={}", j["n_frames"].get<int>());
    out.insert(s);
  }
  return out;
}

json index_of(const std::string& dir) {
  std::ifstream in(dir + "/index.json");
  EXPECT_TRUE(in.good()) << dir;
  return json::parse(in);
}

/// Sequences by id, with the fields live and offline may differ in removed (README, "Live").
std::map<std::string, json> sequences_of(const std::string& dir) {
  json index = index_of(dir);
  std::map<std::string, json> out;
  for (const auto& s : index["sequences"]) out[s["id"].get<std::string>()] = s;
  return out;
}

/// Numbers equal within tol (live poses pass through 4×4 matrices: rounding at 1e-15).
void expect_close(const json& a, const json& b, const std::string& where, double tol = 1e-9) {
  if (a.is_number() && b.is_number()) {
    EXPECT_NEAR(a.get<double>(), b.get<double>(), tol * std::max(1.0, std::abs(a.get<double>()))) << where;
  } else if (a.is_object() && b.is_object()) {
    EXPECT_EQ(a.size(), b.size()) << where;
    for (auto it = a.begin(); it != a.end(); ++it) {
      if (!b.contains(it.key())) {
        ADD_FAILURE() << where << "." << it.key() << " missing";
        continue;
      }
      expect_close(it.value(), b[it.key()], where + "." + it.key(), tol);
    }
  } else if (a.is_array() && b.is_array()) {
    ASSERT_EQ(a.size(), b.size()) << where;
    for (std::size_t i = 0; i < a.size(); ++i) expect_close(a[i], b[i], fmt::format("{}[{}]", where, i), tol);
  } else {
    EXPECT_EQ(a, b) << where;
  }
}

void expect_same_sequences(const std::string& offline, const std::string& live) {
  auto off = sequences_of(offline), on = sequences_of(live);
  ASSERT_EQ(off.size(), on.size());
  for (const auto& [id, s] : off) {
    ASSERT_TRUE(on.count(id)) << id;
    expect_close(s, on[id], id);
    for (const char* kind : {"features", "joints", "conditions"}) {
      auto a = read_npy(offline + "/" + s[kind].get<std::string>());
      auto b = read_npy(live + "/" + on[id][kind].get<std::string>());
      ASSERT_EQ(a.shape, b.shape) << id << " " << kind;
      for (std::size_t i = 0; i < a.data.size(); ++i) ASSERT_NEAR(a.data[i], b.data[i], 1e-4) << id << " " << kind;
    }
  }
}

/// Offline: the same nodes on the files, the results through the same publisher node.
void curate_offline(const std::vector<std::string>& recs, const std::string& out, const std::string& jsonl) {
  std::string paths;
  for (const auto& r : recs) paths += (paths.empty() ? "" : ",") + r;
  const std::string line = fmt::format(
      "adt_reader path={} ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter ! feature_encoder ! "
      "live_publisher jsonl={} ! dataset_writer out={}",
      paths, jsonl, out);
  ASSERT_EQ(test::run_binary("run \"" + line + "\"", out + ".log"), 0);
}

struct LiveRun {
  std::string dir, ep, out, jsonl;
  explicit LiveRun(const std::string& name) : dir(test::temp_dir("live-" + name)), ep(endpoint(name)) {
    out = dir + "/live";
    jsonl = dir + "/live.jsonl";
  }
  std::string receiver_args(int stop_after, double idle_s = 3) const {
    return fmt::format("live --listen {} --out {} --events-jsonl {} --stop-after {} --idle-s {} --progress-s 1", ep,
                       out, jsonl, stop_after, idle_s);
  }
};

std::string join(const std::vector<std::string>& v, const char* sep = " ") {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : sep) + x;
  return s;
}

void live_equals_offline(const std::string& name, const std::vector<std::string>& recs, double speed) {
  LiveRun run(name);
  curate_offline(recs, run.dir + "/offline", run.dir + "/offline.jsonl");
  Process receiver(run.receiver_args(static_cast<int>(recs.size())), run.dir + "/live.log");
  Process client(fmt::format("replay --format adt {} --to {} --speed {}", join(recs), run.ep, speed),
                 run.dir + "/replay.log");
  ASSERT_EQ(client.wait(300), 0) << test::read_text(run.dir + "/replay.log");
  ASSERT_EQ(receiver.wait(60), 0) << test::read_text(run.dir + "/live.log");
  auto offline = read_jsonl(run.dir + "/offline.jsonl");
  auto live = read_jsonl(run.jsonl);
  ASSERT_FALSE(offline.empty());
  EXPECT_EQ(decisions(offline), decisions(live));
  expect_same_sequences(run.dir + "/offline", run.out);
  // Each item says when its decisive input arrived and when it left.
  for (const auto& j : live) {
    EXPECT_GT(j["wall_in_ns"].get<std::int64_t>(), 0);
    EXPECT_GE(j["wall_out_ns"].get<std::int64_t>(), j["wall_in_ns"].get<std::int64_t>());
  }
}

std::vector<std::string> recordings(const std::string& prefix, int n, double seconds) {
  std::vector<std::string> out;
  for (int i = 0; i < n; ++i) out.push_back(test::scenario(fmt::format("{}{}", prefix, i), seconds, 4, 21 + i));
  return out;
}

TEST(LiveGraph, ARecordingReplayedAt20xEqualsOffline) {
  live_equals_offline("x20", recordings("live-a", 1, 40), 20);
}

TEST(LiveGraph, ARecordingReplayedAt1xEqualsOffline) {
  live_equals_offline("x1", recordings("live-a", 1, 40), 1);
}

TEST(LiveGraph, EightConcurrentStreamsEachGetTheirOfflineResult) {
  // Under a sanitizer the receiver is several times slower: a pace it can keep up with.
  live_equals_offline("eight", recordings("live-b", 8, 40), test::under_sanitizer() ? 4 : 20);
}

TEST(LiveGraph, AClientKilledMidStreamIsEndedByTheIdleTimeoutAndItsResultsKept) {
  LiveRun run("vanish");
  auto recs = recordings("live-a", 1, 40);
  Process receiver(run.receiver_args(1, 1.0), run.dir + "/live.log");
  Process client(fmt::format("replay --format adt {} --to {} --speed 4", recs[0], run.ep), run.dir + "/replay.log");
  std::this_thread::sleep_for(std::chrono::seconds(6));  // about 24 s of the recording
  client.signal(SIGKILL);
  client.wait(10);
  ASSERT_EQ(receiver.wait(30), 0) << test::read_text(run.dir + "/live.log");
  json counters = json::parse(test::read_text(run.out + "/live_counters.json"));
  const auto& c = counters["streams"].begin().value();
  EXPECT_EQ(c["ended_by_idle"], 1);
  EXPECT_GT(c["messages"].get<int>(), 10);
  // What was decided before the kill is in the dataset, and nothing else.
  auto live = read_jsonl(run.jsonl);
  std::set<std::string> published;
  for (const auto& j : live)
    if (j["type"] == "sequence") published.insert(j["id"].get<std::string>());
  auto seqs = sequences_of(run.out);
  EXPECT_EQ(seqs.size(), published.size());
  for (const auto& id : published) EXPECT_TRUE(seqs.count(id)) << id;
}

TEST(LiveGraph, AReceiverKilledMidSessionKeepsItsSequencesAndARestartAddsNoDuplicates) {
  LiveRun run("sigkill");
  auto recs = recordings("live-c", 1, 120);
  curate_offline(recs, run.dir + "/offline", run.dir + "/offline.jsonl");
  const std::size_t expected = sequences_of(run.dir + "/offline").size();
  ASSERT_GE(expected, 4u);
  {
    Process receiver(run.receiver_args(1), run.dir + "/live1.log");
    Process client(fmt::format("replay --format adt {} --to {} --speed 10", recs[0], run.ep),
                   run.dir + "/replay1.log");
    // Kill the receiver once a few sequences have landed.
    const auto t0 = std::chrono::steady_clock::now();
    for (;;) {
      std::size_t lines = 0;
      std::ifstream j(run.out + "/journal.jsonl");
      std::string l;
      while (std::getline(j, l)) lines += l.find("\"sequence\"") != std::string::npos;
      if (lines >= 2) break;
      ASSERT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 60);
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    receiver.signal(SIGKILL);
    receiver.wait(10);
    client.wait(60);
  }
  // Every sequence the journal holds is complete and readable.
  std::set<std::string> journaled;
  {
    std::ifstream j(run.out + "/journal.jsonl");
    std::string l;
    while (std::getline(j, l)) {
      json e;
      try {
        e = json::parse(l);
      } catch (...) {
        continue;  // a torn last line: the restart drops it
      }
      if (e.value("type", "") != "sequence") continue;
      journaled.insert(e["id"].get<std::string>());
      for (const char* kind : {"features", "joints", "conditions"}) {
        auto a = read_npy(run.out + "/" + e[kind].get<std::string>());
        EXPECT_FALSE(a.data.empty()) << e["id"] << " " << kind;
      }
    }
  }
  EXPECT_GE(journaled.size(), 2u);
  // The restart on the same --out: the client plays the session again from the start.
  Process receiver(run.receiver_args(1), run.dir + "/live2.log");
  Process client(fmt::format("replay --format adt {} --to {} --speed 20", recs[0], run.ep), run.dir + "/replay2.log");
  ASSERT_EQ(client.wait(120), 0);
  ASSERT_EQ(receiver.wait(60), 0) << test::read_text(run.dir + "/live2.log");
  json index = index_of(run.out);
  std::set<std::string> ids;
  for (const auto& s : index["sequences"]) EXPECT_TRUE(ids.insert(s["id"].get<std::string>()).second) << s["id"];
  EXPECT_EQ(ids.size(), expected);
  for (const auto& id : journaled) EXPECT_TRUE(ids.count(id)) << id;
  expect_same_sequences(run.dir + "/offline", run.out);
}

TEST(LiveGraph, AClientThatStartsBeforeTheReceiverWorksOnceItIsUp) {
  LiveRun run("early");
  auto recs = recordings("live-a", 1, 40);
  curate_offline(recs, run.dir + "/offline", run.dir + "/offline.jsonl");
  Process client(fmt::format("replay --format adt {} --to {} --speed 10", recs[0], run.ep), run.dir + "/replay.log");
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  Process receiver(run.receiver_args(1), run.dir + "/live.log");
  ASSERT_EQ(client.wait(120), 0) << test::read_text(run.dir + "/replay.log");
  ASSERT_EQ(receiver.wait(60), 0) << test::read_text(run.dir + "/live.log");
  EXPECT_EQ(decisions(read_jsonl(run.dir + "/offline.jsonl")), decisions(read_jsonl(run.jsonl)));
}

TEST(LiveGraph, LiveSourceWorksInAGraphLine) {
  // A user's own live graph: Gen 2-like streams (no objects) through the reach detector.
  LiveRun run("line");
  auto recs = recordings("live-a", 1, 40);
  const std::string log = run.dir + "/events.jsonl";
  Process receiver(fmt::format("run \"live_source listen={} stop_after=1 ! gaze_projector ! reach_detector ! "
                               "prime_detector ! event_log file={} kinds=event,prime,discard\"",
                               run.ep, log),
                   run.dir + "/live.log");
  Process client(fmt::format("replay --format adt {} --to {} --speed 20 --profile gen2", recs[0], run.ep),
                 run.dir + "/replay.log");
  ASSERT_EQ(client.wait(120), 0) << test::read_text(run.dir + "/replay.log");
  ASSERT_EQ(receiver.wait(60), 0) << test::read_text(run.dir + "/live.log");
  auto lines = read_jsonl(log);
  std::size_t events = 0, answers = 0;
  for (const auto& j : lines) {
    if (j["kind"] == "event") {
      ++events;
      EXPECT_EQ(j["source"], "reach");
    } else {
      ++answers;
    }
  }
  EXPECT_GT(events, 0u);
  EXPECT_EQ(answers, events);  // every event answered: a prime or a discard
}

TEST(LiveGraph, SigtermEndsTheSessionCleanly) {
  LiveRun run("sigterm");
  auto recs = recordings("live-a", 1, 40);
  Process receiver(fmt::format("live --listen {} --out {} --events-jsonl {}", run.ep, run.out, run.jsonl),
                   run.dir + "/live.log");
  Process client(fmt::format("replay --format adt {} --to {} --speed 20", recs[0], run.ep), run.dir + "/replay.log");
  ASSERT_EQ(client.wait(120), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  receiver.signal(SIGTERM);
  ASSERT_EQ(receiver.wait(30), 0) << test::read_text(run.dir + "/live.log");
  EXPECT_FALSE(sequences_of(run.out).empty());
  EXPECT_TRUE(fs::exists(run.out + "/live_counters.json"));
}

/// Waits until `path` holds `what` (true) or timeout_s pass (false).
bool log_holds(const std::string& path, const std::string& what, double timeout_s) {
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < timeout_s) {
    if (test::read_text(path).find(what) != std::string::npos) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

// replay and live take SIGINT/SIGTERM the same way (app/stop_signals.hpp): the first stops cleanly.
TEST(LiveGraph, SigintStopsAReplayWithByeAndTheReceiverEndsTheStream) {
  LiveRun run("replay-sigint");
  auto recs = recordings("live-a", 1, 40);
  Process receiver(fmt::format("live --listen {} --out {} --events-jsonl {}", run.ep, run.out, run.jsonl),
                   run.dir + "/live.log");
  const std::string report = run.dir + "/replay.json", log = run.dir + "/replay.log";
  Process client(fmt::format("replay --format adt {} --to {} --speed 1 --report {}", recs[0], run.ep, report), log);
  ASSERT_TRUE(log_holds(run.dir + "/live.log", "joined", 30)) << test::read_text(run.dir + "/live.log");
  client.signal(SIGINT);
  ASSERT_EQ(client.wait(30), 0) << test::read_text(log);
  EXPECT_TRUE(test::contains(test::read_text(log), "replay: Interrupt: stopping")) << test::read_text(log);
  const json r = json::parse(test::read_text(report));
  ASSERT_EQ(r["streams"].size(), 1u);
  EXPECT_TRUE(r["streams"][0]["stopped"].get<bool>());
  EXPECT_FALSE(r["streams"][0].contains("error")) << r.dump();
  // The receiver saw the stream end (bye) and still runs; SIGTERM ends it cleanly.
  EXPECT_TRUE(log_holds(run.dir + "/live.log", "left", 10)) << test::read_text(run.dir + "/live.log");
  receiver.signal(SIGTERM);
  ASSERT_EQ(receiver.wait(30), 0) << test::read_text(run.dir + "/live.log");
  EXPECT_TRUE(test::contains(test::read_text(run.dir + "/live.log"), "live: Terminated: stopping"));
  EXPECT_TRUE(fs::exists(run.out + "/live_counters.json"));
}

// A second signal does not wait: here the first one's bye cannot be delivered (nobody listens),
// so the replay would linger 5 s; SIGTERM after SIGINT exits at once with 128 + 15.
TEST(LiveGraph, ASecondSignalEndsAReplayAtOnce) {
  LiveRun run("replay-second-signal");
  auto recs = recordings("live-a", 1, 40);
  const std::string log = run.dir + "/replay.log";
  Process client(fmt::format("replay --format adt {} --to {} --speed 1", recs[0], run.ep), log);
  ASSERT_TRUE(log_holds(log, "stream", 30)) << test::read_text(log);
  client.signal(SIGINT);
  ASSERT_TRUE(log_holds(log, "replay: Interrupt: stopping", 10)) << test::read_text(log);
  client.signal(SIGTERM);
  EXPECT_EQ(client.wait(3), 128 + SIGTERM) << test::read_text(log);
  EXPECT_TRUE(test::contains(test::read_text(log), "replay: a second Terminated: exiting now")) << test::read_text(log);
}

/// A python3 with pyzmq and msgpack (Debian's python3-zmq, python3-msgpack), or "".
std::string python_with_zmq() {
  for (const char* py : {"/usr/bin/python3", "python3"})
    if (std::system(fmt::format("{} -c 'import zmq, msgpack' >/dev/null 2>&1", py).c_str()) == 0) return py;
  return "";
}

/// The per-stream curation counters of a live dataset (what each node counted), without the
/// receiver's own message bookkeeping.
std::map<std::string, json> curation_counters(const std::string& out) {
  std::map<std::string, json> by_recording;
  json index = index_of(out);
  for (const auto& r : index["recordings"]) {
    json c = r["counters"];
    c.erase("live_source.messages");  // the two clients batch alike, but count their own way
    by_recording[r["recording"].get<std::string>()] = c;
  }
  return by_recording;
}

TEST(LiveGraph, ThePythonClientIsCuratedLikeReplay) {
  const std::string py = python_with_zmq();
  if (py.empty()) GTEST_SKIP() << "no python3 with zmq and msgpack (python3-zmq, python3-msgpack)";
  if (!test::has_data()) GTEST_SKIP() << "no bundled data";
  const std::string mps = test::data_dir() + "/aria/mps_sample";
  const std::string client = std::string(PR_TESTDATA_DIR) + "/../../examples/live_client_mps.py";
  std::map<std::string, std::multiset<std::string>> results;
  std::map<std::string, std::map<std::string, json>> counters;
  for (const std::string who : {"python", "replay"}) {
    LiveRun run("mps-" + who);
    Process receiver(run.receiver_args(1), run.dir + "/live.log");
    const std::string args = fmt::format("{} --to {} --speed 10 --stream mps_sample", mps, run.ep);
    Process sender(who == "python" ? client + " " + args : "replay --format mps " + args, run.dir + "/client.log",
                   who == "python" ? py : PR_BINARY);
    ASSERT_EQ(sender.wait(120), 0) << who << ": " << test::read_text(run.dir + "/client.log");
    ASSERT_EQ(receiver.wait(60), 0) << test::read_text(run.dir + "/live.log");
    results[who] = decisions(read_jsonl(run.jsonl));
    counters[who] = curation_counters(run.out);
    json live_counters = json::parse(test::read_text(run.out + "/live_counters.json"));
    const auto& c = live_counters["streams"]["mps_sample"];
    EXPECT_GT(c["samples"]["gaze"].get<int>(), 100) << who;
    EXPECT_GT(c["samples"]["hands"].get<int>(), 10) << who;
    EXPECT_EQ(c["seq_gaps"], 0) << who;
  }
  EXPECT_EQ(results["python"], results["replay"]);
  EXPECT_EQ(counters["python"], counters["replay"]);
  ASSERT_TRUE(counters["python"].count("mps_sample"));
  EXPECT_GT(counters["python"]["mps_sample"]["gaze_projector.rays"].get<int>(), 100);
}

// The same Python client with CURVE keys (README "Security between machines"): the receiver lets
// in the client whose NAME.pub it lists; the client without keys is refused, logged, and its
// session never reaches the graph (no stream, nothing curated).
TEST(LiveGraph, ThePythonClientConnectsWithCurveKeysAndWithoutThemIsRefused) {
  const std::string py = python_with_zmq();
  if (py.empty()) GTEST_SKIP() << "no python3 with zmq and msgpack (python3-zmq, python3-msgpack)";
  if (!test::has_data()) GTEST_SKIP() << "no bundled data";
  const std::string mps = test::data_dir() + "/aria/mps_sample";
  const std::string client = std::string(PR_TESTDATA_DIR) + "/../../examples/live_client_mps.py";
  const std::string keys = test::temp_dir("live-curve-keys");
  std::filesystem::remove_all(keys);
  for (const char* name : {"receiver", "headset"})
    ASSERT_EQ(test::run_binary(fmt::format("keys generate {} --name {}", keys, name), keys + "-" + name + ".log"), 0);
  const std::string curve = fmt::format(" --curve-key {0}/receiver.key --curve-allow {0}/headset.pub", keys);
  {
    LiveRun run("curve-allowed");
    Process receiver(run.receiver_args(1) + curve, run.dir + "/live.log");
    Process sender(fmt::format("{0} {1} --to {2} --speed 10 --stream mps_sample --curve-key {3}/headset.key "
                               "--curve-server {3}/receiver.pub",
                               client, mps, run.ep, keys),
                   run.dir + "/client.log", py);
    ASSERT_EQ(sender.wait(120), 0) << test::read_text(run.dir + "/client.log");
    ASSERT_EQ(receiver.wait(60), 0) << test::read_text(run.dir + "/live.log");
    const json c = json::parse(test::read_text(run.out + "/live_counters.json"))["streams"]["mps_sample"];
    EXPECT_GT(c["samples"]["gaze"].get<int>(), 100);
    EXPECT_NE(test::read_text(run.dir + "/live.log").find("CURVE: 1 handshake(s) allowed, 0 refused"), std::string::npos)
        << test::read_text(run.dir + "/live.log");
  }
  {
    LiveRun run("curve-refused");
    Process receiver(fmt::format("live --listen {} --out {} --duration-s 4 --progress-s 1", run.ep, run.out) + curve,
                     run.dir + "/live.log");
    Process sender(fmt::format("{} {} --to {} --speed 10 --stream mps_sample --linger-ms 0", client, mps, run.ep),
                   run.dir + "/client.log", py);
    EXPECT_EQ(sender.wait(120), 0) << test::read_text(run.dir + "/client.log");
    ASSERT_EQ(receiver.wait(60), 0) << test::read_text(run.dir + "/live.log");
    const std::string log = test::read_text(run.dir + "/live.log");
    // "it speaks no CURVE", or a broken pipe when the client left before the handshake could fail.
    EXPECT_NE(log.find("refused a peer"), std::string::npos) << log;
    const json counters = json::parse(test::read_text(run.out + "/live_counters.json"));
    EXPECT_TRUE(counters["streams"].empty()) << counters.dump();  // not one message got in
  }
}

TEST(LiveGraph, ATwoHourSessionNeedsNoMoreMemoryThanATenMinuteOne) {
  if (test::under_sanitizer()) GTEST_SKIP() << "resident memory under a sanitizer is not the program's own";
  // Gen 2 rates (gaze 30 Hz, pose and hands 10 Hz, 100-ms batches) from a 5-minute recording
  // looped, at 240x: 10 minutes of session (2 loops) against 2 hours (24 loops, 30 s).
  auto rec = test::scenario("live-soak", 300, 6, 9);
  std::map<int, long> peak_kb;
  for (int loops : {2, 24}) {
    LiveRun run(fmt::format("soak{}", loops));
    Process receiver(run.receiver_args(1, 5), run.dir + "/live.log");
    Process client(fmt::format("replay --format adt {} --to {} --profile gen2 --loop {} --speed 240", rec, run.ep,
                               loops),
                   run.dir + "/replay.log");
    ASSERT_EQ(client.wait(300), 0) << test::read_text(run.dir + "/replay.log");
    ASSERT_EQ(receiver.wait(60), 0) << test::read_text(run.dir + "/live.log");
    peak_kb[loops] = receiver.peak_rss_kb();
    json c = json::parse(test::read_text(run.out + "/live_counters.json"))["streams"].begin().value();
    EXPECT_EQ(c["overflows"], 0) << test::read_text(run.dir + "/live.log");
    EXPECT_GT(c["samples"]["gaze"].get<double>(), loops * 300 * 30 * 0.95);  // the whole session arrived
  }
  std::cerr << fmt::format("peak RSS of the receiver: 10-minute session {} kB, 2-hour session {} kB\n", peak_kb[2],
                           peak_kb[24]);
  EXPECT_LE(peak_kb[24], peak_kb[2] * 1.10);
}

}  // namespace live_graph_test
}  // namespace pr
