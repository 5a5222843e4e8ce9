// The scenario generator's person: a walking gait with planted feet (the ground truth does not
// skate, by the evaluation's own foot-skating measure), legs of constant length, one foot in the
// air at a time.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "nodes/adt_reader.hpp"
#include "nodes/eval/motion_metrics.hpp"
#include "nodes/gaze_projector.hpp"
#include "nodes/sim/scenario.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace scenario_body_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

struct Recorded {
  std::vector<BodySample> body;
  std::vector<GazeRay> rays;
};

// A generated recording (made once per seed) with its body at 20 fps, the evaluation's rate.
std::string recording_dir(std::uint64_t seed, bool shelves = false) {
  sim::ScenarioOptions o;
  o.duration_s = 90;
  o.objects = 8;
  o.seed = seed;
  o.body_hz = 20;
  o.shelves = shelves;
  return test::scenario((shelves ? "shelves-" : "body-") + std::to_string(seed), o);
}

// That recording read back through the ADT reader.
const Recorded& recorded(std::uint64_t seed, bool shelves = false) {
  static std::map<std::pair<std::uint64_t, bool>, Recorded> cache;
  auto it = cache.find({seed, shelves});
  if (it != cache.end()) return it->second;
  const std::string dir = recording_dir(seed, shelves);
  Params p;
  p.set("path", dir);
  auto recs = open_adt(p);
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<GazeProjector>());
  const auto out = test::run_nodes(test::read_all(recs.at(0)), std::move(nodes));
  Recorded r;
  r.body = test::samples<BodyBatch>(out);
  r.rays = test::samples<GazeRayBatch>(out);
  return cache.emplace(std::make_pair(seed, shelves), std::move(r)).first->second;
}

eval::Motion motion(const std::vector<BodySample>& b) {
  eval::Motion m;
  for (const auto& s : b) m.push_back(s.joints);
  return m;
}

double horizontal(const Vec3& a, const Vec3& b) { return std::hypot(a.x() - b.x(), a.z() - b.z()); }

// The body sample nearest in time to an event.
const BodySample& nearest_sample(const std::vector<BodySample>& body, TimeNs t) {
  return *std::min_element(body.begin(), body.end(), [&](const BodySample& a, const BodySample& b) {
    return std::llabs(a.t - t) < std::llabs(b.t - t);
  });
}

// How far the nearer wrist is from the event's grip point (4 cm above the box centre).
double wrist_gap(const BodyPose& joints, const sim::TruthEvent& e) {
  const Vec3 grip = e.target.center + Vec3(0, 0.04, 0);
  return std::min((joints[20] - grip).norm(), (joints[21] - grip).norm());
}

TEST(ScenarioBody, TheGroundTruthWalksWithoutSkating) {
  for (std::uint64_t seed : {2u, 7u}) {
    const auto& r = recorded(seed);
    ASSERT_GT(r.body.size(), 1700u);
    // It walks: the pelvis covers many metres.
    double path = 0;
    for (std::size_t k = 1; k < r.body.size(); ++k) path += horizontal(r.body[k].joints[0], r.body[k - 1].joints[0]);
    EXPECT_GT(path, 20.0) << "seed " << seed;
    const auto skating = eval::foot_skating(motion(r.body), eval::MetricParams{});
    ASSERT_TRUE(skating.has_value());
    EXPECT_LE(*skating, 0.05) << "seed " << seed;
  }
}

TEST(ScenarioBody, APlantedFootStaysWhereItWasPlantedAndOneFootSwingsAtATime) {
  const auto& r = recorded(2);
  int steps[2] = {0, 0}, planted_pairs = 0;
  double worst_slide = 0, lowest_swing_peak = 1e9;
  double peak[2] = {0, 0};
  for (std::size_t k = 1; k < r.body.size(); ++k) {
    const BodyPose& a = r.body[k - 1].joints;
    const BodyPose& b = r.body[k].joints;
    int up = 0;
    for (int s = 0; s < 2; ++s) {
      const int foot = s == 0 ? 10 : 11;
      const bool was = a[foot].y() < 0.0201, is = b[foot].y() < 0.0201;  // on the ground: exactly 0.02
      if (was && is) {
        ++planted_pairs;
        worst_slide = std::max(worst_slide, (a[foot] - b[foot]).norm());
      }
      if (!is) {
        ++up;
        peak[s] = std::max(peak[s], b[foot].y());
      }
      if (!was && is) {  // a landing: the swing cleared the contact height
        ++steps[s];
        lowest_swing_peak = std::min(lowest_swing_peak, peak[s]);
        peak[s] = 0;
      }
    }
    EXPECT_LE(up, 1) << "both feet in the air at frame " << k;
  }
  EXPECT_GT(steps[0], 20);
  EXPECT_GT(steps[1], 20);
  EXPECT_GT(planted_pairs, 2000);
  EXPECT_LT(worst_slide, 1e-9);
  EXPECT_GT(lowest_swing_peak, 0.07);
}

TEST(ScenarioBody, LegBonesKeepTheirLengthsAndKneesBendForward) {
  const auto& r = recorded(2);
  for (int s = 0; s < 2; ++s) {
    const int hip = s == 0 ? 1 : 2, knee = s == 0 ? 4 : 5, ankle = s == 0 ? 7 : 8;
    double lo[2] = {1e9, 1e9}, hi[2] = {0, 0};
    int backward = 0;
    for (const auto& f : r.body) {
      const BodyPose& j = f.joints;
      const double thigh = (j[knee] - j[hip]).norm(), shin = (j[ankle] - j[knee]).norm();
      lo[0] = std::min(lo[0], thigh), hi[0] = std::max(hi[0], thigh);
      lo[1] = std::min(lo[1], shin), hi[1] = std::max(hi[1], shin);
      // The knee lies in front of the hip-ankle line (facing: the hips' normal).
      const Vec3 left = j[1] - j[2];
      const Vec3 fwd = Vec3(-left.z(), 0, left.x()).normalized();  // left × up... x left, z forward
      const Vec3 mid = 0.5 * (j[hip] + j[ankle]);
      if ((j[knee] - mid).dot(fwd) < -0.005) ++backward;
    }
    EXPECT_LT(hi[0] - lo[0], 1e-3);
    EXPECT_LT(hi[1] - lo[1], 1e-3);
    EXPECT_EQ(backward, 0) << "side " << s;
  }
}

// Yaw (about +Y, 0 along +Z) of the direction a body line faces: forward is left × up.
double facing(const Vec3& left) { return std::atan2(-left.z(), left.x()) ; }
double wrapped(double a) { return std::remainder(a, 2 * M_PI); }

TEST(ScenarioBody, TheTrunkFollowsLargeGazeShiftsAfterTheEyes) {
  const auto& r = recorded(2);
  ASSERT_GT(r.rays.size(), 100u);
  // Per body frame: the gaze's and the shoulders' yaw relative to the hips.
  std::vector<double> gaze, shoulders;
  std::size_t g = 0;
  for (const auto& f : r.body) {
    while (g + 1 < r.rays.size() && std::abs(r.rays[g + 1].t - f.t) <= std::abs(r.rays[g].t - f.t)) ++g;
    const double hips = facing(f.joints[1] - f.joints[2]);
    const Vec3 d = r.rays[g].dir;
    gaze.push_back(wrapped(std::atan2(d.x(), d.z()) - hips));
    shoulders.push_back(wrapped(facing(f.joints[16] - f.joints[17]) - hips));
  }
  // Where the gaze has stayed well to one side (> 40°) for 0.5 s, the shoulders have turned toward it.
  int held = 0, turned = 0;
  double share = 0;
  for (std::size_t k = 10; k < gaze.size(); ++k) {
    bool steady = true;
    for (std::size_t i = k - 10; i <= k && steady; ++i) steady = std::abs(gaze[i]) > 0.7 && gaze[i] * gaze[k] > 0;
    if (!steady) continue;
    ++held;
    share += shoulders[k] / gaze[k];
    turned += shoulders[k] * gaze[k] > 0 && std::abs(shoulders[k]) > 0.2 * std::abs(gaze[k]);
  }
  ASSERT_GT(held, 10);
  EXPECT_GT(static_cast<double>(turned) / held, 0.5);  // (none of it before the trunk turned)
  EXPECT_GT(share / held, 0.25);
  EXPECT_LT(share / held, 0.9);  // part of the way: the head and eyes do the rest
  // At the onset of a large shift the shoulders have barely moved 0.15 s later; by 0.8 s they have.
  double early = 0, late = 0;
  int onsets = 0;
  for (std::size_t k = 2; k + 16 < gaze.size(); ++k) {
    if (std::abs(wrapped(gaze[k + 2] - gaze[k - 2])) < 0.6) continue;
    const double dir = wrapped(gaze[k + 2] - gaze[k - 2]) > 0 ? 1 : -1;
    early += dir * (shoulders[k + 3] - shoulders[k - 2]);
    late += dir * (shoulders[k + 16] - shoulders[k - 2]);
    ++onsets;
    k += 16;
  }
  ASSERT_GT(onsets, 5);
  EXPECT_GT(late, 0.1 * onsets);
  EXPECT_LT(early, 0.5 * late);
}

TEST(ScenarioBody, EachRecordingHasItsOwnHeightWithProportionalBones) {
  std::vector<double> heights;
  for (std::uint64_t seed : {2u, 7u}) {
    const BodyPose& j = recorded(seed).body.front().joints;  // standing at the start
    const double thigh = (j[4] - j[1]).norm(), shin = (j[7] - j[4]).norm();
    const double upper_arm = (j[18] - j[16]).norm(), forearm = (j[20] - j[18]).norm();
    // The 1.75 m rest skeleton's proportions: thigh 0.380, shin 0.421, upper arm 0.28, forearm 0.27.
    EXPECT_NEAR(shin / thigh, 0.4211 / 0.3801, 2e-3);
    EXPECT_NEAR(upper_arm / thigh, 0.28 / 0.3801, 2e-3);
    EXPECT_NEAR(forearm / thigh, 0.27 / 0.3801, 2e-3);
    const double height = 1.75 * thigh / 0.3801;
    EXPECT_GE(height, 1.50);
    EXPECT_LE(height, 1.95);
    // The head and shoulders sit at their share of the height (upright, legs nearly straight).
    EXPECT_NEAR(j[16].y() / height, 1.41 / 1.75, 0.01);
    EXPECT_NEAR(j[12].y() / height, 1.50 / 1.75, 0.01);
    heights.push_back(height);
  }
  EXPECT_GT(std::abs(heights[0] - heights[1]), 0.01);
}


// Tall and short people alike reach every grasp and every place: at each pick and put a wrist is
// at the object (the arm never falls short), and a tall person at a low table bends the knees.
TEST(ScenarioBody, EveryGraspIsReachedAndTallPeopleBendTheirKnees) {
  bool saw_tall = false, saw_short = false, saw_crouch = false;
  for (std::uint64_t seed = 20; seed < 28; ++seed) {
    const std::string dir = recording_dir(seed);
    const auto& body = recorded(seed).body;
    const BodyPose& j0 = body.front().joints;
    const double height = 1.75 * (j0[4] - j0[1]).norm() / 0.3801;
    saw_tall |= height > 1.85;
    saw_short |= height < 1.60;
    const double pelvis_standing = j0[0].y();
    const auto events = sim::read_ground_truth(dir);
    ASSERT_GT(events.size(), 4u) << "seed " << seed;
    for (const auto& e : events) {
      const BodySample& near = nearest_sample(body, e.t_event);
      ASSERT_LT(std::llabs(near.t - e.t_event), 60'000'000LL) << "seed " << seed;
      const double gap = wrist_gap(near.joints, e);
      EXPECT_LT(gap, 0.08) << "seed " << seed << " height " << height << " " << e.object << " at "
                           << e.t_event;
      if (height > 1.85 && pelvis_standing - near.joints[0].y() > 0.03) saw_crouch = true;
    }
  }
  EXPECT_TRUE(saw_tall);
  EXPECT_TRUE(saw_short);
  EXPECT_TRUE(saw_crouch);
}

TEST(ScenarioBody, ShelvesAreReachedHighAndLowWithoutSkatingAndMostEventsArePrimed) {
  int high = 0, low = 0, events = 0, primed = 0;
  bool saw_tall = false, saw_short = false;
  for (std::uint64_t seed = 20; seed < 28; ++seed) {  // the seeds of the tall and short people above
    const auto& body = recorded(seed, true).body;
    const BodyPose& j0 = body.front().joints;
    const double height = 1.75 * (j0[4] - j0[1]).norm() / 0.3801;
    saw_tall |= height > 1.80;
    saw_short |= height < 1.65;
    const auto skating = eval::foot_skating(motion(body), eval::MetricParams{});
    ASSERT_TRUE(skating.has_value());
    EXPECT_LE(*skating, 0.05) << "seed " << seed;
    for (const auto& e : sim::read_ground_truth(recording_dir(seed, true))) {
      const double gap = wrist_gap(nearest_sample(body, e.t_event).joints, e);
      EXPECT_LT(gap, 0.08) << "seed " << seed << " height " << height << " " << e.object << " at " << e.t_event
                           << " (place at " << e.target.min.y() << " m)";
      high += e.target.min.y() > 1.2;
      low += e.target.min.y() < 0.4;
      ++events;
      primed += e.primed;
    }
  }
  EXPECT_TRUE(saw_tall);
  EXPECT_TRUE(saw_short);
  EXPECT_GT(high, 3);
  EXPECT_GT(low, 3);
  EXPECT_GE(primed, 0.6 * events) << primed << " of " << events;
}

}  // namespace scenario_body_test
}  // namespace pr
