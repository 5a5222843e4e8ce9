#pragma once
// Gaze-ray / target tests of curation.md §2-3 (paper supplementary, slab test + near miss).
#include "messages/geometry.hpp"

namespace pr {

struct SlabResult {
  bool hit = false;
  double t_near = 0, t_far = 0;
};

/// Slab test of the ray o + t·d against the box [lo, hi]. Hit iff t_near < t_far and t_far ≥ 0
/// (an origin inside the box counts). A zero direction component constrains nothing when the
/// origin lies within that slab and rules the hit out otherwise; 0·inf never occurs.
SlabResult slab_test(const Vec3& o, const Vec3& d, const Vec3& lo, const Vec3& hi);

struct IntersectResult {
  bool hit = false;        // the ray meets the box
  bool near_miss = false;  // gap to the box surface ≤ threshold, object in front
  double delta = 0;        // gap between the gaze line and the box surface (m)
  double t_closest = 0;    // distance along the ray to the point closest to the centre
  bool primed() const { return hit || near_miss; }
};

/// intersect(t) = hit ∨ near miss. Point targets are zero-size boxes: the slab test never hits
/// and the near miss is a perpendicular distance ≤ threshold with the point in front.
IntersectResult intersect(const Vec3& origin, const Vec3& dir, const Target& target,
                          double near_miss_m = 0.05);

}  // namespace pr
