#pragma once
// sequence_cutter — cuts the body motion of each primed event, [t_p − 2 s, t_e] (curation.md §5-6).
//
// Input:  StreamInfo, BodyBatch (22 joints, native world), GazeRayBatch, Prime; Prime and everything
//         else is forwarded (a Prime at once, so results downstream see it before its sequence).
// Output: Sequence per prime (20-fps frames s−1 .. e+1 in the Y-up world frame, with the target
//         converted the same way), or Discard (stage "sequence_cutter"): "minimal movement",
//         "no body at event", "body starts after the prime", "too short", "body gap".
// Frames come from linear interpolation of the native body samples on the recording's 20-fps
// grid (frame k at k/20 s): s = round((t_p − lead)·20), e = round(t_e·20), clipped so frame s−1
// and e+1 exist. The movement filter drops sequences whose joints all move < min_movement_m
// between the first and the last frame. A recording without a body yields sequences with
// n_frames = 0 and no joints (they still carry the prime).
// Each sequence also carries the gaze direction nearest each of its frames (within 0.1 s, else NaN).
// Streaming: body samples are kept only as long as a waiting prime or the window may need them;
// a prime is cut as soon as body samples past frame e+1 have arrived.
//
// Parameters: fps = 20, lead_s = 2, min_movement_m = 0.2, max_gap_s = 0.25, keep_s = 20
// Counters on EndOfStream: sequence_cutter.{sequences, no_motion}
#include <deque>

#include "nodes/algo/ring_buffer.hpp"
#include <unordered_map>
#include <vector>

#include "nodes/node.hpp"

namespace pr {

/// Native world → Y-up world with a proper rotation (Z-up: (x, y, z) → (x, z, −y)).
Vec3 to_y_up(const Vec3& p, char world_up);
Target to_y_up(const Target& t, char world_up);

/// Sequence ids name files: they use only [A-Za-z0-9_.-] and are at most kMaxSequenceIdBytes long
/// (a longer one keeps its first bytes and ends in "-" and the 16 hex digits of the whole id's
/// FNV-1a hash, so distinct ids stay distinct).
inline constexpr std::size_t kMaxSequenceIdBytes = 200;
std::string sequence_id(const std::string& dataset, const std::string& recording, const Event& e);
std::string prompt_for(Action a);

class SequenceCutter : public Node {
 public:
  explicit SequenceCutter(const Params& p = {});
  std::string type() const override { return "sequence_cutter"; }
  void process(const Envelope& in, Emitter& out) override;

 private:
  struct State {
    StreamInfo info;
    RingBuffer<BodySample> body;
    RingBuffer<GazeRay> gaze;
    TimeNs first_body = kNoTime;
    std::vector<Prime> waiting;
    std::int64_t sequences = 0, no_motion = 0;
  };

  std::int64_t grid(TimeNs t) const;
  TimeNs grid_time(std::int64_t k) const;
  bool ready(const State& s, const Prime& p) const;
  void cut(StreamId sid, State& s, const Prime& p, bool at_end, Emitter& out);
  void cut_ready(StreamId sid, State& s, bool at_end, Emitter& out);
  bool sample(const State& s, TimeNs t, BodyPose& out) const;

  double fps_;
  TimeNs lead_, max_gap_, keep_;
  double min_movement_;
  std::unordered_map<StreamId, State> streams_;
};

}  // namespace pr
