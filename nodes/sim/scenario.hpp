#pragma once
// Scenario generator: writes a recording in which a person walks between tables, primes objects
// with gaze and picks and puts them, in one of three layouts (ScenarioOptions::layout):
//
//   adt    (default) an ADT ground-truth folder (aria_trajectory.csv, eyegaze.csv,
//          scene_objects.csv, 3d_bounding_box.csv, instances.json, Skeleton_T.json, ...), world
//          Y-up, device clock, together with ground_truth.json: every pick/put with its t_e and the
//          prime time t_p that the written gaze implies (first sample in [t_e − 10 s, t_e] whose ray
//          hits the target box or passes within 5 cm of it), computed with geometry written
//          independently of the curation code.
//   hot3d  a HOT3D Aria folder as hot3d_reader reads real HOT3D (input-formats.md §1, §3): the same
//          scene in the MPS world, Z-up (the ADT scene frame rotated +90° about X, (x, y, z) →
//          (x, −z, y), applied to every pose, object, wrist and box), with
//            mps/slam/closed_loop_trajectory.csv    device clock, the 28-column MPS schema, at traj_hz
//                                                   (real MPS: ~1 kHz; velocities written as 0)
//            mps/eye_gaze/general_eye_gaze.csv      the vergence schema (as HOT3D ships it); per-eye
//                                                   yaws whose combined yaw is the ADT layout's yaw
//            headset_trajectory.csv, dynamic_objects.csv   the ADT object schema on HOT3D's TIME_CODE
//                                                   clock = device time − kHot3dTimeCodeOffsetNs; the
//                                                   headset rows are the closed-loop poses (so the
//                                                   reader's offset estimate is exact); object rows
//                                                   700 ns after them, as in the ADT layout
//            mano_hand_pose_trajectory.jsonl         wrist_xform t_xyz = the body's wrists (SMPL joints
//                                                   20 left "0", 21 right "1") at body_hz, time code
//            object_library/instance.json            the generated objects' names, inside the folder
//                                                   (hot3d_reader looks there first; no .glb meshes),
//                                                   and metadata.json (no masks, box2d or UmeTrack files)
//          Object poses have their origin at the box centre (HOT3D object frames sit at the mesh
//          centre): the reader reads no boxes, so its point targets are the box centres. No body
//          (HOT3D has none). ground_truth.json is written in the Z-up frame, with "world_up": "z",
//          "layout": "hot3d" and "time_code_offset_ns"; its targets are the boxes rotated and its
//          times are on the device clock (what the reader emits); its primes are those of the boxes,
//          which a reader with point targets only approximates.
//   bvh    a single .bvh file (out_dir is the file's path, e.g. X/rec.bvh; written atomically): the
//          body's 22 SMPL joints (Y-up metres) at body_hz via motion::write_bvh, frame k = the body
//          at k/body_hz s after kScenarioClockStartNs. No gaze, objects or ground truth:
//          bvh_reader reads it as kind kSmpl22 (dataset "primereach") and curation relies on the reach
//          detector. The summary's events keep t_e on the device clock and no prime information.
//
// Each event is given a gaze case: "hit" (fixates the box), "near_in" (the gaze line passes the
// box at 2-4 cm), "near_out" (8-12 cm) or "unprimed" (looks elsewhere — at the ceiling — for the
// whole window). Time is generated as a pure function of t, so recordings of any length stream
// to disk in constant memory (the bvh layout holds its frames in memory).
//
// Situations that real recordings have and that trip naive in-hand detection, each off by default
// (a fraction of the tasks, or an amplitude):
//   hover        the carried object decelerates to a full stop ~6 cm above its place, rests there
//                0-0.15 s while still held, then is lowered onto the place in 0.3 s (one put);
//   regrasp      the hand lets go of the resting object and takes it again within a second,
//                without moving it: before the lift, or after the placement;
//   early glance the eyes glance at the future place during the reach, before the object is lifted
//                (half of these puts are then never looked at again: "unprimed" puts whose only
//                intersecting gaze lies before the lift, which curation.md §4 does not count);
//   jitter       tracker noise on every written object pose: a uniform offset of up to jitter_m and
//                a rotation of up to jitter_deg, drawn afresh each row.
//   shelves      every third table is a shelf unit whose places alternate between a high board
//                (1.25 m: the hand reaches up) and a low one (0.38 m: the body bends and crouches).
// A put's prime window is [max(t_e − window, lift), t_e], lift = its pick's t_e (curation.md §4).
#include <cstdint>
#include <string>
#include <vector>

#include "messages/payloads.hpp"

namespace pr::sim {

enum class ScenarioLayout { kAdt, kHot3d, kBvh };
/// "adt", "hot3d", "bvh".
const char* layout_name(ScenarioLayout l);
/// The inverse of layout_name; throws std::invalid_argument for anything else.
ScenarioLayout parse_layout(const std::string& name);

/// The device clock of a generated recording starts here (1000 s, like a real recording); the bvh
/// layout's frame 0 is this instant.
inline constexpr TimeNs kScenarioClockStartNs = 1'000'000'000'000;

/// hot3d layout: device time − TIME_CODE time (the real sample: 113 585 s vs 56 752 s; here the
/// device clock starts at 1000 s, so the time code starts near 500 s). Not a multiple of a frame.
inline constexpr TimeNs kHot3dTimeCodeOffsetNs = 500'123'456'789;

struct ScenarioOptions {
  std::string out_dir;          // folder to create (replaced atomically); bvh: the .bvh file
  ScenarioLayout layout = ScenarioLayout::kAdt;
  double duration_s = 180;
  int objects = 8;
  std::uint64_t seed = 1;
  double traj_hz = 30, gaze_hz = 30, body_hz = 30;  // objects share the trajectory's frames
  double unprimed_fraction = 0.15, near_in_fraction = 0.15, near_out_fraction = 0.10;
  bool object_rows_always = true;  // ADT writes every dynamic object every frame; else only while moving
  double window_s = 10, near_miss_m = 0.05;  // the ground truth's prime definition
  double hover_fraction = 0, regrasp_fraction = 0, early_glance_fraction = 0;
  double jitter_m = 0, jitter_deg = 0;
  bool shelves = false;  // every third table a shelf unit with boards at 1.25 m and 0.38 m
};

struct TruthEvent {
  std::uint64_t object_uid = 0;
  std::string object;
  Action action = Action::kPick;
  TimeNs t_event = 0;
  std::string gaze_case;         // hit, near_in, near_out, unprimed
  double planned_gap_m = 0;      // near-miss gap the gaze was aimed at
  bool primed = false;           // per the written gaze
  TimeNs t_prime = 0;            // first primed gaze sample (if primed)
  TimeNs t_prime_planned = 0;    // when the planned fixation starts
  double min_gap_m = 0;          // smallest near-miss gap in the window (0 if hit)
  bool hit = false;              // primed by a hit (else near miss)
  Target target;                 // world AABB of the pose written at t_event: ADT scene frame (Y-up);
                                 // read back from a hot3d layout: its Z-up world (world_up "z")
  TimeNs window_start = 0;       // gaze before this cannot prime: t_e − window, for puts max(that, lift)
  TimeNs t_lift = 0;             // puts: the t_e of the pick that lifted the object (0 for picks)
  bool hover = false;            // puts: set down after a stop in the air
  bool regrasp = false;          // the hand let go and regrasped at this event's place
  TimeNs t_glance = 0;           // puts: start of a glance at the place before the lift (0: none)
  bool primed_before_lift = false;  // puts: gaze met the place in [t_e − window, lift) (not counted)
};

struct ScenarioSummary {
  std::int64_t frames = 0, gaze_samples = 0, body_frames = 0, object_rows = 0;
  std::vector<TruthEvent> events;
};

/// Writes the recording; throws std::runtime_error on I/O failure (the folder is then absent).
ScenarioSummary write_scenario(const ScenarioOptions& o);

/// Reads ground_truth.json back.
std::vector<TruthEvent> read_ground_truth(const std::string& recording_dir);

}  // namespace pr::sim
