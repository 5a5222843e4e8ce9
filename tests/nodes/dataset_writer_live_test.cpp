// dataset_writer live=true: per-sequence files and journal lines, periodic index, restart, SIGKILL.
#include "nodes/dataset_writer.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

#include "nodes/io/npy.hpp"
#include "util/sanitizer.hpp"
#include "util/test_util.hpp"

namespace fs = std::filesystem;

namespace pr {
namespace dataset_writer_live_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

struct Null : Emitter {
  void emit(Envelope) override {}
};

// A canonical sequence with features, conditions and (for even k) gaze; frames == 0: no motion.
Sequence seq(const std::string& rec, int k, int frames) {
  Sequence s;
  s.dataset = "d";
  s.recording = rec;
  s.event.t_event = (10 + k) * 1'000'000'000LL;
  s.event.key = std::to_string(k);
  s.event.object = "mug";
  s.event.target = Target::box(Vec3(0, 0, 0), Vec3(0.1, 0.1, 0.1));
  s.id = "d_" + rec + "_" + std::to_string(k) + "_pick";
  s.t_prime = s.event.t_event - 3'000'000'000LL + k * 1'000'000LL;
  s.prime_kind = "hit";
  s.first_frame = 100 + k;
  s.prime_frame = 40;
  s.n_frames = frames;
  s.text = "The person moves across and picks an object.";
  if (frames == 0) return s;
  for (int f = 0; f < frames + 2; ++f) {
    BodyPose p;
    for (int j = 0; j < kBodyJoints; ++j) p[j] = Vec3(0.01 * f * (1 + k % 3), j * 0.05, 0.001 * k);
    s.joints.push_back(p);
  }
  s.canonical = true;
  s.canonical_transform = {0.1, 0.2, 0.3, 1, 0, 0, 0};
  for (int f = 0; f < frames; ++f)
    for (int d = 0; d < 263; ++d) s.features.push_back(std::sin(0.1 * f + 0.37 * d + k) * (1 + d % 7));
  for (int d = 0; d < 201; ++d) s.conditions.push_back(0.01 * d + k);
  if (k % 2 == 0)
    for (int f = 0; f < frames; ++f) {
      s.gaze.insert(s.gaze.end(), {0.0, 0.0, 1.0});
      if (f == 1) s.gaze[s.gaze.size() - 3] = std::nan("");
    }
  return s;
}

StreamInfo info(const std::string& rec) {
  StreamInfo s;
  s.dataset = "d";
  s.recording = rec;
  s.source = "/data/" + rec;
  return s;
}

Discard discard(int k, const std::string& reason) {
  Discard d;
  d.event.t_event = (20 + k) * 1'000'000'000LL + 123;
  d.event.key = "k" + std::to_string(k);
  d.event.action = k % 2 ? Action::kPut : Action::kPick;
  if (k % 3 == 0) d.event.window_start = d.event.t_event - 2'000'000'000LL;
  d.stage = "prime_detector";
  d.reason = reason;
  return d;
}

// Three recordings on streams 1..3, interleaved; sequences, no-motion ones, discards, errors, ends.
std::vector<Envelope> scenario(int per_recording = 6) {
  std::vector<Envelope> out;
  for (int r = 1; r <= 3; ++r) out.push_back(test::env(info("r" + std::to_string(r)), r));
  for (int k = 0; k < per_recording; ++k)
    for (int r = 1; r <= 3; ++r) {
      const std::string rec = "r" + std::to_string(r);
      out.push_back(test::env(seq(rec, k, k == 2 ? 0 : 20 + 3 * k + r), r));
      if (k % 2 == r % 2) out.push_back(test::env(discard(10 * r + k, k % 4 ? "not primed" : "gap, \"too\" long"), r));
      if (k == 3) out.push_back(test::env(ErrorReport{"reader", rec + ".csv:" + std::to_string(k), "bad row", false}, r));
    }
  for (int r = 1; r <= 3; ++r)
    out.push_back(test::env(EndOfStream{"r" + std::to_string(r), false, {{"x.count", r}, {"y", 7}}}, r));
  return out;
}

Params live_params(const std::string& out, int index_every = 20, double interval_s = 0) {
  Params p;
  p.set("out", out);
  p.set("live", "true");
  p.set("index_every", std::to_string(index_every));
  p.set("index_interval_s", std::to_string(interval_s));
  p.set("print", "false");
  return p;
}

Params offline_params(const std::string& out) {
  Params p;
  p.set("out", out);
  p.set("print", "false");
  return p;
}

void feed(DatasetWriter& w, const std::vector<Envelope>& in) {
  Null null;
  for (const auto& e : in) w.process(e, null);
}

void run_writer(const std::vector<Envelope>& in, const Params& p) {
  DatasetWriter w(p);
  feed(w, in);
  Null null;
  w.finish(null);
}

nlohmann::json load_json(const std::string& path) { return nlohmann::json::parse(test::read_text(path)); }

std::vector<nlohmann::json> journal(const std::string& out) {
  std::vector<nlohmann::json> lines;
  std::ifstream in(out + "/journal.jsonl");
  std::string line;
  while (std::getline(in, line))
    if (!in.eof()) lines.push_back(nlohmann::json::parse(line));
  return lines;
}

std::vector<std::string> index_ids(const std::string& out) {
  std::vector<std::string> ids;
  const auto index = load_json(out + "/index.json");
  for (const auto& s : index["sequences"]) ids.push_back(s["id"]);
  return ids;
}

// Every file a journaled sequence names loads with the shape its line says.
void expect_readable(const std::string& out, const nlohmann::json& s) {
  const std::size_t n = s["n_frames"].get<std::size_t>();
  if (s.contains("joints")) {
    EXPECT_EQ(read_npy(out + "/" + s["joints"].get<std::string>()).shape, (std::vector<std::size_t>{n, 22, 3}));
  }
  if (s.contains("context")) {
    EXPECT_EQ(read_npy(out + "/" + s["context"].get<std::string>()).shape, (std::vector<std::size_t>{2, 22, 3}));
  }
  if (s.contains("gaze")) {
    EXPECT_EQ(read_npy(out + "/" + s["gaze"].get<std::string>()).shape, (std::vector<std::size_t>{n, 3}));
  }
  if (s.contains("features")) {
    EXPECT_EQ(read_npy(out + "/" + s["features"].get<std::string>()).shape, (std::vector<std::size_t>{n, 263}));
  }
  if (s.contains("conditions")) {
    EXPECT_EQ(read_npy(out + "/" + s["conditions"].get<std::string>()).shape, (std::vector<std::size_t>{201}));
  }
}

bool has_temp_files(const std::string& out) {
  for (const auto& e : fs::recursive_directory_iterator(out))
    if (e.path().filename().string().find(".tmp-") != std::string::npos) return true;
  return false;
}

// The dataset files both modes write (journal.jsonl is live's own).
void expect_same_files(const std::string& a, const std::string& b, bool exact_mean_std = true) {
  std::set<std::string> fa, fb;
  for (const auto& e : fs::recursive_directory_iterator(a))
    if (e.is_regular_file()) fa.insert(fs::relative(e.path(), a).string());
  for (const auto& e : fs::recursive_directory_iterator(b))
    if (e.is_regular_file() && e.path().filename() != "journal.jsonl") fb.insert(fs::relative(e.path(), b).string());
  EXPECT_EQ(fa, fb);
  for (const auto& f : fa) {
    if (!exact_mean_std && (f == "Mean.npy" || f == "Std.npy")) {
      const auto x = read_npy(a + "/" + f), y = read_npy(b + "/" + f);
      ASSERT_EQ(x.shape, y.shape);
      for (std::size_t i = 0; i < x.data.size(); ++i) EXPECT_NEAR(x.data[i], y.data[i], 1e-5 * (1 + std::abs(x.data[i]))) << f << i;
      continue;
    }
    EXPECT_EQ(test::read_text(a + "/" + f), test::read_text(b + "/" + f)) << f;
  }
}

TEST(DatasetWriterLive, EachSequenceLandsAsItArrives) {
  const std::string out = test::temp_dir("live_each") + "/ds";
  DatasetWriter w(live_params(out, 4));
  Null null;
  int sequences = 0;
  for (const auto& e : scenario()) {
    w.process(e, null);
    const auto* s = e.get<Sequence>();
    if (!s) continue;
    ++sequences;
    // Complete now: its journal line is the last one, and its files load.
    const auto lines = journal(out);
    ASSERT_FALSE(lines.empty());
    EXPECT_EQ(lines.back()["type"], "sequence");
    EXPECT_EQ(lines.back()["id"], s->id);
    expect_readable(out, lines.back());
    EXPECT_EQ(fs::exists(out + "/joints/" + s->id + ".npy"), s->n_frames > 0);
    // index.json every 4 sequences (index_interval_s = 0: no time trigger).
    if (sequences < 4) {
      EXPECT_FALSE(fs::exists(out + "/index.json"));
    } else {
      EXPECT_EQ(index_ids(out).size(), static_cast<std::size_t>(sequences / 4 * 4));
    }
  }
  w.finish(null);
  EXPECT_EQ(index_ids(out).size(), static_cast<std::size_t>(sequences));
  EXPECT_EQ(w.live_counters().written, sequences);
  EXPECT_EQ(w.live_counters().rewrites, sequences / 4 + 1);
  EXPECT_FALSE(has_temp_files(out));
}

TEST(DatasetWriterLive, IndexAfterIntervalWhenSomethingChanged) {
  const std::string out = test::temp_dir("live_interval") + "/ds";
  DatasetWriter w(live_params(out, 0, 0.05));
  Null null;
  w.process(test::env(info("r1"), 1), null);
  w.process(test::env(seq("r1", 1, 20), 1), null);
  EXPECT_FALSE(fs::exists(out + "/index.json"));
  std::this_thread::sleep_for(std::chrono::milliseconds(80));
  w.process(test::env(info("r1"), 1), null);  // changes nothing, but the check runs
  ASSERT_TRUE(fs::exists(out + "/index.json"));
  EXPECT_EQ(index_ids(out).size(), 1u);
  EXPECT_EQ(w.live_counters().rewrites, 1);
  std::this_thread::sleep_for(std::chrono::milliseconds(80));
  w.process(test::env(info("r1"), 1), null);  // nothing changed since: no rewrite
  EXPECT_EQ(w.live_counters().rewrites, 1);
}

TEST(DatasetWriterLive, SameFilesAsOffline) {
  const std::string root = test::temp_dir("live_offline");
  const auto in = scenario();
  run_writer(in, offline_params(root + "/off"));
  run_writer(in, live_params(root + "/live", 5));
  expect_same_files(root + "/off", root + "/live");
  EXPECT_GT(load_json(root + "/live/index.json")["sequences"].size(), 10u);
}

TEST(DatasetWriterLive, RestartSkipsWhatIsJournaled) {
  const std::string root = test::temp_dir("live_restart");
  const std::string out = root + "/live";
  auto in = scenario();
  // A fourth recording only the second session sees.
  std::vector<Envelope> more = in;
  more.push_back(test::env(info("r4"), 4));
  for (int k = 0; k < 3; ++k) more.push_back(test::env(seq("r4", k, 25), 4));
  more.push_back(test::env(EndOfStream{"r4", false, {{"x.count", 4}}}, 4));
  {
    DatasetWriter w(live_params(out, 3));
    feed(w, std::vector<Envelope>(in.begin(), in.begin() + static_cast<long>(in.size() / 2)));
  }  // gone without finish, as a killed session
  std::vector<std::string> ids;
  {
    DatasetWriter w(live_params(out, 3));
    feed(w, more);
    Null null;
    w.finish(null);
    EXPECT_GT(w.live_counters().duplicates, 0);
    EXPECT_GT(w.live_counters().written, 0);
    // Each id once, in the journal and the index; the index equals an offline run over everything.
    std::set<std::string> journaled;
    for (const auto& l : journal(out))
      if (l["type"] == "sequence") {
        EXPECT_TRUE(journaled.insert(l["id"]).second) << l["id"];
      }
    ids = index_ids(out);
    EXPECT_EQ(std::set<std::string>(ids.begin(), ids.end()).size(), ids.size());
    EXPECT_EQ(ids.size(), journaled.size());
    run_writer(more, offline_params(root + "/off"));
    expect_same_files(root + "/off", out, /*exact_mean_std=*/false);
  }

  // A third session replaying everything adds nothing to the journal.
  const auto size = fs::file_size(out + "/journal.jsonl");
  DatasetWriter again(live_params(out, 3));
  feed(again, more);
  Null null;
  again.finish(null);
  EXPECT_EQ(fs::file_size(out + "/journal.jsonl"), size);
  EXPECT_EQ(again.live_counters().written, 0);
  EXPECT_EQ(again.live_counters().duplicates, static_cast<std::int64_t>(ids.size()));
  expect_same_files(root + "/off", out, false);
}

TEST(DatasetWriterLive, TruncatedLastLineIsDropped) {
  const std::string root = test::temp_dir("live_truncated");
  const std::string out = root + "/live";
  const auto in = scenario(3);
  {
    DatasetWriter w(live_params(out));
    feed(w, in);
  }
  const auto size = fs::file_size(out + "/journal.jsonl");
  {
    std::ofstream j(out + "/journal.jsonl", std::ios::app | std::ios::binary);
    j << R"({"type":"sequence","id":"d_r9_1_pick","dataset":"d","rec)";
  }
  DatasetWriter w(live_params(out));
  feed(w, in);
  Null null;
  w.finish(null);
  EXPECT_EQ(fs::file_size(out + "/journal.jsonl"), size);  // cut back to the last '\n'
  EXPECT_EQ(w.live_counters().written, 0);
  run_writer(in, offline_params(root + "/off"));
  expect_same_files(root + "/off", out, false);  // no error counted: the cut line never completed
}

TEST(DatasetWriterLive, CorruptMiddleLineIsAnErrorAndSkipped) {
  const std::string out = test::temp_dir("live_corrupt") + "/live";
  const auto in = scenario(3);
  {
    DatasetWriter w(live_params(out));
    feed(w, in);
  }
  // Line 3 (the first sequence of r1) becomes garbage.
  std::vector<std::string> lines;
  {
    std::ifstream j(out + "/journal.jsonl");
    for (std::string l; std::getline(j, l);) lines.push_back(l);
  }
  ASSERT_GT(lines.size(), 5u);
  const std::string lost = nlohmann::json::parse(lines[3])["id"];
  lines[3] = "{\"type\":\"sequence\",\"id\": oops";
  {
    std::ofstream j(out + "/journal.jsonl", std::ios::binary | std::ios::trunc);
    for (const auto& l : lines) j << l << "\n";
  }
  DatasetWriter w(live_params(out));
  Null null;
  w.process(test::env(info("r1"), 1), null);
  w.process(test::env(seq("r1", 50, 20), 1), null);  // the run goes on
  w.finish(null);
  const auto index = load_json(out + "/index.json");
  bool named = false;
  for (const auto& e : index["errors"]) named |= test::contains(e["where"], "journal.jsonl:4");
  EXPECT_TRUE(named) << index["errors"].dump();
  const auto ids = index_ids(out);
  EXPECT_EQ(std::count(ids.begin(), ids.end(), lost), 0);
  EXPECT_EQ(std::count(ids.begin(), ids.end(), "d_r1_50_pick"), 1);
  EXPECT_TRUE(fs::exists(out + "/joints/" + lost + ".npy"));  // unreadable journal: nothing removed
}

TEST(DatasetWriterLive, RefusesAnOfflineDatasetAndASecondWriter) {
  const std::string root = test::temp_dir("live_refuse");
  run_writer(scenario(1), offline_params(root + "/off"));
  EXPECT_THROW(DatasetWriter w(live_params(root + "/off")), ConfigError);
  Params bad = live_params(root + "/x");
  bad.set("index_every", "-1");
  EXPECT_THROW(DatasetWriter w(bad), ConfigError);
  EXPECT_NO_THROW(DatasetWriter w(live_params(root + "/x")));  // every live parameter is known
  EXPECT_FALSE(fs::exists(root + "/x"));                        // and nothing is created before a message
  DatasetWriter a(live_params(root + "/live")), b(live_params(root + "/live"));
  Null null;
  a.process(test::env(info("r1"), 1), null);
  EXPECT_THROW(b.process(test::env(info("r1"), 1), null), std::runtime_error);
}

// The child writes sequences k = 0, 1, ... (those already journaled come back as duplicates).
[[noreturn]] void write_forever(const std::string& out) {
  try {
    DatasetWriter w(live_params(out, 3, 0.01));
    Null null;
    for (int r = 1; r <= 3; ++r) w.process(test::env(info("r" + std::to_string(r)), r), null);
    for (int k = 0; k < 3000; ++k)
      for (int r = 1; r <= 3; ++r) {
        w.process(test::env(seq("r" + std::to_string(r), k, k % 5 == 2 ? 0 : 10 + k % 13), r), null);
        if (k % 3 == r - 1) w.process(test::env(discard(k, "not primed"), r), null);
      }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "child: %s\n", e.what());
    ::_exit(3);
  }
  ::_exit(0);
}

TEST(DatasetWriterLive, SigkillKeepsEveryCompletedSequence) {
  const std::string out = test::temp_dir("live_sigkill") + "/live";
  std::mt19937 rng(20261216);
  std::size_t journaled = 0;
  for (int round = 0; round < 6; ++round) {
    const int delay_ms = 15 + static_cast<int>(rng() % 150);
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) write_forever(out);
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
    ::kill(pid, SIGKILL);
    int status = 0;
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << "round " << round << " status " << status;
    // Every complete journal line's sequence is readable; index.json, if there, is whole.
    std::set<std::string> ids;
    for (const auto& l : journal(out))
      if (l["type"] == "sequence") {
        EXPECT_TRUE(ids.insert(l["id"]).second) << l["id"];
        expect_readable(out, l);
      }
    EXPECT_GE(ids.size(), journaled) << "round " << round;  // nothing completed is ever lost
    journaled = ids.size();
    if (fs::exists(out + "/index.json")) {
      EXPECT_NO_THROW(load_json(out + "/index.json"));
    }
  }
  // A restart finishes cleanly: each id once, files readable, no temp or orphan files left.
  DatasetWriter w(live_params(out, 20));
  Null null;
  for (int r = 1; r <= 3; ++r) w.process(test::env(info("r" + std::to_string(r)), r), null);
  const int last = static_cast<int>(journaled / 3) + 2;
  for (int k = 0; k <= last; ++k)
    for (int r = 1; r <= 3; ++r) w.process(test::env(seq("r" + std::to_string(r), k, k % 5 == 2 ? 0 : 10 + k % 13), r), null);
  w.finish(null);
  const auto ids = index_ids(out);
  EXPECT_EQ(std::set<std::string>(ids.begin(), ids.end()).size(), ids.size());
  EXPECT_GE(ids.size(), static_cast<std::size_t>(3 * (last + 1)));
  const auto index = load_json(out + "/index.json");
  for (const auto& s : index["sequences"]) expect_readable(out, s);
  EXPECT_FALSE(has_temp_files(out));
  const std::set<std::string> idset(ids.begin(), ids.end());
  for (const auto& e : fs::directory_iterator(out + "/joints")) EXPECT_TRUE(idset.count(e.path().stem().string())) << e.path();
  EXPECT_GT(journaled, 0u);
}

long rss_kb() {
  std::ifstream in("/proc/self/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return 0;
}

TEST(DatasetWriterLive, MemoryDoesNotHoldFeatures) {
  if (test::under_sanitizer()) GTEST_SKIP() << "resident memory under a sanitizer is not the program's own";
  // 150 sequences of 300 frames: ~95 MB of features as doubles if the writer kept them.
  const std::string out = test::temp_dir("live_memory") + "/live";
  DatasetWriter w(live_params(out, 20));
  Null null;
  w.process(test::env(info("r1"), 1), null);
  w.process(test::env(seq("r1", 0, 300), 1), null);
  const long before = rss_kb();
  for (int k = 1; k < 150; ++k) w.process(test::env(seq("r1", k, 300), 1), null);
  w.finish(null);
  EXPECT_LT(rss_kb() - before, 16 * 1024) << "KiB";
}

}  // namespace dataset_writer_live_test
}  // namespace pr
