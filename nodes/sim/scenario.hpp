#pragma once
// Scenario generator: writes a recording in the ADT ground-truth format (aria_trajectory.csv,
// eyegaze.csv, scene_objects.csv, 3d_bounding_box.csv, instances.json, Skeleton_T.json, ...)
// in which a person walks between tables, primes objects with gaze and picks and puts them,
// together with ground_truth.json: every pick/put with its t_e and the prime time t_p that the
// written gaze implies (first sample in [t_e − 10 s, t_e] whose ray hits the target box or
// passes within 5 cm of it), computed with geometry written independently of the curation code.
//
// Each event is given a gaze case: "hit" (fixates the box), "near_in" (the gaze line passes the
// box at 2-4 cm), "near_out" (8-12 cm) or "unprimed" (looks elsewhere — at the ceiling — for the
// whole window). Time is generated as a pure function of t, so recordings of any length stream
// to disk in constant memory.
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
// A put's prime window is [max(t_e − window, lift), t_e], lift = its pick's t_e (curation.md §4).
#include <cstdint>
#include <string>
#include <vector>

#include "messages/payloads.hpp"

namespace pr::sim {

struct ScenarioOptions {
  std::string out_dir;          // folder to create (replaced atomically)
  double duration_s = 180;
  int objects = 8;
  std::uint64_t seed = 1;
  double traj_hz = 30, gaze_hz = 30, body_hz = 30;  // objects share the trajectory's frames
  double unprimed_fraction = 0.15, near_in_fraction = 0.15, near_out_fraction = 0.10;
  bool object_rows_always = true;  // ADT writes every dynamic object every frame; else only while moving
  double window_s = 10, near_miss_m = 0.05;  // the ground truth's prime definition
  double hover_fraction = 0, regrasp_fraction = 0, early_glance_fraction = 0;
  double jitter_m = 0, jitter_deg = 0;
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
  Target target;                 // world AABB (ADT scene frame, Y-up), of the pose written at t_event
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
