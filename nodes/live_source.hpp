#pragma once
// live_source — receives live devices over the live protocol (../shared/spec/live-protocol.md,
// nodes/live/protocol.hpp): binds a PULL socket, takes any number of clients (fan-in), and turns
// each live session into a stream of the graph, as a reader turns a recording into one.
//
// Output, per session: StreamInfo (at `hello`: dataset, recording = the stream id, world_up,
//   device_T_gaze = T_device_cpf, has_* from `has`), ObjectInfoBatch (`object_info`), PoseBatch,
//   GazeSampleBatch, HandBatch (device frame), ObjectStateBatch, BodyBatch, EventBatch (`event`,
//   source "live"), and EndOfStream (at `bye`, a new `hello` with seq 0, idle_s without a message,
//   or the end of the run) carrying the session's counters as live_source.<name>.
//   Header t_emit = the wall-clock ns (since the epoch) at which the message arrived; nodes pass it
//   on to what they emit from it, so the end of the graph knows when its decisive input came in.
// Without `has`, a hello means pose, gaze and hands (what Aria Gen 2 streams); a client that sends
// body, objects or events must say so (`has` decides which event detector runs: reach_detector).
// Rules, counted per stream (never fatal; the next message is taken):
//   messages before the stream's hello (before_hello), seq gaps (seq_gaps: messages the client
//   dropped), messages older than the newest seq (reordered), samples older than the newest of
//   their type (late_<type>, dropped), objects rows of an uid without object_info
//   (unknown_object_rows, dropped), malformed messages by kind (malformed_<kind>: multi_frame,
//   oversized, not_msgpack, not_a_map, missing_key, wrong_type, unequal_columns, not_finite,
//   unknown_type, bad_version, bad_stream, bad_value; a message without a usable stream id, or of
//   a new stream once max_streams are known (too_many_streams), is counted under
//   "(unidentified)"), and sample batches dropped because the graph fell behind
//   (overflows: more than `queue` envelopes waiting). Control messages are never dropped.
// At the end the per-stream totals are logged as a table; with counters=FILE they are also written
// as JSON (atomically), every 10 s during the session and at its end.
//
// Parameters: listen (required: tcp://*:5560, ipc:///tmp/pr-live), idle_s = 10, queue = 4096,
//   max_message_mb = 16, max_streams = 1024, counters = (file), progress_s = 0 (periodic line: streams, rates, drops,
//   lag), duration_s = 0 (end after this long; 0 = until stopped), stop_after = 0 (end once this
//   many sessions have ended and none is open; 0 = never), curve_key, curve_allow (CURVE server:
//   its NAME.key, the devices' .pub files), insecure = false (nodes/io/link_security.hpp)
// Example: primereach run "live_source listen=tcp://*:5560 ! gaze_projector ! reach_detector !
//          prime_detector ! event_log"
// Deviation from the spec: a message over 4 × max_message_mb (64 MiB by default) is refused by
// ZeroMQ itself, which drops the client's connection (it reconnects), so it is neither received
// nor counted; that keeps memory bounded. Up to there an oversized message is counted.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <thread>

#include "nodes/live/protocol.hpp"
#include "nodes/io/link_security.hpp"
#include "nodes/node.hpp"

namespace zmq {
class socket_t;
}

namespace pr {

class LiveSource : public Source {
 public:
  explicit LiveSource(const Params& p);
  ~LiveSource() override;
  std::string name() const override { return "live_source"; }
  bool next(Envelope& out) override;

  /// Ends every live_source of the process: open sessions are flushed, then next() returns false.
  /// Async-signal-safe (SIGINT/SIGTERM handlers call it).
  static void request_stop();
  static void reset_stop();  // for tests that run several sessions in one process

  /// Per-stream totals (summed over the stream's sessions).
  struct Counts {
    std::int64_t sessions = 0, messages = 0, seq_gaps = 0, reordered = 0, before_hello = 0, overflows = 0,
                 unknown_object_rows = 0, ended_by_idle = 0;
    std::map<std::string, std::int64_t> samples, late, malformed;
    void add(const Counts& o);
  };
  /// Totals so far by stream id ("(unidentified)" for messages without one). Thread-safe.
  std::map<std::string, Counts> counts() const;
  /// The endpoint actually bound (tcp://*:0 becomes the real port).
  std::string bound_endpoint() const;

 private:
  struct Session {
    bool open = false;
    StreamId sid = 0;
    std::uint64_t last_seq = 0;
    std::chrono::steady_clock::time_point last_message;
    std::map<std::string, TimeNs> newest;  // per sample type
    std::set<std::uint64_t> objects;       // uids announced by object_info
    TimeNs newest_any = 0;
    Counts counts;                         // this session (goes on its EndOfStream)
  };
  struct StreamState {
    Session session;
    Counts closed;  // sessions already ended, and messages outside any session
  };

  void run();
  void handle(const std::string& bytes, bool multi_frame, TimeNs wall_in);
  void handle_message(live::Message m, TimeNs wall_in);
  void open_session(const std::string& id, StreamState& st, const live::Hello& h, std::uint64_t seq, TimeNs wall_in);
  void close_session(const std::string& id, StreamState& st, TimeNs wall_in, bool idle);
  void count_malformed(const std::string& stream, const std::string& kind, const std::string& what, long long seq);
  /// Adds an envelope for the graph; sample batches are dropped (and counted) when the queue is full.
  void push(Envelope e, StreamState& st, bool droppable);
  void progress(bool last);
  void write_summary(bool log_table);

  std::string listen_;
  LinkSecurity security_;  // CURVE server (curve_key, curve_allow) or a plain link
  double idle_s_;
  std::size_t queue_max_;
  std::size_t max_bytes_;
  std::size_t max_streams_;
  bool known_stream(const std::string& stream);  // false (counted) for a new stream past max_streams_
  std::string counters_file_;
  double progress_s_, duration_s_;
  std::int64_t stop_after_;

  mutable std::mutex m_;
  std::condition_variable cv_;
  std::deque<Envelope> queue_;
  bool done_ = false, stop_ = false;
  std::string bound_;
  std::map<std::string, StreamState> streams_;  // by stream id; guarded by m_
  Counts unidentified_;
  StreamId next_sid_ = 1;
  std::int64_t sessions_ended_ = 0;
  // Progress bookkeeping (receiver thread only).
  std::int64_t messages_total_ = 0, samples_total_ = 0;
  std::int64_t prev_messages_ = 0, prev_samples_ = 0;
  std::chrono::steady_clock::time_point prev_t_ = std::chrono::steady_clock::now();
  zmq::socket_t* sock_ = nullptr;  // owned by the receiver thread
  std::thread thread_;
};

}  // namespace pr
