// zmq_sink → zmq_source: a graph edge across processes (here: threads of one process, over TCP).
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <chrono>
#include <map>
#include <netinet/in.h>
#include <set>
#include <sys/socket.h>
#include <thread>
#include <unistd.h>
#include <zmq.hpp>

#include "messages/codec.hpp"
#include "nodes/zmq_sink.hpp"
#include "nodes/zmq_source.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace zmq_link_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

std::string endpoint(int k) { return "tcp://127.0.0.1:" + std::to_string(21000 + (::getpid() % 4000) * 4 + k); }

struct Null : Emitter {
  void emit(Envelope) override {}
};

Params params(const std::string& ep, double timeout = 10) {
  Params p;
  p.set("endpoint", ep);
  p.set("timeout_s", std::to_string(timeout));
  return p;
}

std::vector<Envelope> drain(ZmqSource& src) {
  std::vector<Envelope> out;
  Envelope e;
  while (src.next(e)) out.push_back(e);
  return out;
}

TEST(ZmqLink, CarriesEveryEnvelopeInOrderThenEnds) {
  const std::string ep = endpoint(0);
  ZmqSource src(params(ep));
  std::thread sender([&] {
    ZmqSink sink(params(ep));
    Null null;
    for (std::uint64_t i = 0; i < 500; ++i) {
      Envelope e = make_envelope(1 + i % 2, i / 2, static_cast<TimeNs>(i), GazeRayBatch{{{static_cast<TimeNs>(i), Vec3(1, 2, 3), Vec3(0, 0, 1), 1.0}}});
      sink.process(e, null);
    }
    sink.process(make_envelope(1, 250, 0, EndOfStream{"a", false, {{"n", 250}}}), null);
    sink.finish(null);
  });
  auto got = drain(src);
  sender.join();
  ASSERT_EQ(got.size(), 501u);
  for (std::size_t i = 0; i < 500; ++i) {
    EXPECT_EQ(got[i].header.stream, 1 + i % 2);
    EXPECT_EQ(got[i].get<GazeRayBatch>()->samples[0].t, static_cast<TimeNs>(i));
  }
  EXPECT_EQ(got.back().get<EndOfStream>()->counters.at("n"), 250);
}

TEST(ZmqLink, BackPressureBlocksTheSenderInsteadOfDropping) {
  const std::string ep = endpoint(1);
  Params sp = params(ep);
  sp.set("hwm", "4");
  ZmqSource src(sp);
  std::atomic<int> sent{0};
  std::thread sender([&] {
    Params kp = params(ep);
    kp.set("hwm", "4");
    ZmqSink sink(kp);
    Null null;
    for (std::uint64_t i = 0; i < 2000; ++i) {
      sink.process(make_envelope(1, i, 0, GazeRayBatch{std::vector<GazeRay>(100)}), null);
      ++sent;
    }
    sink.finish(null);
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  // Nobody reads: the sender is held by the high-water marks, far short of 2000.
  EXPECT_LT(sent.load(), 1000);
  auto got = drain(src);
  sender.join();
  EXPECT_EQ(got.size(), 2000u);
}

TEST(ZmqLink, CorruptMessagesAreReportedAndTheLinkGoesOn) {
  const std::string ep = endpoint(2);
  ZmqSource src(params(ep));
  zmq::context_t ctx(1);
  zmq::socket_t raw(ctx, zmq::socket_type::push);
  raw.connect(ep);
  auto good = encode(make_envelope(5, 0, 0, GazeRayBatch{{{1, Vec3::Zero(), Vec3::UnitZ(), 1}}}));
  auto bad = encode(make_envelope(5, 1, 0, GazeRayBatch{{{2, Vec3::Zero(), Vec3::UnitZ(), 1}}}));
  bad.payload.resize(bad.payload.size() / 2);  // truncated
  auto after = encode(make_envelope(5, 2, 0, GazeRayBatch{{{3, Vec3::Zero(), Vec3::UnitZ(), 1}}}));
  auto dup = after;
  auto end = encode(make_envelope(0, 0, 0, EndOfStream{"", true, {}}));
  for (auto* m : {&good, &bad, &after, &dup}) {
    raw.send(zmq::buffer(m->header), zmq::send_flags::sndmore);
    raw.send(zmq::buffer(m->payload));
  }
  raw.send(zmq::buffer(std::string("\xc1\xc1")), zmq::send_flags::sndmore);  // not msgpack
  raw.send(zmq::buffer(std::string("x")));
  raw.send(zmq::buffer(std::string("one frame only")));
  raw.send(zmq::buffer(end.header), zmq::send_flags::sndmore);
  raw.send(zmq::buffer(end.payload));
  auto got = drain(src);
  std::vector<std::string> errors;
  std::vector<TimeNs> rays;
  for (const auto& e : got) {
    if (auto* r = e.get<ErrorReport>()) errors.push_back(r->where + ": " + r->message);
    if (auto* b = e.get<GazeRayBatch>()) rays.push_back(b->samples[0].t);
  }
  EXPECT_EQ(rays, (std::vector<TimeNs>{1, 3}));
  ASSERT_EQ(errors.size(), 4u);
  EXPECT_NE(errors[0].find("stream 5:seq 1"), std::string::npos) << errors[0];
  EXPECT_NE(errors[0].find("corrupt"), std::string::npos);
  EXPECT_NE(errors[1].find("duplicate"), std::string::npos) << errors[1];
  EXPECT_NE(errors[2].find("corrupt header"), std::string::npos) << errors[2];
  EXPECT_NE(errors[3].find("expected 2 frames"), std::string::npos) << errors[3];
}

TEST(ZmqLink, AnUnreachablePeerIsAnErrorNotAHang) {
  Params p = params(endpoint(3), 1.0);
  ZmqSink sink(p);
  Null null;
  auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 10; ++i) sink.process(make_envelope(1, i, 0, GazeRayBatch{}), null);
  try {
    sink.finish(null);
    FAIL() << "finish should report the unreachable peer";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("unreachable"), std::string::npos) << e.what();
  }
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 10.0);
}

TEST(ZmqLink, ASilentLinkTimesOut) {
  Params p = params(endpoint(3), 0.5);
  ZmqSource src(p);
  auto got = drain(src);
  ASSERT_EQ(got.size(), 1u);
  ASSERT_NE(got[0].get<ErrorReport>(), nullptr);
  EXPECT_NE(got[0].get<ErrorReport>()->message.find("no message"), std::string::npos);
}

// The wire of a link (codec.hpp): header field 7 names the sender; control messages stay out of graphs.
TEST(ZmqLink, TheLinkFieldAndControlMessagesRoundTrip) {
  const Envelope e = make_envelope(3, 7, 11, GazeRayBatch{std::vector<GazeRay>(2)});
  const auto plain = encode(e), linked = encode(e, 0xabcdef0123456789ull);
  std::uint64_t link = 1;
  EXPECT_EQ(decode_header(plain.header, link), decode_header(linked.header));
  EXPECT_EQ(link, 0u);  // no field 7: an anonymous sender
  decode_header(linked.header, link);
  EXPECT_EQ(link, 0xabcdef0123456789ull);
  EXPECT_EQ(plain.payload, linked.payload);
  EXPECT_EQ(decode(linked.header, linked.payload).header, e.header);  // readers of 7 fields ignore it

  LinkControl hello;
  hello.name = "s1";
  hello.host = "h";
  hello.pid = 42;
  hello.heartbeat_s = 0.5;
  const auto m = encode_link_control(kLinkHello, 9, hello);
  const Header h = decode_header(m.header, link);
  EXPECT_TRUE(is_link_control(h.type));
  EXPECT_EQ(link, 9u);
  const LinkControl back = decode_link_control(m.payload);
  EXPECT_EQ(back.name, "s1");
  EXPECT_EQ(back.host, "h");
  EXPECT_EQ(back.pid, 42);
  EXPECT_EQ(back.heartbeat_s, 0.5);
  EXPECT_THROW(decode(m.header, m.payload), DecodeError);  // never an envelope
}

// Fan-in: each sender numbers its streams 1 and 2; the receiver keeps them apart.
TEST(ZmqLink, FanInCountsEachSenderAndKeepsItsStreamsApart) {
  const std::string ep = test::free_tcp_endpoint();
  Params sp = params(ep);
  sp.set("producers", "3");
  ZmqSource src(sp);
  std::vector<std::thread> senders;
  for (const std::string name : {"a", "b", "c"}) {
    senders.emplace_back([&, name] {
      Params kp = params(ep);
      kp.set("name", name);
      ZmqSink sink(kp);
      Null null;
      for (StreamId s = 1; s <= 2; ++s) {
        StreamInfo info;
        info.dataset = "test";
        info.recording = name + std::to_string(s);
        sink.process(make_envelope(s, 0, 0, info), null);
      }
      for (std::uint64_t i = 0; i < 40; ++i) {
        const StreamId s = 1 + i % 2;
        sink.process(make_envelope(s, 1 + i / 2, static_cast<TimeNs>(i), GazeRayBatch{std::vector<GazeRay>(1)}), null);
      }
      for (StreamId s = 1; s <= 2; ++s) sink.process(make_envelope(s, 21, 0, EndOfStream{name + std::to_string(s), false, {}}), null);
      sink.finish(null);
    });
  }
  auto got = drain(src);
  for (auto& t : senders) t.join();
  std::map<StreamId, std::string> recording;  // output stream → its recording
  std::map<StreamId, int> rays, ends;
  for (const auto& e : got) {
    ASSERT_EQ(e.get<ErrorReport>(), nullptr) << e.get<ErrorReport>()->where << ": " << e.get<ErrorReport>()->message;
    if (const auto* info = e.get<StreamInfo>()) {
      EXPECT_FALSE(recording.count(e.header.stream)) << "two recordings on stream " << e.header.stream;
      recording[e.header.stream] = info->recording;
    }
    if (e.get<GazeRayBatch>()) ++rays[e.header.stream];
    if (const auto* eos = e.get<EndOfStream>()) {
      ++ends[e.header.stream];
      EXPECT_EQ(eos->recording, recording[e.header.stream]);  // the end belongs to its own stream
    }
  }
  ASSERT_EQ(recording.size(), 6u);
  std::set<std::string> names;
  for (const auto& [stream, rec] : recording) {
    names.insert(rec);
    EXPECT_EQ(rays[stream], 20) << rec;
    EXPECT_EQ(ends[stream], 1) << rec;
  }
  EXPECT_EQ(names, (std::set<std::string>{"a1", "a2", "b1", "b2", "c1", "c2"}));
}

// A sender whose graph stalls (here: sleeps) keeps its link alive with heartbeats.
TEST(ZmqLink, HeartbeatsKeepAStalledSenderAlive) {
  const std::string ep = test::free_tcp_endpoint();
  Params sp = params(ep);
  sp.set("peer_timeout_s", "1");
  ZmqSource src(sp);
  std::thread sender([&] {
    Params kp = params(ep);
    kp.set("heartbeat_s", "0.2");
    ZmqSink sink(kp);
    Null null;
    sink.process(make_envelope(1, 0, 0, GazeRayBatch{std::vector<GazeRay>(1)}), null);
    std::this_thread::sleep_for(std::chrono::milliseconds(2500));
    sink.process(make_envelope(1, 1, 0, GazeRayBatch{std::vector<GazeRay>(1)}), null);
    sink.finish(null);
  });
  auto got = drain(src);
  sender.join();
  ASSERT_EQ(got.size(), 2u);
  for (const auto& e : got) EXPECT_NE(e.get<GazeRayBatch>(), nullptr);
}

// A sender that stops without its end of link is named in a fatal error, and the link ends.
TEST(ZmqLink, ASenderThatGoesSilentIsNamedAndTheLinkEnds) {
  const std::string ep = test::free_tcp_endpoint();
  Params sp = params(ep, 30);
  sp.set("producers", "2");
  sp.set("peer_timeout_s", "1");
  ZmqSource src(sp);
  std::thread fine([&] {
    Params kp = params(ep);
    kp.set("name", "fine");
    ZmqSink sink(kp);
    Null null;
    sink.process(make_envelope(1, 0, 0, GazeRayBatch{std::vector<GazeRay>(1)}), null);
    sink.finish(null);
  });
  std::thread quiet([&] {
    Params kp = params(ep);
    kp.set("name", "quiet");
    kp.set("heartbeat_s", "0.2");
    ZmqSink sink(kp);
    Null null;
    StreamInfo info;
    info.dataset = "test";
    info.recording = "quiet-rec";
    sink.process(make_envelope(1, 0, 0, info), null);
    for (std::uint64_t i = 1; i <= 3; ++i) sink.process(make_envelope(1, i, 0, GazeRayBatch{std::vector<GazeRay>(1)}), null);
    // No finish: the sink goes away as a killed process's would (no end of link, no heartbeats).
  });
  const auto t0 = std::chrono::steady_clock::now();
  auto got = drain(src);
  fine.join();
  quiet.join();
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 10.0);
  ASSERT_FALSE(got.empty());
  const auto* err = got.back().get<ErrorReport>();
  ASSERT_NE(err, nullptr);
  EXPECT_TRUE(err->fatal);
  EXPECT_NE(err->where.find("sender quiet"), std::string::npos) << err->where;
  EXPECT_NE(err->message.find("taken for dead"), std::string::npos) << err->message;
  EXPECT_NE(err->message.find("its stream 1:seq 3"), std::string::npos) << err->message;
  EXPECT_NE(err->message.find("test/quiet-rec"), std::string::npos) << err->message;
  EXPECT_NE(err->message.find("1 of 2 senders had ended"), std::string::npos) << err->message;
  int rays = 0;
  for (const auto& e : got) rays += e.get<GazeRayBatch>() != nullptr;
  EXPECT_EQ(rays, 4);  // fine's one and quiet's three: what arrived is passed on
}

}  // namespace zmq_link_test
}  // namespace pr
