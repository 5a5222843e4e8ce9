#pragma once
// in_hand_detector — pick/put events from object poses and hands (curation.md §7, HOT3D/ADT).
//
// Input:  ObjectInfoBatch (boxes), ObjectStateBatch, BodyBatch (wrists 20/21) or world HandBatch
//         (wrists and palms); everything is forwarded unchanged.
// Output: EventBatch (source "in_hand") as soon as each event is decided.
// A frame of a dynamic object is "near" when a hand point lies within hand_threshold_m of the
// object (its location, or its box with distance=box). In-hand segments are the maximal runs of
// near frames. The object is moving when its 5-frame centred-average speed exceeds
// speed_threshold (m/s) or its angular speed exceeds angular_threshold (rad/s).
//   pick: the object starts moving within ±search_s of a segment start;
//         t_e = the last stationary frame before it moves; target = the object at that pose.
//   put:  the object stops within ±search_s of a segment end;
//         t_e = the first stationary frame after it stops; target = the object where it rests.
// Thresholds the paper does not give are defaults here (flagged in curation.md §7).
//
// Parameters: hand_threshold_m = 0.15, distance = center|box, speed_threshold = 0.05,
//             angular_threshold = 0.3, search_s = 1, hands = auto|body|hands,
//             max_hand_lag_s = 30 (object frames wait this long for hand data, then count as "no hand")
// Counters on EndOfStream: in_hand_detector.{picks, puts, objects, max_frames_held}
#include <deque>

#include "nodes/algo/ring_buffer.hpp"
#include <map>
#include <unordered_map>
#include <vector>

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
    double speed = 0, ang_speed = 0;  // raw, from the previous frame
    int moving = -1;                  // smoothed state: -1 unknown, 0 stationary, 1 moving
    int near = -1;                    // -1 unknown
  };
  struct Candidate {
    Action action;
    TimeNs t;   // t_e
    Pose pose;  // the object's rest pose at t_e
  };
  struct Track {
    ObjectInfo info;
    RingBuffer<Frame> frames;
    std::size_t base = 0;     // absolute index of frames.front()
    std::size_t smoothed = 0; // absolute index of the next frame whose state is unknown
    std::size_t neared = 0;   // next frame whose near flag is unknown
    int last_state = -1;      // motion state of the previous smoothed frame
    std::vector<Candidate> candidates;
    std::vector<TimeNs> onsets, offsets;  // in-hand segment starts / ends (times)
    int last_near = -1;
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
    std::int64_t picks = 0, puts = 0;
    std::size_t max_frames_held = 0;  // memory bound check: frames kept for one object
  };

  void add_hands(State& s, HandPoints h);
  void advance(StreamId sid, State& s, bool at_end, Emitter& out);
  void advance_track(State& s, Track& tr, bool at_end, std::vector<Event>& events);
  int near_at(const State& s, const Track& tr, const Frame& f) const;
  Frame& frame(Track& tr, std::size_t abs) { return tr.frames[abs - tr.base]; }
  Target target_of(const Track& tr, const Pose& pose) const;

  double hand_threshold_, speed_threshold_, angular_threshold_;
  bool box_distance_;
  TimeNs search_, max_hand_lag_;
  std::string hands_mode_;
  std::unordered_map<StreamId, State> streams_;
};

}  // namespace pr
