// live_source: real ZeroMQ PUSH clients in the test, the node's PULL socket, the spec's rules and
// counters (../shared/spec/live-protocol.md).
#include <gtest/gtest.h>

#include <chrono>
#include <functional>
#include <msgpack.hpp>
#include <set>
#include <thread>
#include <unistd.h>
#include <zmq.hpp>

#include "nodes/live/protocol.hpp"
#include "nodes/live_source.hpp"

namespace pr {
namespace live_source_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

std::string endpoint(const std::string& name) {
  return "ipc:///tmp/pr-live-test-" + std::to_string(::getpid()) + "-" + name;
}

Params source_params(const std::string& ep, double idle_s = 5, int stop_after = 1) {
  Params p;
  p.set("listen", ep);
  p.set("idle_s", std::to_string(idle_s));
  p.set("stop_after", std::to_string(stop_after));
  p.set("duration_s", "20");  // a failing test ends, it does not hang
  return p;
}

struct Client {
  zmq::context_t ctx{1};
  zmq::socket_t sock{ctx, zmq::socket_type::push};
  std::string stream;
  std::uint64_t seq = 0;
  Client(const std::string& ep, std::string id) : stream(std::move(id)) {
    sock.set(zmq::sockopt::linger, 2000);
    sock.connect(ep);
  }
  void raw(const std::string& bytes) { sock.send(zmq::buffer(bytes), zmq::send_flags::none); }
  void send(live::Body b) { raw(live::encode({stream, seq++, std::move(b)})); }
  void send_seq(std::uint64_t s, live::Body b) { raw(live::encode({stream, s, std::move(b)})); }
  void hello(std::vector<std::string> has = {"pose", "gaze", "objects"}) {
    live::Hello h;
    h.dataset = "test";
    h.device = "unit";
    h.world_up = 'z';
    h.has_list = true;
    h.has = std::move(has);
    seq = 0;
    send(h);
  }
};

PoseBatch poses(TimeNs t0, int n) {
  PoseBatch b;
  for (int i = 0; i < n; ++i) b.samples.push_back({t0 + i * 100'000'000LL, Pose{}});
  return b;
}
GazeSampleBatch gazes(TimeNs t0, int n) {
  GazeSampleBatch b;
  for (int i = 0; i < n; ++i) b.samples.push_back({t0 + i * 33'000'000LL, Vec3::UnitZ(), 1.0});
  return b;
}

/// Everything the source yields until it ends.
std::vector<Envelope> drain(LiveSource& src) {
  std::vector<Envelope> out;
  Envelope e;
  while (src.next(e)) out.push_back(e);
  return out;
}

const EndOfStream* last_end(const std::vector<Envelope>& v) {
  for (auto it = v.rbegin(); it != v.rend(); ++it)
    if (const auto* e = it->get<EndOfStream>()) return e;
  return nullptr;
}

TEST(LiveSource, ASessionBecomesAStreamOfTheGraph) {
  const auto ep = endpoint("session");
  LiveSource src(source_params(ep));
  Client c(ep, "headset-1");
  c.hello();
  c.send(poses(1'000'000'000, 3));
  c.send(gazes(1'000'000'000, 4));
  c.send(live::Bye{});
  auto env = drain(src);
  ASSERT_GE(env.size(), 4u);
  const auto* info = env[0].get<StreamInfo>();
  ASSERT_NE(info, nullptr);
  EXPECT_EQ(info->recording, "headset-1");
  EXPECT_EQ(info->dataset, "test");
  EXPECT_EQ(info->world_up, 'z');
  EXPECT_TRUE(info->has_objects);
  EXPECT_FALSE(info->has_hands);
  ASSERT_NE(env[1].get<PoseBatch>(), nullptr);
  EXPECT_EQ(env[1].get<PoseBatch>()->samples.size(), 3u);
  ASSERT_NE(env[2].get<GazeSampleBatch>(), nullptr);
  for (const auto& e : env) {
    EXPECT_EQ(e.header.stream, env[0].header.stream);
    EXPECT_GT(e.header.t_emit, 1'600'000'000'000'000'000LL);  // arrival wall time, ns since the epoch
  }
  const auto* eos = last_end(env);
  ASSERT_NE(eos, nullptr);
  EXPECT_EQ(eos->recording, "headset-1");
  EXPECT_EQ(eos->counters.at("live_source.messages"), 4);
  EXPECT_EQ(eos->counters.at("live_source.samples_pose"), 3);
  EXPECT_EQ(eos->counters.at("live_source.samples_gaze"), 4);
  EXPECT_EQ(eos->counters.at("live_source.seq_gaps"), 0);
}

TEST(LiveSource, FaultsAreCountedPerStreamAndTheSessionGoesOn) {
  const auto ep = endpoint("faults");
  LiveSource src(source_params(ep));
  Client c(ep, "dev");
  c.send_seq(0, poses(0, 1));  // before the hello: dropped
  c.hello();                     // seq 0
  c.send(poses(1'000'000'000, 2));     // seq 1
  c.seq += 3;                          // the client dropped seq 2..4
  c.send(poses(2'000'000'000, 2));     // seq 5
  c.send(poses(1'500'000'000, 1));     // seq 6: older than the newest pose: late
  ObjectStateBatch unknown;
  unknown.samples.push_back({3'000'000'000, 77, Pose{}});
  c.send(unknown);                     // seq 7: uid 77 has no object_info
  // Malformed messages of each kind the receiver sees (decode kinds are covered by the
  // protocol test; here they must be counted against the stream).
  auto map_with = [&](const std::function<void(msgpack::packer<msgpack::sbuffer>&)>& f, int n, int v = 1) {
    msgpack::sbuffer b;
    msgpack::packer<msgpack::sbuffer> pk(b);
    pk.pack_map(4 + n);
    pk.pack("v"); pk.pack(v);
    pk.pack("stream"); pk.pack(c.stream);
    pk.pack("seq"); pk.pack(c.seq);  // malformed messages are not in the seq count
    pk.pack("type");
    f(pk);
    return std::string(b.data(), b.size());
  };
  c.raw(map_with([](auto& pk) { pk.pack("teleport"); }, 0));                          // unknown_type
  c.raw(map_with([](auto& pk) { pk.pack("pose"); }, 0));                              // missing_key
  c.raw(map_with([](auto& pk) { pk.pack("pose"); pk.pack("t_ns"); pk.pack("x"); }, 1));  // wrong_type
  c.raw(map_with([](auto& pk) { pk.pack("bye"); }, 0, 9));                            // bad_version
  {
    std::string big(17u << 20, '\0');  // a 17 MiB message: a gaze batch padded with a huge key
    std::string msg = map_with([&](auto& pk) {
      pk.pack("gaze");
      pk.pack("padding");
      pk.pack(big);
    }, 1);
    c.raw(msg);  // oversized
  }
  {
    std::string part = live::encode({c.stream, c.seq, gazes(4'000'000'000, 1)});
    c.sock.send(zmq::buffer(part), zmq::send_flags::sndmore);
    c.sock.send(zmq::buffer(part), zmq::send_flags::none);  // multi_frame
  }
  c.raw("\xc1\xc1\xc1");  // not msgpack: no stream to count it against
  c.send(gazes(5'000'000'000, 2));  // the session goes on
  c.send(live::Bye{});
  auto env = drain(src);
  const auto* eos = last_end(env);
  ASSERT_NE(eos, nullptr);
  const auto& k = eos->counters;
  EXPECT_EQ(k.at("live_source.seq_gaps"), 3);
  EXPECT_EQ(k.at("live_source.late_pose"), 1);
  EXPECT_EQ(k.at("live_source.unknown_object_rows"), 1);
  EXPECT_EQ(k.at("live_source.malformed_unknown_type"), 1);
  EXPECT_EQ(k.at("live_source.malformed_missing_key"), 1);
  EXPECT_EQ(k.at("live_source.malformed_wrong_type"), 1);
  EXPECT_EQ(k.at("live_source.malformed_bad_version"), 1);
  EXPECT_EQ(k.at("live_source.malformed_oversized"), 1);
  EXPECT_EQ(k.at("live_source.malformed_multi_frame"), 1);
  EXPECT_EQ(k.at("live_source.samples_gaze"), 2);
  EXPECT_EQ(k.at("live_source.samples_pose"), 4);
  auto counts = src.counts();
  EXPECT_EQ(counts.at("dev").before_hello, 1);
  EXPECT_EQ(counts.at("(unidentified)").malformed.at("not_msgpack"), 1);
  // The late pose never reached the graph.
  std::int64_t poses_out = 0;
  for (const auto& e : env)
    if (const auto* p = e.get<PoseBatch>()) poses_out += static_cast<std::int64_t>(p->samples.size());
  EXPECT_EQ(poses_out, 4);
}

TEST(LiveSource, AClientThatVanishesIsEndedByTheIdleTimeout) {
  const auto ep = endpoint("idle");
  LiveSource src(source_params(ep, 0.3));
  auto t0 = std::chrono::steady_clock::now();
  {
    Client c(ep, "gone");
    c.hello();
    c.send(poses(0, 2));
  }  // no bye
  auto env = drain(src);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const auto* eos = last_end(env);
  ASSERT_NE(eos, nullptr);
  EXPECT_EQ(eos->counters.at("live_source.ended_by_idle"), 1);
  EXPECT_EQ(eos->counters.at("live_source.samples_pose"), 2);
  EXPECT_LT(s, 5.0);
}

TEST(LiveSource, ASecondHelloStartsANewSessionOfTheStream) {
  const auto ep = endpoint("rehello");
  LiveSource src(source_params(ep, 5, 2));
  Client c(ep, "dev");
  c.hello();
  c.send(poses(0, 1));
  c.hello();  // seq 0 again: the headset restarted
  c.send(poses(0, 1));  // not late: a new session has its own clock
  c.send(live::Bye{});
  auto env = drain(src);
  std::vector<StreamId> infos, ends;
  for (const auto& e : env) {
    if (e.get<StreamInfo>()) infos.push_back(e.header.stream);
    if (e.get<EndOfStream>()) ends.push_back(e.header.stream);
  }
  ASSERT_EQ(infos.size(), 2u);
  EXPECT_NE(infos[0], infos[1]);
  EXPECT_EQ(ends, infos);
  EXPECT_EQ(src.counts().at("dev").sessions, 2);
}

TEST(LiveSource, AClientThatStartsFirstIsHeardOnceTheReceiverIsUp) {
  const auto ep = endpoint("early");
  Client c(ep, "early");
  c.hello();
  c.send(poses(0, 2));
  c.send(live::Bye{});
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  LiveSource src(source_params(ep));
  auto env = drain(src);
  ASSERT_FALSE(env.empty());
  EXPECT_NE(env.front().get<StreamInfo>(), nullptr);
  ASSERT_NE(last_end(env), nullptr);
  EXPECT_EQ(last_end(env)->counters.at("live_source.samples_pose"), 2);
}

TEST(LiveSource, ManyStreamsAtOnceEachGetTheirOwnStream) {
  const auto ep = endpoint("many");
  const int n = 8;
  LiveSource src(source_params(ep, 5, n));
  std::vector<std::thread> clients;
  for (int i = 0; i < n; ++i)
    clients.emplace_back([&, i] {
      Client c(ep, "dev" + std::to_string(i));
      c.hello();
      for (int k = 0; k < 5; ++k) c.send(poses(k * 1'000'000'000LL, 3));
      c.send(live::Bye{});
    });
  for (auto& t : clients) t.join();
  auto env = drain(src);
  std::map<StreamId, std::string> names;
  std::map<StreamId, std::int64_t> samples;
  for (const auto& e : env) {
    if (const auto* i = e.get<StreamInfo>()) names[e.header.stream] = i->recording;
    if (const auto* p = e.get<PoseBatch>()) samples[e.header.stream] += static_cast<std::int64_t>(p->samples.size());
  }
  ASSERT_EQ(names.size(), static_cast<std::size_t>(n));
  for (const auto& [sid, count] : samples) EXPECT_EQ(count, 15) << names[sid];
}

TEST(LiveSource, ABadEndpointIsAConfigurationError) {
  Params p;
  p.set("listen", "tcp://not-an-interface-name:1");
  EXPECT_THROW(LiveSource src(p), ConfigError);
}


// Limits: a receiver keeps at most max_streams streams; the messages of a further stream are refused
// and counted (too_many_streams, under "(unidentified)"), and the known streams go on.
TEST(LiveSource, StreamsBeyondMaxStreamsAreRefusedAndCounted) {
  const auto ep = endpoint("max_streams");
  Params p = source_params(ep, 5, 2);
  p.set("max_streams", "2");
  LiveSource src(p);
  {
    Client a(ep, "a"), b(ep, "b"), c(ep, "c");
    a.hello();
    b.hello();
    std::this_thread::sleep_for(std::chrono::milliseconds(200));  // a and b are known before c
    c.hello();
    c.send(poses(0, 3));
    std::this_thread::sleep_for(std::chrono::milliseconds(200));  // heard before the byes end the run
    a.send(poses(0, 3));
    b.send(poses(0, 3));
    a.send(live::Bye{});
    b.send(live::Bye{});
  }
  auto env = drain(src);
  std::set<std::string> opened;
  for (const auto& e : env)
    if (const auto* i = e.get<StreamInfo>()) opened.insert(i->recording);
  EXPECT_EQ(opened, (std::set<std::string>{"a", "b"}));
  const auto totals = src.counts();
  ASSERT_TRUE(totals.count("(unidentified)"));
  EXPECT_EQ(totals.at("(unidentified)").malformed.at("too_many_streams"), 2);
}

}  // namespace live_source_test
}  // namespace pr
