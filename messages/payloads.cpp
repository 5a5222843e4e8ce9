#include "messages/payloads.hpp"

namespace pr {

const char* to_string(MsgType t) {
  switch (t) {
    case MsgType::kStreamInfo: return "stream_info";
    case MsgType::kObjectInfo: return "object_info";
    case MsgType::kPose: return "pose";
    case MsgType::kGazeSample: return "gaze_sample";
    case MsgType::kGazeRay: return "gaze_ray";
    case MsgType::kObjectState: return "object_state";
    case MsgType::kBody: return "body";
    case MsgType::kHand: return "hand";
    case MsgType::kEvent: return "event";
    case MsgType::kPrime: return "prime";
    case MsgType::kDiscard: return "discard";
    case MsgType::kSequence: return "sequence";
    case MsgType::kGenerated: return "generated";
    case MsgType::kEndOfStream: return "end_of_stream";
    case MsgType::kError: return "error";
  }
  return "unknown";
}

const char* to_string(Action a) { return a == Action::kPick ? "pick" : "put"; }

MsgType type_of(const Payload& p) {
  struct Visitor {
    MsgType operator()(const StreamInfo&) const { return MsgType::kStreamInfo; }
    MsgType operator()(const ObjectInfoBatch&) const { return MsgType::kObjectInfo; }
    MsgType operator()(const PoseBatch&) const { return MsgType::kPose; }
    MsgType operator()(const GazeSampleBatch&) const { return MsgType::kGazeSample; }
    MsgType operator()(const GazeRayBatch&) const { return MsgType::kGazeRay; }
    MsgType operator()(const ObjectStateBatch&) const { return MsgType::kObjectState; }
    MsgType operator()(const BodyBatch&) const { return MsgType::kBody; }
    MsgType operator()(const HandBatch&) const { return MsgType::kHand; }
    MsgType operator()(const EventBatch&) const { return MsgType::kEvent; }
    MsgType operator()(const Prime&) const { return MsgType::kPrime; }
    MsgType operator()(const Discard&) const { return MsgType::kDiscard; }
    MsgType operator()(const Sequence&) const { return MsgType::kSequence; }
    MsgType operator()(const GeneratedSequence&) const { return MsgType::kGenerated; }
    MsgType operator()(const EndOfStream&) const { return MsgType::kEndOfStream; }
    MsgType operator()(const ErrorReport&) const { return MsgType::kError; }
  };
  return std::visit(Visitor{}, p);
}

}  // namespace pr
