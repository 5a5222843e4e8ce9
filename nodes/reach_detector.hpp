#pragma once
// reach_detector: pick events for motion capture without objects. As GIMO does, the target of a
// reach is the wrist position at t_e, here the moment a wrist comes to rest after a reach.
//
// Takes BodyBatch (22 HumanML3D joints; up axis from the stream's StreamInfo, default Y) or, for a
// stream without a body (an Aria Gen 2 live stream), world-frame HandBatch (after gaze_projector)
// with the pelvis taken as head_to_pelvis_m below the device (the last PoseBatch); a hand the
// tracker lost (valid = false) restarts that wrist. It stays silent on streams whose StreamInfo has
// objects (the in_hand_detector decides there) or events (the client decides), and forwards every
// envelope unchanged. Per stream and per wrist:
//   moving   smoothed wrist speed rises above reach_speed
//   rest     it then stays below rest_speed for rest_hold_s; t_e = the first slow sample
//   accepted if the wrist moved >= min_reach_m since it was last slow, rests >= min_body_dist_m from
//            the pelvis in the ground plane or >= above_pelvis_m above the pelvis (a reach away from
//            the body, not arms hanging), and no event of that wrist lies within debounce_s before.
// An accepted reach is emitted, right after the body batch that confirmed it, as an EventBatch
// (t_capture = t_e): Event{t_e, kPick, object "left_wrist_target"/"right_wrist_target",
// key "left@<t_e ns>", Target::point(wrist at t_e), source "reach"}. A rest still unconfirmed at
// EndOfStream is dropped; the EndOfStream is forwarded with counters["reach_detector.events"]
// (and "reach_detector.skipped_samples" when samples were out of order or not finite).
//
// Speed = |p(i) − p(i−n+1)| / (t(i) − t(i−n+1)) over the last n = smooth_frames samples, assigned to
// the window's middle sample (a centred, noise-robust velocity; real time stamps, so any rate works).
//
// Parameters (defaults):
//   reach_speed=0.4      m/s, speed that marks a reach (a relaxed reach peaks at 0.8-1.5 m/s)
//   rest_speed=0.1       m/s, below this the wrist is at rest
//   rest_hold_s=0.2      s, how long the rest must hold (arm-swing turning points last < 0.1 s)
//   min_reach_m=0.2      m, wrist displacement from the last rest
//   min_body_dist_m=0.3  m, horizontal wrist-pelvis distance (hanging wrists sit 0.15-0.25 m out)
//   above_pelvis_m=0.25  m, or the wrist this far above the pelvis (hands held together in front of
//                        the belly rest 0.05-0.2 m above the pelvis joint in the Bandai clips)
//   debounce_s=1.0       s, minimum gap between events of one wrist
//   smooth_frames=5      samples in the speed window (>= 2)
//   max_gap_s=0.5        s, a larger gap between body samples restarts detection
//   head_to_pelvis_m=0.65 m, hands only: the pelvis this far below the device (eye height ~1.6 m,
//                        pelvis ~0.95 m for an adult)
//   bodies_only=false    only streams with a body (mocap); set by curate for a mix of formats, so an
//                        MPS recording's tracked hands give no reaches there, as in curate --format mps
#include <array>
#include <deque>
#include <unordered_map>

#include "nodes/node.hpp"

namespace pr {

class ReachDetector : public Node {
 public:
  struct Config {
    double reach_speed = 0.4;
    double rest_speed = 0.1;
    double rest_hold_s = 0.2;
    double min_reach_m = 0.2;
    double min_body_dist_m = 0.3;
    double above_pelvis_m = 0.25;
    double debounce_s = 1.0;
    int smooth_frames = 5;
    double max_gap_s = 0.5;
    double head_to_pelvis_m = 0.65;
    bool bodies_only = false;
  };

  explicit ReachDetector(const Params& p = {});
  std::string type() const override { return "reach_detector"; }
  void process(const Envelope& in, Emitter& out) override;
  const Config& config() const { return cfg_; }

 private:
  enum class Phase { kIdle, kMoving, kResting };
  struct Wrist {
    Phase phase = Phase::kIdle;
    bool has_start = false;
    Vec3 start = Vec3::Zero();  // where the wrist was last slow: the reach starts here
    TimeNs rest_t = 0;
    Vec3 rest_p = Vec3::Zero(), rest_pelvis = Vec3::Zero();
    TimeNs last_event = kNoTime;
  };
  struct Sample {
    TimeNs t;
    Vec3 wrist[2];
    bool valid[2];
    Vec3 pelvis;
  };
  struct Stream {
    int up = 1;  // index of the world up axis
    bool active = true, use_hands = false;
    bool has_head = false;
    Vec3 head = Vec3::Zero();  // device position from the latest pose
    std::deque<Sample> window;
    Wrist wrists[2];
    TimeNs last_t = kNoTime;
    std::int64_t events = 0, skipped = 0;
  };

  void add_sample(Stream& s, TimeNs t, std::array<Vec3, 2> wrist, std::array<bool, 2> valid, const Vec3& pelvis,
                  std::vector<Event>& events);
  void update(Stream& s, int side, TimeNs t, const Vec3& p, const Vec3& pelvis, double speed,
              std::vector<Event>& events);

  Config cfg_;
  TimeNs rest_hold_ns_, debounce_ns_, max_gap_ns_;
  std::unordered_map<StreamId, Stream> streams_;
};

}  // namespace pr
