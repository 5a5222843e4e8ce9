#pragma once
// adt_reader — Aria Digital Twin ground-truth sequences (input-formats.md §2), and the recordings
// `primereach scenario` generates in the same format.
//
// Reads per folder: aria_trajectory.csv, eyegaze.csv (else mps/eye_gaze/general_eye_gaze.csv),
// scene_objects.csv + 3d_bounding_box.csv + instances.json (objects, boxes in the object frame),
// and the body Skeleton_<name>.json named by skeleton_aria_association.json (51 joints mapped
// by name to the 22 HumanML3D joints; spine2 = mid(Ab, Chest)). World: ADT scene, Y-up.
//
// Parameters: path (comma list of folders, required), gaze (file), body = true,
//             dataset (default from metadata.json: "adt", or "generated" for primereach scenes)
#include "nodes/readers/reader.hpp"

namespace pr {

std::vector<Recording> open_adt(const Params& p);

/// ADT's 51 skeleton joints → the 22 SMPL joints (input-formats.md §2 joint order).
BodyPose adt_joints_to_smpl(const std::vector<Vec3>& joints51);

}  // namespace pr
