#pragma once
// gaze_projector — eye gaze in the gaze-origin frame → world gaze rays (paper Eq. 1).
//
// Input:  StreamInfo (device_T_gaze), PoseBatch (T_world_device), GazeSampleBatch,
//         HandBatch in the device frame; everything else is forwarded unchanged.
// Output: GazeRayBatch (replaces GazeSampleBatch), HandBatch in world (replaces device-frame ones),
//         and all other messages.
// The pose at a sample's time is interpolated between the bracketing trajectory rows
// (translation linear, rotation slerp). Samples more than one trajectory period outside the
// trajectory, or inside a gap longer than max_gap_s, are dropped and counted, never extrapolated;
// within one period of an end the end pose is used (ADT gaze sits 3 µs before its trajectory).
// Samples wait (bounded by max_pending_s) until a pose at or after them arrives.
//
// Parameters: max_gap_s = 0.5, max_pending_s = 5, pose_history_s = 2 (how far a sample may lag the
//   trajectory rows that bracket it; readers' batches span ≤ 0.1 s)
// Counters on EndOfStream: gaze_projector.{rays, hands} and, for gaze and hand samples,
//   gaze_projector.{gaze,hand}_dropped_{before_trajectory, after_trajectory, in_gap, waiting_too_long}
// Example: mps_reader path=rec ! gaze_projector ! gaze_csv_writer file=rays.csv
#include <deque>

#include "nodes/algo/ring_buffer.hpp"
#include <unordered_map>

#include "nodes/node.hpp"

namespace pr {

class GazeProjector : public Node {
 public:
  explicit GazeProjector(const Params& p = {});
  std::string type() const override { return "gaze_projector"; }
  void process(const Envelope& in, Emitter& out) override;

 private:
  enum class Outcome { kResolved, kWait, kDropBefore, kDropAfter, kDropGap };
  struct State {
    Pose device_T_gaze;
    RingBuffer<PoseSample> poses;    // recent trajectory rows (pose_history_s)
    TimeNs first_pose = kNoTime;     // first trajectory time ever seen
    TimeNs period = 0;               // trajectory period (first interval seen)
    RingBuffer<GazeSample> gaze_wait;  // samples after the latest pose
    RingBuffer<HandSample> hand_wait;
    std::int64_t rays = 0, hands = 0;
    // Drops by reason, for gaze [0] and hand [1] samples.
    std::int64_t dropped_before[2] = {}, dropped_after[2] = {}, dropped_gap[2] = {}, dropped_overflow[2] = {};
  };

  Outcome pose_at(const State& s, TimeNs t, bool at_end, Pose& out) const;
  template <class Sample>
  void drain(State& s, RingBuffer<Sample>& wait, bool at_end);
  void count(State& s, Outcome o, int kind);
  void project(const State& s, const GazeSample& g, const Pose& world_T_device);
  void project(const State& s, const HandSample& h, const Pose& world_T_device);
  void flush(StreamId sid, State& s, Emitter& out);

  TimeNs max_gap_, max_pending_, pose_history_;
  std::unordered_map<StreamId, State> streams_;
  GazeRayBatch ray_out_;
  HandBatch hand_out_;
};

}  // namespace pr
