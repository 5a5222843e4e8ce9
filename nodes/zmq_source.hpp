#pragma once
// zmq_source — the receiving end of a graph edge that crosses processes (PULL).
//
// Output: the sending graph's envelopes, stream by stream, as they were sent.
// One thread owns the socket; decoded messages wait in a queue of `hwm` entries (a full queue
// stops receiving, and ZeroMQ's high-water marks push back to the sender). Every message is
// checked: two frames, size ≤ max_message_mb, a header and payload that decode, and a per-stream
// sequence number that follows the last one. A bad message becomes an ErrorReport naming the
// endpoint and stream:seq and the run goes on; duplicates are dropped, gaps are reported.
// The source ends after end-of-link from `producers` senders, or after timeout_s of silence.
//
// Parameters: endpoint (required), bind = true, hwm = 64, timeout_s = 60, producers = 1,
//             max_message_mb = 64
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <thread>

#include "nodes/node.hpp"

namespace pr {

class ZmqSource : public Source {
 public:
  explicit ZmqSource(const Params& p);
  ~ZmqSource() override;
  std::string name() const override { return "zmq_source"; }
  bool next(Envelope& out) override;

 private:
  void run();
  void deliver(Envelope e);
  void report(const std::string& where, const std::string& what);

  std::string endpoint_;
  bool bind_;
  int hwm_;
  double timeout_s_;
  int producers_;
  std::size_t max_bytes_;
  std::mutex m_;
  std::condition_variable cv_;
  std::deque<Envelope> queue_;
  bool done_ = false, stop_ = false;
  std::map<std::uint64_t, std::uint64_t> last_seq_;
  std::int64_t received_ = 0;
  std::thread thread_;
};

}  // namespace pr
