#pragma once
// Payloads carried by envelopes. Sample payloads are batches: one message holds a run of
// samples of one kind from one stream, in time order, so the graph's per-message cost is
// paid once per batch, not once per sample.
#include <array>
#include <map>
#include <string>
#include <variant>
#include <vector>

#include "messages/geometry.hpp"

namespace pr {

enum class MsgType : std::uint16_t {
  kStreamInfo = 1,
  kObjectInfo = 2,
  kPose = 3,
  kGazeSample = 4,
  kGazeRay = 5,
  kObjectState = 6,
  kBody = 7,
  kHand = 8,
  kEvent = 9,
  kPrime = 10,
  kDiscard = 11,
  kSequence = 12,
  kGenerated = 13,
  kEndOfStream = 100,
  kError = 101,
};

const char* to_string(MsgType t);

/// First message of every stream: what the recording is and which sensors it has.
struct StreamInfo {
  std::string dataset;    // "adt", "hot3d", "mps", "hdepic", "bvh"
  std::string recording;  // recording id, unique within the dataset
  std::string source;     // path it was read from
  char world_up = 'y';    // up axis of the native world frame: 'y' or 'z'
  bool has_pose = false, has_gaze = false, has_objects = false, has_body = false,
       has_hands = false, has_events = false;
  Pose device_T_gaze;     // gaze origin frame (Aria CPF, BVH head camera) in the device frame
  std::string notes;      // reader's remarks (defaults used, quirks handled)
  bool operator==(const StreamInfo&) const = default;
};

struct ObjectInfo {
  std::uint64_t uid = 0;
  std::string name;
  std::string category;
  bool is_dynamic = false;
  bool has_box = false;
  Vec3 box_min = Vec3::Zero();  // axis-aligned box in the object's own frame
  Vec3 box_max = Vec3::Zero();
  bool operator==(const ObjectInfo&) const = default;
};
struct ObjectInfoBatch { std::vector<ObjectInfo> objects; bool operator==(const ObjectInfoBatch&) const = default; };

/// T_world_device at time t.
struct PoseSample { TimeNs t = 0; Pose world_T_device;
  bool operator==(const PoseSample&) const = default; };
struct PoseBatch { std::vector<PoseSample> samples; bool operator==(const PoseBatch&) const = default; };

/// Eye gaze in the gaze-origin frame: unit direction and depth (NaN when unknown).
struct GazeSample { TimeNs t = 0; Vec3 dir = Vec3::UnitZ(); double depth_m = 0;
  bool operator==(const GazeSample&) const = default; };
struct GazeSampleBatch { std::vector<GazeSample> samples; bool operator==(const GazeSampleBatch&) const = default; };

/// World gaze ray (paper Eq. 1).
struct GazeRay { TimeNs t = 0; Vec3 origin = Vec3::Zero(); Vec3 dir = Vec3::UnitZ(); double depth_m = 0;
  bool operator==(const GazeRay&) const = default; };
struct GazeRayBatch { std::vector<GazeRay> samples; bool operator==(const GazeRayBatch&) const = default; };

/// T_world_object at time t. Static objects have one sample at the stream's start.
struct ObjectState { TimeNs t = 0; std::uint64_t uid = 0; Pose world_T_object;
  bool operator==(const ObjectState&) const = default; };
struct ObjectStateBatch { std::vector<ObjectState> samples; bool operator==(const ObjectStateBatch&) const = default; };

/// 22 HumanML3D joints in the native world frame, metres.
struct BodySample { TimeNs t = 0; BodyPose joints;
  bool operator==(const BodySample&) const = default; };
struct BodyBatch { std::vector<BodySample> samples; bool operator==(const BodyBatch&) const = default; };

/// Wrist and palm positions; `in_device_frame` until the projector maps them to world.
struct HandSample {
  TimeNs t = 0;
  Vec3 left_wrist = Vec3::Zero(), right_wrist = Vec3::Zero();
  Vec3 left_palm = Vec3::Zero(), right_palm = Vec3::Zero();
  bool left_valid = false, right_valid = false;
  bool in_device_frame = false;
  bool operator==(const HandSample&) const = default;
};
struct HandBatch { std::vector<HandSample> samples; bool operator==(const HandBatch&) const = default; };

enum class Action : std::uint8_t { kPick = 0, kPut = 1 };
const char* to_string(Action a);

/// A pick or put at t_e with the target that priming is tested against
/// (pick: the object at rest before t_e; put: its location after placement).
struct Event {
  TimeNs t_event = 0;
  Action action = Action::kPick;
  std::uint64_t object_uid = 0;
  std::string object;          // object name or id
  std::string key;             // stable id within the recording (track id, "uid@time")
  Target target;               // native world frame
  TimeNs window_start = kNoTime;    // explicit window start (HD-EPIC put rule), else t_e − w
  TimeNs annotated_prime = kNoTime; // dataset-supplied prime time (HD-EPIC priming_info)
  bool annotated_unprimed = false;  // dataset says: not primed / excluded
  std::string source;          // "annotation", "in_hand", "reach"
  bool has_location = true;    // false: the annotation gives no 3-D location
  bool operator==(const Event&) const = default;
};
struct EventBatch { std::vector<Event> events; bool operator==(const EventBatch&) const = default; };

struct Prime {
  Event event;
  TimeNs t_prime = 0;
  std::string kind;     // "hit", "near_miss", "annotated"
  double delta_m = 0;   // near-miss gap at t_prime (0 for a hit)
  bool operator==(const Prime&) const = default;
};

/// An event dropped by a stage, with the reason (counted in index.json "discarded").
struct Discard {
  Event event;
  std::string stage;
  std::string reason;
  bool operator==(const Discard&) const = default;
};

/// A curated Prime & Reach sequence. `joints` holds raw 20-fps frames s−1 .. e+1 (n_frames + 2
/// frames) in the Y-up world frame; the sequence proper is frames s..e (n_frames of them).
/// n_frames == 0 and no joints: the recording has no body stream.
struct Sequence {
  std::string id;
  std::string dataset;
  std::string recording;
  Event event;             // target converted to Y-up world
  TimeNs t_prime = 0;
  std::string prime_kind;
  std::int64_t first_frame = 0;  // s: index on the recording's 20-fps grid (t = s / 20 s)
  std::int32_t prime_frame = 0;  // k_p = round(t_p·20) − s
  std::int32_t n_frames = 0;     // N = e − s + 1
  std::vector<BodyPose> joints;  // n_frames + 2 frames (empty without a body)
  std::string text;
  // Set by the feature encoder: joints and target are then in the sequence's canonical frame
  // (skeleton-and-features.md §3.1), p_canonical = qrot(q0, p_world − (ox, floor, oz)).
  bool canonical = false;
  std::array<double, 7> canonical_transform{};  // floor, ox, oz, q0 (w, x, y, z)
  std::vector<double> features;                 // n_frames × 263 (de-normalised)
  std::vector<double> conditions;               // 201: x¹ (66), x¹ − x⁰ (66), x^N (66), o (3)
  /// Unit gaze direction at each of the n_frames frames (NaN where no gaze sample is near), in the
  /// same frame as the joints (the released P&R gazes/*.npy: directions from the head joint).
  std::vector<double> gaze;  // n_frames × 3, empty when the recording has no gaze
  bool operator==(const Sequence&) const = default;
};

/// Motion a model generated for a curated sequence (the generator node): frames s..e of the
/// sequence's canonical frame, as the predictions folder's <id>.npy holds them.
struct GeneratedSequence {
  std::string id;         // the Sequence it was generated for
  std::string dataset, recording;
  std::string method;     // table row ("P&R w/ L_opt")
  std::string condition;  // table block: goal-pose, object-location or unspecified
  std::vector<BodyPose> joints;  // n_frames of the sequence
  std::int32_t dno_iterations = -1;  // L_opt iterations run (−1: no noise optimisation)
  double goal_distance_m = 0;        // after L_opt: wrist–object distance or mean goal-pose error
  bool operator==(const GeneratedSequence&) const = default;
};

struct EndOfStream {
  std::string recording;
  bool end_of_link = false;  // zmq: the sender has no more streams
  /// Per-stream counters added by the nodes the end of stream passed through
  /// ("gaze_projector.dropped_outside_trajectory": 7), so they reach the final sink in-band.
  std::map<std::string, std::int64_t> counters;
  bool operator==(const EndOfStream&) const = default;
};

struct ErrorReport {
  std::string node;      // which node or reader
  std::string where;     // "file:line" or "stream:seq"
  std::string message;
  bool fatal = false;
  bool operator==(const ErrorReport&) const = default;
};

using Payload = std::variant<StreamInfo, ObjectInfoBatch, PoseBatch, GazeSampleBatch, GazeRayBatch,
                             ObjectStateBatch, BodyBatch, HandBatch, EventBatch, Prime, Discard,
                             Sequence, GeneratedSequence, EndOfStream, ErrorReport>;

MsgType type_of(const Payload& p);

}  // namespace pr
