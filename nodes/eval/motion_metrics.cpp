#include "nodes/eval/motion_metrics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace pr::eval {
namespace {

constexpr int kPelvis = 0, kLeftFoot = 10, kRightFoot = 11, kNeck = 12, kHead = 15;
constexpr int kLeftShoulder = 16, kRightShoulder = 17, kLeftWrist = 20, kRightWrist = 21;

void require_same_length(const Motion& pred, const Motion& gt) {
  if (pred.size() != gt.size() || pred.empty())
    throw std::invalid_argument("prediction has " + std::to_string(pred.size()) + " frames, ground truth " +
                                std::to_string(gt.size()));
}

}  // namespace

int MetricParams::tau_frames() const { return static_cast<int>(std::lround(prime_tau_s * fps)); }
int MetricParams::sigma_frames() const { return static_cast<int>(std::lround(prime_sigma_s * fps)); }

Vec3 head_up(const BodyPose& p) { return (p[kHead] - p[kNeck]).normalized(); }
Vec3 head_left(const BodyPose& p) { return (p[kLeftShoulder] - p[kRightShoulder]).normalized(); }

HeadRays head_rays(const Motion& joints, double theta0) {
  HeadRays r;
  r.origin.reserve(joints.size());
  r.forward.reserve(joints.size());
  for (const BodyPose& p : joints) {
    const Vec3 l = head_left(p);
    const Vec3 f0 = l.cross(head_up(p)).normalized();
    r.origin.push_back(p[kHead]);
    r.forward.push_back(theta0 == 0 ? f0 : Eigen::AngleAxisd(theta0, l) * f0);
  }
  return r;
}

std::optional<double> gaze_pitch_offset(const BodyPose& p, const Vec3& gaze) {
  if (!gaze.allFinite()) return std::nullopt;
  const Vec3 l = head_left(p);
  const Vec3 f0 = l.cross(head_up(p)).normalized();
  const Vec3 g = gaze - gaze.dot(l) * l;  // the part of the gaze a rotation about l can reach
  if (g.norm() < 1e-6 || !f0.allFinite()) return std::nullopt;
  return std::atan2(f0.cross(g).dot(l), f0.dot(g));
}

double point_ray_distance(const Vec3& origin, const Vec3& forward, const Vec3& o) {
  const Vec3 v = o - origin;
  const double s = v.dot(forward);
  return s >= 0 ? (v - s * forward).norm() : v.norm();
}

PrimeTrace prime_trace(const HeadRays& rays, const Vec3& o, double fps) {
  PrimeTrace t;
  const std::size_t n = rays.origin.size();
  t.dist.resize(n);
  t.omega.assign(n, std::numeric_limits<double>::quiet_NaN());
  for (std::size_t i = 0; i < n; ++i) {
    t.dist[i] = point_ray_distance(rays.origin[i], rays.forward[i], o);
    if (i == 0) continue;
    const Vec3& a = rays.forward[i - 1];
    const Vec3& b = rays.forward[i];
    t.omega[i] = std::atan2(a.cross(b).norm(), a.dot(b)) * fps;  // exact near 0, unlike acos
  }
  return t;
}

bool prime_success(const PrimeTrace& trace, int prime_frame, const MetricParams& p) {
  const int n = static_cast<int>(trace.dist.size());
  const int tau = p.tau_frames(), sigma = p.sigma_frames();
  const int lo = std::max(prime_frame - sigma, 2), hi = std::min(prime_frame + sigma, n - 1 - tau);
  for (int t = lo; t <= hi; ++t) {
    bool dwell = true;
    for (int k = t; k <= t + tau && dwell; ++k) dwell = trace.dist[k] <= p.prime_delta_m;
    if (!dwell) continue;
    if (!(trace.omega[t] - trace.omega[t - 1] < -p.decel_epsilon)) continue;
    if (p.require_onset && !(trace.dist[t - 1] > p.prime_delta_m)) continue;
    return true;
  }
  return false;
}

int first_reach_frame(const Motion& pred, const Vec3& o, const MetricParams& p) {
  for (std::size_t t = 0; t < pred.size(); ++t)
    if (std::min((pred[t][kLeftWrist] - o).norm(), (pred[t][kRightWrist] - o).norm()) <= p.reach_m)
      return static_cast<int>(t);
  return -1;
}

bool reach_success(const Motion& pred, const Vec3& o, const MetricParams& p) { return first_reach_frame(pred, o, p) >= 0; }

bool location_error(const Motion& pred, const Motion& gt, const MetricParams& p) {
  require_same_length(pred, gt);
  const Vec3 d = pred.back()[kPelvis] - gt.back()[kPelvis];
  return std::hypot(d.x(), d.z()) >= p.loc_err_m;
}

double goal_mpjpe(const Motion& pred, const Motion& gt) {
  require_same_length(pred, gt);
  double sum = 0;
  for (int j = 0; j < kBodyJoints; ++j) sum += (pred.back()[j] - gt.back()[j]).norm();
  return sum / kBodyJoints;
}

double mpjpe(const Motion& pred, const Motion& gt) {
  require_same_length(pred, gt);
  double sum = 0;
  for (std::size_t n = 0; n < pred.size(); ++n)
    for (int j = 0; j < kBodyJoints; ++j) sum += (pred[n][j] - gt[n][j]).norm();
  return sum / static_cast<double>(pred.size() * kBodyJoints);
}

std::optional<double> foot_skating(const Motion& pred, const MetricParams& p) {
  if (pred.size() < 2) return std::nullopt;
  const std::size_t m = pred.size() - 1;  // transitions t → t+1
  std::vector<bool> skating(m, false);
  double fastest = 0;
  for (int foot : {kLeftFoot, kRightFoot}) {
    std::vector<double> speed(m);
    for (std::size_t t = 0; t < m; ++t) {
      const Vec3 d = pred[t + 1][foot] - pred[t][foot];
      speed[t] = std::hypot(d.x(), d.z()) * p.fps;
      fastest = std::max(fastest, speed[t]);
    }
    for (std::size_t t = 0; t < m; ++t) {
      double window = 0;  // centred mean of 5 with zero padding (scipy uniform_filter1d, mode constant)
      for (std::ptrdiff_t k = -2; k <= 2; ++k) {
        const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(t) + k;
        if (i >= 0 && i < static_cast<std::ptrdiff_t>(m)) window += speed[static_cast<std::size_t>(i)];
      }
      window /= 5;
      const bool contact = pred[t][foot].y() < p.contact_height_m && pred[t + 1][foot].y() < p.contact_height_m;
      if (contact && speed[t] > p.skate_speed_mps && window > p.skate_speed_mps) skating[t] = true;
    }
  }
  if (fastest <= 1e-9) return std::nullopt;  // the feet never move: skating is not defined
  return static_cast<double>(std::count(skating.begin(), skating.end(), true)) / static_cast<double>(m);
}

double largest_joint_jump(const Motion& m) {
  double best = 0;
  for (std::size_t t = 1; t < m.size(); ++t)
    for (int j = 0; j < kBodyJoints; ++j) best = std::max(best, (m[t][j] - m[t - 1][j]).norm());
  return best;
}

int single_frame_flips(const Motion& m, double jump_m) {
  int flips = 0;
  for (std::size_t t = 1; t + 1 < m.size(); ++t)
    for (int j = 0; j < kBodyJoints; ++j) {
      const double back = (m[t][j] - m[t - 1][j]).norm(), ahead = (m[t][j] - m[t + 1][j]).norm();
      if (back > jump_m && ahead > jump_m && (m[t + 1][j] - m[t - 1][j]).norm() < 0.5 * std::min(back, ahead)) {
        ++flips;
        break;
      }
    }
  return flips;
}

SequenceMetrics evaluate_sequence(const Motion& pred, const Motion& gt, const Vec3& o, int prime_frame,
                                  double theta0, const MetricParams& p) {
  require_same_length(pred, gt);
  SequenceMetrics m;
  m.prime_success = prime_success(prime_trace(head_rays(pred, theta0), o, p.fps), prime_frame, p);
  m.reach_success = reach_success(pred, o, p);
  m.loc_err = location_error(pred, gt, p);
  m.goal_mpjpe = goal_mpjpe(pred, gt);
  m.mpjpe = mpjpe(pred, gt);
  m.foot_skating = foot_skating(pred, p);
  m.max_joint_jump = largest_joint_jump(pred);
  m.flip_frames = single_frame_flips(pred);
  return m;
}

}  // namespace pr::eval
