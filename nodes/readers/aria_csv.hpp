#pragma once
// Sources for the CSV files shared by Aria MPS, ADT and HOT3D (input-formats.md §0-3).
#include <memory>
#include <string>

#include "nodes/readers/batch_source.hpp"

namespace pr {

/// closed_loop_trajectory.csv / aria_trajectory.csv → PoseBatch (T_world_device, qx..qw columns).
std::unique_ptr<Source> open_closed_loop_trajectory(const std::string& path);

/// Eye gaze in any schema (legacy v1/v2, vergence, Gen2), detected from the header.
/// `schema` receives "legacy", "vergence" or "gen2".
std::unique_ptr<Source> open_eye_gaze(const std::string& path, std::string* schema = nullptr);

/// hand_tracking/wrist_and_palm_poses.csv → HandBatch in the device frame.
std::unique_ptr<Source> open_wrist_and_palm(const std::string& path);

/// ADT/HOT3D object-pose schema (object_uid, timestamp[ns], t_wo_*, q_wo_w,x,y,z; w first) →
/// ObjectStateBatch. Static rows (timestamp −1) get time 0. `offset_ns` is added to times.
std::unique_ptr<Source> open_object_poses(const std::string& path, TimeNs offset_ns = 0);

/// The same schema read as a device trajectory (HOT3D headset_trajectory.csv) → PoseBatch.
std::unique_ptr<Source> open_object_schema_trajectory(const std::string& path, TimeNs offset_ns = 0);

/// Reads a unit quaternion, normalising it; throws DataError if it is far from unit length.
Quat read_quat(const CsvRow& csv, int w, int x, int y, int z);
/// A microsecond timestamp column as ns; DataError if ×1000 would overflow (damage, not time).
TimeNs us_to_ns(const CsvRow& csv, int col);

}  // namespace pr
