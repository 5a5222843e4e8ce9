#pragma once
// zmq_sink — the sending end of a graph edge that crosses processes (PUSH).
//
// Input:  every message (shared placement: all streams of the graph).
// Output: nothing downstream; each envelope goes out as two frames [header][payload] (codec.hpp).
// One thread owns the socket (ZeroMQ sockets never move between TBB threads). process() puts the
// encoded message into a queue of `hwm` entries and blocks while it is full; with the socket's
// own high-water mark this carries back-pressure from the receiver to the readers, so nothing
// is dropped. A receiver that accepts nothing for timeout_s is reported as unreachable (fatal for
// this run).
//
// The link (wire in messages/codec.hpp, "zmq links"): every message carries this sink's link id, a
// random 64-bit number (header field 7), so one zmq_source can take several senders (fan-in).
//   1. hello {name, host, pid, heartbeat_s}, sent just before the first envelope (a sink that never
//      gets a message — a graph's parameter probe — sends nothing at all);
//   2. the envelopes, in the order process() got them;
//   3. heartbeat {sent} whenever heartbeat_s pass with nothing to send (the sink's own thread, so
//      a sender whose graph is busy or stalled on its input still shows it is alive). A send that
//      waits on a full pipe cannot be overtaken by a heartbeat (ZeroMQ keeps a pipe's order); the
//      receiver counts a sender's silence only while it is itself listening;
//   4. at finish, end of link: EndOfStream{end_of_link = true} on stream 0, counters {sent}.
// A sender that dies (SIGKILL) stops heartbeating; the receiver names it after its peer_timeout_s.
//
// Counters (logged at finish): messages sent, not delivered; heartbeats sent.
// Example: primereach curate --format adt recs/a recs/b --send tcp://recv:5555 --sender-name a
//          → zmq_sink endpoint=tcp://recv:5555 name=a
//
// Parameters: endpoint (required), bind = false, hwm = 64, timeout_s = 30,
//             name = <hostname>:<pid> (how the receiver names this sender),
//             heartbeat_s = 1 (0: no heartbeats; the receiver then never declares this sender dead),
//             curve_key, curve_server (CURVE client: its own NAME.key, the receiver's NAME.pub),
//             insecure = false (a plain tcp link that can leave the machine is refused without it)
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>

#include "messages/codec.hpp"
#include "nodes/io/link_security.hpp"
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

  /// The id this sink puts in header field 7 (non-zero, random per instance).
  std::uint64_t link_id() const { return link_; }

 private:
  void run();
  void enqueue(EncodedEnvelope m);
  void say_hello();

  std::string endpoint_;
  LinkSecurity security_;  // CURVE client (curve_key, curve_server) or a plain link
  bool bind_;
  int hwm_;
  double timeout_s_;
  std::string name_;
  double heartbeat_s_;
  std::uint64_t link_;
  std::mutex m_;
  std::condition_variable cv_;
  std::deque<EncodedEnvelope> queue_;
  bool closing_ = false, failed_ = false, finished_ = false, hello_queued_ = false;
  std::string failure_;
  std::int64_t sent_ = 0, dropped_ = 0, heartbeats_ = 0;
  std::int64_t queued_ = 0;  // envelopes given to the queue (the end of link counts them as "sent")
  std::thread thread_;
};

}  // namespace pr
