#pragma once
// The HumanML3D motion representation (skeleton-and-features.md): the 22-joint skeleton, the
// quaternion conventions, canonicalisation, g⁻¹ (joints → 263-dim features) and g (features →
// joints), the optional "uniform skeleton" retargeting, and feature statistics. Eigen, double
// precision; model/ has the batched, differentiable libtorch g.
#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "messages/geometry.hpp"

namespace pr::motion {

inline constexpr int kJoints = 22;
inline constexpr int kFeatureDim = 263;  // 4 + 63 + 126 + 66 + 4

extern const std::array<const char*, kJoints> kJointNames;
extern const std::array<int, kJoints> kParents;  // -1 for the pelvis
extern const std::array<std::vector<int>, 5> kChains;
extern const std::array<Vec3, kJoints> kRawOffsets;     // unit directions of the bones
extern const std::array<Vec3, kJoints> kTargetOffsets;  // HumanML3D's target skeleton (000021 frame 0)

/// Feature slices (begin, end) in the 263-dim vector.
struct Slice {
  int begin, end;
};
inline constexpr std::array<Slice, 7> kSlices = {{{0, 1}, {1, 3}, {3, 4}, {4, 67}, {67, 193}, {193, 259}, {259, 263}}};

/// Quaternion (w, x, y, z), real part first, as HumanML3D's common/quaternion.py.
struct Q {
  double w = 1, x = 0, y = 0, z = 0;
};
Q qmul(const Q& a, const Q& b);  // Hamilton product a ⊗ b
Q qinv(const Q& q);              // (w, −x, −y, −z)
Vec3 qrot(const Q& q, const Vec3& v);
Q qbetween(const Vec3& a, const Vec3& b);  // rotation taking direction a to direction b (antiparallel: a half turn)
Eigen::Matrix3d qmatrix(const Q& q);
std::array<double, 6> cont6d(const Q& q);  // first two columns of the rotation matrix
Eigen::Matrix3d from_cont6d(const std::array<double, 6>& c);

using Frames = std::vector<BodyPose>;  // T frames of 22 joints
using Features = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;  // N × 263
using LocalRotations = std::vector<std::array<Q, kJoints>>;

/// The per-sequence transform of §3.1: p' = qrot(q0, p − (ox, floor, oz)). External 3-D quantities
/// (object location, gaze rays, the preceding frame) are mapped with the same transform.
struct Canonical {
  double floor = 0, ox = 0, oz = 0;
  Q q0;
  Vec3 point(const Vec3& p) const { return qrot(q0, p - Vec3(ox, floor, oz)); }
  Vec3 direction(const Vec3& d) const { return qrot(q0, d); }
  Vec3 inverse_point(const Vec3& p) const { return qrot(qinv(q0), p) + Vec3(ox, floor, oz); }
  Frames frames(const Frames& f) const;
};

/// The transform from `frames` (floor over all frames, root and facing of frame 0).
Canonical canonical_transform(const Frames& frames);

struct FeatureOptions {
  bool fix_facing_bug = false;  // false: HumanML3D's legacy across vector in the IK facing (needed for its Mean/Std)
  bool retarget = false;        // HumanML3D's uniform skeleton first (off for P&R data: it moves the wrists)
  double foot_threshold = 0.002;  // squared m per frame
};

/// g⁻¹: T world frames (Y-up, 20 fps) → (T−1) × 263 features of the canonicalised motion.
/// `transform` receives the canonicalisation used. Throws std::invalid_argument for T < 2 or
/// non-finite input.
Features joints_to_features(const Frames& world, const FeatureOptions& options = {}, Canonical* transform = nullptr);

/// g (recover_from_ric): N × 263 de-normalised features → N frames, canonical frame.
Frames features_to_joints(const Features& f);

/// Swing-only IK per chain (§3.5) with the facing of §3.3; `smooth_forward` applies the σ = 20
/// Gaussian filter to the facing.
LocalRotations inverse_kinematics(const Frames& global, bool smooth_forward, bool fix_facing_bug);

/// FK (§3.6) from local rotations, root positions and bone offsets.
Frames forward_kinematics(const LocalRotations& q, const std::vector<Vec3>& root, const std::array<Vec3, kJoints>& offsets);

/// HumanML3D's uniform_skeleton: the motion re-posed on the target bone lengths (§3.0).
Frames retarget_to_target_skeleton(const Frames& frames);

/// 1-D Gaussian filter along time, boundary "nearest", truncated at 4σ (scipy.ndimage semantics).
std::vector<Vec3> gaussian_filter(const std::vector<Vec3>& x, double sigma);

/// Per-dimension mean and (population) std over feature rows, with HumanML3D's group-averaged
/// std: each slice's std is replaced by the mean of that slice's stds. Mergeable (Chan et al.).
class FeatureStats {
 public:
  FeatureStats();
  void add(const Features& f);
  void merge(const FeatureStats& o);
  std::size_t rows() const { return n_; }
  std::vector<double> mean() const;
  std::vector<double> std_grouped() const;  // every entry > 0 (a zero-variance slice gets 1)
  /// The exact accumulator state (count, running means, sums of squared deviations), so partial
  /// statistics can be saved and merged later with the same bits as in one process.
  const std::vector<double>& m2() const { return m2_; }
  static FeatureStats from_state(std::size_t n, std::vector<double> mean, std::vector<double> m2);

 private:
  std::size_t n_ = 0;
  std::vector<double> mean_, m2_;
};

/// Normalise / de-normalise rows in place: (v − mean) / std and back.
void normalise(Features& f, const std::vector<double>& mean, const std::vector<double>& std);
void denormalise(Features& f, const std::vector<double>& mean, const std::vector<double>& std);

}  // namespace pr::motion
