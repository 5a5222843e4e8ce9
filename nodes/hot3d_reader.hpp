#pragma once
// hot3d_reader — HOT3D Aria sequences (input-formats.md §3).
//
// Reads per folder: mps/slam/closed_loop_trajectory.csv (device time, used for gaze),
// mps/eye_gaze/{personalized,general}_eye_gaze.csv (vergence schema), dynamic_objects.csv,
// and hand wrists from mano_hand_pose_trajectory.jsonl (else umetrack_...). Object names come
// from object_library/instance.json (next to the folder, or object_library=). World: MPS, Z-up.
// HOT3D's ground-truth files are on the TIME_CODE clock, MPS files on the device clock: without
// the VRS the offset is estimated by matching headset_trajectory.csv poses to the closed-loop
// trajectory (or given as time_offset_ns=). No hand meshes are read: the in-hand test uses wrist
// positions (flagged deviation from the paper's mesh-vertex distance).
//
// Parameters: path (comma list, required), object_library (folder), time_offset_ns, dataset = hot3d
#include "nodes/readers/reader.hpp"

namespace pr {

std::vector<Recording> open_hot3d(const Params& p);

/// Device time − time-code time, from matching the headset GT poses to the closed-loop
/// trajectory. `residual_m` receives the translation mismatch of the match.
TimeNs estimate_timecode_offset(const std::string& headset_csv, const std::string& closed_loop_csv,
                                double* residual_m = nullptr);

}  // namespace pr
