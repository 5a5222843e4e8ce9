#pragma once
// in_hand_detector — pick/put events from object poses and hands (curation.md §7, HOT3D/ADT).
//
// Input:  ObjectInfoBatch (boxes), ObjectStateBatch, BodyBatch (wrists 20/21) or world HandBatch
//         (wrists and palms); everything is forwarded unchanged.
// Output: EventBatch (source "in_hand") as soon as each event is decided; none on a stream whose
//         StreamInfo has events of its own (a live client that declares `event`).
//
// Near: a frame of a dynamic object is near when a hand point lies within hand_threshold_m of the
// object (its location, or its box with distance=box). In-hand segments are the maximal runs of
// near frames: a segment starts at an onset and ends at an offset.
// Moving: the centred 5-frame velocity, |p(i+2) − p(i−2)| / (t(i+2) − t(i−2)), exceeds
// speed_threshold (m/s), or the rotation between those frames over the same time exceeds
// angular_threshold (rad/s). Averaging the velocity vector, not its magnitude, cancels tracker
// jitter: 2 mm / 0.2° of noise per 30-Hz frame stays below 0.03 m/s and 0.06 rad/s. Rows less than
// same_frame_s after the previous row of an object are the same frame (HOT3D writes each frame at
// two camera timestamps ~90 µs apart) and are skipped.
// Each change of the moving state is a candidate, refined to the raw boundary:
//   start (rest → moving): t_e = the last frame still at its rest pose; target = the object there;
//   stop  (moving → rest): t_e = the first frame at its final rest pose; target = the object there.
// A start is a pick when an onset lies within ±search_s of it with no other change of the moving
// state in between: the first motion after the hand arrives. A stop is a put when an offset lies
// within ±search_s with no change in between: the last stop before the hand lets go. So a stop in
// the air (a hover before a careful set-down, a pause while carrying) is not a put, the motion
// after it is not a pick, a regrasp (the hand leaves the resting object and returns) adds nothing,
// and each carry gives one pick and one put.
// A put's window_start is its carry's lift time, the pick's t_e (curation.md §4: the put window is
// [max(t_e − 10 s, lift), t_e]); it is unset when the carry's pick was not seen.
// Thresholds the paper does not give are defaults here (flagged in curation.md §7).
//
// Parameters: hand_threshold_m = 0.15, distance = center|box, speed_threshold = 0.05,
//             angular_threshold = 0.3, search_s = 1, hands = auto|body|hands,
//             same_frame_s = 0.005,
//             max_hand_lag_s = 30 (object frames wait this long for hand data, then count as "no hand")
// Counters on EndOfStream: in_hand_detector.{picks, puts, objects, max_frames_held,
//   starts_not_picks, stops_not_puts (moving-state changes that were no event: a stop in the air,
//   motion without a hand), same_frame_rows}
// Example: hot3d_reader path=P0003 ! gaze_projector ! in_hand_detector hands=hands ! prime_detector
#include <unordered_map>
#include <vector>

#include "nodes/algo/ring_buffer.hpp"
#include "nodes/node.hpp"

namespace pr {

class InHandDetector : public Node {
 public:
  explicit InHandDetector(const Params& p = {});
  std::string type() const override { return "in_hand_detector"; }
  void process(const Envelope& in, Emitter& out) override;

 private:
  struct Frame {
    TimeNs t;
    Pose pose;
  };
  struct Candidate {
    Action action;  // kPick for a start, kPut for a stop
    TimeNs t;       // t_e
    Pose pose;      // the object's rest pose at t_e
  };
  struct Track {
    ObjectInfo info;
    RingBuffer<Frame> frames;
    std::size_t base = 0;     // absolute index of frames.front()
    std::size_t smoothed = 0; // absolute index of the next frame whose state is unknown
    std::size_t neared = 0;   // next frame whose near flag is unknown
    int last_state = -1;      // motion state of the previous smoothed frame
    std::vector<Candidate> candidates;    // not decided yet
    std::vector<TimeNs> changes;          // t_e of every change of the moving state, decided or not
    std::vector<TimeNs> onsets, offsets;  // in-hand segment starts / ends (times)
    int last_near = -1;
    TimeNs lift = kNoTime;  // t_e of the pick of the carry in progress
  };
  struct HandPoints {
    TimeNs t;
    std::vector<Vec3> points;
  };
  struct State {
    bool use_body = true;
    std::unordered_map<std::uint64_t, ObjectInfo> infos;
    std::unordered_map<std::uint64_t, Track> tracks;  // events are sorted before they leave
    RingBuffer<HandPoints> hands;
    TimeNs hand_watermark = kNoTime;
    TimeNs object_watermark = kNoTime;  // newest object sample seen
    bool hands_possible = true;
    bool silent = false;  // the stream's StreamInfo has events of its own
    std::int64_t picks = 0, puts = 0, starts_not_picks = 0, stops_not_puts = 0, same_frame_rows = 0;
    std::size_t max_frames_held = 0;  // memory bound check: frames kept for one object
  };

  void add_hands(State& s, HandPoints h);
  void advance(StreamId sid, State& s, bool at_end, Emitter& out);
  void advance_track(State& s, Track& tr, bool at_end, std::vector<Event>& events);
  int near_at(const State& s, const Track& tr, const Frame& f) const;
  Frame& frame(Track& tr, std::size_t abs) { return tr.frames[abs - tr.base]; }
  Target target_of(const Track& tr, const Pose& pose) const;
  double offset(const Frame& a, const Frame& b, double span_s) const;
  bool confirmed(const Track& tr, const Candidate& c) const;

  double hand_threshold_, speed_threshold_, angular_threshold_;
  bool box_distance_;
  TimeNs search_, max_hand_lag_, same_frame_;
  std::string hands_mode_;
  std::unordered_map<StreamId, State> streams_;
};

}  // namespace pr
