#include "nodes/motion/motion.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace pr::motion {

const std::array<const char*, kJoints> kJointNames = {
    "pelvis",     "left_hip",    "right_hip",     "spine1",         "left_knee",  "right_knee",
    "spine2",     "left_ankle",  "right_ankle",   "spine3",         "left_foot",  "right_foot",
    "neck",       "left_collar", "right_collar",  "head",           "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist",    "right_wrist"};

const std::array<int, kJoints> kParents = {-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19};

const std::array<std::vector<int>, 5> kChains = {{{0, 2, 5, 8, 11}, {0, 1, 4, 7, 10}, {0, 3, 6, 9, 12, 15},
                                                  {9, 14, 17, 19, 21}, {9, 13, 16, 18, 20}}};

const std::array<Vec3, kJoints> kRawOffsets = {
    Vec3(0, 0, 0),  Vec3(1, 0, 0),  Vec3(-1, 0, 0), Vec3(0, 1, 0),  Vec3(0, -1, 0), Vec3(0, -1, 0),
    Vec3(0, 1, 0),  Vec3(0, -1, 0), Vec3(0, -1, 0), Vec3(0, 1, 0),  Vec3(0, 0, 1),  Vec3(0, 0, 1),
    Vec3(0, 1, 0),  Vec3(1, 0, 0),  Vec3(-1, 0, 0), Vec3(0, 0, 1),  Vec3(0, -1, 0), Vec3(0, -1, 0),
    Vec3(0, -1, 0), Vec3(0, -1, 0), Vec3(0, -1, 0), Vec3(0, -1, 0)};

const std::array<Vec3, kJoints> kTargetOffsets = {
    Vec3(0, 0, 0),         Vec3(0.103100, 0, 0),  Vec3(-0.109868, 0, 0), Vec3(0, 0.131603, 0),
    Vec3(0, -0.393589, 0), Vec3(0, -0.390126, 0), Vec3(0, 0.143164, 0),  Vec3(0, -0.432215, 0),
    Vec3(0, -0.425708, 0), Vec3(0, 0.057362, 0),  Vec3(0, 0, 0.143381),  Vec3(0, 0, 0.149541),
    Vec3(0, 0.219349, 0),  Vec3(0.137450, 0, 0),  Vec3(-0.143361, 0, 0), Vec3(0, 0, 0.103109),
    Vec3(0, -0.131558, 0), Vec3(0, -0.123003, 0), Vec3(0, -0.256925, 0), Vec3(0, -0.263132, 0),
    Vec3(0, -0.266010, 0), Vec3(0, -0.269718, 0)};

// ------------------------------------------------------------------------------ quaternions

Q qmul(const Q& a, const Q& b) {
  return {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z, a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
          a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x, a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}

Q qinv(const Q& q) { return {q.w, -q.x, -q.y, -q.z}; }

Vec3 qrot(const Q& q, const Vec3& v) {
  const Vec3 u(q.x, q.y, q.z);
  const Vec3 uv = u.cross(v);
  const Vec3 uuv = u.cross(uv);
  return v + 2.0 * (q.w * uv + uuv);
}

Q qbetween(const Vec3& a, const Vec3& b) {
  const Vec3 v = a.cross(b);
  const double w = std::sqrt(a.squaredNorm() * b.squaredNorm()) + a.dot(b);
  const double n = std::sqrt(w * w + v.squaredNorm());
  if (n < 1e-12 * (a.squaredNorm() + b.squaredNorm()) + 1e-300) {
    // Antiparallel (HumanML3D gives NaN here): half a turn about an axis perpendicular to a,
    // chosen as a × x̂ (or a × ŷ when a is along x).
    Vec3 axis = a.cross(Vec3::UnitX());
    if (axis.squaredNorm() < 1e-12 * a.squaredNorm()) axis = a.cross(Vec3::UnitY());
    axis.normalize();
    return {0, axis.x(), axis.y(), axis.z()};
  }
  return {w / n, v.x() / n, v.y() / n, v.z() / n};
}

Eigen::Matrix3d qmatrix(const Q& q) {
  const double s = 2.0 / (q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
  const double x = q.x, y = q.y, z = q.z, w = q.w;
  Eigen::Matrix3d m;
  m << 1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w),  //
      s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w),   //
      s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y);
  return m;
}

std::array<double, 6> cont6d(const Q& q) {
  const Eigen::Matrix3d m = qmatrix(q);
  return {m(0, 0), m(1, 0), m(2, 0), m(0, 1), m(1, 1), m(2, 1)};
}

Eigen::Matrix3d from_cont6d(const std::array<double, 6>& c) {
  const Vec3 x = Vec3(c[0], c[1], c[2]).normalized();
  const Vec3 z = x.cross(Vec3(c[3], c[4], c[5])).normalized();
  const Vec3 y = z.cross(x);
  Eigen::Matrix3d r;
  r.col(0) = x;
  r.col(1) = y;
  r.col(2) = z;
  return r;
}

// ------------------------------------------------------------------------------ canonical frame

Frames Canonical::frames(const Frames& f) const {
  Frames out(f.size());
  for (std::size_t t = 0; t < f.size(); ++t)
    for (int j = 0; j < kJoints; ++j) out[t][j] = point(f[t][j]);
  return out;
}

Canonical canonical_transform(const Frames& frames) {
  if (frames.empty()) throw std::invalid_argument("canonical_transform: no frames");
  Canonical c;
  c.floor = frames[0][0].y();
  for (const auto& f : frames)
    for (const auto& j : f) c.floor = std::min(c.floor, j.y());
  c.ox = frames[0][0].x();
  c.oz = frames[0][0].z();
  // HumanML3D face_joint_indx = [r_hip 2, l_hip 1, r_shoulder 17, l_shoulder 16]: right minus left.
  const BodyPose& p = frames[0];
  Vec3 across = (p[2] - p[1]) + (p[17] - p[16]);
  across.normalize();
  Vec3 forward = Vec3::UnitY().cross(across);
  forward.normalize();
  c.q0 = qbetween(forward, Vec3::UnitZ());
  return c;
}

// ------------------------------------------------------------------------------ smoothing, IK, FK

std::vector<Vec3> gaussian_filter(const std::vector<Vec3>& x, double sigma) {
  const int radius = static_cast<int>(4.0 * sigma + 0.5);
  std::vector<double> w(2 * radius + 1);
  double sum = 0;
  for (int k = -radius; k <= radius; ++k) sum += w[k + radius] = std::exp(-0.5 * k * k / (sigma * sigma));
  for (double& v : w) v /= sum;
  const int n = static_cast<int>(x.size());
  std::vector<Vec3> out(x.size(), Vec3::Zero());
  for (int t = 0; t < n; ++t)
    for (int k = -radius; k <= radius; ++k) out[t] += w[k + radius] * x[std::clamp(t + k, 0, n - 1)];  // "nearest"
  return out;
}

namespace {

// Per-frame facing r_t (§3.3); r_0 is the identity.
std::vector<Q> root_rotations(const Frames& g, bool smooth_forward, bool fix_facing_bug) {
  std::vector<Vec3> forward(g.size());
  for (std::size_t t = 0; t < g.size(); ++t) {
    const BodyPose& p = g[t];
    // Legacy quirk (MDM fix_bug=false): the IK unpacks the face joints in another order.
    Vec3 across = fix_facing_bug ? (p[2] - p[1]) + (p[17] - p[16]) : (p[1] - p[2]) + (p[17] - p[16]);
    across.normalize();
    forward[t] = Vec3::UnitY().cross(across);
  }
  if (smooth_forward) forward = gaussian_filter(forward, 20.0);
  std::vector<Q> r(g.size());
  for (std::size_t t = 0; t < g.size(); ++t) r[t] = qbetween(forward[t].normalized(), Vec3::UnitZ());
  if (!r.empty()) r[0] = Q{};
  return r;
}

}  // namespace

LocalRotations inverse_kinematics(const Frames& g, bool smooth_forward, bool fix_facing_bug) {
  const std::vector<Q> root = root_rotations(g, smooth_forward, fix_facing_bug);
  LocalRotations q(g.size());
  for (std::size_t t = 0; t < g.size(); ++t) {
    q[t][0] = root[t];
    for (const auto& chain : kChains) {
      Q r = root[t];  // each chain, arms included, restarts from the root rotation
      for (std::size_t k = 0; k + 1 < chain.size(); ++k) {
        const Vec3 v = (g[t][chain[k + 1]] - g[t][chain[k]]).normalized();
        const Q local = qmul(qinv(r), qbetween(kRawOffsets[chain[k + 1]], v));
        q[t][chain[k + 1]] = local;
        r = qmul(r, local);
      }
    }
  }
  return q;
}

Frames forward_kinematics(const LocalRotations& q, const std::vector<Vec3>& root, const std::array<Vec3, kJoints>& offsets) {
  Frames out(q.size());
  for (std::size_t t = 0; t < q.size(); ++t) {
    out[t][0] = root[t];
    for (const auto& chain : kChains) {
      Q r = q[t][0];
      for (std::size_t k = 1; k < chain.size(); ++k) {
        r = qmul(r, q[t][chain[k]]);
        out[t][chain[k]] = out[t][chain[k - 1]] + qrot(r, offsets[chain[k]]);
      }
    }
  }
  return out;
}

Frames retarget_to_target_skeleton(const Frames& frames) {
  if (frames.empty()) return frames;
  // scale = L_tgt / L_src with L = max|offset[5]| + max|offset[8]| (leg bones, frame 0).
  auto leg = [](const Vec3& a, const Vec3& b) { return a.cwiseAbs().maxCoeff() + b.cwiseAbs().maxCoeff(); };
  const BodyPose& f0 = frames[0];
  const double src = leg(f0[5] - f0[kParents[5]], f0[8] - f0[kParents[8]]);
  const double tgt = leg(kTargetOffsets[5], kTargetOffsets[8]);
  const double scale = tgt / src;
  const LocalRotations q = inverse_kinematics(frames, /*smooth_forward=*/false, /*fix_facing_bug=*/false);
  std::vector<Vec3> root(frames.size());
  for (std::size_t t = 0; t < frames.size(); ++t) root[t] = frames[t][0] * scale;
  return forward_kinematics(q, root, kTargetOffsets);
}

// ------------------------------------------------------------------------------ g⁻¹ and g

Features joints_to_features(const Frames& world, const FeatureOptions& o, Canonical* transform) {
  const std::size_t T = world.size();
  if (T < 2) throw std::invalid_argument("joints_to_features: need at least 2 frames");
  for (const auto& f : world)
    for (const auto& j : f)
      if (!j.allFinite()) throw std::invalid_argument("joints_to_features: non-finite joint position");
  const Frames src = o.retarget ? retarget_to_target_skeleton(world) : world;
  const Canonical c = canonical_transform(src);
  if (transform) *transform = c;
  const Frames g = c.frames(src);  // global_positions

  const LocalRotations q = inverse_kinematics(g, /*smooth_forward=*/true, o.fix_facing_bug);
  // HumanML3D's qfix: the root quaternions keep a continuous sign, or the angular velocity
  // asin(dq.y) jumps where the facing passes ±180° from the start. (The 6-D rotations do not
  // depend on the sign.)
  std::vector<Q> root(T);
  root[0] = q[0][0];
  for (std::size_t t = 1; t < T; ++t) {
    Q r = q[t][0];
    const Q& p = root[t - 1];
    if (r.w * p.w + r.x * p.x + r.y * p.y + r.z * p.z < 0) r = {-r.w, -r.x, -r.y, -r.z};
    root[t] = r;
  }
  Features f(static_cast<Eigen::Index>(T - 1), kFeatureDim);
  for (std::size_t t = 0; t + 1 < T; ++t) {
    const Q& r = root[t];
    const Q& r_next = root[t + 1];
    auto row = f.row(static_cast<Eigen::Index>(t));
    // Root: angular velocity (half the yaw change), linear velocity in the facing of t+1, height.
    const Q dq = qmul(r_next, qinv(r));
    row(0) = std::asin(std::clamp(dq.y, -1.0, 1.0));
    const Vec3 vel = qrot(r_next, g[t + 1][0] - g[t][0]);
    row(1) = vel.x();
    row(2) = vel.z();
    row(3) = g[t][0].y();
    // RIC positions: relative to the root in the ground plane, in the facing of t.
    for (int j = 1; j < kJoints; ++j) {
      const Vec3 p = qrot(r, g[t][j] - Vec3(g[t][0].x(), 0, g[t][0].z()));
      row.segment<3>(4 + 3 * (j - 1)) = p;
    }
    for (int j = 1; j < kJoints; ++j) {
      const auto c6 = cont6d(q[t][j]);
      for (int k = 0; k < 6; ++k) row(67 + 6 * (j - 1) + k) = c6[k];
    }
    for (int j = 0; j < kJoints; ++j) row.segment<3>(193 + 3 * j) = qrot(r, g[t + 1][j] - g[t][j]);
    const int feet[4] = {7, 10, 8, 11};
    for (int k = 0; k < 4; ++k)
      row(259 + k) = (g[t + 1][feet[k]] - g[t][feet[k]]).squaredNorm() < o.foot_threshold ? 1.0 : 0.0;
  }
  return f;
}

Frames features_to_joints(const Features& f) {
  if (f.cols() != kFeatureDim) throw std::invalid_argument("features_to_joints: rows must have 263 values");
  const Eigen::Index N = f.rows();
  Frames out(static_cast<std::size_t>(N));
  double theta = 0;  // exclusive cumulative sum of the angular velocities
  Vec3 root(0, 0, 0);
  for (Eigen::Index n = 0; n < N; ++n) {
    if (n > 0) theta += f(n - 1, 0);
    const Q q{std::cos(theta), 0, std::sin(theta), 0};
    const Q qi = qinv(q);
    if (n > 0) root += qrot(qi, Vec3(f(n - 1, 1), 0, f(n - 1, 2)));
    BodyPose& p = out[static_cast<std::size_t>(n)];
    p[0] = Vec3(root.x(), f(n, 3), root.z());
    for (int j = 1; j < kJoints; ++j) {
      Vec3 v = qrot(qi, Vec3(f(n, 4 + 3 * (j - 1)), f(n, 5 + 3 * (j - 1)), f(n, 6 + 3 * (j - 1))));
      v.x() += root.x();
      v.z() += root.z();
      p[j] = v;
    }
  }
  return out;
}

// ------------------------------------------------------------------------------ statistics

FeatureStats::FeatureStats() : mean_(kFeatureDim, 0.0), m2_(kFeatureDim, 0.0) {}

void FeatureStats::add(const Features& f) {
  for (Eigen::Index r = 0; r < f.rows(); ++r) {
    ++n_;
    for (int d = 0; d < kFeatureDim; ++d) {
      const double x = f(r, d), delta = x - mean_[d];
      mean_[d] += delta / static_cast<double>(n_);
      m2_[d] += delta * (x - mean_[d]);
    }
  }
}

void FeatureStats::merge(const FeatureStats& o) {
  if (o.n_ == 0) return;
  if (n_ == 0) {
    *this = o;
    return;
  }
  const double na = static_cast<double>(n_), nb = static_cast<double>(o.n_), n = na + nb;
  for (int d = 0; d < kFeatureDim; ++d) {
    const double delta = o.mean_[d] - mean_[d];
    mean_[d] += delta * nb / n;
    m2_[d] += o.m2_[d] + delta * delta * na * nb / n;
  }
  n_ += o.n_;
}

std::vector<double> FeatureStats::mean() const { return mean_; }

FeatureStats FeatureStats::from_state(std::size_t n, std::vector<double> mean, std::vector<double> m2) {
  if (mean.size() != static_cast<std::size_t>(kFeatureDim) || m2.size() != static_cast<std::size_t>(kFeatureDim))
    throw std::invalid_argument("FeatureStats: a state needs 263 means and 263 squared deviations");
  FeatureStats s;
  s.n_ = n;
  s.mean_ = std::move(mean);
  s.m2_ = std::move(m2);
  return s;
}

std::vector<double> FeatureStats::std_grouped() const {
  std::vector<double> s(kFeatureDim, 0.0);
  for (int d = 0; d < kFeatureDim; ++d) s[d] = n_ ? std::sqrt(m2_[d] / static_cast<double>(n_)) : 0.0;
  for (const auto& sl : kSlices) {
    double m = 0;
    for (int d = sl.begin; d < sl.end; ++d) m += s[d];
    m /= (sl.end - sl.begin);
    if (m <= 0) m = 1.0;  // a constant slice: leave it unscaled rather than divide by zero
    for (int d = sl.begin; d < sl.end; ++d) s[d] = m;
  }
  return s;
}

void normalise(Features& f, const std::vector<double>& mean, const std::vector<double>& std) {
  for (Eigen::Index r = 0; r < f.rows(); ++r)
    for (int d = 0; d < kFeatureDim; ++d) f(r, d) = (f(r, d) - mean[d]) / std[d];
}

void denormalise(Features& f, const std::vector<double>& mean, const std::vector<double>& std) {
  for (Eigen::Index r = 0; r < f.rows(); ++r)
    for (int d = 0; d < kFeatureDim; ++d) f(r, d) = f(r, d) * std[d] + mean[d];
}

}  // namespace pr::motion
