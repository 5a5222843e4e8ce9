#include "nodes/algo/aria.hpp"

#include <cmath>

namespace pr::aria {

Vec3 gaze_dir_from_yaw_pitch(double yaw, double pitch) {
  return Vec3(std::tan(yaw), std::tan(pitch), 1.0).normalized();
}

double combined_yaw(double left_yaw, double right_yaw) {
  return std::atan(0.5 * (std::tan(left_yaw) + std::tan(right_yaw)));
}

Pose default_device_T_cpf() {
  Eigen::Matrix3d r;
  r << -0.031860, -0.998630, -0.041521,
        0.793353,  0.000000, -0.608761,
        0.607927, -0.052336,  0.792266;
  // The CAD table is rounded to 6 digits: re-orthonormalise so the rotation is proper.
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d rot = svd.matrixU() * svd.matrixV().transpose();
  Pose p;
  p.q = Quat(rot).normalized();
  p.t = Vec3(0.004953, -0.049148, -0.049185);
  return p;
}

}  // namespace pr::aria
