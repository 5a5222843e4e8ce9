#pragma once
// mps_reader — Project Aria MPS output folders (input-formats.md §1).
//
// Reads per folder: the closed-loop trajectory (trajectory/ or slam/), the eye gaze (default: the
// file under eye_gaze/, personalized > general > generalized > eyegaze.csv; any schema), and the
// wrist/palm poses (hand_tracking/wrist_and_palm_poses.csv) when present. World: MPS, Z-up.
// T_device_cpf is the Gen1 CAD default (no MPS file carries it); Gen2 gaze is flagged in notes.
//
// Parameters: path (comma list of MPS folders, required), gaze (file, relative to the folder or
//             absolute), trajectory (file), hands = true, dataset = mps
#include "nodes/readers/reader.hpp"

namespace pr {

std::vector<Recording> open_mps(const Params& p);

}  // namespace pr
