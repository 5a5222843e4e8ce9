#pragma once
// zmq_source — the receiving end of a graph edge that crosses processes (PULL), from one or
// several senders (fan-in: several `curate --send` processes into one `curate --receive`).
//
// Output: the sending graphs' envelopes, stream by stream, as each sender sent them, plus this
// node's ErrorReports (stream 0). Senders are told apart by the link id in header field 7 (wire:
// messages/codec.hpp, "zmq links"; nodes/zmq_sink.hpp); messages without one are an anonymous
// sender (a raw socket), counted as one sender. Each sender numbers its own streams, so streams
// are remapped: (sender, stream) keeps the sender's stream id when no other sender has used it,
// else gets a fresh one (from 2^40 up); stream 0 stays 0. Downstream output does not depend on
// the ids (dataset_writer sorts by (dataset, recording)); which sender gets which id depends on
// arrival order.
// One thread owns the socket; decoded messages wait in a queue of `hwm` entries (a full queue
// stops receiving, and ZeroMQ's high-water marks push back to the senders). Every message is
// checked: two frames, size ≤ max_message_mb, a header and payload that decode, and a sequence
// number, per sender and stream, that follows the last one. A bad message becomes an ErrorReport
// naming the endpoint, the sender and its stream:seq, and the run goes on; duplicates are dropped,
// gaps are reported. A sender's end of link carries how many envelopes it sent; a different count
// received is reported (not fatal, like a gap).
//
// The end: once `producers` senders have sent their end of link and no sender that was seen is
// still open (one more than `producers` is waited for, with a warning). Each end is logged:
//   zmq_source tcp://*:5555: end of link from s2 (2 of 3 senders, 1841 messages)
// A sender that said hello with heartbeats and is then silent for peer_timeout_s — counted only
// while this node is listening, not while it waits for the graph to take its queue — without an
// end of link is dead: a fatal ErrorReport naming it (name, host:pid, endpoint, its last
// stream:seq, the recordings it had begun and not ended) and the source ends at once, without
// waiting for it or the others (the run has failed; dataset_writer then publishes nothing). With
// no message at all for timeout_s (senders that never connect, anonymous senders gone quiet)
// the source gives up: fatal when fewer than `producers` senders had ended. A socket that cannot
// bind (or connect) is fatal too.
//
// Counters (logged at the end): messages received, senders seen / ended / dead.
// Example: primereach curate --receive tcp://*:5555 --senders 3 --sender-timeout 10 --out ds
//          → zmq_source endpoint=tcp://*:5555 producers=3 peer_timeout_s=10
//
// Parameters: endpoint (required), bind = true, hwm = 64, timeout_s = 60, producers = 1,
//             peer_timeout_s = 10, max_message_mb = 64,
//             curve_key, curve_allow (CURVE server: its NAME.key, the clients' .pub files), insecure =
//             false (a plain tcp link that can leave the machine is refused without it:
//             nodes/io/link_security.hpp)
#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include "nodes/io/link_security.hpp"
#include "nodes/node.hpp"

namespace pr {

class ZmqSource : public Source {
 public:
  explicit ZmqSource(const Params& p);
  ~ZmqSource() override;
  std::string name() const override { return "zmq_source"; }
  bool next(Envelope& out) override;

 private:
  /// One sending process (one zmq_sink), by its link id.
  struct Sender {
    std::string name;            // from its hello; else "anonymous sender" / "link <id>"
    std::string host;
    std::int64_t pid = 0;
    double heartbeat_s = 0;      // from its hello; 0: never declared dead (no heartbeats)
    bool hello = false, ended = false, dead = false;
    double last_heard = 0;       // on the listening clock
    std::int64_t messages = 0;   // envelopes received (not control messages, not its end)
    bool any = false;
    StreamId last_stream = 0;
    std::uint64_t last_seq = 0;
    std::map<StreamId, std::uint64_t> last_seq_by_stream;
    std::map<StreamId, std::string> open;  // its stream id → "dataset/recording", begun, not ended
    std::int64_t recordings_ended = 0;
  };

  void run();
  void deliver(Envelope e);
  void report(const std::string& where, const std::string& what, bool fatal = false);
  Sender& sender_for(std::uint64_t link);
  StreamId remap(std::uint64_t link, StreamId stream);
  std::string label(const Sender& s) const;
  std::string death_notice(const Sender& s, double silent_s) const;

  std::string endpoint_;
  LinkSecurity security_;  // CURVE server (curve_key, curve_allow) or a plain link
  bool bind_;
  int hwm_;
  double timeout_s_;
  int producers_;
  double peer_timeout_s_;
  std::size_t max_bytes_;
  std::mutex m_;
  std::condition_variable cv_;
  std::deque<Envelope> queue_;
  bool done_ = false, stop_ = false;
  std::int64_t received_ = 0;
  // The run thread's own state.
  std::map<std::uint64_t, Sender> senders_;
  std::map<std::pair<std::uint64_t, StreamId>, StreamId> remap_;
  std::set<StreamId> used_streams_;
  StreamId next_fresh_ = StreamId{1} << 40;
  int ended_ = 0;
  double listening_ = 0;  // seconds this node has spent listening (the clock of peer_timeout_s)
  std::chrono::steady_clock::time_point tick_;
  std::thread thread_;
};

}  // namespace pr
