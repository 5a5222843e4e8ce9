// zmq_sink → zmq_source: a graph edge across processes (here: threads of one process, over TCP).
#include <gtest/gtest.h>

#include <chrono>
#include <thread>
#include <unistd.h>
#include <zmq.hpp>

#include "messages/codec.hpp"
#include "nodes/zmq_sink.hpp"
#include "nodes/zmq_source.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace {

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

}  // namespace
}  // namespace pr
