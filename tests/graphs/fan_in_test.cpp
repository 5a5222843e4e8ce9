// Fan-in over the zmq edge with real processes: several `curate --send` into one `curate
// --receive --senders N` give the bytes of one process; a sender killed mid-stream is named by the
// receiver, which exits 70 and leaves no half-written dataset.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <fcntl.h>
#include <filesystem>
#include <fmt/format.h>
#include <mutex>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

#include "graphs/graph_spec.hpp"
#include "graphs/runner.hpp"
#include "nodes/zmq_sink.hpp"
#include "util/process.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace fs = std::filesystem;

namespace pr {
namespace fan_in_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

using Clock = std::chrono::steady_clock;
using test::Proc;
using test::since;

const std::vector<std::string>& recordings() {
  static const std::vector<std::string> recs = [] {
    std::vector<std::string> r;
    for (int i = 0; i < 6; ++i) r.push_back(test::scenario(fmt::format("fanin-rec{}", i), 40, 4, 70 + i));
    return r;
  }();
  return recs;
}

TEST(FanIn, TheCurateOptionsReachTheZmqNodes) {
  const std::string dir = test::temp_dir("fanin-options");
  ASSERT_EQ(test::run_binary("curate --receive tcp://*:5555 --senders 3 --sender-timeout 4 --out x --print-graph",
                             dir + "/recv.log"), 0);
  EXPECT_NE(test::read_text(dir + "/recv.log").find("zmq_source endpoint=tcp://*:5555 peer_timeout_s=4 producers=3 !"),
            std::string::npos) << test::read_text(dir + "/recv.log");
  ASSERT_EQ(test::run_binary(fmt::format("curate --format adt {} --send tcp://h:5555 --sender-name m1 --print-graph",
                                         recordings()[0]), dir + "/send.log"), 0);
  EXPECT_NE(test::read_text(dir + "/send.log").find("zmq_sink endpoint=tcp://h:5555 name=m1"), std::string::npos)
      << test::read_text(dir + "/send.log");
  EXPECT_EQ(test::run_binary(fmt::format("curate --format adt {} --out x --senders 2", recordings()[0]), dir + "/bad.log"), 64);
  EXPECT_EQ(test::run_binary(fmt::format("curate --format adt {} --out x --sender-name m", recordings()[0]), dir + "/bad.log"), 64);
}

TEST(FanIn, ThreeSendersIntoOneReceiverEqualOneProcess) {
  const auto t0 = Clock::now();
  const std::string dir = test::temp_dir("fanin-three");
  const auto& recs = recordings();
  std::string all;
  for (const auto& r : recs) all += " " + r;
  ASSERT_EQ(test::run_binary(fmt::format("curate --format adt{} --out {}/one", all, dir), dir + "/one.log"), 0)
      << test::read_text(dir + "/one.log");

  const std::string ep = test::free_tcp_endpoint();
  Proc receiver(fmt::format("curate --receive {} --senders 3 --out {}/fan", ep, dir), dir + "/recv.log");
  std::vector<std::unique_ptr<Proc>> senders;
  for (int k = 0; k < 3; ++k)
    senders.push_back(std::make_unique<Proc>(
        fmt::format("curate --format adt {} {} --send {} --sender-name s{}", recs[2 * k], recs[2 * k + 1], ep, k),
        fmt::format("{}/send{}.log", dir, k)));
  for (auto& s : senders) EXPECT_EQ(s->wait(60), 0) << s->text();
  ASSERT_EQ(receiver.wait(60), 0) << receiver.text();

  test::expect_same_folder(dir + "/one", dir + "/fan");
  const std::string log = receiver.text();
  for (int k = 0; k < 3; ++k) EXPECT_NE(log.find(fmt::format("end of link from s{} (", k)), std::string::npos) << log;
  EXPECT_NE(log.find("(3 of 3 senders"), std::string::npos) << log;
  EXPECT_NE(log.find("3 senders (3 ended, 0 dead)"), std::string::npos) << log;
  EXPECT_LT(since(t0), 60.0);
}

/// A copy of `rec` whose eyegaze.csv is a FIFO: a thread writes its first `bytes` and then holds
/// the pipe open, so the reader of a sender stalls mid-recording (alive, heartbeating) until
/// release().
struct StalledRecording {
  std::string dir;
  std::thread writer;
  std::mutex m;
  std::condition_variable cv;
  bool released = false;
  StalledRecording(const std::string& rec, const std::string& into, std::size_t bytes) : dir(into) {
    fs::create_directories(dir);
    for (const auto& e : fs::directory_iterator(rec))
      if (e.path().filename() != "eyegaze.csv") fs::copy(e.path(), fs::path(dir) / e.path().filename());
    const std::string fifo = dir + "/eyegaze.csv";
    if (::mkfifo(fifo.c_str(), 0644) != 0) throw std::runtime_error("mkfifo failed");
    const std::string prefix = test::read_text(rec + "/eyegaze.csv").substr(0, bytes);
    ::signal(SIGPIPE, SIG_IGN);  // the reader is killed while we hold the pipe
    writer = std::thread([this, fifo, prefix] {
      const int fd = ::open(fifo.c_str(), O_WRONLY);  // blocks until the sender opens it
      if (fd < 0) return;
      std::size_t done = 0;
      while (done < prefix.size()) {
        const ssize_t n = ::write(fd, prefix.data() + done, prefix.size() - done);
        if (n <= 0) break;
        done += static_cast<std::size_t>(n);
      }
      std::unique_lock<std::mutex> lock(m);
      cv.wait(lock, [this] { return released; });
      ::close(fd);
    });
  }
  void release() {
    {
      std::lock_guard<std::mutex> lock(m);
      released = true;
    }
    cv.notify_all();
    // If nobody ever opened the FIFO, the writer still waits in open(): open the other end.
    const int fd = ::open((dir + "/eyegaze.csv").c_str(), O_RDONLY | O_NONBLOCK);
    if (writer.joinable()) writer.join();
    if (fd >= 0) ::close(fd);
  }
  ~StalledRecording() {
    if (writer.joinable()) release();
  }
};

TEST(FanIn, ASenderKilledMidStreamIsNamedAndTheReceiverExits70WithNoDataset) {
  const auto t0 = Clock::now();
  const std::string dir = test::temp_dir("fanin-killed");
  const std::string out = dir + "/ds";
  // 240 s of eye gaze is ~640 kB: the reader takes its header (64 kB) and one 256 kB chunk
  // (~2 minutes of the recording) and then waits on the pipe.
  const std::string long_rec = test::scenario("fanin-long", 240, 6, 9);
  StalledRecording stalled(long_rec, dir + "/stalled", 340000);

  const std::string ep = test::free_tcp_endpoint();
  const double sender_timeout = 3;
  Proc receiver(fmt::format("curate --receive {} --senders 2 --sender-timeout {} --out {}", ep, sender_timeout, out),
                dir + "/recv.log");
  // s1 sends a short recording and ends normally.
  Proc s1(fmt::format("curate --format adt {} --send {} --sender-name s1", recordings()[0], ep), dir + "/s1.log");
  ASSERT_EQ(s1.wait(60), 0) << s1.text();
  ASSERT_TRUE(receiver.wait_for_log("end of link from s1 (1 of 2 senders", 30)) << receiver.text();
  // s2 sends a recording whose reader stalls after a part of it.
  Proc s2(fmt::format("curate --format adt {} --send {} --sender-name s2", stalled.dir, ep), dir + "/s2.log");
  ASSERT_TRUE(receiver.wait_for_log("sender s2 (", 30)) << receiver.text() << s2.text();
  // Stalled on its input but heartbeating: not taken for dead, however long it takes.
  std::this_thread::sleep_for(std::chrono::duration<double>(sender_timeout + 2));
  ASSERT_TRUE(receiver.running()) << receiver.text();
  ASSERT_TRUE(s2.running()) << s2.text();

  ::kill(s2.pid, SIGKILL);
  const auto killed = Clock::now();
  EXPECT_EQ(s2.wait(10), -2);
  stalled.release();
  EXPECT_EQ(receiver.wait(30), 70) << receiver.text();
  EXPECT_LT(since(killed), 20.0);  // sender_timeout, then the rest of the graph; not timeout_s

  const std::string log = receiver.text();
  EXPECT_NE(log.find("sender s2 ("), std::string::npos) << log;
  EXPECT_NE(log.find("taken for dead"), std::string::npos) << log;
  // What it had been sending: the recording begun and not ended.
  EXPECT_NE(log.find("recordings begun and not ended: generated/stalled"), std::string::npos) << log;
  EXPECT_NE(log.find("1 of 2 senders had ended"), std::string::npos) << log;
  EXPECT_NE(log.find("(1 fatal)"), std::string::npos) << log;
  // No dataset and no staging folder left behind.
  EXPECT_FALSE(fs::exists(out));
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().rfind("ds.partial", 0), std::string::npos) << e.path();
  EXPECT_LT(since(t0), 60.0);
}

// In one process (fast): the receiving graph with a dataset_writer over an `out` from an earlier
// run; a sender that stops without its end of link fails the run and leaves `out` as it was.
TEST(FanIn, AnEarlierDatasetIsLeftUntouchedWhenASenderDies) {
  const std::string dir = test::temp_dir("fanin-earlier");
  const std::string out = dir + "/ds";
  fs::create_directories(out + "/joints");
  test::write_text(out + "/index.json", "{\"earlier\": true}\n");
  test::write_text(out + "/joints/x.npy", "earlier bytes");
  const auto before = test::folder_contents(out);

  const std::string ep = test::free_tcp_endpoint();
  RunStats stats;
  std::thread receiver([&] {
    stats = run_graph(parse_graph_line(fmt::format(
        "zmq_source endpoint={} producers=2 peer_timeout_s=1 timeout_s=30 ! dataset_writer out={} print=false", ep, out)));
  });
  struct Null : Emitter {
    void emit(Envelope) override {}
  } null;
  auto stream = [&](ZmqSink& sink, const std::string& recording) {
    StreamInfo info;
    info.dataset = "test";
    info.recording = recording;
    sink.process(make_envelope(1, 0, 0, info), null);
    Discard d;
    d.event.key = "k";
    d.stage = "test";
    d.reason = "because";
    sink.process(make_envelope(1, 1, 0, d), null);
  };
  {
    Params p;
    p.set("endpoint", ep);
    p.set("name", "done");
    ZmqSink sink(p);
    stream(sink, "a");
    sink.process(make_envelope(1, 2, 0, EndOfStream{"a", false, {}}), null);
    sink.finish(null);
  }
  {
    Params p;
    p.set("endpoint", ep);
    p.set("name", "gone");
    p.set("heartbeat_s", "0.2");
    ZmqSink sink(p);
    stream(sink, "b");
  }  // no finish: as if killed
  receiver.join();
  EXPECT_EQ(stats.fatal_errors, 1);
  EXPECT_EQ(test::folder_contents(out), before);
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().rfind("ds.partial", 0), std::string::npos) << e.path();
}

}  // namespace fan_in_test
}  // namespace pr
