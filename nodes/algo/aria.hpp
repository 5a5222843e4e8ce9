#pragma once
// Project Aria conventions (input-formats.md §0): CPF gaze directions and the default
// device-to-CPF transform.
#include "messages/geometry.hpp"

namespace pr::aria {

/// projectaria_tools getUnitVectorFromYawPitch: normalize(tan yaw, tan pitch, 1) in CPF.
Vec3 gaze_dir_from_yaw_pitch(double yaw, double pitch);

/// Combined yaw from the vergence schema's per-eye yaws (computeDepthAndCombinedGazeDirection
/// with the hard-coded 63 mm IPD): atan(x/z) = atan((tan l + tan r) / 2).
double combined_yaw(double left_yaw, double right_yaw);

/// Gen1 DVT-S CAD T_device_cpf (input-formats.md §0), used when no calibration JSON is given.
Pose default_device_T_cpf();

}  // namespace pr::aria
