#include "graphs/registry.hpp"

#include <fmt/format.h>

#include "nodes/adt_reader.hpp"
#include "nodes/bvh_reader.hpp"
#include "nodes/dataset_writer.hpp"
#include "nodes/event_log.hpp"
#include "nodes/feature_encoder.hpp"
#include "nodes/gaze_csv_writer.hpp"
#include "nodes/gaze_projector.hpp"
#include "nodes/hdepic_reader.hpp"
#include "nodes/hot3d_reader.hpp"
#include "nodes/in_hand_detector.hpp"
#include "nodes/metrics.hpp"
#include "nodes/mixed_reader.hpp"
#include "nodes/mps_reader.hpp"
#include "nodes/prime_detector.hpp"
#include "nodes/reach_detector.hpp"
#include "nodes/sequence_cutter.hpp"
#include "nodes/tee.hpp"
#include "nodes/zmq_sink.hpp"
#include "nodes/zmq_source.hpp"
#include "nodes/live_source.hpp"
#include "nodes/live_publisher.hpp"

namespace pr {

Registry& Registry::mutable_instance() {
  static Registry r;
  return r;
}

const Registry& Registry::instance() { return mutable_instance(); }

namespace {

using enum MsgType;

// What each reader can emit (per format: what its files give; not every recording has all).
const KindSet kAdtOut{kStreamInfo, kObjectInfo, kPose, kGazeSample, kObjectState, kBody, kError, kEndOfStream};
const KindSet kMpsOut{kStreamInfo, kPose, kGazeSample, kHand, kError, kEndOfStream};
const KindSet kHot3dOut{kStreamInfo, kObjectInfo, kPose, kGazeSample, kObjectState, kHand, kError, kEndOfStream};
const KindSet kHdepicOut{kStreamInfo, kPose, kGazeSample, kEvent, kError, kEndOfStream};
const KindSet kBvhOut{kStreamInfo, kPose, kGazeSample, kBody, kError, kEndOfStream};
const KindSet kLiveOut{kStreamInfo, kObjectInfo, kPose,  kGazeSample, kHand,
                       kObjectState, kBody,     kEvent, kEndOfStream};

KindSet format_out(const std::string& format) {
  if (format == "adt") return kAdtOut;
  if (format == "mps") return kMpsOut;
  if (format == "hot3d") return kHot3dOut;
  if (format == "hdepic") return kHdepicOut;
  if (format == "bvh") return kBvhOut;
  return kAdtOut | kMpsOut | kHot3dOut | kHdepicOut | kBvhOut;
}

// Elements registered elsewhere (tee by its own add_node without ports, the generator by
// register_node in primereach-model): their ports, placement and example, filled in when their doc
// has none.
void fill_known(NodeDoc& d) {
  if (d.ports.known) return;
  if (d.name == "tee") {
    d.ports = Ports::node();
    if (d.example.empty())
      d.example = "adt_reader path=rec ! gaze_projector ! t: tee ! gaze_csv_writer file=g.csv "
                  "t. ! in_hand_detector ! prime_detector ! sequence_cutter ! dataset_writer out=ds";
  } else if (d.name == "generator") {
    d.ports = Ports::node().need({kSequence}).add({kGenerated});
    d.placement = Placement::kShared;
    if (d.example.empty())
      d.example = "adt_reader path=rec ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter ! "
                  "feature_encoder ! generator checkpoint=loc.pt dno_iters=32 ! metrics out=eval ! dataset_writer out=ds";
  }
}

}  // namespace

const NodeDoc* Registry::doc(const std::string& n) const {
  for (const auto& d : docs_)
    if (d.name == n) return &d;
  return nullptr;
}

void Registry::register_node(NodeDoc doc, NodeFactory factory) {
  Registry& r = mutable_instance();
  if (r.is_reader(doc.name) || r.is_link(doc.name) || r.is_node(doc.name))
    throw ConfigError(fmt::format("register_node: '{}' is already registered", doc.name));
  r.add_node(std::move(doc), std::move(factory));
}

void Registry::register_reader(NodeDoc doc, ReaderFactory factory) {
  Registry& r = mutable_instance();
  if (r.is_reader(doc.name) || r.is_link(doc.name) || r.is_node(doc.name))
    throw ConfigError(fmt::format("register_reader: '{}' is already registered", doc.name));
  r.add_reader(std::move(doc), std::move(factory));
}

void Registry::add_reader(NodeDoc d, ReaderFactory f) {
  d.kind = "reader";
  if (!d.ports.known) d.ports = Ports::emitting(KindSet::any());  // a user reader without port info
  readers_[d.name] = std::move(f);
  docs_.push_back(std::move(d));
}
void Registry::add_link(NodeDoc d, LinkFactory f) {
  d.kind = "source";
  if (!d.ports.known) d.ports = Ports::emitting(KindSet::any());
  links_[d.name] = std::move(f);
  docs_.push_back(std::move(d));
}
void Registry::add_node(NodeDoc d, NodeFactory f) {
  d.kind = "node";
  fill_known(d);
  nodes_[d.name] = std::move(f);
  docs_.push_back(std::move(d));
}

template <class T>
static NodeFactory factory() {
  return [](const Params& p) { return std::unique_ptr<Node>(new T(p)); };
}

Registry::Registry() {
  const auto not_if = [](const char* param, KindSet kinds) {
    return [param, kinds](const Params& p) { return p.flag(param, true) ? KindSet::any() : KindSet::any() - kinds; };
  };
  add_reader({"adt_reader", "", "Aria Digital Twin ground truth (and generated scenarios)", "files",
              kinds_text(kAdtOut) + " (per recording: what its files have)",
              {{"path", "required — comma list of sequence folders"},
               {"gaze", "eyegaze.csv — gaze file (else mps/eye_gaze/general_eye_gaze.csv)"},
               {"body", "true — read Skeleton_*.json: true | false"},
               {"dataset", "from metadata.json — dataset name (adt, or generated for primereach scenes)"}},
              Placement::kPerStream,
              "adt_reader path=rec ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter ! "
              "feature_encoder ! dataset_writer out=ds",
              Ports::emitting(kAdtOut).narrowed_by(not_if("body", {kBody}))},
             open_adt);
  add_reader({"mps_reader", "", "Project Aria MPS output folders (no objects, no body: gaze, trajectory, wrists)",
              "files", kinds_text(kMpsOut) + " (HandBatch in the device frame)",
              {{"path", "required — comma list of MPS folders"},
               {"gaze", "eye_gaze/<first found> — gaze file, relative to the folder or absolute"},
               {"trajectory", "trajectory/closed_loop_trajectory.csv — or slam/"},
               {"hands", "true — read hand_tracking/wrist_and_palm_poses.csv: true | false"},
               {"dataset", "mps"}},
              Placement::kPerStream, "mps_reader path=mps_sample ! gaze_projector ! gaze_csv_writer file=rays.csv",
              Ports::emitting(kMpsOut).narrowed_by(not_if("hands", {kHand}))},
             open_mps);
  add_reader({"hot3d_reader", "", "HOT3D Aria sequences (GT clock aligned to MPS device time)", "files",
              kinds_text(kHot3dOut) + " (wrists as HandBatch, no body)",
              {{"path", "required — comma list of sequence folders"},
               {"object_library", "<folder>/object_library, else ../object_library — instance.json's folder"},
               {"time_offset_ns", "estimated — device minus time-code clock"},
               {"dataset", "hot3d"}},
              Placement::kPerStream,
              "hot3d_reader path=P0003 ! gaze_projector ! in_hand_detector hands=hands ! prime_detector ! "
              "sequence_cutter ! feature_encoder ! dataset_writer out=ds",
              Ports::emitting(kHot3dOut)},
             open_hot3d);
  add_reader({"hdepic_reader", "", "HD-EPIC annotations (+ per-video MPS gaze when present)", "files",
              kinds_text(kHdepicOut) + " (its own pick/put events; no body)",
              {{"path", "required — bundle folder or assoc_info.json (comma list: several bundles)"},
               {"window_s", "10 — s, put window: window_start = max(t_put - window_s, t_pick)"},
               {"use_priming_info", "true — apply eye-gaze-priming/priming_info.json when present: true | false"}},
              Placement::kPerStream,
              "hdepic_reader path=hd-epic ! gaze_projector ! prime_detector ! sequence_cutter ! feature_encoder ! "
              "dataset_writer out=ds",
              Ports::emitting(kHdepicOut)},
             open_hdepic);
  add_reader({"bvh_reader", "", "BVH motion capture (Bandai-Namco, CMU): head pose as camera, head forward as gaze",
              "files", kinds_text(kBvhOut),
              {{"path", "required — comma list of .bvh files or folders"},
               {"scale", "detected — metres per BVH unit (Bandai 0.01, CMU 0.056444)"}},
              Placement::kPerStream,
              "bvh_reader path=mocap/cmu ! gaze_projector ! reach_detector ! prime_detector ! sequence_cutter ! "
              "feature_encoder ! dataset_writer out=ds",
              Ports::emitting(kBvhOut)},
             open_bvh);
  add_reader({"mixed_reader", "", "recordings of several formats, each path as FORMAT:PATH", "files",
              "what each format's reader emits (the union over the formats in path)",
              {{"path", "required — comma list of adt:|hot3d:|mps:|hdepic:|bvh: + path"}},
              Placement::kPerStream,
              "mixed_reader path=adt:rec,bvh:walk.bvh ! gaze_projector ! in_hand_detector ! "
              "reach_detector bodies_only=true ! prime_detector ! sequence_cutter ! feature_encoder ! dataset_writer out=ds",
              Ports::emitting(format_out("")).narrowed_by([](const Params& p) {
                KindSet k;
                for (const auto& entry : p.list("path")) k |= format_out(split_format_prefix(entry).first);
                return k;
              })},
             open_mixed);
  add_link({"zmq_source", "", "receives a graph edge from another process (PULL)", "network",
            "any (the sending graph's messages)",
            {{"endpoint", "required — e.g. tcp://127.0.0.1:5555"},
             {"bind", "true — bind (else connect)"},
             {"hwm", "64 — receive high-water mark"},
             {"timeout_s", "60 — give up after this long without a message"},
             {"producers", "1 — senders (fan-in) whose end-of-link ends the stream"},
             {"peer_timeout_s", "10 — a sender silent this long without its end of link is dead (fatal)"},
             {"max_message_mb", "64 — larger messages are rejected"},
             {"curve_key", "(none) — CURVE: this receiver's key pair, NAME.key (primereach keys generate)"},
             {"curve_allow", "(none) — CURVE: the clients allowed in, a NAME.pub or a folder of them"},
             {"insecure", "false — allow a plain tcp link that can leave this machine"}},
            Placement::kPerStream,
            "zmq_source endpoint=tcp://*:5555 curve_key=keys/recv.key curve_allow=keys/senders ! sequence_cutter ! "
            "feature_encoder ! dataset_writer out=ds",
            Ports::emitting(KindSet::any())},
           [](const Params& p) { return std::unique_ptr<Source>(new ZmqSource(p)); });
  add_link({"live_source", "", "live devices over the live protocol (PULL, fan-in): one stream per session",
            "network (../shared/spec/live-protocol.md)",
            "StreamInfo, ObjectInfoBatch, PoseBatch, GazeSampleBatch, HandBatch(device), ObjectStateBatch, BodyBatch, "
            "EventBatch, EndOfStream (with the session's counters)",
            {{"listen", "required — e.g. tcp://*:5560 or ipc:///tmp/pr-live"},
             {"idle_s", "10 — a stream silent this long is ended as if by bye"},
             {"queue", "4096 — envelopes waiting for the graph; beyond, sample batches are dropped (overflows)"},
             {"max_message_mb", "16 — larger messages are counted (oversized) and dropped"},
             {"max_streams", "1024 — streams one receiver keeps; a new one beyond is refused (too_many_streams)"},
             {"counters", "(none) — write the per-stream counters as JSON here at the end"},
             {"progress_s", "0 — a progress line this often: streams, rates, drops, lag"},
             {"duration_s", "0 — end after this long (0: until SIGINT/SIGTERM)"},
             {"stop_after", "0 — end once this many sessions have ended and none is open"},
             {"curve_key", "(none) — CURVE: this receiver's key pair, NAME.key (primereach keys generate)"},
             {"curve_allow", "(none) — CURVE: the clients allowed in, a NAME.pub or a folder of them"},
             {"insecure", "false — allow a plain tcp link that can leave this machine"}},
            Placement::kPerStream,
            "live_source listen=tcp://*:5560 curve_key=keys/recv.key curve_allow=keys/devices ! gaze_projector ! reach_detector ! "
            "prime_detector ! event_log",
            Ports::emitting(kLiveOut)},
           [](const Params& p) { return std::unique_ptr<Source>(new LiveSource(p)); });
  add_node({"tee", "", "every message to every branch (names a fork: branches start from NAME.)", "anything",
            "the same, to each successor", {}},
           factory<Tee>());
  add_node({"gaze_projector", "", "eye gaze in the gaze frame -> world gaze rays (paper Eq. 1)",
            "PoseBatch, GazeSampleBatch, HandBatch(device)", "GazeRayBatch, HandBatch(world), the rest",
            {{"max_gap_s", "0.5 — s, samples in a longer trajectory gap are dropped"},
             {"max_pending_s", "5 — s a sample waits for a pose at or after it"},
             {"pose_history_s", "2 — s a sample may lag the trajectory rows that bracket it"}},
            Placement::kPerStream, "mps_reader path=rec ! gaze_projector ! gaze_csv_writer file=rays.csv",
            Ports::node().need({kPose}).need({kGazeSample, kHand}).add({kGazeRay}).drop({kGazeSample})},
           factory<GazeProjector>());
  add_node({"in_hand_detector", "", "pick/put events from objects and hands (HOT3D/ADT rule): one pick and one put per carry",
            "ObjectInfoBatch, ObjectStateBatch, BodyBatch or HandBatch(world)", "EventBatch, the rest",
            {{"hand_threshold_m", "0.15 — m, a hand point this near an object is near it"},
             {"distance", "center — to the object's center | box"},
             {"speed_threshold", "0.05 — m/s, moving above this"},
             {"angular_threshold", "0.3 — rad/s, or turning above this"},
             {"search_s", "1 — s, an onset/offset within this of a start/stop makes it a pick/put"},
             {"hands", "auto — auto | body | hands: which hand points"},
             {"same_frame_s", "0.005 — s, rows closer than this are one frame"},
             {"max_hand_lag_s", "30 — s object frames wait for hand data, then count as no hand"}},
            Placement::kPerStream,
            "hot3d_reader path=P0003 ! gaze_projector ! in_hand_detector hands=hands ! prime_detector ! event_log",
            // Any of what it handles is enough to run: a stream with hands but no objects (Aria MPS) or
            // objects but no hands is silent, not wrong, so those are warnings.
            Ports::node()
                .need({kObjectState, kBody, kHand})
                .want({kObjectState}, "it finds no events")
                .want({kBody, kHand}, "it finds no events")
                .add({kEvent})},
           factory<InHandDetector>());
  add_node({"reach_detector", "", "pick events where a wrist comes to rest after a reach (mocap or live hands, no objects)",
            "BodyBatch or world HandBatch", "EventBatch, the rest",
            {{"reach_speed", "0.4 — m/s, speed that marks a reach"},
             {"rest_speed", "0.1 — m/s, below this the wrist is at rest"},
             {"rest_hold_s", "0.2 — s the rest must hold"},
             {"min_reach_m", "0.2 — m, wrist displacement from the last rest"},
             {"min_body_dist_m", "0.3 — m, horizontal wrist-pelvis distance"},
             {"above_pelvis_m", "0.25 — m, or the wrist this far above the pelvis"},
             {"debounce_s", "1 — s, minimum gap between events of one wrist"},
             {"smooth_frames", "5 — samples in the speed window (>= 2)"},
             {"max_gap_s", "0.5 — s, a larger gap between body samples restarts detection"},
             {"head_to_pelvis_m", "0.65 — m, hands only: the pelvis this far below the device"},
             {"bodies_only", "false — only streams with a body (curate of mixed formats)"}},
            Placement::kPerStream,
            "bvh_reader path=walk.bvh ! gaze_projector ! reach_detector ! prime_detector ! event_log",
            Ports::node().need({kBody, kHand}).add({kEvent})},
           factory<ReachDetector>());
  add_node({"prime_detector", "", "prime time t_p: slab test + 5 cm near miss in [t_e - w, t_e]",
            "GazeRayBatch, EventBatch", "Prime or Discard per event, the rest",
            {{"window_s", "10 — s, the prime window w: [t_e - w, t_e]"},
             {"near_miss_m", "0.05 — m, a ray this near the target (in front) primes it"},
             {"margin_s", "5 — s of rays kept beyond the window"},
             {"use_annotated", "true — use an event's dataset prime (HD-EPIC priming_info): true | false"}},
            Placement::kPerStream,
            "adt_reader path=rec ! gaze_projector ! in_hand_detector ! prime_detector window_s=10 ! "
            "event_log kinds=prime,discard",
            Ports::node().need({kGazeRay}).need({kEvent}).add({kPrime, kDiscard})},
           factory<PrimeDetector>());
  add_node({"sequence_cutter", "", "20-fps body frames of [t_p - 2 s, t_e], movement filter",
            "BodyBatch, Prime", "Sequence or Discard per prime, the rest",
            {{"fps", "20 — frames per second of the cut"},
             {"lead_s", "2 — s of motion before t_p"},
             {"min_movement_m", "0.2 — m, movement filter: some joint moves this much"},
             {"max_gap_s", "0.25 — s, a longer gap in the body samples drops the sequence"},
             {"keep_s", "20 — s of body samples kept for primes still to come"}},
            Placement::kPerStream,
            "adt_reader path=rec ! gaze_projector ! in_hand_detector ! prime_detector ! "
            "sequence_cutter min_movement_m=0.2 ! dataset_writer out=ds",
            // Without a body (HD-EPIC, MPS) it still cuts each prime: a sequence with no frames.
            Ports::node()
                .need({kPrime})
                .want({kBody}, "its sequences have no frames (n_frames 0, no joints)")
                .add({kSequence, kDiscard})},
           factory<SequenceCutter>());
  add_node({"feature_encoder", "", "canonical frame, 263-dim HumanML3D features and the P&R conditions per sequence",
            "Sequence", "Sequence (canonical, with features and conditions), the rest",
            {{"retarget", "false — HumanML3D uniform skeleton first: true | false"},
             {"fix_facing_bug", "false — HumanML3D's legacy IK facing: true | false"}},
            Placement::kPerStream,
            "adt_reader path=rec ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter ! "
            "feature_encoder ! dataset_writer out=ds",
            Ports::node().need({kSequence})},
           factory<FeatureEncoder>());
  add_node({"gaze_csv_writer", "", "writes world gaze rays as CSV (t_s,ox,oy,oz,dx,dy,dz,depth_m)",
            "GazeRayBatch", "everything (pass-through)", {{"file", "required — {recording} is replaced"}},
            Placement::kPerStream,
            "adt_reader path=rec ! gaze_projector ! gaze_csv_writer file=gaze-{recording}.csv",
            Ports::node().need({kGazeRay})},
           factory<GazeCsvWriter>());
  add_node({"dataset_writer", "", "writes index.json, joints/<id>.npy, stats.json (shared by all streams)",
            "Sequence, Discard, ErrorReport, EndOfStream", "nothing",
            {{"out", "required — dataset folder"}, {"split_seed", "0"}, {"train_fraction", "0.7"}, {"print", "true"},
             {"live", "false — write into out as sequences complete (journal.jsonl); resumes on restart"},
             {"index_every", "20 — live: rewrite index.json after this many new sequences (0: off)"},
             {"index_interval_s", "5 — live: ... or after this many seconds with changes (0: off)"},
             {"feature_stats", "false — also write feature_stats.json (exact per-recording accumulators, for merge)"}},
            Placement::kShared,
            "adt_reader path=rec ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter ! "
            "feature_encoder ! dataset_writer out=ds split_seed=0",
            Ports::sink().need({kSequence, kDiscard})},
           factory<DatasetWriter>());
  add_node({"metrics", "", "the paper's six metrics per sequence and dataset, tables (shared by all streams)",
            "StreamInfo, Sequence (canonical), GeneratedSequence", "everything (pass-through); on finish the results folder",
            {{"out", "required — results folder"}, {"pred", "predictions folder: <id>.npy (N,22,3)"},
             {"method", "pred's folder name"}, {"condition", "unspecified — table block"},
             {"split", "test — test | all"}, {"theta0", "auto — degrees, or fitted on the training gaze"},
             {"split_seed", "0"}, {"train_fraction", "0.7"}, {"delta", "0.25"}, {"sigma", "1.0"}, {"tau", "0.1"},
             {"require_onset", "false"}, {"reach", "0.10"}, {"loc_err", "0.5"}, {"print", "true"}},
            Placement::kShared,
            "adt_reader path=rec ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter ! "
            "feature_encoder ! metrics out=eval ! dataset_writer out=ds",
            Ports::node().need({kSequence})},
           factory<MetricsNode>());
  add_node({"live_publisher", "", "every event, prime, discard and sequence as it happens: PUB (msgpack) and/or JSON lines",
            "EventBatch, Prime, Discard, Sequence", "everything (pass-through)",
            {{"publish", "(none) — PUB endpoint to bind, e.g. tcp://*:5561 (docs/live-output.md)"},
             {"jsonl", "(none) — JSON-lines file, appended"},
             {"curve_key", "(none) — CURVE: this publisher's key pair, NAME.key (primereach keys generate)"},
             {"curve_allow", "(none) — CURVE: the subscribers allowed in, a NAME.pub or a folder of them"},
             {"insecure", "false — allow a plain tcp link that can leave this machine"}},
            Placement::kShared,
            "live_source listen=tcp://*:5560 ! gaze_projector ! in_hand_detector ! reach_detector ! prime_detector ! "
            "sequence_cutter ! feature_encoder ! live_publisher publish=tcp://*:5561 ! dataset_writer out=ds live=true",
            Ports::node().need({kEvent, kPrime, kDiscard, kSequence})},
           factory<LivePublisher>());
  add_node({"event_log", "", "events, primes, discards, sequences, errors as JSON lines (stdout or file)",
            "EventBatch, Prime, Discard, Sequence, GeneratedSequence, ErrorReport", "everything (pass-through)",
            {{"file", "- (stdout)"},
             {"kinds", "event,prime,discard,sequence,generated,error — comma list of those"}},
            Placement::kPerStream,
            "adt_reader path=rec ! gaze_projector ! in_hand_detector ! prime_detector ! event_log file=events.jsonl",
            Ports::node().want({kEvent, kPrime, kDiscard, kSequence, kGenerated}, "it logs only errors")},
           factory<EventLog>());
  add_node({"zmq_sink", "", "sends everything to another process (PUSH), with back-pressure", "any", "nothing",
            {{"endpoint", "required — e.g. tcp://127.0.0.1:5555"},
             {"bind", "false — connect (else bind)"},
             {"hwm", "64 — send high-water mark"},
             {"timeout_s", "30 — a peer that takes nothing this long is unreachable"},
             {"name", "HOST:PID — how the receiver names this sender"},
             {"heartbeat_s", "1 — heartbeat while there is nothing to send (0: none)"},
             {"curve_key", "(none) — CURVE: this sender's key pair, NAME.key (primereach keys generate)"},
             {"curve_server", "(none) — CURVE: the receiver's public key, NAME.pub"},
             {"insecure", "false — allow a plain tcp link that can leave this machine"}},
            Placement::kShared,
            "adt_reader path=rec ! gaze_projector ! in_hand_detector ! prime_detector ! zmq_sink endpoint=tcp://recv:5555 "
            "curve_key=keys/m1.key curve_server=keys/recv.pub",
            Ports::sink()},
           factory<ZmqSink>());
}

std::vector<Recording> Registry::open(const std::string& n, const Params& p) const { return readers_.at(n)(p); }
std::unique_ptr<Source> Registry::open_link(const std::string& n, const Params& p) const { return links_.at(n)(p); }
std::unique_ptr<Node> Registry::make(const std::string& n, const Params& p) const { return nodes_.at(n)(p); }

void Registry::check_known(const std::string& n, std::size_t position) const {
  if (is_reader(n) || is_link(n) || is_node(n)) return;
  std::string known;
  for (const auto& d : docs_) known += (known.empty() ? "" : ", ") + d.name;
  throw ConfigError(fmt::format("element {}: unknown node '{}' (known: {})", position, n, known));
}

}  // namespace pr
