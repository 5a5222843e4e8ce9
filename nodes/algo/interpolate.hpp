#pragma once
#include "messages/geometry.hpp"

namespace pr {

/// Pose between two samples: translation linear, rotation slerp along the shortest arc.
inline Pose interpolate(const Pose& a, const Pose& b, double w) {
  Quat qb = b.q;
  if (a.q.dot(qb) < 0) qb.coeffs() = -qb.coeffs();
  return {a.t + w * (b.t - a.t), a.q.slerp(w, qb).normalized()};
}

inline double weight(TimeNs t0, TimeNs t1, TimeNs t) {
  return t1 == t0 ? 0.0 : static_cast<double>(t - t0) / static_cast<double>(t1 - t0);
}

}  // namespace pr
