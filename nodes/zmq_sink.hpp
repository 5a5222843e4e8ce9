#pragma once
// zmq_sink — the sending end of a graph edge that crosses processes (PUSH).
//
// Input:  every message (shared placement: all streams of the graph).
// Output: nothing downstream; each envelope goes out as two frames [header][payload] (codec.hpp).
// One thread owns the socket (ZeroMQ sockets never move between TBB threads). process() puts the
// encoded message into a queue of `hwm` entries and blocks while it is full; with the socket's
// own high-water mark this carries back-pressure from the receiver to the readers, so nothing
// is dropped. At the end an end-of-link marker follows the last stream. A receiver that accepts
// nothing for timeout_s is reported as unreachable (fatal for this run).
//
// Parameters: endpoint (required), bind = false, hwm = 64, timeout_s = 30
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>

#include "messages/codec.hpp"
#include "nodes/node.hpp"

namespace pr {

class ZmqSink : public Node {
 public:
  explicit ZmqSink(const Params& p);
  ~ZmqSink() override;
  std::string type() const override { return "zmq_sink"; }
  Placement placement() const override { return Placement::kShared; }
  void process(const Envelope& in, Emitter& out) override;
  void finish(Emitter& out) override;

 private:
  void run();
  void enqueue(EncodedEnvelope m);

  std::string endpoint_;
  bool bind_;
  int hwm_;
  double timeout_s_;
  std::mutex m_;
  std::condition_variable cv_;
  std::deque<EncodedEnvelope> queue_;
  bool closing_ = false, failed_ = false, finished_ = false;
  std::string failure_;
  std::int64_t sent_ = 0, dropped_ = 0;
  std::thread thread_;
};

}  // namespace pr
