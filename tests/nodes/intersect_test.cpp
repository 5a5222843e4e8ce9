// Gaze ray vs target (curation.md §2-3): the slab test with its zero-direction and inside-the-box
// cases, the near-miss gap δ against τ = 0.05 m (with the object in front), and point targets.
#include "nodes/algo/intersect.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace pr {
namespace intersect_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

constexpr double kInf = std::numeric_limits<double>::infinity();

const Vec3 kLo(-0.5, -0.5, 4.5), kHi(0.5, 0.5, 5.5);  // unit cube centred at (0, 0, 5)

bool no_nan(const SlabResult& s) { return !std::isnan(s.t_near) && !std::isnan(s.t_far); }

// ================================================================== slab test

// Rays along ±x, ±y, ±z toward the cube hit it, with the entry/exit distances of the slab method.
TEST(SlabTest, HitsAlongEachAxis) {
  const Vec3 c(0, 0, 5);
  for (int axis = 0; axis < 3; ++axis) {
    for (double sign : {1.0, -1.0}) {
      SCOPED_TRACE(testing::Message() << "axis " << axis << " sign " << sign);
      Vec3 d = Vec3::Zero();
      d[axis] = sign;
      const Vec3 o = c - 3.0 * d;  // 3 m before the centre, looking at it
      SlabResult s = slab_test(o, d, kLo, kHi);
      EXPECT_TRUE(s.hit);
      EXPECT_DOUBLE_EQ(s.t_near, 2.5);
      EXPECT_DOUBLE_EQ(s.t_far, 3.5);
      EXPECT_TRUE(no_nan(s));
      // The same ray looking away: the box is behind.
      EXPECT_FALSE(slab_test(o, -d, kLo, kHi).hit);
    }
  }
}

// Offsetting the ray sideways by just under / just over the half size flips hit to miss, per axis.
TEST(SlabTest, MissesBesideEachFace) {
  const Vec3 c(0, 0, 5);
  for (int axis = 0; axis < 3; ++axis) {
    const int side = (axis + 1) % 3;
    Vec3 d = Vec3::Zero();
    d[axis] = 1;
    for (double off : {0.49, -0.49, 0.51, -0.51, 2.0}) {
      SCOPED_TRACE(testing::Message() << "axis " << axis << " offset " << off);
      Vec3 o = c - 3.0 * d;
      o[side] += off;
      EXPECT_EQ(slab_test(o, d, kLo, kHi).hit, std::abs(off) < 0.5);
    }
  }
}

TEST(SlabTest, ObliqueHitAndMiss) {
  const Vec3 o(0, 0, 0);
  EXPECT_TRUE(slab_test(o, Vec3(0.05, 0.05, 1).normalized(), kLo, kHi).hit);
  EXPECT_FALSE(slab_test(o, Vec3(0.2, 0, 1).normalized(), kLo, kHi).hit);  // at z = 4.5, x = 0.9
  // A diagonal ray (x + z constant) just past the edge x = 0.5, z = 5.5: it leaves the z slab before it
  // enters the x slab. 2 cm nearer, it cuts the box.
  EXPECT_FALSE(slab_test(Vec3(-2, 0, 8.01), Vec3(1, 0, -1).normalized(), kLo, kHi).hit);
  EXPECT_TRUE(slab_test(Vec3(-2, 0, 7.99), Vec3(1, 0, -1).normalized(), kLo, kHi).hit);
}

// An origin inside the box is a hit (t_near < 0 ≤ t_far), whichever way the ray looks.
TEST(SlabTest, OriginInsideBoxIsHit) {
  for (const Vec3& d :
       {Vec3(0, 0, 1), Vec3(0, 0, -1), Vec3(1, 1, 1).normalized(), Vec3(-0.3, 0.9, 0.1).normalized()}) {
    SlabResult s = slab_test(Vec3(0.1, -0.2, 5.3), d, kLo, kHi);
    EXPECT_TRUE(s.hit);
    EXPECT_LT(s.t_near, 0);
    EXPECT_GE(s.t_far, 0);
  }
}

TEST(SlabTest, BoxBehindOriginIsNoHit) {
  SlabResult s = slab_test(Vec3(0, 0, 10), Vec3(0, 0, 1), kLo, kHi);
  EXPECT_FALSE(s.hit);
  EXPECT_LT(s.t_far, 0);  // the line meets the box, but behind the origin
  EXPECT_LT(s.t_near, s.t_far);
  EXPECT_FALSE(slab_test(Vec3(0.2, 0.2, 20), Vec3(0.01, 0.01, 1).normalized(), kLo, kHi).hit);
  // An origin on the far face, looking away: t_far = 0 still counts (≥ 0).
  EXPECT_TRUE(slab_test(Vec3(0, 0, 5.5), Vec3(0, 0, 1), kLo, kHi).hit);
}

// d_i = 0 inside the slab constrains nothing, outside it rules the hit out; no NaN either way, also
// on the slab's boundary where (lo - o) / d would be 0 / 0.
TEST(SlabTest, ZeroDirectionComponents) {
  // Along z only, origin inside the x and y slabs: hit with the z-slab distances.
  SlabResult s = slab_test(Vec3(0.2, -0.3, 0), Vec3(0, 0, 1), kLo, kHi);
  EXPECT_TRUE(s.hit);
  EXPECT_DOUBLE_EQ(s.t_near, 4.5);
  EXPECT_DOUBLE_EQ(s.t_far, 5.5);
  EXPECT_TRUE(no_nan(s));
  // Outside the x slab with d_x = 0: never a hit.
  s = slab_test(Vec3(0.6, 0, 0), Vec3(0, 0, 1), kLo, kHi);
  EXPECT_FALSE(s.hit);
  EXPECT_TRUE(no_nan(s));
  s = slab_test(Vec3(0, -0.7, 0), Vec3(0, 0, 1), kLo, kHi);
  EXPECT_FALSE(s.hit);
  EXPECT_TRUE(no_nan(s));
  // Exactly on the slab boundaries (o_i == lo_i or hi_i) counts as inside.
  for (double x : {-0.5, 0.5}) {
    s = slab_test(Vec3(x, 0.5, 0), Vec3(0, 0, 1), kLo, kHi);
    EXPECT_TRUE(s.hit) << x;
    EXPECT_TRUE(no_nan(s)) << x;
  }
  // Negative zero is zero too.
  s = slab_test(Vec3(0, 0, 0), Vec3(-0.0, -0.0, 1), kLo, kHi);
  EXPECT_TRUE(s.hit);
  EXPECT_TRUE(no_nan(s));
  // Two zero components along y, inside and outside.
  EXPECT_TRUE(slab_test(Vec3(0, -3, 5), Vec3(0, 1, 0), kLo, kHi).hit);
  EXPECT_FALSE(slab_test(Vec3(0, -3, 6), Vec3(0, 1, 0), kLo, kHi).hit);
  // Infinite box extents with a zero component (0 · inf would be NaN if not branched).
  s = slab_test(Vec3(0, 0, 0), Vec3(0, 0, 1), Vec3(-kInf, -kInf, 1), Vec3(kInf, kInf, 2));
  EXPECT_TRUE(s.hit);
  EXPECT_TRUE(no_nan(s));
  EXPECT_DOUBLE_EQ(s.t_near, 1);
  EXPECT_DOUBLE_EQ(s.t_far, 2);
}

// A ray that only touches an edge or corner has t_near == t_far: not a hit (strict <).
TEST(SlabTest, GrazingTouchIsNoHit) {
  // Touches the edge x = -0.5, z = 4.5 at 45° (x + z = 4 along the ray).
  SlabResult s = slab_test(Vec3(1.0, 0, 3.0), Vec3(-1, 0, 1).normalized(), kLo, kHi);
  EXPECT_DOUBLE_EQ(s.t_near, s.t_far);
  EXPECT_FALSE(s.hit);
}

// ================================================================== point targets

// A zero-size box is never hit by the slab test, even by a ray through the point itself.
TEST(Intersect, PointTargetNeverSlabHits) {
  const Vec3 p(0.3, 1.2, 2.0);
  const Target t = Target::point(p);
  for (const Vec3& o : {Vec3(0, 0, 0), Vec3(0.3, 1.2, 0), Vec3(1, 1, 1)}) {
    const Vec3 d = (p - o).normalized();
    EXPECT_FALSE(slab_test(o, d, t.lo(), t.hi()).hit);
    IntersectResult r = intersect(o, d, t);
    EXPECT_FALSE(r.hit);
    EXPECT_TRUE(r.near_miss);  // the line passes through the point: δ = 0, point in front
    EXPECT_NEAR(r.delta, 0.0, 1e-12);
    EXPECT_TRUE(r.primed());
  }
}

// Point target: near miss iff the perpendicular distance to the gaze ray is ≤ 5 cm and the point is
// in front.
TEST(Intersect, PointTargetPerpendicularDistance) {
  const Vec3 o(0, 0, 0), d(0, 0, 1);
  struct Case {
    Vec3 p;
    bool near;
    double delta;
  };
  for (const Case& c : {Case{Vec3(0.02, 0, 2), true, 0.02}, Case{Vec3(0, -0.04, 1), true, 0.04},
                        Case{Vec3(0.05, 0, 3), true, 0.05},  // exactly τ: ≤
                        Case{Vec3(0.06, 0, 3), false, 0.06}, Case{Vec3(0.03, 0.04, 1), true, 0.05},
                        Case{Vec3(0.3, 0.4, 10), false, 0.5}, Case{Vec3(0.01, 0, -1), false, 0.01},  // behind
                        Case{Vec3(0, 0, -0.5), false, 0.0}}) {
    SCOPED_TRACE(testing::Message() << c.p.transpose());
    IntersectResult r = intersect(o, d, Target::point(c.p));
    EXPECT_FALSE(r.hit);
    EXPECT_NEAR(r.delta, c.delta, 1e-9);
    EXPECT_EQ(r.near_miss, c.near);
    EXPECT_NEAR(r.t_closest, c.p.z(), 1e-12);
    EXPECT_EQ(r.primed(), c.near);
  }
}

// A point exactly at the origin (t_c = 0) counts as in front.
TEST(Intersect, PointAtOriginIsInFront) {
  IntersectResult r = intersect(Vec3(1, 2, 3), Vec3(0, 1, 0), Target::point(Vec3(1, 2, 3)));
  EXPECT_EQ(r.t_closest, 0.0);
  EXPECT_TRUE(r.near_miss);
}

// ================================================================== box targets: near miss

// A gaze ray passing beside a 0.1 m cube at a controlled gap to its face. The ray is oblique (not axis
// aligned) but perpendicular to the face normal at its closest approach, so the gap measured from the
// centre toward the ray is exactly the distance to the face.
TEST(Intersect, NearMissGapSweep) {
  const Vec3 c(0.3, 1.1, 2.0);
  const double half = 0.05;
  const Target cube = Target::box(c - Vec3::Constant(half), c + Vec3::Constant(half));
  const Vec3 d = Vec3(0, 0.6, 0.8);  // unit, in the y-z plane; the face normal is +x
  struct Case {
    double gap;
    bool near;
  };
  for (const Case& k : {Case{0.02, true}, Case{0.03, true}, Case{0.04, true}, Case{0.049, true},
                        Case{0.051, false}, Case{0.08, false}, Case{0.10, false}, Case{0.12, false}}) {
    SCOPED_TRACE(k.gap);
    const Vec3 p_c = c + Vec3(half + k.gap, 0, 0);  // closest point of the ray to the centre
    const Vec3 o = p_c - 1.5 * d;                   // origin 1.5 m before it
    IntersectResult r = intersect(o, d, cube);
    EXPECT_FALSE(r.hit);
    EXPECT_NEAR(r.delta, k.gap, 1e-9);
    EXPECT_NEAR(r.t_closest, 1.5, 1e-9);
    EXPECT_EQ(r.near_miss, k.near);
    EXPECT_EQ(r.primed(), k.near);
    // Same geometry with the object behind the viewer: never a near miss.
    IntersectResult b = intersect(p_c + 1.5 * d, d, cube);
    EXPECT_LT(b.t_closest, 0);
    EXPECT_NEAR(b.delta, k.gap, 1e-9);
    EXPECT_FALSE(b.near_miss);
    EXPECT_FALSE(b.primed());
  }
}

// δ exactly τ = 0.05 m is a near miss (≤). Coordinates chosen so every step is exact in binary.
TEST(Intersect, GapExactlyThresholdIsNearMiss) {
  const Target cube = Target::box(Vec3(-0.0625, -0.0625, 1.9375), Vec3(0.0625, 0.0625, 2.0625));
  IntersectResult r = intersect(Vec3(0.0625 + 0.05, 0, 0), Vec3(0, 0, 1), cube);
  EXPECT_FALSE(r.hit);
  EXPECT_EQ(r.delta, 0.05);
  EXPECT_TRUE(r.near_miss);
  // A threshold one ulp below δ turns it off.
  EXPECT_FALSE(
      intersect(Vec3(0.0625 + 0.05, 0, 0), Vec3(0, 0, 1), cube, std::nextafter(0.05, 0.0)).near_miss);
  // The threshold parameter is honoured.
  EXPECT_TRUE(intersect(Vec3(0.0625 + 0.08, 0, 0), Vec3(0, 0, 1), cube, 0.1).near_miss);
  EXPECT_FALSE(intersect(Vec3(0.0625 + 0.08, 0, 0), Vec3(0, 0, 1), cube).near_miss);
}

// δ worked out by hand for non-axial approach directions: toward an edge and toward a face at an
// angle (curation.md §3: slab from the centre along d̂_c, p_i = c + t_near·d̂_c, δ = |p_i − p_c|).
TEST(Intersect, DeltaHandComputedCases) {
  const Vec3 c(0, 0, 2);
  const Target cube = Target::box(c - Vec3::Constant(0.05), c + Vec3::Constant(0.05));
  const Vec3 d(0, 0, 1);
  // 1. Ray at (0.1, 0.1): d̂_c = -(1,1,0)/√2, t_near = -0.05√2, p_i = corner edge (0.05, 0.05):
  //    δ = √2 · 0.05 ≈ 0.0707 > τ.
  IntersectResult r = intersect(Vec3(0.1, 0.1, 0), d, cube);
  EXPECT_NEAR(r.delta, std::sqrt(2.0) * 0.05, 1e-9);
  EXPECT_FALSE(r.near_miss);
  // 2. Ray at (0.08, 0.08): δ = √2 · 0.03 ≈ 0.0424 ≤ τ, although each axis gap alone is 0.03.
  r = intersect(Vec3(0.08, 0.08, 0), d, cube);
  EXPECT_NEAR(r.delta, std::sqrt(2.0) * 0.03, 1e-9);
  EXPECT_TRUE(r.near_miss);
  // 3. Ray at (0.2, 0.1): d̂_c = -(2,1,0)/√5; x slab at t = -0.025√5 is reached first, p_i = (0.05, 0.025),
  //    δ = |(0.15, 0.075)| = 0.075√5 ≈ 0.1677.
  r = intersect(Vec3(0.2, 0.1, 0), d, cube);
  EXPECT_NEAR(r.delta, 0.075 * std::sqrt(5.0), 1e-9);
  EXPECT_FALSE(r.near_miss);
  // 4. Ray at (0.07, -0.01): p_i = (0.05, -0.05/7), δ = |(0.02, -0.01 + 0.05/7)| = (1/7)·|(0.14, -0.02)|.
  r = intersect(Vec3(0.07, -0.01, 0), d, cube);
  EXPECT_NEAR(r.delta, std::hypot(0.02, -0.01 + 0.05 / 7), 1e-9);
  EXPECT_TRUE(r.near_miss);
  // 5. A non-cubic box (0.4 × 0.1 × 0.1) with the ray beside its long side: gap 0.03 to the y face.
  const Target bar = Target::box(Vec3(-0.2, -0.05, 1.95), Vec3(0.2, 0.05, 2.05));
  r = intersect(Vec3(0.15, 0.08, 0), d, bar);
  // d̂_c = -(0.15, 0.08)/0.17; y slab first: t = -0.05/(0.08/0.17) = -0.10625, p_i = (0.09375, 0.05).
  EXPECT_NEAR(r.delta, std::hypot(0.15 - 0.09375, 0.03), 1e-9);
  EXPECT_FALSE(r.hit);
}

// Direct hits: δ = 0 through the centre; hits count as primed regardless of δ.
TEST(Intersect, HitsAndLineThroughCentre) {
  const Target cube = Target::box(Vec3(-0.05, -0.05, 1.95), Vec3(0.05, 0.05, 2.05));
  IntersectResult r = intersect(Vec3(0, 0, 0), Vec3(0, 0, 1), cube);
  EXPECT_TRUE(r.hit);
  EXPECT_EQ(r.delta, 0.0);
  EXPECT_NEAR(r.t_closest, 2.0, 1e-12);
  EXPECT_TRUE(r.primed());
  // Off-centre hit of a large box: primed by the hit even though the centre is far from the line.
  const Target big = Target::box(Vec3(-1, -1, 4), Vec3(1, 1, 6));
  r = intersect(Vec3(0.9, 0.9, 0), Vec3(0, 0, 1), big);
  EXPECT_TRUE(r.hit);
  EXPECT_TRUE(r.primed());
  // Line through the centre of a box behind: not a hit, not a near miss.
  r = intersect(Vec3(0, 0, 3), Vec3(0, 0, 1), cube);
  EXPECT_FALSE(r.hit);
  EXPECT_FALSE(r.near_miss);
  EXPECT_FALSE(r.primed());
  // Viewer inside the box: a hit whichever way it looks.
  r = intersect(Vec3(0.01, 0.02, 2.0), Vec3(0, 1, 0), cube);
  EXPECT_TRUE(r.hit);
}

// No NaN anywhere for axis-aligned gaze with zero components and a box whose centre is on a slab
// boundary of the ray (the §2 0·inf pitfall), nor for a flat box.
TEST(Intersect, NoNanInDegenerateGeometry) {
  const Target flat = Target::box(Vec3(-0.1, 0.0, 1.9), Vec3(0.1, 0.0, 2.1));  // zero height
  for (const Vec3& o : {Vec3(0, 0, 0), Vec3(0, 0.03, 0), Vec3(0.2, 0.0, 0), Vec3(0, -0.2, 2.0)}) {
    for (const Vec3& d : {Vec3(0, 0, 1), Vec3(0, 1, 0), Vec3(1, 0, 0)}) {
      IntersectResult r = intersect(o, d, flat);
      EXPECT_FALSE(std::isnan(r.delta)) << o.transpose() << " / " << d.transpose();
      EXPECT_FALSE(std::isnan(r.t_closest));
    }
  }
  // Ray 3 cm above the flat box, along z: passes over it (the slab in y has zero thickness).
  IntersectResult r = intersect(Vec3(0, 0.03, 0), Vec3(0, 0, 1), flat);
  EXPECT_FALSE(r.hit);
  EXPECT_NEAR(r.delta, 0.03, 1e-12);
  EXPECT_TRUE(r.near_miss);
}

}  // namespace intersect_test
}  // namespace pr
