#include "nodes/sim/scenario.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <random>
#include <unistd.h>

#include "nodes/algo/aria.hpp"
#include "nodes/algo/interpolate.hpp"
#include "nodes/motion/bvh_export.hpp"

namespace fs = std::filesystem;
using ordered_json = nlohmann::ordered_json;  // keys keep their order: stable files

namespace pr::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr TimeNs kBase = kScenarioClockStartNs;  // device clock starts at 1000 s, like a real recording
constexpr double kCeiling = 2.6;
// Shelf boards (ScenarioOptions::shelves): the high one within reach of a 1.50 m person, the low
// one at about half a table's height.
constexpr double kHighShelfM = 1.25, kLowShelfM = 0.38;

double smoothstep(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * (3 - 2 * u);
}
double min_jerk(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * u * (10 - 15 * u + 6 * u * u);
}
double ease_out(double u) {  // fast start: objects are lifted abruptly
  u = std::clamp(u, 0.0, 1.0);
  return 1 - (1 - u) * (1 - u) * (1 - u);
}
double ease_in(double u) {  // fast end: objects are set down abruptly
  u = std::clamp(u, 0.0, 1.0);
  return u * u * u;
}
double wrap(double a) {
  while (a > kPi) a -= 2 * kPi;
  while (a < -kPi) a += 2 * kPi;
  return a;
}
// Object rows are written on the trajectory's frames, 700 ns after them (as ADT writes them).
TimeNs object_row_time(double hz, std::int64_t frame) {
  return kBase + static_cast<TimeNs>(std::llround(frame * 1e6 / hz)) * 1000 + 700;
}

// Tracker noise for one written row: a pure function of (seed, object, frame), so the ground truth
// can recompute the pose a detector reads. Offset uniform in a ball of radius jitter_m; rotation
// about a random axis by up to jitter_deg.
Pose add_jitter(const Pose& p, const ScenarioOptions& o, int object, std::int64_t frame) {
  if (o.jitter_m <= 0 && o.jitter_deg <= 0) return p;
  std::uint64_t state = o.seed * 0x9E3779B97F4A7C15ull ^ (static_cast<std::uint64_t>(object) << 40) ^
                        static_cast<std::uint64_t>(frame);
  auto next = [&] {  // splitmix64
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return static_cast<double>((z ^ (z >> 31)) >> 11) * 0x1.0p-53;
  };
  Vec3 d;
  do d = Vec3(2 * next() - 1, 2 * next() - 1, 2 * next() - 1);
  while (d.squaredNorm() > 1);
  Vec3 axis(2 * next() - 1, 2 * next() - 1, 2 * next() - 1);
  if (axis.norm() < 1e-6) axis = Vec3::UnitY();
  const double angle = next() * o.jitter_deg * kPi / 180;
  return {p.t + d * o.jitter_m, (p.q * Quat(Eigen::AngleAxisd(angle, axis.normalized()))).normalized()};
}

Eigen::Matrix3d rot_y(double a) { return Eigen::AngleAxisd(a, Vec3::UnitY()).toRotationMatrix(); }
Eigen::Matrix3d rot_x(double a) { return Eigen::AngleAxisd(a, Vec3::UnitX()).toRotationMatrix(); }
double yaw_of(const Vec3& d) { return std::atan2(d.x(), d.z()); }

// ---------------------------------------------------------------------------- ground truth geometry
// Written independently of nodes/algo/intersect.cpp (Liang-Barsky clipping; the distance from a box
// centre to its surface along m is min_i h_i/|m_i|), so the tests compare two implementations.

bool gt_hit(const Vec3& o, const Vec3& d, const Vec3& lo, const Vec3& hi) {
  double t0 = 0, t1 = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 3; ++i) {
    const double p[2] = {-d[i], d[i]};
    const double q[2] = {o[i] - lo[i], hi[i] - o[i]};
    for (int k = 0; k < 2; ++k) {
      if (p[k] == 0) {
        if (q[k] < 0) return false;
      } else {
        double r = q[k] / p[k];
        if (p[k] < 0) t0 = std::max(t0, r);
        else t1 = std::min(t1, r);
      }
    }
  }
  return t0 < t1;
}

/// Gap between the gaze line and the box surface, measured toward the centre; and whether the
/// closest point lies in front.
double gt_gap(const Vec3& o, const Vec3& d, const Vec3& lo, const Vec3& hi, bool* in_front) {
  const Vec3 c = 0.5 * (lo + hi), h = 0.5 * (hi - lo);
  const double tc = (c - o).dot(d);
  if (in_front) *in_front = tc >= 0;
  const Vec3 w = o + tc * d - c;
  const double dist = w.norm();
  if (dist == 0) return 0;
  const Vec3 m = w / dist;
  double r = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 3; ++i)
    if (m[i] != 0) r = std::min(r, h[i] / std::abs(m[i]));
  return std::abs(dist - r);
}

// ---------------------------------------------------------------------------- the world

struct Spot {
  Vec3 p;      // where an object's base sits (table top)
  Vec3 stand;  // where the person stands to reach it
  double face_yaw;
};

struct ObjectSpec {
  std::uint64_t uid;
  std::string name;
  Vec3 lo, hi;  // local box, origin at the base centre
  int spot;
  double yaw;
};

struct Task {
  int object;
  int from_spot, to_spot;
  int side;  // 0 left hand, 1 right hand
  Vec3 stand0;
  double yaw0;
  double T0, T1, T2, T3, T4, T5, T6, T7, Tend;
  double yaw_walk1, yaw_face1, yaw_walk2, yaw_face2;  // yaw_face: the tables' (the stand offsets)
  double turn_at = 1e300;  // standing before the walk: the body turns to the walk from here (after the eyes)
  double face1 = 0, face2 = 0;  // the body's yaw standing at each: turned most of the way to the object
  Pose P0, P1;  // object rest poses before and after
  double carry_yaw_offset;
  double lean1, lean2;
  double crouch1 = 0, crouch2 = 0;  // how far the pelvis lowers (knees bend) at each, beyond the lean
  double dist_before;  // distance walked before this task (walk phase)
  TimeNs te_pick = 0, te_put = 0;
  // Situations (ScenarioOptions): a hover stop at Th, held until Th_end, before the 0.3 s set-down;
  // a regrasp (the wrist leaves and returns) over [regrasp_t0, regrasp_t0 + regrasp_len); the
  // release after the set-down at release_at; a glance at the future place before the lift.
  bool hover = false;
  double Th = 0, Th_end = 0;
  int regrasp_at = -1;  // -1 none, 0 before the lift, 1 after the set-down
  double regrasp_t0 = 0, regrasp_len = 0;
  double release_at = 0;
  bool glance = false;
};

struct Fixation {
  double t0;
  enum Kind { kCeiling, kBoxCentre, kNearMiss } kind;
  Vec3 point;
  int event = -1;  // index into events for box/near-miss fixations
  double gap = 0;
};

Pose object_world(const ObjectSpec& o, const Vec3& base, double yaw) {
  return {base, Quat(Eigen::AngleAxisd(yaw, Vec3::UnitY()))};
}

Target world_box(const ObjectSpec& o, const Pose& pose) {
  Vec3 lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
  for (int c = 0; c < 8; ++c) {
    Vec3 corner((c & 1) ? o.hi.x() : o.lo.x(), (c & 2) ? o.hi.y() : o.lo.y(), (c & 4) ? o.hi.z() : o.lo.z());
    Vec3 w = pose.apply(corner);
    lo = lo.cwiseMin(w);
    hi = hi.cwiseMax(w);
  }
  return Target::box(lo, hi);
}

// Where the wrist holds an object, relative to its origin (the base centre, as in ADT): within
// 12 cm of the origin, so the in-hand distance test (object location to wrist) sees it.
Vec3 grip_offset(const ObjectSpec& o) { return Vec3(0, 0.5 * o.hi.y() + 0.04, 0); }

// Body-frame rest pose (x left, y up, z forward), 22 SMPL joints.
// Body-frame rest pose of a 1.75 m person; each recording's person is this scaled to its height.
constexpr double kRestHeightM = 1.75;
const Vec3 kRest175[kBodyJoints] = {
    {0, 0.93, 0},          {0.09, 0.88, 0},       {-0.09, 0.88, 0},      {0, 1.05, -0.01},   {0.09, 0.50, 0.01},
    {-0.09, 0.50, 0.01},   {0, 1.19, -0.015},     {0.09, 0.08, -0.02},   {-0.09, 0.08, -0.02}, {0, 1.33, -0.02},
    {0.10, 0.02, 0.12},    {-0.10, 0.02, 0.12},   {0, 1.50, -0.01},      {0.07, 1.43, -0.01}, {-0.07, 1.43, -0.01},
    {0, 1.60, 0.03},       {0.18, 1.41, -0.02},   {-0.18, 1.41, -0.02},  {0.20, 1.13, -0.02}, {-0.20, 1.13, -0.02},
    {0.21, 0.88, 0.02},    {-0.21, 0.88, 0.02}};

class Scene {
 public:
  explicit Scene(const ScenarioOptions& o) : opt_(o), rng_(o.seed) { build(); }

  const std::vector<ObjectSpec>& objects() const { return objects_; }
  const std::vector<TruthEvent>& events() const { return events_; }
  std::vector<TruthEvent>& events() { return events_; }
  const std::vector<Spot>& spots() const { return spots_; }
  double duration() const { return opt_.duration_s; }

  // The body at time t (seconds since the start), world frame.
  BodyPose body(double t) const;
  // CPF pose (X left, Y up, Z forward) at time t.
  Pose cpf(double t) const;
  // Object pose at time t; `moving` is set when the object is not at rest.
  Pose object_pose(int k, double t, bool* moving = nullptr) const;
  // The pose written in the object row of trajectory frame `frame` (tracker noise included).
  Pose written_object_pose(int k, std::int64_t frame) const {
    return add_jitter(object_pose(k, (object_row_time(opt_.traj_hz, frame) - kBase) * 1e-9), opt_, k, frame);
  }
  // The active fixation at time t, and the one before it.
  const Fixation& fixation(double t) const;
  const Fixation& previous_fixation(double t) const;

 private:
  double uniform(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng_); }
  void build();
  int task_at(double t) const;
  void pelvis(double t, Vec3& p, double& yaw, double& walked, double& speed) const;
  Vec3 rest_wrist_world(int side, double t, double swing) const;
  Vec3 look_point_nominal(const Fixation& f) const;
  double lean_at(int task, double t) const;
  double crouch_at(int task, double t) const;
  double reach_blend(const Task& k, double t, double at1, double at2) const;
  // Where the body stands beside a spot facing face_yaw, so that the hand `side` is in front of it.
  Vec3 side_offset(double face_yaw, int side) const {
    return Vec3(std::cos(face_yaw), 0, -std::sin(face_yaw)) * (side == 0 ? -0.15 : 0.15) * sc_;
  }
  Vec3 carry_base(const Task& k, double t) const;
  // Walking gait: footsteps planned once from the pelvis path (plan_steps); a foot rests exactly
  // where it was planted until its next swing.
  struct FootStep {
    double t0, t1;         // swing start and landing
    Vec3 from, to;         // toe (joint 10/11) on the ground
    double yaw_from, yaw_to;
  };
  struct Legs {
    Vec3 hip[2], knee[2], ankle[2], toe[2];
    double drop = 0;  // how far the pelvis is lowered so that no leg overstretches
  };
  void plan_steps();
  void nominal_foot(int side, const Vec3& p, double yaw, Vec3& toe, double& fyaw) const;
  void foot_at(int side, double t, Vec3& toe, double& fyaw, double& lift) const;
  Legs legs(double t, const Vec3& p, double yaw) const;
  // Head–trunk coordination: the trunk's turn about the spine (radians, left positive) at t.
  double twist(double t, const Vec3& p, double yaw) const;

  ScenarioOptions opt_;
  std::mt19937_64 rng_;
  std::vector<Spot> spots_;
  std::vector<ObjectSpec> objects_;
  std::vector<Task> tasks_;
  std::vector<std::vector<int>> moves_;  // per object: its tasks, in time order
  std::vector<Fixation> fix_;
  std::vector<TruthEvent> events_;
  std::vector<Pose> initial_;
  Vec3 start_stand_;
  double start_yaw_ = 0;
  // The person: height drawn per recording (1.50-1.95 m, from the seed but not from rng_, so the
  // scene and its plan stay those of the seed), every bone scaled by sc_ = height / 1.75 m.
  double height_ = kRestHeightM, sc_ = 1;
  Vec3 rest_[kBodyJoints];
  double thigh_ = 0.3801, shin_ = 0.4211, leg_max_ = 0.985 * (0.3801 + 0.4211);  // a leg never straightens further
  std::vector<FootStep> steps_[2];  // per foot (0 left, 1 right), in time order
  Vec3 foot0_[2];
  double foot_yaw0_[2] = {0, 0};
};

constexpr double kSwingS = 0.36, kSupportS = 0.04, kStepLeadS = 0.22;  // swing, double support, landing lead
// The trunk follows the head for large gaze shifts: it covers kTrunkShare of a shift beyond
// ~30° (none below ~17°), over a lag of kTrunkLag0..kTrunkLag1 s after the fixation begins (the
// head takes 0.25 s).
constexpr double kTrunkShare = 0.6, kTrunkFrom = 0.30, kTrunkFull = 0.70, kTrunkLag0 = 0.10, kTrunkLag1 = 0.60;
constexpr double kStepPosM = 0.10, kStepYaw = 0.30;  // a foot steps when it is this far from where it belongs

void Scene::build() {
  {
    std::mt19937_64 g(opt_.seed * 0x9E3779B97F4A7C15ull + 0x6865696768ull);
    height_ = 1.50 + 0.45 * std::uniform_real_distribution<double>(0, 1)(g);
    sc_ = height_ / kRestHeightM;
    for (int j = 0; j < kBodyJoints; ++j) rest_[j] = kRest175[j] * sc_;
    rest_[10].y() = rest_[11].y() = kRest175[10].y();  // the toes touch the ground
    thigh_ = (rest_[4] - rest_[1]).norm();
    shin_ = (rest_[7] - rest_[4]).norm();
    leg_max_ = 0.985 * (thigh_ + shin_);
  }
  const int n_obj = std::max(1, opt_.objects);
  const int per_table = 6;
  const int n_tables = std::max(3, (n_obj + 4 + per_table - 1) / per_table);
  const double radius = std::max(2.6, n_tables * 2.4 / (2 * kPi));
  for (int i = 0; i < n_tables; ++i) {
    const double a = 2 * kPi * i / n_tables;
    const Vec3 out(std::sin(a), 0, std::cos(a));
    const Vec3 tangent(std::cos(a), 0, -std::sin(a));
    const double height = 0.74 + 0.06 * (i % 3);
    // With shelves, every third table is a shelf unit: its places alternate between a high board
    // (reached up to, standing a little closer) and a low one (reached by bending and crouching).
    const bool shelf = opt_.shelves && i % 3 == 2;
    for (int k = 0; k < per_table; ++k) {
      Spot s;
      const bool high = k % 2 == 0;
      const double h = shelf ? (high ? kHighShelfM : kLowShelfM) : height;
      s.p = radius * out + (k - 2.5) * 0.32 * tangent + Vec3(0, h, 0);
      s.stand = Vec3(s.p.x(), 0, s.p.z()) - (shelf && high ? 0.34 : 0.42) * sc_ * out;
      s.face_yaw = yaw_of(out);
      spots_.push_back(s);
    }
  }
  // Objects on random distinct spots.
  std::vector<int> free(spots_.size());
  for (std::size_t i = 0; i < free.size(); ++i) free[i] = static_cast<int>(i);
  std::shuffle(free.begin(), free.end(), rng_);
  std::vector<int> occupant(spots_.size(), -1);
  for (int i = 0; i < n_obj; ++i) {
    ObjectSpec o;
    o.uid = 100000000000ull + 7919ull * static_cast<std::uint64_t>(i + 1);
    o.name = fmt::format("object_{:02d}", i);
    const double hx = uniform(0.03, 0.07), hz = uniform(0.03, 0.07), h = uniform(0.06, 0.16);
    o.lo = Vec3(-hx, 0, -hz);
    o.hi = Vec3(hx, h, hz);
    o.spot = free[i];
    o.yaw = uniform(-kPi, kPi);
    occupant[o.spot] = i;
    objects_.push_back(o);
    initial_.push_back(object_world(o, spots_[o.spot].p, o.yaw));
  }
  moves_.assign(objects_.size(), {});

  // Tasks: move one object to a free spot, until the recording is full.
  start_stand_ = spots_[0].stand;
  start_yaw_ = spots_[0].face_yaw;
  Vec3 stand = start_stand_;
  double yaw = start_yaw_, t = 2.5, walked = 0;
  int last_object = -1;
  std::vector<Pose> pose_now = initial_;
  std::vector<int> spot_of(objects_.size());
  for (std::size_t i = 0; i < objects_.size(); ++i) spot_of[i] = objects_[i].spot;
  fix_.push_back({0.0, Fixation::kCeiling, Vec3(0, kCeiling, 0)});
  while (true) {
    Task k;
    do {
      k.object = static_cast<int>(rng_() % objects_.size());
    } while (objects_.size() > 1 && k.object == last_object);
    std::vector<int> empty;
    for (std::size_t s = 0; s < spots_.size(); ++s)
      if (occupant[s] < 0) empty.push_back(static_cast<int>(s));
    k.from_spot = spot_of[k.object];
    if (opt_.early_glance_fraction > 0 && uniform(0, 1) < opt_.early_glance_fraction) {
      // A glance needs a place the eyes reach without turning away from the object: within 60°.
      const Spot& from = spots_[k.from_spot];
      std::vector<int> seen;
      for (int sp : empty) {
        const Vec3 d = spots_[sp].p - from.stand;
        if (std::abs(wrap(yaw_of(d) - from.face_yaw)) < kPi / 3) seen.push_back(sp);
      }
      if (!seen.empty()) {
        k.glance = true;
        empty = seen;
      }
    }
    k.to_spot = empty[rng_() % empty.size()];
    {
      // The nearer hand: coming from the spot's right (as it faces the table), the object is on the
      // left, so the left hand (0) takes it; head-on, either.
      const int either = static_cast<int>(rng_() % 2);
      const Spot& a = spots_[k.from_spot];
      const Vec3 left_axis(std::cos(a.face_yaw), 0, -std::sin(a.face_yaw));
      const double from_left = (stand - a.stand).dot(left_axis);
      k.side = std::abs(from_left) < 0.10 ? either : (from_left < 0 ? 0 : 1);
    }
    k.hover = opt_.hover_fraction > 0 && uniform(0, 1) < opt_.hover_fraction;
    k.stand0 = stand;
    k.yaw0 = yaw;
    k.dist_before = walked;
    const Spot& a = spots_[k.from_spot];
    const Spot& b = spots_[k.to_spot];
    // Stand a little to the side of the spot so the reaching hand is in front of the object.
    const Vec3 side_a = side_offset(a.face_yaw, k.side);
    const Vec3 side_b = side_offset(b.face_yaw, k.side);
    const Vec3 s1 = a.stand + side_a, s2 = b.stand + side_b;
    k.T0 = t;
    k.T1 = t + uniform(0.8, 2.0);
    const double d1 = (s1 - stand).norm();
    k.T2 = k.T1 + std::max(0.8, d1 / 1.0);
    k.yaw_walk1 = d1 > 0.05 ? yaw_of(s1 - stand) : yaw;
    k.yaw_face1 = a.face_yaw;
    // People face what they reach for: 85 % of the way from the table's normal to the object.
    k.face1 = a.face_yaw + 0.85 * wrap(yaw_of(pose_now[k.object].t - s1) - a.face_yaw);
    k.T3 = k.T2 + 0.7;   // reach
    k.T4 = k.T3 + 0.3;   // hold, then the object starts to move
    if (opt_.regrasp_fraction > 0 && uniform(0, 1) < opt_.regrasp_fraction) {
      // Let go and take it again: the wrist leaves the object's 15 cm for under a second.
      k.regrasp_at = uniform(0, 1) < 0.5 ? 0 : 1;
      k.regrasp_len = uniform(0.6, 0.9);
      if (k.regrasp_at == 0) {
        k.regrasp_t0 = k.T3 + 0.15;
        k.T4 = k.regrasp_t0 + k.regrasp_len + 0.15;
      }
    }
    k.T5 = k.T4 + 0.8;   // lift, then walk
    const double d2 = (s2 - s1).norm();
    k.T6 = k.T5 + std::max(0.8, d2 / 1.0);
    k.yaw_walk2 = d2 > 0.05 ? yaw_of(s2 - s1) : k.face1;
    k.yaw_face2 = b.face_yaw;
    k.face2 = b.face_yaw + 0.85 * wrap(yaw_of(b.p - s2) - b.face_yaw);
    k.T7 = k.T6 + 0.7;   // lower; the object stops at T7
    if (k.hover) {
      // Decelerate to a stop 6 cm above the place, stay a moment, set it down in 0.3 s.
      k.Th = k.T6 + 0.6;
      k.Th_end = k.Th + uniform(0.0, 0.15);
      k.T7 = k.Th_end + 0.3;
    }
    k.release_at = k.T7 + 0.3;
    if (k.regrasp_at == 1) {
      k.regrasp_t0 = k.T7 + 0.2;
      k.release_at = k.regrasp_t0 + k.regrasp_len + 0.2;
    }
    k.Tend = k.release_at + 0.7;  // release and retract
    if (k.Tend > opt_.duration_s - 1.0) break;
    k.P0 = pose_now[k.object];
    const double final_yaw = uniform(-kPi, kPi);
    k.P1 = object_world(objects_[k.object], b.p, final_yaw);
    k.carry_yaw_offset = wrap(std::atan2(2 * (k.P0.q.w() * k.P0.q.y()), 1 - 2 * k.P0.q.y() * k.P0.q.y()) - k.face1);
    k.lean1 = k.lean2 = 0;  // filled below
    tasks_.push_back(k);
    const int ti = static_cast<int>(tasks_.size()) - 1;
    moves_[k.object].push_back(ti);
    occupant[k.from_spot] = -1;
    occupant[k.to_spot] = k.object;
    spot_of[k.object] = k.to_spot;
    pose_now[k.object] = k.P1;
    last_object = k.object;
    stand = s2;
    yaw = k.face2;
    walked += d1 + d2;
    t = k.Tend;
  }
  // Lean forward as far as needed for the shoulder to reach the grasp point (bisection); where
  // the largest lean is not enough (a tall person at a low table), bend the knees as well.
  constexpr double kMaxLean = 1.0;
  for (auto& k : tasks_) {
    const double arm = 0.5 * sc_;  // the shoulder–grasp distance a comfortable reach keeps
    auto lean_for = [&](const Vec3& stand_pt, double face, const Vec3& grasp, double& crouch) {
      const Vec3 shoulder_rest = rest_[k.side == 0 ? 16 : 17];
      const Vec3 spine1 = rest_[3];
      auto shoulder_at = [&](double lean, double down) -> Vec3 {  // a Vec3: an Eigen expression would refer to `local` after it is gone
        Vec3 local = spine1 + rot_x(lean) * (shoulder_rest - spine1);
        local.y() -= down;
        return Vec3(stand_pt.x(), 0, stand_pt.z()) + rot_y(face) * local;
      };
      crouch = 0;
      if ((shoulder_at(0, 0) - grasp).norm() <= arm) return 0.0;
      double lo = 0, hi = kMaxLean;
      if ((shoulder_at(hi, 0) - grasp).norm() > arm) {
        double clo = 0, chi = 0.45 * sc_;  // a deep knee bend at most
        for (int it = 0; it < 40; ++it) {
          const double mid = 0.5 * (clo + chi);
          ((shoulder_at(hi, mid) - grasp).norm() > arm ? clo : chi) = mid;
        }
        crouch = chi;
        return hi;
      }
      for (int it = 0; it < 40; ++it) {
        double mid = 0.5 * (lo + hi);
        ((shoulder_at(mid, 0) - grasp).norm() > arm ? lo : hi) = mid;
      }
      return hi;
    };
    const ObjectSpec& o = objects_[k.object];
    const Vec3 side_a = side_offset(k.yaw_face1, k.side);
    const Vec3 side_b = side_offset(k.yaw_face2, k.side);
    k.lean1 = lean_for(spots_[k.from_spot].stand + side_a, k.face1, k.P0.t + grip_offset(o), k.crouch1);
    k.lean2 = lean_for(spots_[k.to_spot].stand + side_b, k.face2, k.P1.t + grip_offset(o), k.crouch2);
  }

  // Events and the gaze plan.
  auto pick_case = [&]() -> std::string {
    double u = uniform(0, 1);
    if (u < opt_.unprimed_fraction) return "unprimed";
    u -= opt_.unprimed_fraction;
    if (u < opt_.near_in_fraction) return "near_in";
    u -= opt_.near_in_fraction;
    if (u < opt_.near_out_fraction) return "near_out";
    return "hit";
  };
  double busy_until = 0;  // gaze plan time already used
  for (std::size_t ti = 0; ti < tasks_.size(); ++ti) {
    Task& k = tasks_[ti];
    const ObjectSpec& o = objects_[k.object];
    // The object rests until T4 (last stationary row ≤ T4) and stops at T7 (first row ≥ T7).
    const auto pick_frame = static_cast<std::int64_t>(std::floor(k.T4 * opt_.traj_hz + 1e-9));
    const auto put_frame = static_cast<std::int64_t>(std::ceil(k.T7 * opt_.traj_hz - 1e-9));
    k.te_pick = object_row_time(opt_.traj_hz, pick_frame);
    k.te_put = object_row_time(opt_.traj_hz, put_frame);
    for (int which = 0; which < 2; ++which) {
      TruthEvent e;
      e.object_uid = o.uid;
      e.object = o.name;
      e.action = which == 0 ? Action::kPick : Action::kPut;
      e.t_event = which == 0 ? k.te_pick : k.te_put;
      // The target is the box at the pose written at t_e, tracker noise included, as a detector sees it.
      if (opt_.jitter_m > 0 || opt_.jitter_deg > 0) {
        e.target = world_box(o, written_object_pose(k.object, which == 0 ? pick_frame : put_frame));
      } else {
        e.target = world_box(o, which == 0 ? k.P0 : k.P1);
      }
      const TimeNs window_ns = s_to_ns(opt_.window_s);
      e.window_start = which == 0 ? e.t_event - window_ns : std::max(e.t_event - window_ns, k.te_pick);
      e.t_lift = which == 0 ? 0 : k.te_pick;
      e.hover = which == 1 && k.hover;
      e.regrasp = k.regrasp_at == which;
      e.gaze_case = pick_case();
      if (which == 1 && k.glance && uniform(0, 1) < 0.5) e.gaze_case = "unprimed";  // the glance is all it gets
      const double te = ns_to_s(e.t_event - kBase);
      const double earliest = std::max(busy_until + 0.3, which == 0 ? k.T0 + 0.2 : ns_to_s(k.te_pick - kBase) + 0.4);
      const double latest = te - (which == 0 ? 1.0 : 0.8);
      double tp = std::max(earliest, te - uniform(which == 0 ? 1.5 : 1.0, which == 0 ? 6.0 : 4.0));
      if (tp > latest) tp = std::max(earliest, latest);
      if (tp >= te - 0.2) e.gaze_case = "unprimed";  // no room to look
      e.t_prime_planned = kBase + s_to_ns(tp);
      // Looking at the next object while standing: the body turns toward it (to the walk's
      // heading) just after the eyes and head, when there is time before the walk.
      if (which == 0 && e.gaze_case != "unprimed" && tp + 0.1 < k.T1 - 0.4) k.turn_at = tp + 0.1;
      const int ei = static_cast<int>(events_.size());
      // Distractors (ceiling points) until the fixation; the event's own fixation; then ceiling.
      auto add_ceiling = [&](double from, double to) {
        for (double s = from; s < to; s += uniform(0.3, 1.0)) {
          // In front of the body: the head turns, the eyes do the rest.
          Vec3 p;
          double yaw_b;
          double walked, speed;
          pelvis(s, p, yaw_b, walked, speed);
          const double a = yaw_b + uniform(-0.8, 0.8), r = uniform(1.0, 3.0);
          fix_.push_back({s, Fixation::kCeiling, Vec3(p.x() + r * std::sin(a), kCeiling, p.z() + r * std::cos(a))});
        }
      };
      add_ceiling(std::max(busy_until, fix_.back().t0 + 0.05), tp);
      if (e.gaze_case == "hit") {
        fix_.push_back({tp, Fixation::kBoxCentre, e.target.center, ei});
        busy_until = te + 0.25;
      } else if (e.gaze_case == "near_in" || e.gaze_case == "near_out") {
        e.planned_gap_m = e.gaze_case == "near_in" ? uniform(0.02, 0.04) : uniform(0.08, 0.12);
        fix_.push_back({tp, Fixation::kNearMiss, e.target.center, ei, e.planned_gap_m});
        busy_until = tp + uniform(0.4, 0.8);
      } else {
        busy_until = tp;
      }
      events_.push_back(e);
    }
  }
  {
    double s = std::max(busy_until, fix_.back().t0 + 0.05);
    for (; s < opt_.duration_s; s += uniform(0.3, 1.0)) {
      Vec3 p;
      double yaw_b, walked, speed;
      pelvis(s, p, yaw_b, walked, speed);
      const double a = yaw_b + uniform(-0.8, 0.8), r = uniform(1.0, 3.0);
      fix_.push_back({s, Fixation::kCeiling, Vec3(p.x() + r * std::sin(a), kCeiling, p.z() + r * std::cos(a))});
    }
  }
  std::stable_sort(fix_.begin(), fix_.end(), [](const Fixation& a, const Fixation& b) { return a.t0 < b.t0; });
  // Glances at the future place during the reach: after the pick's own fixation has begun, over
  // before the lift; then the gaze returns to where it was.
  auto by_start = [](const Fixation& a, const Fixation& b) { return a.t0 < b.t0; };
  for (std::size_t ti = 0; ti < tasks_.size(); ++ti) {
    Task& k = tasks_[ti];
    if (!k.glance) continue;
    const double dur = uniform(0.3, 0.45);
    const double from = std::max(k.T2 + 0.1, ns_to_s(events_[2 * ti].t_prime_planned - kBase) + 0.3);
    const double to = k.T4 - 0.1 - dur;
    if (to < from) {
      k.glance = false;
      continue;
    }
    const double t0 = uniform(from, to), t1 = t0 + dur;
    Fixation resume = fixation(t1);
    resume.t0 = t1;
    fix_.erase(std::remove_if(fix_.begin(), fix_.end(), [&](const Fixation& f) { return f.t0 >= t0 && f.t0 < t1; }),
               fix_.end());
    const int put = static_cast<int>(2 * ti + 1);
    fix_.push_back({t0, Fixation::kBoxCentre, events_[put].target.center, put});
    fix_.push_back(resume);
    std::stable_sort(fix_.begin(), fix_.end(), by_start);
    events_[put].t_glance = kBase + s_to_ns(t0);
  }
  plan_steps();
}

// Where a foot belongs under a pelvis at p facing yaw: its rest place (toe on the ground).
void Scene::nominal_foot(int side, const Vec3& p, double yaw, Vec3& toe, double& fyaw) const {
  const Vec3 r = rest_[side == 0 ? 10 : 11];
  toe = Vec3(p.x(), 0, p.z()) + rot_y(yaw) * Vec3(r.x(), 0, r.z());
  toe.y() = r.y();
  fyaw = yaw;
}

// Footsteps from the pelvis path, sampled at 100 Hz: when a foot is too far (or turned too far)
// from where it would belong at the end of a swing started now, it swings there — to where the
// pelvis will be kStepLeadS after the landing, so the body passes over it. One foot at a time,
// the one that is further off; a short double support between swings. Turning on the spot is the
// same rule with the yaw. Memory: the steps only.
void Scene::plan_steps() {
  Vec3 p;
  double yaw, walked, speed;
  pelvis(0, p, yaw, walked, speed);
  Vec3 cur[2];
  double cur_yaw[2];
  for (int s = 0; s < 2; ++s) {
    nominal_foot(s, p, yaw, foot0_[s], foot_yaw0_[s]);
    cur[s] = foot0_[s];
    cur_yaw[s] = foot_yaw0_[s];
    steps_[s].clear();
  }
  const double end = opt_.duration_s;
  int last = 1;
  const auto n = static_cast<std::int64_t>(std::ceil(end * 100));
  double free_at = 0;
  for (std::int64_t i = 0; i <= n; ++i) {
    const double tau = i * 0.01;
    if (tau < free_at) continue;
    pelvis(std::min(end, tau + kSwingS + kStepLeadS), p, yaw, walked, speed);
    double score[2];
    Vec3 want[2];
    double want_yaw[2];
    for (int s = 0; s < 2; ++s) {
      nominal_foot(s, p, yaw, want[s], want_yaw[s]);
      const Vec3 d = want[s] - cur[s];
      score[s] = std::max(std::hypot(d.x(), d.z()) / kStepPosM, std::abs(wrap(want_yaw[s] - cur_yaw[s])) / kStepYaw);
    }
    if (std::max(score[0], score[1]) < 1) continue;
    int s = score[0] > score[1] ? 0 : 1;
    if (std::abs(score[0] - score[1]) < 0.25 && s == last) s = 1 - s;  // alternate when alike
    steps_[s].push_back({tau, tau + kSwingS, cur[s], want[s], cur_yaw[s], want_yaw[s]});
    cur[s] = want[s];
    cur_yaw[s] = want_yaw[s];
    last = s;
    free_at = tau + kSwingS + kSupportS;
  }
}

// The toe of one foot at t, its yaw, and how high the swing lifts it (0 while planted). The
// horizontal move starts after the lift-off and ends before the touch-down, so the foot leaves
// and meets the ground vertically.
void Scene::foot_at(int side, double t, Vec3& toe, double& fyaw, double& lift) const {
  const auto& st = steps_[side];
  auto it = std::upper_bound(st.begin(), st.end(), t, [](double v, const FootStep& f) { return v < f.t0; });
  lift = 0;
  if (it == st.begin()) {
    toe = foot0_[side];
    fyaw = foot_yaw0_[side];
    return;
  }
  const FootStep& f = *(it - 1);
  if (t >= f.t1) {
    toe = f.to;
    fyaw = f.yaw_to;
    return;
  }
  const double u = (t - f.t0) / (f.t1 - f.t0);
  const double h = smoothstep((u - 0.1) / 0.8);
  toe = f.from + (f.to - f.from) * h;
  fyaw = f.yaw_from + wrap(f.yaw_to - f.yaw_from) * h;
  const Vec3 d = f.to - f.from;
  const double len = std::hypot(d.x(), d.z());
  lift = (0.08 + 0.06 * std::min(1.0, len / 0.6)) * std::sin(kPi * u);
}

// Both legs at t under a pelvis at p (ground point) facing yaw: the toes from the step plan, the
// heel of a foot behind the hip rising (the foot pivots on its toe) before the pelvis lowers,
// knees by two-bone IK bending forward.
Scene::Legs Scene::legs(double t, const Vec3& p, double yaw) const {
  Legs g;
  const Eigen::Matrix3d r = rot_y(yaw);
  const Vec3 base(p.x(), 0, p.z());
  double need = 0;
  for (int s = 0; s < 2; ++s) {
    const int hip = s == 0 ? 1 : 2, ankle = s == 0 ? 7 : 8, foot = s == 0 ? 10 : 11;
    double fyaw, lift;
    foot_at(s, t, g.toe[s], fyaw, lift);
    g.toe[s].y() += lift;
    g.hip[s] = base + r * rest_[hip];
    const Eigen::Matrix3d rf = rot_y(fyaw);
    const Vec3 heel = rest_[ankle] - rest_[foot];  // toe → ankle, foot frame
    auto ankle_at = [&](double phi) -> Vec3 { return g.toe[s] + rf * (rot_x(phi) * heel); };
    // The heel may rise the more the foot trails (up to 0.7 rad once the toe is 15 cm behind the
    // hip), as little as keeps the leg from overstretching: continuous in t.
    const double behind = -(g.toe[s] - g.hip[s]).dot(rf * Vec3::UnitZ());
    const double cap = 0.7 * smoothstep(behind / 0.15);
    double phi = 0;
    if (cap > 0 && (g.hip[s] - ankle_at(0)).norm() > leg_max_) {
      double lo = 0, hi = cap;
      if ((g.hip[s] - ankle_at(hi)).norm() > leg_max_) lo = hi;
      else
        for (int it = 0; it < 30; ++it) {
          const double mid = 0.5 * (lo + hi);
          ((g.hip[s] - ankle_at(mid)).norm() > leg_max_ ? lo : hi) = mid;
        }
      phi = hi;
    }
    g.ankle[s] = ankle_at(phi);
    const Vec3 d = g.hip[s] - g.ankle[s];
    const double hxz = std::hypot(d.x(), d.z());
    const double v = hxz < leg_max_ ? std::sqrt(leg_max_ * leg_max_ - hxz * hxz) : 0.0;
    need = std::max(need, d.y() - v);
  }
  g.drop = std::max({0.0, need, crouch_at(task_at(t), t)});  // no overstretched leg; a knee bend when reaching low
  for (int s = 0; s < 2; ++s) {
    g.hip[s].y() -= g.drop;
    Vec3 d = g.ankle[s] - g.hip[s];
    double dist = std::max(1e-9, d.norm());
    const double reach = std::min(dist, thigh_ + shin_ - 1e-6);
    const Vec3 dir = d / dist;
    const double a = (thigh_ * thigh_ - shin_ * shin_ + reach * reach) / (2 * reach);
    const double h = std::sqrt(std::max(0.0, thigh_ * thigh_ - a * a));
    Vec3 pole = r * Vec3::UnitZ();
    pole -= pole.dot(dir) * dir;
    if (pole.norm() < 1e-9) pole = r * Vec3::UnitZ();
    g.knee[s] = g.hip[s] + a * dir + h * pole.normalized();
  }
  return g;
}

int Scene::task_at(double t) const {
  auto it = std::upper_bound(tasks_.begin(), tasks_.end(), t, [](double v, const Task& k) { return v < k.T0; });
  if (it == tasks_.begin()) return -1;
  int i = static_cast<int>(it - tasks_.begin()) - 1;
  return t < tasks_[i].Tend ? i : -2 - i;  // -2-i: idle after task i
}

void Scene::pelvis(double t, Vec3& p, double& yaw, double& walked, double& speed) const {
  speed = 0;
  int ti = task_at(t);
  if (ti == -1) {
    p = start_stand_;
    yaw = start_yaw_;
    walked = 0;
    return;
  }
  if (ti <= -2) {
    const Task& k = tasks_[-2 - ti];
    const Vec3 side_b = side_offset(k.yaw_face2, k.side);
    p = spots_[k.to_spot].stand + side_b;
    yaw = k.face2;
    const Vec3 side_a = side_offset(k.yaw_face1, k.side);
    walked = k.dist_before + (spots_[k.from_spot].stand + side_a - k.stand0).norm() + (p - (spots_[k.from_spot].stand + side_a)).norm();
    return;
  }
  const Task& k = tasks_[ti];
  const Vec3 side_a = side_offset(k.yaw_face1, k.side);
  const Vec3 side_b = side_offset(k.yaw_face2, k.side);
  const Vec3 s1 = spots_[k.from_spot].stand + side_a, s2 = spots_[k.to_spot].stand + side_b;
  auto walk = [&](const Vec3& a, const Vec3& b, double ta, double tb, double y0, double yw, double yf, double base) {
    const double u = (t - ta) / (tb - ta);
    const double s = smoothstep(u);
    p = a + (b - a) * s;
    walked = base + (b - a).norm() * s;
    speed = (b - a).norm() * 6 * u * (1 - u) / (tb - ta);
    // Turns at up to ~3 rad/s on average (the feet step round), within the walk's halves.
    const double b_in = std::min(0.5 * (tb - ta), std::max(0.4, std::abs(wrap(yw - y0)) / 3.0));
    const double b_out = std::min(0.5 * (tb - ta), std::max(0.4, std::abs(wrap(yf - yw)) / 3.0));
    if (t < ta + b_in) yaw = y0 + wrap(yw - y0) * smoothstep((t - ta) / b_in);
    else if (t > tb - b_out) yaw = yw + wrap(yf - yw) * smoothstep((t - (tb - b_out)) / b_out);
    else yaw = yw;
  };
  const double d1 = (s1 - k.stand0).norm();
  const bool turned = k.turn_at < k.T1;  // then the heading is reached by T1
  if (t < k.T1) {
    p = k.stand0;
    yaw = k.yaw0;
    walked = k.dist_before;
    if (t >= k.turn_at) {
      const double d = wrap(k.yaw_walk1 - k.yaw0);
      const double dur = std::min(std::max(0.5, std::abs(d) / 2.5), k.T1 - k.turn_at);
      yaw = k.yaw0 + d * smoothstep((t - k.turn_at) / dur);
    }
  } else if (t < k.T2) {
    walk(k.stand0, s1, k.T1, k.T2, turned ? k.yaw0 + wrap(k.yaw_walk1 - k.yaw0) : k.yaw0, k.yaw_walk1, k.face1,
         k.dist_before);
  } else if (t < k.T5) {
    p = s1;
    yaw = k.face1;
    walked = k.dist_before + d1;
  } else if (t < k.T6) {
    walk(s1, s2, k.T5, k.T6, k.face1, k.yaw_walk2, k.face2, k.dist_before + d1);
  } else {
    p = s2;
    yaw = k.face2;
    walked = k.dist_before + d1 + (s2 - s1).norm();
  }
}

// How far into each reach the body is at t: 0 standing, 1 at the grasp (first reach) or the place
// (second), blended smoothly in and out.
double Scene::reach_blend(const Task& k, double t, double at1, double at2) const {
  if (t < k.T2) return 0;
  if (t < k.T3) return at1 * smoothstep((t - k.T2) / (k.T3 - k.T2));
  if (t < k.T4) return at1;
  if (t < k.T5) return at1 * (1 - smoothstep((t - k.T4) / (k.T5 - k.T4)));
  if (t < k.T6) return 0;
  // A hover stops 6 cm above the place: the body is bent fully by then, so the hand is at the object.
  const double bent_by = k.hover ? k.Th : k.T7;
  if (t < bent_by) return at2 * smoothstep((t - k.T6) / (bent_by - k.T6));
  if (t < k.release_at) return at2;
  return at2 * (1 - smoothstep((t - k.release_at) / (k.Tend - k.release_at)));
}

double Scene::lean_at(int ti, double t) const {
  return ti < 0 ? 0 : reach_blend(tasks_[ti], t, tasks_[ti].lean1, tasks_[ti].lean2);
}

double Scene::crouch_at(int ti, double t) const {
  return ti < 0 ? 0 : reach_blend(tasks_[ti], t, tasks_[ti].crouch1, tasks_[ti].crouch2);
}

// Where the carried object's base is while walking: in front of the body, on the hand's side.
Vec3 Scene::carry_base(const Task& k, double t) const {
  Vec3 p;
  double yaw, walked, speed;
  pelvis(t, p, yaw, walked, speed);
  const Vec3 local = sc_ * Vec3((k.side == 0 ? 0.17 : -0.17), 0.95, 0.30);
  return Vec3(p.x(), 0, p.z()) + rot_y(yaw + twist(t, p, yaw)) * local;  // in front of the trunk
}

Pose Scene::object_pose(int idx, double t, bool* moving) const {
  if (moving) *moving = false;
  Pose rest = initial_[idx];
  for (int ti : moves_[idx]) {
    const Task& k = tasks_[ti];
    if (t <= k.T4) return rest;
    if (t >= k.T7) {
      rest = k.P1;
      continue;
    }
    if (moving) *moving = true;
    double walk_yaw;
    {
      Vec3 p;
      double walked, speed;
      pelvis(t, p, walk_yaw, walked, speed);
    }
    const double carry_yaw = walk_yaw + k.carry_yaw_offset;
    const Quat q_carry(Eigen::AngleAxisd(carry_yaw, Vec3::UnitY()));
    if (t < k.T5) {  // lift: fast start
      const double s = ease_out((t - k.T4) / (k.T5 - k.T4));
      const Vec3 to = carry_base(k, k.T5);
      return {k.P0.t + (to - k.P0.t) * s, k.P0.q.slerp(s, q_carry)};
    }
    if (t < k.T6) return {carry_base(k, t), q_carry};
    const Vec3 from = carry_base(k, k.T6);
    if (k.hover) {
      // Smoothly to a full stop 6 cm above the place (zero speed at Th), a moment there, then down.
      const Vec3 above = k.P1.t + Vec3(0, 0.06, 0);
      if (t < k.Th) {
        const double s = smoothstep((t - k.T6) / (k.Th - k.T6));
        return {from + (above - from) * s, q_carry.slerp(s, k.P1.q)};
      }
      if (t < k.Th_end) return {above, k.P1.q};
      const double s = ease_in((t - k.Th_end) / (k.T7 - k.Th_end));  // set down: abrupt stop
      return {above + (k.P1.t - above) * s, k.P1.q};
    }
    const double s = ease_in((t - k.T6) / (k.T7 - k.T6));  // lower: abrupt stop
    return {from + (k.P1.t - from) * s, q_carry.slerp(s, k.P1.q)};
  }
  return rest;
}

// A hanging hand, swung forward by `swing` metres (the arms swing against the legs).
Vec3 Scene::rest_wrist_world(int side, double t, double swing) const {
  Vec3 p;
  double yaw, walked, speed;
  pelvis(t, p, yaw, walked, speed);
  Vec3 local = rest_[side == 0 ? 20 : 21];
  local.z() += swing;
  return Vec3(p.x(), 0, p.z()) + rot_y(yaw) * local;
}

// How much of a gaze offset (target yaw − pelvis yaw) the trunk takes.
// Continuous in off through ±π: a point straight behind turns the trunk neither way.
double trunk_share(double off) {
  const double a = std::abs(off);
  return std::clamp(off, -1.6, 1.6) * kTrunkShare * smoothstep((a - kTrunkFrom) / (kTrunkFull - kTrunkFrom)) *
         smoothstep((kPi - a) / 0.8);
}

// The trunk turn: each fixation's share, weighted by a smooth lagging kernel over the fixations
// (the weight of fixation f is C(t − t0_f) − C(t − t0_{f+1}), C a smoothstep from kTrunkLag0 to
// kTrunkLag1), so it is smooth in t and settles after the head. None while a hand holds or
// places an object at a table (the shoulder stays where the reach needs it).
double Scene::twist(double t, const Vec3& p, double yaw) const {
  if (fix_.empty()) return 0;
  const Vec3 eye_level(p.x(), 1.66 * sc_, p.z());
  auto C = [](double x) { return smoothstep((x - kTrunkLag0) / (kTrunkLag1 - kTrunkLag0)); };
  auto by_t0 = [](double v, const Fixation& f) { return v < f.t0; };
  auto first = std::upper_bound(fix_.begin(), fix_.end(), t - kTrunkLag1, by_t0);
  if (first != fix_.begin()) --first;
  auto last = std::upper_bound(fix_.begin(), fix_.end(), t - kTrunkLag0, by_t0);
  double tw = 0;
  for (auto f = first; f != last; ++f) {
    const double in = f == fix_.begin() ? 1.0 : C(t - f->t0);
    const double out = f + 1 == fix_.end() ? 0.0 : C(t - (f + 1)->t0);
    const double w = in - out;
    if (w <= 0) continue;
    const Vec3 d = look_point_nominal(*f) - eye_level;
    tw += w * trunk_share(wrap(yaw_of(d) - yaw));
  }
  if (first == last) {  // before every kernel's reach: the first fixation
    const Vec3 d = look_point_nominal(fix_.front()) - eye_level;
    tw = trunk_share(wrap(yaw_of(d) - yaw));
  }
  const int ti = task_at(t);
  if (ti >= 0) {
    const Task& k = tasks_[ti];
    auto bump = [&](double a, double b, double c, double d) {
      if (t < a || t >= d) return 0.0;
      if (t < b) return smoothstep((t - a) / (b - a));
      if (t < c) return 1.0;
      return 1 - smoothstep((t - c) / (d - c));
    };
    const double held = std::max(bump(k.T2 - 0.1, k.T3 - 0.2, k.T5 - 0.3, k.T5 + 0.2),
                                 bump(k.T6, k.T7 - 0.2, k.release_at, k.Tend));
    tw *= 1 - held;
  }
  return tw;
}

BodyPose Scene::body(double t) const {
  Vec3 p;
  double yaw, walked, speed;
  pelvis(t, p, yaw, walked, speed);
  BodyPose local;
  for (int j = 0; j < kBodyJoints; ++j) local[j] = rest_[j];
  // Legs from the step plan (set in the world below); the pelvis lowers where a leg would overstretch.
  const Legs lg = legs(t, p, yaw);
  for (int j = 0; j < kBodyJoints; ++j) local[j].y() -= lg.drop;
  // Upper body leans forward about spine1 when reaching low.
  // The trunk turns toward large gaze shifts, after the head.
  const int ti = task_at(t);
  const double lean = lean_at(ti, t);
  const double tw = twist(t, p, yaw);
  const Eigen::Matrix3d upper = rot_y(tw) * rot_x(lean);
  const bool bent = lean > 0 || tw != 0;
  if (bent)
    for (int j : {6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21})
      local[j] = local[3] + upper * (local[j] - local[3]);
  // Head turns toward where the eyes look (the CPF pose carries the same rotation).
  BodyPose w;
  const Eigen::Matrix3d r = rot_y(yaw);
  const Vec3 base(p.x(), 0, p.z());
  for (int j = 0; j < kBodyJoints; ++j) w[j] = base + r * local[j];
  for (int s = 0; s < 2; ++s) {
    w[s == 0 ? 1 : 2] = lg.hip[s];
    w[s == 0 ? 4 : 5] = lg.knee[s];
    w[s == 0 ? 7 : 8] = lg.ankle[s];
    w[s == 0 ? 10 : 11] = lg.toe[s];
  }
  const Pose head = cpf(t);
  w[15] = w[12] + head.q * (sc_ * Vec3(0, 0.10, 0.03));
  // Arms: the reaching hand follows the plan; the other hangs and swings.
  for (int side = 0; side < 2; ++side) {
    const int sh = side == 0 ? 16 : 17, el = side == 0 ? 18 : 19, wr = side == 0 ? 20 : 21;
    // Each arm swings with the opposite leg: forward by an eighth of how far that foot leads.
    const double lead = (lg.toe[1 - side] - lg.toe[side]).dot(r * Vec3::UnitZ());
    Vec3 wrist = rest_wrist_world(side, t, std::clamp(0.125 * lead, -0.12, 0.12));
    wrist.y() -= lg.drop;
    if (bent) wrist = base + r * (local[3] + upper * (r.transpose() * (wrist - base) - local[3]));
    if (ti >= 0 && tasks_[ti].side == side) {
      const Task& k = tasks_[ti];
      const ObjectSpec& o = objects_[k.object];
      const Vec3 grip = grip_offset(o);
      const Vec3 grasp0 = k.P0.t + grip, grasp1 = k.P1.t + grip;
      if (t >= k.T2 && t < k.T3) wrist = wrist + (grasp0 - wrist) * min_jerk((t - k.T2) / (k.T3 - k.T2));
      else if (t >= k.T3 && t < k.T4) wrist = grasp0;
      else if (t >= k.T4 && t < k.T7) wrist = object_pose(k.object, t).t + grip;
      else if (t >= k.T7 && t < k.release_at) wrist = grasp1;
      else if (t >= k.release_at) wrist = grasp1 + (wrist - grasp1) * min_jerk((t - k.release_at) / (k.Tend - k.release_at));
      if (k.regrasp_at >= 0 && t >= k.regrasp_t0 && t < k.regrasp_t0 + k.regrasp_len) {
        // Let go: up and back toward the body by 15 cm, and take it again.
        const Vec3 back = Vec3(p.x(), 0, p.z()) - (k.regrasp_at == 0 ? grasp0 : grasp1);
        const Vec3 away = (Vec3(0, 1, 0) + 0.5 * Vec3(back.x(), 0, back.z()).normalized()).normalized();
        wrist += away * (0.15 * 0.5 * (1 - std::cos(2 * kPi * (t - k.regrasp_t0) / k.regrasp_len)));
      }
    }
    // Two-bone arm: elbow from the shoulder-wrist distance, bending down and out.
    const Vec3 s = w[sh];
    Vec3 d = wrist - s;
    const double L1 = 0.28 * sc_, L2 = 0.27 * sc_;
    double dist = std::max(1e-6, d.norm());
    if (dist > L1 + L2) {
      wrist = s + d * ((L1 + L2) / dist);
      d = wrist - s;
      dist = L1 + L2;
    }
    const Vec3 dir = d / dist;
    const double a = (L1 * L1 - L2 * L2 + dist * dist) / (2 * dist);
    const double h = std::sqrt(std::max(0.0, L1 * L1 - a * a));
    Vec3 pole = Vec3(0, -1, 0) + r * Vec3(side == 0 ? 0.5 : -0.5, 0, -0.3);
    pole = (pole - pole.dot(dir) * dir);
    if (pole.norm() < 1e-6) pole = r * Vec3(side == 0 ? 1 : -1, 0, 0);
    w[el] = s + a * dir + h * pole.normalized();
    w[wr] = wrist;
  }
  return w;
}

const Fixation& Scene::fixation(double t) const {
  auto it = std::upper_bound(fix_.begin(), fix_.end(), t, [](double v, const Fixation& f) { return v < f.t0; });
  return it == fix_.begin() ? fix_.front() : *(it - 1);
}

const Fixation& Scene::previous_fixation(double t) const {
  auto it = std::upper_bound(fix_.begin(), fix_.end(), t, [](double v, const Fixation& f) { return v < f.t0; });
  return it - fix_.begin() >= 2 ? *(it - 2) : fix_.front();
}

Vec3 Scene::look_point_nominal(const Fixation& f) const { return f.point; }

Pose Scene::cpf(double t) const {
  // Head angles toward the current fixation, blended from the previous one over 0.25 s. The neck
  // pivot is the body's neck (the trunk's turn and lean and the pelvis's drop, as in body()); the
  // CPF sits above and in front of it. The head takes 85 % of the yaw (the trunk's share
  // included) and the pitch but kEyesBelow: the eyes look that much below the head.
  constexpr double kEyesBelow = 0.12;
  Vec3 p;
  double yaw, walked, speed;
  pelvis(t, p, yaw, walked, speed);
  const int ti = task_at(t);
  const double lean = lean_at(ti, t);
  const double drop = legs(t, p, yaw).drop;
  const Eigen::Matrix3d upper = rot_y(twist(t, p, yaw)) * rot_x(lean);
  const Vec3 spine = rest_[3] - Vec3(0, drop, 0);
  const Vec3 neck = Vec3(p.x(), 0, p.z()) + rot_y(yaw) * (spine + upper * (rest_[12] - rest_[3]));
  const Vec3 eye = neck + sc_ * (Vec3(0, 0.14, 0) + rot_y(yaw) * Vec3(0, 0, 0.10));
  auto head_angles = [&](const Fixation& f, double& hy, double& hp) {
    const Vec3 d = look_point_nominal(f) - eye;
    const double ty = yaw_of(d);
    const double tp = std::atan2(-d.y(), std::hypot(d.x(), d.z()));  // down positive
    hy = yaw + std::clamp(wrap(ty - yaw), -1.6, 1.6) * 0.85;
    hp = std::clamp(tp - kEyesBelow, -0.5, 1.2);
  };
  auto it = std::upper_bound(fix_.begin(), fix_.end(), t, [](double v, const Fixation& f) { return v < f.t0; });
  const Fixation& cur = it == fix_.begin() ? fix_.front() : *(it - 1);
  double hy, hp;
  head_angles(cur, hy, hp);
  if (it != fix_.begin() && it - 1 != fix_.begin()) {
    const Fixation& prev = *(it - 2);
    const double u = (t - cur.t0) / 0.25;
    if (u < 1) {
      double py, pp;
      head_angles(prev, py, pp);
      const double s = smoothstep(u);
      hy = py + wrap(hy - py) * s;
      hp = pp + (hp - pp) * s;
    }
  }
  const Eigen::Matrix3d r = rot_y(hy) * rot_x(hp);
  return {neck + r * (sc_ * Vec3(0, 0.14, 0.10)), Quat(r).normalized()};
}

// ---------------------------------------------------------------------------- writing

void write_json(const fs::path& p, const ordered_json& j) {
  std::ofstream out(p);
  out << j.dump(2) << "\n";
  if (!out) throw std::runtime_error(fmt::format("{}: write failed", p.string()));
}

class File {
 public:
  explicit File(const fs::path& p) : path_(p.string()), f_(std::fopen(path_.c_str(), "wb")) {
    if (!f_) throw std::runtime_error(fmt::format("{}: cannot create", path_));
    buf_.reserve(1 << 20);
  }
  ~File() {
    if (f_) std::fclose(f_);
  }
  std::string& buf() { return buf_; }
  void maybe_flush() {
    if (buf_.size() > (1 << 20) - 4096) flush();
  }
  void flush() {
    if (!buf_.empty() && std::fwrite(buf_.data(), 1, buf_.size(), f_) != buf_.size())
      throw std::runtime_error(fmt::format("{}: write failed", path_));
    buf_.clear();
  }
  void close() {
    flush();
    if (std::fclose(f_) != 0) throw std::runtime_error(fmt::format("{}: close failed", path_));
    f_ = nullptr;
  }

 private:
  std::string path_;
  std::FILE* f_;
  std::string buf_;
};

template <class... A>
void put(File& f, fmt::format_string<A...> s, A&&... a) {
  fmt::format_to(std::back_inserter(f.buf()), s, std::forward<A>(a)...);
  f.maybe_flush();
}

// ADT's 51-joint skeleton from the 22 joints (fingers near the hands); the reader maps it back.
std::vector<Vec3> to_adt51(const BodyPose& b) {
  std::vector<Vec3> j(51);
  j[0] = b[0]; j[1] = b[3]; j[2] = b[9]; j[3] = b[12]; j[4] = b[15];
  j[5] = b[13]; j[6] = b[16]; j[7] = b[18]; j[8] = b[20];
  j[24] = b[14]; j[25] = b[17]; j[26] = b[19]; j[27] = b[21];
  const Vec3 lf = (b[20] - b[18]).normalized(), rf = (b[21] - b[19]).normalized();
  for (int k = 0; k < 15; ++k) {
    j[9 + k] = b[20] + lf * (0.03 + 0.02 * (k % 3)) + Vec3(0.005 * (k / 3), 0, 0);
    j[28 + k] = b[21] + rf * (0.03 + 0.02 * (k % 3)) - Vec3(0.005 * (k / 3), 0, 0);
  }
  j[43] = b[1]; j[44] = b[4]; j[45] = b[7]; j[46] = b[10];
  j[47] = b[2]; j[48] = b[5]; j[49] = b[8]; j[50] = b[11];
  return j;
}

// hot3d layout: the MPS world (Z up) is the ADT scene frame (Y up) turned +90° about X,
// (x, y, z) → (x, −z, y): exact on positions and boxes.
Vec3 zup(const Vec3& p) { return {p.x(), -p.z(), p.y()}; }
Pose zup(const Pose& p) {
  static const Quat r(Eigen::AngleAxisd(kPi / 2, Vec3::UnitX()));
  return {zup(p.t), (r * p.q).normalized()};
}
Target zup(const Target& b) {
  return Target::box(Vec3(b.min.x(), -b.max.z(), b.min.y()), Vec3(b.max.x(), -b.min.z(), b.max.y()));
}

// HOT3D's object frames sit at the mesh centre: the hot3d layout writes the box centre's pose.
Pose centred(const ObjectSpec& o, const Pose& p) { return {p.t + p.q * (0.5 * (o.lo + o.hi)), p.q}; }

constexpr const char* kHot3dSession = "5e1f0c2a-7d3b-4c8e-9a61-3c0ffee00001";
constexpr std::uint64_t kHot3dHeadsetUid = 5411364721403;  // the real sample's headset uid

// The body's 22 joints at body_hz, frame k at k/body_hz s, written as one BVH file.
ScenarioSummary write_bvh_layout(const Scene& scene, const ScenarioOptions& opt) {
  ScenarioSummary sum;
  const auto n = static_cast<std::int64_t>(std::floor(opt.duration_s * opt.body_hz));
  if (n < 1) throw std::runtime_error("scenario: the recording is shorter than one body frame");
  motion::Frames frames;
  frames.reserve(static_cast<std::size_t>(n));
  for (std::int64_t k = 0; k < n; ++k) frames.push_back(scene.body(static_cast<double>(k) / opt.body_hz));
  const fs::path file(opt.out_dir);
  if (file.has_parent_path()) fs::create_directories(file.parent_path());
  motion::write_bvh(file.string(), frames, opt.body_hz);
  sum.body_frames = n;
  sum.events = scene.events();
  return sum;
}

}  // namespace

const char* layout_name(ScenarioLayout l) {
  switch (l) {
    case ScenarioLayout::kAdt: return "adt";
    case ScenarioLayout::kHot3d: return "hot3d";
    case ScenarioLayout::kBvh: return "bvh";
  }
  return "?";
}

ScenarioLayout parse_layout(const std::string& name) {
  for (auto l : {ScenarioLayout::kAdt, ScenarioLayout::kHot3d, ScenarioLayout::kBvh})
    if (name == layout_name(l)) return l;
  throw std::invalid_argument(fmt::format("scenario: unknown layout '{}' (adt, hot3d or bvh)", name));
}

ScenarioSummary write_scenario(const ScenarioOptions& opt) {
  if (opt.out_dir.empty()) throw std::runtime_error("scenario: no output folder");
  if (opt.traj_hz <= 0 || opt.gaze_hz <= 0 || opt.body_hz <= 0 || opt.duration_s <= 0)
    throw std::runtime_error("scenario: rates and duration must be positive");
  Scene scene(opt);
  if (opt.layout == ScenarioLayout::kBvh) return write_bvh_layout(scene, opt);
  const bool adt = opt.layout == ScenarioLayout::kAdt;
  const TimeNs tc = kHot3dTimeCodeOffsetNs;  // hot3d: time code = device time − tc
  ScenarioSummary sum;
  fs::path final_dir(opt.out_dir);
  fs::path dir = fs::path(opt.out_dir + fmt::format(".partial-{}", ::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const Pose device_T_cpf = aria::default_device_T_cpf();
  const Pose cpf_T_device = device_T_cpf.inverse();

  // Trajectory rows (T_world_device) and object rows on the trajectory's frames.
  // hot3d: the closed-loop trajectory (device clock) and the headset rows (time code) hold the
  // same poses; objects go to dynamic_objects.csv.
  if (!adt) {
    fs::create_directories(dir / "mps" / "slam");
    fs::create_directories(dir / "mps" / "eye_gaze");
    fs::create_directories(dir / "object_library");
  }
  File traj(dir / (adt ? "aria_trajectory.csv" : "mps/slam/closed_loop_trajectory.csv"));
  put(traj, "graph_uid,tracking_timestamp_us,utc_timestamp_ns,tx_world_device,ty_world_device,tz_world_device,"
            "qx_world_device,qy_world_device,qz_world_device,qw_world_device,device_linear_velocity_x_device,"
            "device_linear_velocity_y_device,device_linear_velocity_z_device,angular_velocity_x_device,"
            "angular_velocity_y_device,angular_velocity_z_device,gravity_x_world,gravity_y_world,gravity_z_world,"
            "quality_score{}\n",
      adt ? "" : ",geo_available,tx_ecef_device,ty_ecef_device,tz_ecef_device,qx_ecef_device,qy_ecef_device,"
                 "qz_ecef_device,qw_ecef_device");
  std::optional<File> headset;
  if (!adt) {
    headset.emplace(dir / "headset_trajectory.csv");
    put(*headset, "object_uid,timestamp[ns],t_wo_x[m],t_wo_y[m],t_wo_z[m],q_wo_w,q_wo_x,q_wo_y,q_wo_z\n");
  }
  File objs(dir / (adt ? "scene_objects.csv" : "dynamic_objects.csv"));
  put(objs, "object_uid,timestamp[ns],t_wo_x[m],t_wo_y[m],t_wo_z[m],q_wo_w,q_wo_x,q_wo_y,q_wo_z\n");
  const auto frames = static_cast<std::int64_t>(std::floor(opt.duration_s * opt.traj_hz));
  std::vector<PoseSample> rows;  // kept only for the gaze interpolation window
  std::vector<bool> was_moving(scene.objects().size(), true);
  auto traj_us = [&](std::int64_t k) { return kBase / 1000 + static_cast<TimeNs>(std::llround(k * 1e6 / opt.traj_hz)); };
  auto write_traj = [&](std::int64_t k) {
    const double t = (traj_us(k) * 1000 - kBase) * 1e-9;
    const Pose world_T_device = scene.cpf(t) * cpf_T_device;
    PoseSample s{traj_us(k) * 1000, world_T_device};
    if (adt) {
      const Quat& q = s.world_T_device.q;
      put(traj, "primereach-scenario,{},-1,{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},0,0,0,0,0,0,0,-9.81,0,1\n",
          traj_us(k), s.world_T_device.t.x(), s.world_T_device.t.y(), s.world_T_device.t.z(), q.x(), q.y(), q.z(), q.w());
    } else {
      const Pose w = zup(world_T_device);
      const Quat& q = w.q;
      // utc: an arbitrary fixed epoch offset (2024-02-22, as the real sample).
      put(traj, "{},{},{},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},0,0,0,0,0,0,-0.0,-0.0,-9.81,1.0,0,"
                "0,0,0,0,0,0,1\n",
          kHot3dSession, traj_us(k), traj_us(k) * 1000 + 1'708'608'946'000'000'000, w.t.x(), w.t.y(), w.t.z(), q.x(),
          q.y(), q.z(), q.w());
      put(*headset, "{},{},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g}\n", kHot3dHeadsetUid,
          traj_us(k) * 1000 - tc, w.t.x(), w.t.y(), w.t.z(), q.w(), q.x(), q.y(), q.z());
    }
    const TimeNs ts = object_row_time(opt.traj_hz, k);
    const double to = (ts - kBase) * 1e-9;
    for (std::size_t i = 0; i < scene.objects().size(); ++i) {
      bool moving = false;
      const Pose p = add_jitter(scene.object_pose(static_cast<int>(i), to, &moving), opt, static_cast<int>(i), k);
      // "motion" mode: rows while moving and one on each side of a rest (the reader interpolates).
      bool next_moving = false;
      scene.object_pose(static_cast<int>(i), to + 1.0 / opt.traj_hz, &next_moving);
      if (!opt.object_rows_always && !moving && !was_moving[i] && !next_moving && k != 0 && k != frames - 1) continue;
      was_moving[i] = moving;
      if (adt) {
        put(objs, "{},{},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g}\n", scene.objects()[i].uid, ts, p.t.x(),
            p.t.y(), p.t.z(), p.q.w(), p.q.x(), p.q.y(), p.q.z());
      } else {
        const Pose w = zup(centred(scene.objects()[i], p));
        put(objs, "{},{},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g}\n", scene.objects()[i].uid, ts - tc,
            w.t.x(), w.t.y(), w.t.z(), w.q.w(), w.q.x(), w.q.y(), w.q.z());
      }
      ++sum.object_rows;
    }
    ++sum.frames;
    return s;
  };

  // Gaze rows, 3 µs before trajectory rows (as ADT); ground truth evaluated on the written rays.
  // hot3d: the vergence schema, per-eye yaws of the gaze point at depth (eyes at ±0.0315 m on X).
  File gaze(dir / (adt ? "eyegaze.csv" : "mps/eye_gaze/general_eye_gaze.csv"));
  if (adt) {
    put(gaze, "tracking_timestamp_us,yaw_rads_cpf,pitch_rads_cpf,depth_m,yaw_low_rads_cpf,pitch_low_rads_cpf,"
              "yaw_high_rads_cpf,pitch_high_rads_cpf\n");
  } else {
    put(gaze, "tracking_timestamp_us,left_yaw_rads_cpf,right_yaw_rads_cpf,pitch_rads_cpf,depth_m,left_yaw_low_rads_cpf,"
              "right_yaw_low_rads_cpf,pitch_low_rads_cpf,left_yaw_high_rads_cpf,right_yaw_high_rads_cpf,"
              "pitch_high_rads_cpf,tx_left_eye_cpf,ty_left_eye_cpf,tz_left_eye_cpf,tx_right_eye_cpf,ty_right_eye_cpf,"
              "tz_right_eye_cpf,session_uid\n");
  }
  auto& events = scene.events();
  std::vector<bool> primed(events.size(), false);
  std::vector<double> min_gap(events.size(), 1e9);
  std::size_t first_open = 0;
  const auto n_gaze = static_cast<std::int64_t>(std::floor(opt.duration_s * opt.gaze_hz));
  std::int64_t next_traj = 0;
  for (std::int64_t g = 0; g < n_gaze; ++g) {
    const TimeNs tg_us = kBase / 1000 + static_cast<TimeNs>(std::llround(g * 1e6 / opt.gaze_hz)) - 3;
    const TimeNs tg = tg_us * 1000;
    while (next_traj < frames && (rows.empty() || rows.back().t < tg)) {
      rows.push_back(write_traj(next_traj++));
      if (rows.size() > 4) rows.erase(rows.begin());
    }
    if (rows.empty() || tg > rows.back().t) break;
    // The pose the reader will interpolate for this sample.
    Pose world_T_device;
    if (tg <= rows.front().t) {
      world_T_device = rows.front().world_T_device;
    } else {
      std::size_t i = 1;
      while (rows[i].t < tg) ++i;
      world_T_device = interpolate(rows[i - 1].world_T_device, rows[i].world_T_device, weight(rows[i - 1].t, rows[i].t, tg));
    }
    const Pose world_T_cpf = world_T_device * device_T_cpf;
    const double t = (tg - kBase) * 1e-9;
    const Vec3 o = world_T_cpf.t;
    // Where the eyes aim for a fixation (near misses: beside the box at exactly the planned gap).
    auto aim = [&](const Fixation& f) -> Vec3 {
      if (f.kind != Fixation::kNearMiss) return f.point;
      const Target& box = events[f.event].target;
      const Vec3 v = box.center - o;
      Vec3 side = Vec3::UnitY().cross(v);
      side = side.norm() > 1e-9 ? side.normalized() : Vec3::UnitX();
      double lo = 0, hi = 0.6;
      for (int it = 0; it < 60; ++it) {
        const double b = 0.5 * (lo + hi);
        const Vec3 d = (std::cos(b) * v.normalized() + std::sin(b) * side).normalized();
        (gt_hit(o, d, box.min, box.max) || gt_gap(o, d, box.min, box.max, nullptr) < f.gap ? lo : hi) = b;
      }
      return o + (std::cos(hi) * v.normalized() + std::sin(hi) * side).normalized() * v.norm();
    };
    // A gaze shift waits until the head brings the new target within the eyes' range (~70°),
    // so the gaze never sweeps across objects on the way.
    Vec3 look = aim(scene.fixation(t));
    Vec3 dir_cpf = world_T_cpf.q.conjugate() * (look - o).normalized();
    if (dir_cpf.z() < 0.35) {
      const Vec3 before = aim(scene.previous_fixation(t));
      const Vec3 d_before = world_T_cpf.q.conjugate() * (before - o).normalized();
      if (d_before.z() > dir_cpf.z()) {
        look = before;
        dir_cpf = d_before;
      }
    }
    if (dir_cpf.z() < 0.1) dir_cpf.z() = 0.1;  // eyes cannot look behind; the truth uses what is written
    const double yaw = std::atan(dir_cpf.x() / dir_cpf.z()), pitch = std::atan(dir_cpf.y() / dir_cpf.z());
    const std::string ys = fmt::format("{:.12f}", yaw), ps = fmt::format("{:.12f}", pitch);
    const double yr = std::stod(ys), pr_ = std::stod(ps);
    if (adt) {
      put(gaze, "{},{},{},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f}\n", tg_us, ys, ps, (look - o).norm(), yaw - 0.02, pitch - 0.02,
          yaw + 0.02, pitch + 0.02);
    } else {
      // The point at the written depth along the written ray; the reader's combined yaw
      // atan((tan l + tan r) / 2) = atan(x / z) gives back yr.
      const std::string ds = fmt::format("{:.6f}", (look - o).norm());
      const Vec3 pt = std::stod(ds) * Vec3(std::tan(yr), std::tan(pr_), 1).normalized();
      const double l = std::atan((pt.x() - 0.0315) / pt.z()), r = std::atan((pt.x() + 0.0315) / pt.z());
      put(gaze, "{},{:.17g},{:.17g},{},{},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},0.0315,0.0,0.0,-0.0315,0.0,0.0,{}\n",
          tg_us, l, r, ps, ds, l - 0.02, r - 0.02, pitch - 0.02, l + 0.02, r + 0.02, pitch + 0.02, kHot3dSession);
    }
    ++sum.gaze_samples;
    // Ground truth on the ray as the reader will rebuild it from the written angles.
    const Vec3 d = (world_T_cpf.q * aria::gaze_dir_from_yaw_pitch(yr, pr_)).normalized();
    while (first_open < events.size() && events[first_open].t_event < tg) ++first_open;
    for (std::size_t e = first_open; e < events.size(); ++e) {
      auto& ev = events[e];
      if (ev.t_event - s_to_ns(opt.window_s) > tg) break;  // events are in time order
      bool front = false;
      const bool hit = gt_hit(o, d, ev.target.min, ev.target.max);
      const double gap = hit ? 0.0 : gt_gap(o, d, ev.target.min, ev.target.max, &front);
      const bool meets = hit || (gap <= opt.near_miss_m && front);
      if (tg < ev.window_start) {  // a put's place seen before the object was lifted: not counted
        ev.primed_before_lift |= meets;
        continue;
      }
      if (!hit && front) min_gap[e] = std::min(min_gap[e], gap);
      if (hit) min_gap[e] = 0;
      if (!primed[e] && meets) {
        primed[e] = true;
        ev.primed = true;
        ev.t_prime = tg;
        ev.hit = hit;
      }
    }
  }
  while (next_traj < frames) rows.push_back(write_traj(next_traj++)), rows.erase(rows.begin());
  for (std::size_t e = 0; e < events.size(); ++e) events[e].min_gap_m = min_gap[e] > 1e8 ? -1 : min_gap[e];
  traj.close();
  if (headset) headset->close();
  objs.close();
  gaze.close();

  // Body: ADT 51-joint skeleton frames, 4.3 ms after the first pose (as the ADT sample).
  // hot3d: no body; the wrists at the same times (time code) as MANO wrist transforms.
  if (!adt) {
    File hands(dir / "mano_hand_pose_trajectory.jsonl");
    const auto n_body = static_cast<std::int64_t>(std::floor((opt.duration_s - 0.01) * opt.body_hz));
    for (std::int64_t j = 0; j < n_body; ++j) {
      const TimeNs tb = kBase + 4'300'000 + static_cast<TimeNs>(std::llround(j * 1e9 / opt.body_hz));
      const BodyPose b = scene.body((tb - kBase) * 1e-9);
      put(hands, "{{\"timestamp_ns\": {}, \"hand_poses\": {{", tb - tc);
      for (int side = 0; side < 2; ++side) {
        const Vec3 wrist = zup(b[side == 0 ? 20 : 21]), elbow = zup(b[side == 0 ? 18 : 19]);
        // Orientation: the hand's x axis along the forearm (not read by primereach).
        const Quat q = Quat::FromTwoVectors(Vec3::UnitX(), wrist - elbow).normalized();
        put(hands, "{}\"{}\": {{\"pose\": [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], \"wrist_xform\": {{\"t_xyz\": "
                   "[{:.6f}, {:.6f}, {:.6f}], \"q_wxyz\": [{:.9f}, {:.9f}, {:.9f}, {:.9f}]}}, \"betas\": [0, 0, 0, 0, 0, "
                   "0, 0, 0, 0, 0]}}",
            side ? ", " : "", side, wrist.x(), wrist.y(), wrist.z(), q.w(), q.x(), q.y(), q.z());
      }
      put(hands, "}}}}\n");
      ++sum.body_frames;
    }
    hands.close();
  } else {
    File skel(dir / "Skeleton_T.json");
    put(skel, "{{\n  \"dt_optitrack_minus_device_ns\": {{\"PRIMEREACH0001\": 0}},\n  \"frames\": [\n");
    const auto n_body = static_cast<std::int64_t>(std::floor((opt.duration_s - 0.01) * opt.body_hz));
    for (std::int64_t j = 0; j < n_body; ++j) {
      const TimeNs tb = kBase + 4'300'000 + static_cast<TimeNs>(std::llround(j * 1e9 / opt.body_hz));
      const auto joints = to_adt51(scene.body((tb - kBase) * 1e-9));
      put(skel, "    {{\"markers\": [], \"joints\": [");
      for (int i = 0; i < 51; ++i)
        put(skel, "{}[{:.6f}, {:.6f}, {:.6f}]", i ? ", " : "", joints[i].x(), joints[i].y(), joints[i].z());
      put(skel, "], \"timestamp_ns\": {}}}{}\n", tb, j + 1 < n_body ? "," : "");
      ++sum.body_frames;
    }
    put(skel, "  ]\n}}\n");
    skel.close();
  }

  // Static tables, object boxes and instances. hot3d: the object library (names), no boxes.
  if (!adt) {
    ordered_json inst = ordered_json::object();
    for (std::size_t i = 0; i < scene.objects().size(); ++i) {
      const auto& o = scene.objects()[i];
      inst[std::to_string(o.uid)] = {{"instance_bop_id", std::to_string(i + 1)}, {"instance_id", std::to_string(o.uid)},
                                     {"instance_name", o.name}, {"instance_type", "object"},
                                     {"motion_type", "dynamic"}, {"rigidity", "rigid"}};
    }
    write_json(dir / "object_library" / "instance.json", inst);
    write_json(dir / "metadata.json",
               {{"gt_available_status", {{"mano_hand_pose_gt", true}, {"umetrack_hand_pose_gt", false},
                                         {"object_pose_gt", true}}},
                {"headset", "Aria"}, {"participant_id", "P0000"},
                {"recording_name", final_dir.filename().string()}, {"generator", "primereach scenario"}});
  } else {
    File box(dir / "3d_bounding_box.csv");
    put(box, "object_uid,timestamp[ns],p_local_obj_xmin[m],p_local_obj_xmax[m],p_local_obj_ymin[m],p_local_obj_ymax[m],"
             "p_local_obj_zmin[m],p_local_obj_zmax[m]\n");
    ordered_json inst = ordered_json::object();
    for (const auto& o : scene.objects()) {
      put(box, "{},-1,{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g}\n", o.uid, o.lo.x(), o.hi.x(), o.lo.y(), o.hi.y(), o.lo.z(),
          o.hi.z());
      inst[std::to_string(o.uid)] = {{"instance_id", o.uid}, {"instance_name", o.name}, {"prototype_name", "box"},
                                     {"category", "box"}, {"category_uid", 1}, {"motion_type", "dynamic"},
                                     {"instance_type", "object"}, {"rigidity", "rigid"},
                                     {"rotational_symmetry", {{"is_annotated", false}}},
                                     {"canonical_pose", {{"up_vector", {0, 1, 0}}, {"front_vector", {0, 0, 1}}}}};
    }
    inst["1"] = {{"instance_id", 1}, {"instance_name", "Skeleton_T"}, {"prototype_name", "human"}, {"category", "human"},
                 {"category_uid", 0}, {"motion_type", "dynamic"}, {"instance_type", "human"}, {"rigidity", "deformable"}};
    box.close();
    write_json(dir / "instances.json", inst);
    write_json(dir / "skeleton_aria_association.json",
               {{"SkeletonMetadata", {{{"AssociatedDeviceSerial", "PRIMEREACH0001"}, {"SkeletonId", 1}, {"SkeletonName", "Skeleton_T"}}}}});
    write_json(dir / "metadata.json", {{"serial", "PRIMEREACH0001"}, {"scene", "generated"}, {"is_multi_person", false},
                                       {"num_skeletons", 1}, {"gt_time_domain", "DEVICE_CAPTURE"},
                                       {"dataset_name", "primereach_generated"}, {"dataset_version", "1.0"}});
  }
  ordered_json evs = ordered_json::array();
  for (const auto& e0 : events) {
    TruthEvent e = e0;
    if (!adt) e.target = zup(e0.target);  // the recording's Z-up world
    evs.push_back({{"object_uid", e.object_uid}, {"object", e.object}, {"action", to_string(e.action)},
                   {"t_event_ns", e.t_event}, {"gaze_case", e.gaze_case}, {"planned_gap_m", e.planned_gap_m},
                   {"primed", e.primed}, {"t_prime_ns", e.t_prime}, {"t_prime_planned_ns", e.t_prime_planned},
                   {"hit", e.hit}, {"min_gap_m", e.min_gap_m}, {"window_start_ns", e.window_start},
                   {"t_lift_ns", e.t_lift}, {"hover", e.hover}, {"regrasp", e.regrasp}, {"t_glance_ns", e.t_glance},
                   {"primed_before_lift", e.primed_before_lift},
                   {"target_min", {e.target.min.x(), e.target.min.y(), e.target.min.z()}},
                   {"target_max", {e.target.max.x(), e.target.max.y(), e.target.max.z()}}});
  }
  ordered_json truth = {{"generator", "primereach scenario"}, {"seed", opt.seed}, {"duration_s", opt.duration_s},
                {"objects", opt.objects}, {"traj_hz", opt.traj_hz}, {"gaze_hz", opt.gaze_hz}, {"body_hz", opt.body_hz},
                {"window_s", opt.window_s}, {"near_miss_m", opt.near_miss_m},
                {"hover_fraction", opt.hover_fraction}, {"regrasp_fraction", opt.regrasp_fraction},
                {"early_glance_fraction", opt.early_glance_fraction}, {"jitter_m", opt.jitter_m},
                {"jitter_deg", opt.jitter_deg},
                {"definition", "t_prime = first written gaze sample in [window_start, t_event] whose ray hits the "
                               "target box or passes within near_miss_m of it (object in front); window_start = "
                               "t_event - window, for puts max(that, t_lift), t_lift = the pick's t_event"}};
  if (opt.shelves) truth["shelves"] = true;
  if (!adt) {
    truth["layout"] = layout_name(opt.layout);
    truth["world_up"] = "z";
    truth["frame"] = "MPS world, Z up: the ADT scene frame turned +90 degrees about X, (x, y, z) -> (x, -z, y); "
                     "targets are the rotated boxes (the reader sees only the box centres, as object origins)";
    truth["time_code_offset_ns"] = tc;
    truth["clock"] = "device (tracking_timestamp_us); the time-code files are device time - time_code_offset_ns";
  }
  truth["events"] = evs;
  write_json(dir / "ground_truth.json", truth);
  std::error_code ec;
  fs::remove_all(final_dir, ec);
  fs::rename(dir, final_dir);
  sum.events = events;
  if (!adt)
    for (auto& e : sum.events) e.target = zup(e.target);
  return sum;
}

std::vector<TruthEvent> read_ground_truth(const std::string& recording_dir) {
  std::ifstream in(fs::path(recording_dir) / "ground_truth.json");
  if (!in) throw std::runtime_error(recording_dir + ": no ground_truth.json");
  auto j = nlohmann::json::parse(in);
  std::vector<TruthEvent> out;
  for (const auto& e : j.at("events")) {
    TruthEvent t;
    t.object_uid = e.at("object_uid").get<std::uint64_t>();
    t.object = e.at("object").get<std::string>();
    t.action = e.at("action").get<std::string>() == "pick" ? Action::kPick : Action::kPut;
    t.t_event = e.at("t_event_ns").get<TimeNs>();
    t.gaze_case = e.at("gaze_case").get<std::string>();
    t.planned_gap_m = e.at("planned_gap_m").get<double>();
    t.primed = e.at("primed").get<bool>();
    t.t_prime = e.at("t_prime_ns").get<TimeNs>();
    t.t_prime_planned = e.at("t_prime_planned_ns").get<TimeNs>();
    t.hit = e.at("hit").get<bool>();
    t.min_gap_m = e.at("min_gap_m").get<double>();
    t.window_start = e.value("window_start_ns", t.t_event - s_to_ns(j.value("window_s", 10.0)));
    t.t_lift = e.value("t_lift_ns", TimeNs{0});
    t.hover = e.value("hover", false);
    t.regrasp = e.value("regrasp", false);
    t.t_glance = e.value("t_glance_ns", TimeNs{0});
    t.primed_before_lift = e.value("primed_before_lift", false);
    auto lo = e.at("target_min"), hi = e.at("target_max");
    t.target = Target::box(Vec3(lo[0], lo[1], lo[2]), Vec3(hi[0], hi[1], hi[2]));
    out.push_back(t);
  }
  return out;
}

}  // namespace pr::sim
