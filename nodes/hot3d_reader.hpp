#pragma once
// hot3d_reader — HOT3D Aria sequences (input-formats.md §3).
//
// Reads per folder: mps/slam/closed_loop_trajectory.csv (device time, used for gaze),
// mps/eye_gaze/{personalized,general}_eye_gaze.csv (vergence schema), dynamic_objects.csv,
// and hand wrists from mano_hand_pose_trajectory.jsonl (else umetrack_...). Object names come
// from instance.json in object_library= if given, else in <folder>/object_library/ (generated
// recordings — primereach scenario --as hot3d — carry their own, so several can sit side by side
// with different objects), else in object_library/ next to the folder (the HOT3D download).
// No boxes are read (HOT3D ships meshes): targets are points, the object poses' origins. World: MPS, Z-up.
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
