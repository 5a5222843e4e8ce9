#pragma once
// Geometry types shared by every message and node. World frames keep the recording's native
// orientation (MPS/HOT3D: Z-up, ADT/BVH: Y-up) until the sequence cutter converts to Y-up.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <limits>

namespace pr {

using TimeNs = std::int64_t;  // nanoseconds on the recording's device clock
using Vec3 = Eigen::Vector3d;
using Quat = Eigen::Quaterniond;

inline constexpr TimeNs kNoTime = std::numeric_limits<TimeNs>::min();
inline constexpr int kBodyJoints = 22;  // HumanML3D / SMPL body joints
using BodyPose = std::array<Vec3, kBodyJoints>;

inline double ns_to_s(TimeNs t) { return static_cast<double>(t) * 1e-9; }
inline TimeNs s_to_ns(double s) { return static_cast<TimeNs>(s * 1e9 + (s >= 0 ? 0.5 : -0.5)); }

/// Rigid transform T_a_b: maps points in frame b into frame a.
struct Pose {
  Vec3 t = Vec3::Zero();
  Quat q = Quat::Identity();

  Vec3 apply(const Vec3& p) const { return q * p + t; }
  Pose operator*(const Pose& o) const { return {q * o.t + t, q * o.q}; }
  Pose inverse() const {
    Quat qi = q.conjugate();
    return {-(qi * t), qi};
  }
};

inline bool operator==(const Pose& a, const Pose& b) {
  return a.t == b.t && a.q.coeffs() == b.q.coeffs();
}

/// Axis-aligned box or point target in a world frame. A point target is a zero-size box.
struct Target {
  Vec3 center = Vec3::Zero();
  bool has_box = false;
  Vec3 min = Vec3::Zero();
  Vec3 max = Vec3::Zero();

  static Target point(const Vec3& p) { return {p, false, p, p}; }
  static Target box(const Vec3& lo, const Vec3& hi) { return {(lo + hi) * 0.5, true, lo, hi}; }
  // The box the intersection tests use: the box itself, or the degenerate box of a point.
  Vec3 lo() const { return has_box ? min : center; }
  Vec3 hi() const { return has_box ? max : center; }
  bool operator==(const Target&) const = default;
};

}  // namespace pr
