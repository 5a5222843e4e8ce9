#pragma once
// Replay: plays recordings as live protocol clients (../shared/spec/live-protocol.md), paced by
// their capture times — `primereach replay` and the in-process streams of `primereach bench live`.
//
// Contract
//  - ReplayPlan turns one recording (a RecordingOpener, reopened for each --loop) into the
//    messages one headset would send, lazily: the reader's sources are merged and consumed as the
//    plan is read, so memory holds about one reader batch span (0.5 s) plus one batch period of
//    samples, whatever the recording's length.
//  - Order: hello (seq 0), object_info for every object of the catalogue, the sample messages,
//    bye; seq +1 per message. A message dropped by `drop` keeps its seq (the receiver sees a gap).
//  - Without a profile every sample the reader yields is sent with its value and timestamp
//    unchanged (encode() turns gaze directions into yaw/pitch), regrouped per type into batches
//    of `batch_ms` of device time on a grid starting at the stream's first sample; an EventBatch
//    event becomes one `event` message. Hands the reader gives in the world frame (HOT3D) are put
//    into the device frame with the recording's pose at their time (the protocol's hands are
//    device-frame), with the gaze projector's rule (slerp between bracketing poses); hands with no
//    pose to map them are dropped and counted (hands_without_pose).
//  - Sample messages come in device-time order of their last sample (ties: pose, gaze, hands,
//    objects, body, event), so a message never holds a sample older than one already planned of
//    its type.
//  - Profile "gen2" (Aria Gen 2 live): eye gaze 30 Hz, VIO pose 10 Hz, hands 10 Hz, batches of
//    100 ms. Resampling picks, for each tick t0 + k/rate, the recorded sample nearest the tick and
//    sends it with its own timestamp and value (no interpolation; a sample is sent at most once,
//    so a source slower than the rate keeps its own rate; a sample is decided as soon as no later
//    one could be nearer its tick, so a source that stops early holds nothing back). Hands go in
//    the device frame: the recording's hands, or without hands the body's wrists (joints 20 left,
//    21 right, palm = wrist, conf 1), mapped with the full-rate recorded pose at the sample's
//    time. No objects, no body, no events; has = [pose, gaze, hands]; device "aria-gen2".
//  - Pacing: a sample message is due `pace_s` seconds after the stream starts (÷ speed), pace_s
//    being its last sample's device time minus the first one's, except that device-time gaps longer
//    than `max_gap_s` count as max_gap_s (ADT's static objects are stamped 0 and the rest hours
//    later; a receiver ends a stream silent for 10 s). --jitter delays a sample message's send by
//    U[0, jitter_ms] after its seq is assigned, so the receiver sees reordering and late samples.
//  - --loop N plays the recording N times in one stream: loop k's times are shifted by k × (the
//    first pass's sensor time span + 1 s); rows stamped before the pass's first sensor sample
//    (static objects) are moved to the loop's start so that times never go back.
//  - ReplayStream sends one plan on its own PUSH socket (connect; sndhwm; every send ZMQ_DONTWAIT:
//    EAGAIN is counted as could_not_send, never waited for), then bye, and closes with a linger so
//    queued messages drain. run() returns when done or when `stop` turns true (it then sends bye).
#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "nodes/live/protocol.hpp"
#include "nodes/node.hpp"

namespace pr::live {

struct ReplayOptions {
  std::string profile;       // "" (as recorded) or "gen2"
  double speed = 1.0;        // device seconds per wall second; 0 = as fast as possible
  double batch_ms = 100;     // batch period without a profile (gen2: always 100)
  double drop = 0;           // probability that a sample message is dropped at the source
  double jitter_ms = 0;      // each sample message's send is delayed by U[0, jitter_ms]
  int loop = 1;              // plays of the recording, back to back in one stream
  std::uint64_t seed = 1;    // drop and jitter draws (mixed with the stream id)
  double max_gap_s = 1.0;    // pacing: longer device-time gaps are played this long
  int sndhwm = 10000;        // messages queued towards the receiver before sends fail
  int linger_ms = 5000;      // how long closing waits for queued messages to drain
  double progress_s = 10;    // progress log period in seconds (0: none)
};

/// Throws ConfigError naming the option if a value is out of range.
void check(const ReplayOptions& o);

/// Opens one recording; called again for each further loop.
using RecordingOpener = std::function<Recording()>;

/// A message of the plan with its timing.
struct PlannedMessage {
  Message msg;
  TimeNs t_last = kNoTime;   // device time of its last sample (kNoTime for hello/object_info/bye)
  std::size_t samples = 0;   // samples it carries (an event: 1)
  double pace_s = 0;         // due this long after the stream's start, at speed 1
  double jitter_s = 0;       // extra delay of its send
  bool dropped = false;      // --drop: not sent, seq still consumed
  bool is_sample() const;    // pose, gaze, hands, objects, body or event
};

/// Counters of one stream.
struct ReplayCounts {
  std::string stream, recording;
  std::int64_t messages_planned = 0;  // seq numbers used, bye included
  std::int64_t messages_sent = 0;     // handed to ZeroMQ
  std::int64_t dropped = 0;           // by --drop
  std::int64_t could_not_send = 0;    // EAGAIN (queue towards the receiver full)
  std::map<std::string, std::int64_t> samples_sent;     // by type
  std::map<std::string, std::int64_t> samples_planned;  // by type, dropped ones included
  std::int64_t reader_errors = 0;       // ErrorReports of the reader (bad rows, skipped)
  std::int64_t hands_without_pose = 0;  // world-frame hands that could not be mapped to the device
  int loops_done = 0;
  TimeNs first_t = kNoTime, last_t = kNoTime;  // device time of the first and last planned sample
  double wall_s = 0;
  bool stopped = false;     // ended by the stop flag
  std::string error;        // what ended the stream early, if anything did
};

nlohmann::json to_json(const ReplayCounts& c);

class ReplayPlan {
 public:
  ReplayPlan(RecordingOpener open, std::string stream, ReplayOptions options);
  ~ReplayPlan();
  ReplayPlan(const ReplayPlan&) = delete;
  ReplayPlan& operator=(const ReplayPlan&) = delete;

  /// The next message (hello first, bye last); false after bye. Throws what the reader throws.
  bool next(PlannedMessage& out);
  /// Ends the plan now: the next message is bye (with the next seq).
  void finish_early();
  const ReplayCounts& counts() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The whole plan of a (small) recording — for tests and tools; a long one wants ReplayPlan.
std::vector<PlannedMessage> plan_messages(RecordingOpener open, const std::string& stream, const ReplayOptions& o);

/// Plays one plan on one PUSH socket connected to `endpoint`.
class ReplayStream {
 public:
  ReplayStream(RecordingOpener open, std::string stream, std::string endpoint, ReplayOptions options);
  /// Sends the plan paced, then bye; returns its counters. `stop` ends it early (bye is still
  /// sent). A bad endpoint or reader error ends it with counts.error set (bye sent if possible).
  ReplayCounts run(const std::atomic<bool>& stop);

 private:
  RecordingOpener open_;
  std::string stream_, endpoint_;
  ReplayOptions options_;
};

/// A recording id made a valid stream id: characters outside [A-Za-z0-9._-] become '_', at most
/// 128 characters, "stream" if nothing is left.
std::string sanitise_stream_id(std::string_view id);

/// Stream ids for recordings: sanitised ids, made unique with -2, -3, ...; or, when `given` is
/// set, `given` for one recording and given-1, given-2, ... for several. Throws ConfigError if
/// `given` is not a valid stream id (or too long for the suffix).
std::vector<std::string> stream_ids(const std::vector<std::string>& recording_ids, const std::string& given = {});

/// One recording to replay: its id and an opener (the first call hands over the recording opened
/// while listing, later calls reopen it).
struct ReplaySource {
  std::string recording;
  RecordingOpener open;
};

/// Opens a reader by name with parameters (Registry::instance().open in the app; this library
/// sits below the registry).
using ReaderOpen = std::function<std::vector<Recording>(const std::string& reader, const Params& params)>;

/// The recordings of `format` (adt, mps, hot3d, bvh) at `paths`, each opened through `open_reader`
/// with path= and `extra` parameters. Throws ConfigError for an unknown format or path.
std::vector<ReplaySource> replay_sources(const ReaderOpen& open_reader, const std::string& format,
                                         const std::vector<std::string>& paths, const Params& extra = {});

}  // namespace pr::live
