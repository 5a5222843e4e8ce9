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
#include "nodes/mps_reader.hpp"
#include "nodes/prime_detector.hpp"
#include "nodes/reach_detector.hpp"
#include "nodes/sequence_cutter.hpp"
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
  readers_[d.name] = std::move(f);
  docs_.push_back(std::move(d));
}
void Registry::add_link(NodeDoc d, LinkFactory f) {
  d.kind = "source";
  links_[d.name] = std::move(f);
  docs_.push_back(std::move(d));
}
void Registry::add_node(NodeDoc d, NodeFactory f) {
  d.kind = "node";
  nodes_[d.name] = std::move(f);
  docs_.push_back(std::move(d));
}

template <class T>
static NodeFactory factory() {
  return [](const Params& p) { return std::unique_ptr<Node>(new T(p)); };
}

Registry::Registry() {
  const std::string recording_out =
      "StreamInfo, ObjectInfoBatch, PoseBatch, GazeSampleBatch, ObjectStateBatch, BodyBatch, HandBatch, "
      "EventBatch, ErrorReport, EndOfStream";
  add_reader({"adt_reader", "", "Aria Digital Twin ground truth (and generated scenarios)", "files", recording_out,
              {{"path", "required — comma list of sequence folders"},
               {"gaze", "eyegaze.csv — gaze file"},
               {"body", "true — read Skeleton_*.json"},
               {"dataset", "from metadata.json — dataset name"}}},
             open_adt);
  add_reader({"mps_reader", "", "Project Aria MPS output folders", "files", recording_out,
              {{"path", "required — comma list of MPS folders"},
               {"gaze", "eye_gaze/<first found> — gaze file"},
               {"trajectory", "trajectory/closed_loop_trajectory.csv"},
               {"hands", "true — read wrist_and_palm_poses.csv"},
               {"dataset", "mps"}}},
             open_mps);
  add_reader({"hot3d_reader", "", "HOT3D Aria sequences (GT clock aligned to MPS device time)", "files", recording_out,
              {{"path", "required — comma list of sequence folders"},
               {"object_library", "../object_library"},
               {"time_offset_ns", "estimated — device minus time-code clock"},
               {"dataset", "hot3d"}}},
             open_hot3d);
  add_reader({"hdepic_reader", "", "HD-EPIC annotations (+ per-video MPS gaze when present)", "files", recording_out,
              {{"path", "required — bundle folder or assoc_info.json"},
               {"window_s", "10 — put window rule"},
               {"use_priming_info", "true"}}},
             open_hdepic);
  add_reader({"bvh_reader", "", "BVH motion capture (Bandai-Namco, CMU): head pose as camera, head forward as gaze",
              "files", "StreamInfo, PoseBatch, GazeSampleBatch, BodyBatch, ErrorReport, EndOfStream",
              {{"path", "required — comma list of .bvh files or folders"},
               {"scale", "detected — metres per BVH unit (Bandai 0.01, CMU 0.056444)"}}},
             open_bvh);
  add_link({"zmq_source", "", "receives a graph edge from another process (PULL)", "network",
            "any (the sending graph's messages)",
            {{"endpoint", "required — e.g. tcp://127.0.0.1:5555"},
             {"bind", "true — bind (else connect)"},
             {"hwm", "64 — receive high-water mark"},
             {"timeout_s", "60 — give up after this long without a message"},
             {"producers", "1 — senders whose end-of-link ends the stream"},
             {"max_message_mb", "64 — larger messages are rejected"}}},
           [](const Params& p) { return std::unique_ptr<Source>(new ZmqSource(p)); });
  add_link({"live_source", "", "live devices over the live protocol (PULL, fan-in): one stream per session",
            "network (../shared/spec/live-protocol.md)",
            "StreamInfo, ObjectInfoBatch, PoseBatch, GazeSampleBatch, HandBatch(device), ObjectStateBatch, BodyBatch, "
            "EventBatch, EndOfStream (with the session's counters)",
            {{"listen", "required — e.g. tcp://*:5560 or ipc:///tmp/pr-live"},
             {"idle_s", "10 — a stream silent this long is ended as if by bye"},
             {"queue", "4096 — envelopes waiting for the graph; beyond, sample batches are dropped (overflows)"},
             {"max_message_mb", "16 — larger messages are counted (oversized) and dropped"},
             {"counters", "(none) — write the per-stream counters as JSON here at the end"},
             {"progress_s", "0 — a progress line this often: streams, rates, drops, lag"},
             {"duration_s", "0 — end after this long (0: until SIGINT/SIGTERM)"},
             {"stop_after", "0 — end once this many sessions have ended and none is open"}}},
           [](const Params& p) { return std::unique_ptr<Source>(new LiveSource(p)); });
  add_node({"gaze_projector", "", "eye gaze in the gaze frame -> world gaze rays (paper Eq. 1)",
            "PoseBatch, GazeSampleBatch, HandBatch(device)", "GazeRayBatch, HandBatch(world), the rest",
            {{"max_gap_s", "0.5"}, {"max_pending_s", "5"}, {"pose_history_s", "2"}}},
           factory<GazeProjector>());
  add_node({"in_hand_detector", "", "pick/put events from objects and hands (HOT3D/ADT rule): one pick and one put per carry",
            "ObjectInfoBatch, ObjectStateBatch, BodyBatch or HandBatch(world)", "EventBatch, the rest",
            {{"hand_threshold_m", "0.15"}, {"distance", "center"}, {"speed_threshold", "0.05"},
             {"angular_threshold", "0.3"}, {"search_s", "1"}, {"hands", "auto"}, {"same_frame_s", "0.005"},
             {"max_hand_lag_s", "30"}}},
           factory<InHandDetector>());
  add_node({"reach_detector", "", "pick events where a wrist comes to rest after a reach (mocap or live hands, no objects)",
            "BodyBatch or world HandBatch", "EventBatch, the rest",
            {{"reach_speed", "0.4"}, {"rest_speed", "0.1"}, {"rest_hold_s", "0.2"}, {"min_reach_m", "0.2"},
             {"min_body_dist_m", "0.3"}, {"above_pelvis_m", "0.25"}, {"debounce_s", "1"}, {"smooth_frames", "5"},
             {"max_gap_s", "0.5"}, {"head_to_pelvis_m", "0.65"}}},
           factory<ReachDetector>());
  add_node({"prime_detector", "", "prime time t_p: slab test + 5 cm near miss in [t_e - w, t_e]",
            "GazeRayBatch, EventBatch", "Prime or Discard per event, the rest",
            {{"window_s", "10"}, {"near_miss_m", "0.05"}, {"margin_s", "5"}, {"use_annotated", "true"}}},
           factory<PrimeDetector>());
  add_node({"sequence_cutter", "", "20-fps body frames of [t_p - 2 s, t_e], movement filter",
            "BodyBatch, Prime", "Sequence or Discard per prime, the rest",
            {{"fps", "20"}, {"lead_s", "2"}, {"min_movement_m", "0.2"}, {"max_gap_s", "0.25"}, {"keep_s", "20"}}},
           factory<SequenceCutter>());
  add_node({"feature_encoder", "", "canonical frame, 263-dim HumanML3D features and the P&R conditions per sequence",
            "Sequence", "Sequence (canonical, with features and conditions), the rest",
            {{"retarget", "false — HumanML3D uniform skeleton first"}, {"fix_facing_bug", "false — legacy IK facing"}}},
           factory<FeatureEncoder>());
  add_node({"gaze_csv_writer", "", "writes world gaze rays as CSV (t_s,ox,oy,oz,dx,dy,dz,depth_m)",
            "GazeRayBatch", "everything (pass-through)", {{"file", "required — {recording} is replaced"}}},
           factory<GazeCsvWriter>());
  add_node({"dataset_writer", "", "writes index.json, joints/<id>.npy, stats.json (shared by all streams)",
            "Sequence, Discard, ErrorReport, EndOfStream", "nothing",
            {{"out", "required — dataset folder"}, {"split_seed", "0"}, {"train_fraction", "0.7"}, {"print", "true"},
             {"live", "false — write into out as sequences complete (journal.jsonl); resumes on restart"},
             {"index_every", "20 — live: rewrite index.json after this many new sequences (0: off)"},
             {"index_interval_s", "5 — live: ... or after this many seconds with changes (0: off)"},
             {"feature_stats", "false — also write feature_stats.json (exact per-recording accumulators, for merge)"}}},
           factory<DatasetWriter>());
  add_node({"metrics", "", "the paper's six metrics per sequence and dataset, tables (shared by all streams)",
            "StreamInfo, Sequence (canonical), GeneratedSequence", "everything (pass-through); on finish the results folder",
            {{"out", "required — results folder"}, {"pred", "predictions folder: <id>.npy (N,22,3)"},
             {"method", "pred's folder name"}, {"condition", "unspecified — table block"},
             {"split", "test — test | all"}, {"theta0", "auto — degrees, or fitted on the training gaze"},
             {"split_seed", "0"}, {"train_fraction", "0.7"}, {"delta", "0.25"}, {"sigma", "1.0"}, {"tau", "0.1"},
             {"require_onset", "false"}, {"reach", "0.10"}, {"loc_err", "0.5"}, {"print", "true"}}},
           factory<MetricsNode>());
  add_node({"live_publisher", "", "every event, prime, discard and sequence as it happens: PUB (msgpack) and/or JSON lines",
            "EventBatch, Prime, Discard, Sequence", "everything (pass-through)",
            {{"publish", "(none) — PUB endpoint to bind, e.g. tcp://*:5561 (docs/live-output.md)"},
             {"jsonl", "(none) — JSON-lines file, appended"}}},
           factory<LivePublisher>());
  add_node({"event_log", "", "events, primes, discards, sequences, errors as JSON lines (stdout or file)",
            "EventBatch, Prime, Discard, Sequence, GeneratedSequence, ErrorReport", "everything (pass-through)",
            {{"file", "- (stdout)"}, {"kinds", "event,prime,discard,sequence,generated,error"}}},
           factory<EventLog>());
  add_node({"zmq_sink", "", "sends everything to another process (PUSH), with back-pressure", "any", "nothing",
            {{"endpoint", "required — e.g. tcp://127.0.0.1:5555"},
             {"bind", "false — connect (else bind)"},
             {"hwm", "64 — send high-water mark"},
             {"timeout_s", "30 — a peer that takes nothing this long is unreachable"}}},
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
