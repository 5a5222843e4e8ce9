#include "nodes/algo/intersect.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace pr {

SlabResult slab_test(const Vec3& o, const Vec3& d, const Vec3& lo, const Vec3& hi) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  double t_near = -kInf, t_far = kInf;
  for (int i = 0; i < 3; ++i) {
    if (d[i] == 0.0) {
      if (o[i] < lo[i] || o[i] > hi[i]) return {false, t_near, t_far};
      continue;  // parallel to this slab and inside it: no constraint
    }
    double t1 = (lo[i] - o[i]) / d[i];
    double t2 = (hi[i] - o[i]) / d[i];
    t_near = std::max(t_near, std::min(t1, t2));
    t_far = std::min(t_far, std::max(t1, t2));
  }
  return {t_near < t_far && t_far >= 0.0, t_near, t_far};
}

IntersectResult intersect(const Vec3& origin, const Vec3& dir, const Target& target, double near_miss_m) {
  IntersectResult r;
  const Vec3 lo = target.lo(), hi = target.hi();
  r.hit = slab_test(origin, dir, lo, hi).hit;
  const Vec3 c = target.has_box ? Vec3((lo + hi) * 0.5) : target.center;
  r.t_closest = (c - origin).dot(dir);
  const Vec3 p_c = origin + r.t_closest * dir;
  const Vec3 to_centre = c - p_c;
  const double dist = to_centre.norm();
  if (dist == 0.0) {
    // The gaze line passes through the centre: a hit for a box, δ = 0 for a point.
    r.delta = 0.0;
  } else {
    const Vec3 d_c = to_centre / dist;
    // From the centre (inside the box), t_near ≤ 0 reaches the surface toward p_c.
    SlabResult s = slab_test(c, d_c, lo, hi);
    double t_near = std::isfinite(s.t_near) ? std::min(s.t_near, 0.0) : 0.0;
    const Vec3 p_i = c + t_near * d_c;
    r.delta = (p_i - p_c).norm();
  }
  r.near_miss = r.delta <= near_miss_m && r.t_closest >= 0.0;
  return r;
}

}  // namespace pr
