// The scenario generator writes the situations it claims, read back through the ADT reader as a
// user's curation would: hover set-downs, regrasps, glances before the lift, bounded pose jitter.
#include "nodes/sim/scenario.hpp"

#include <gtest/gtest.h>

#include <map>

#include "nodes/adt_reader.hpp"
#include "nodes/algo/intersect.hpp"
#include "nodes/gaze_projector.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace {

struct Scene {
  std::vector<sim::TruthEvent> truth;
  std::map<std::uint64_t, std::vector<ObjectState>> objects;
  std::vector<BodySample> body;
  std::vector<GazeRay> rays;
};

Scene generate(const std::string& name, sim::ScenarioOptions o) {
  o.duration_s = 150;
  o.objects = 8;
  o.seed = 3;
  const std::string dir = test::scenario(name, o);
  Params p;
  p.set("path", dir);
  auto recs = open_adt(p);
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<GazeProjector>());
  const auto out = test::run_nodes(test::read_all(recs.at(0)), std::move(nodes));
  Scene s;
  s.truth = sim::read_ground_truth(dir);
  for (const auto& o : test::samples<ObjectStateBatch>(out)) s.objects[o.uid].push_back(o);
  s.body = test::samples<BodyBatch>(out);
  s.rays = test::samples<GazeRayBatch>(out);
  return s;
}

// The object's rows within [from, to].
std::vector<ObjectState> rows(const Scene& s, std::uint64_t uid, TimeNs from, TimeNs to) {
  std::vector<ObjectState> r;
  for (const auto& o : s.objects.at(uid))
    if (o.t >= from && o.t <= to) r.push_back(o);
  return r;
}

constexpr TimeNs kS = 1'000'000'000;

TEST(Scenario, AHoverStopsTheObjectInTheAirAboveItsPlace) {
  sim::ScenarioOptions o;
  o.hover_fraction = 0.5;
  const Scene s = generate("hover", o);
  int hovers = 0;
  for (const auto& e : s.truth) {
    if (!e.hover) continue;
    ++hovers;
    SCOPED_TRACE(ns_to_s(e.t_event));
    const auto r = rows(s, e.object_uid, e.t_event - kS, e.t_event);
    ASSERT_GE(r.size(), 10u);
    const Vec3 place = r.back().world_T_object.t;
    // Somewhere 6 cm above the place the object is (nearly) still: a stop in the air.
    double slowest = 1e9;
    for (std::size_t k = 1; k < r.size(); ++k) {
      const double height = r[k].world_T_object.t.y() - place.y();
      const double speed = (r[k].world_T_object.t - r[k - 1].world_T_object.t).norm() / ns_to_s(r[k].t - r[k - 1].t);
      if (height > 0.055 && height < 0.065) slowest = std::min(slowest, speed);
    }
    EXPECT_LT(slowest, 0.05);
    // Then it is set down on the place: it arrives at t_e and rests.
    EXPECT_GT((r[r.size() - 2].world_T_object.t - place).norm(), 1e-4);
    for (const auto& x : rows(s, e.object_uid, e.t_event, e.t_event + kS / 2))
      EXPECT_LT((x.world_T_object.t - place).norm(), 1e-9);
  }
  EXPECT_GE(hovers, 3);
}

TEST(Scenario, ARegraspLeavesTheRestingObjectForUnderASecond) {
  sim::ScenarioOptions o;
  o.regrasp_fraction = 0.6;
  const Scene s = generate("regrasp", o);
  int regrasps = 0;
  for (const auto& e : s.truth) {
    if (!e.regrasp) continue;
    ++regrasps;
    SCOPED_TRACE(ns_to_s(e.t_event));
    // Around the event, while the object rests, the nearer wrist leaves its 15 cm once and returns.
    const bool pick = e.action == Action::kPick;
    const TimeNs from = pick ? e.t_event - 2 * kS : e.t_event, to = pick ? e.t_event : e.t_event + 2 * kS;
    const Vec3 rest = rows(s, e.object_uid, e.t_event, e.t_event).at(0).world_T_object.t;
    for (const auto& x : rows(s, e.object_uid, from, to)) EXPECT_LT((x.world_T_object.t - rest).norm(), 1e-9);
    std::vector<std::pair<TimeNs, bool>> near;
    for (const auto& b : s.body)
      if (b.t >= from && b.t <= to)
        near.push_back({b.t, std::min((b.joints[20] - rest).norm(), (b.joints[21] - rest).norm()) < 0.15});
    // near … away … near (… away: the final release after a put).
    std::vector<std::pair<TimeNs, TimeNs>> away;
    for (std::size_t k = 1; k < near.size(); ++k) {
      if (near[k - 1].second && !near[k].second) away.push_back({near[k].first, 0});
      if (!near[k - 1].second && near[k].second && !away.empty() && away.back().second == 0) away.back().second = near[k].first;
    }
    ASSERT_FALSE(away.empty());
    ASSERT_NE(away[0].second, 0);
    EXPECT_GT(away[0].second - away[0].first, kS / 5);
    EXPECT_LT(away[0].second - away[0].first, kS);
  }
  EXPECT_GE(regrasps, 3);
}

TEST(Scenario, JitterIsBoundedAndThere) {
  sim::ScenarioOptions o;
  o.jitter_m = 0.002;
  o.jitter_deg = 0.2;
  const Scene s = generate("jitter", o);
  int objects = 0;
  for (const auto& [uid, all] : s.objects) {
    // Resting rows: before the object's first event.
    TimeNs first = all.back().t;
    for (const auto& e : s.truth)
      if (e.object_uid == uid) first = std::min(first, e.t_event - kS);
    std::vector<ObjectState> rest;
    for (const auto& x : all)
      if (x.t < first) rest.push_back(x);
    if (rest.size() < 100) continue;
    ++objects;
    Vec3 mean = Vec3::Zero();
    for (const auto& x : rest) mean += x.world_T_object.t / static_cast<double>(rest.size());
    double worst = 0, worst_angle = 0;
    for (const auto& x : rest) {
      worst = std::max(worst, (x.world_T_object.t - mean).norm());
      worst_angle = std::max(worst_angle, x.world_T_object.q.angularDistance(rest[0].world_T_object.q));
    }
    EXPECT_LT(worst, 0.0022);
    EXPECT_GT(worst, 0.0015);
    EXPECT_LT(worst_angle * 180 / M_PI, 0.4 + 1e-6);
    EXPECT_GT(worst_angle * 180 / M_PI, 0.1);
  }
  EXPECT_GE(objects, 3);
}

TEST(Scenario, AGlanceMeetsThePlaceBeforeTheLiftAndIsNotAPrime) {
  sim::ScenarioOptions o;
  o.early_glance_fraction = 0.6;
  const Scene s = generate("glance", o);
  int glances = 0, before_lift_only = 0;
  for (const auto& e : s.truth) {
    if (e.action == Action::kPick) {
      EXPECT_EQ(e.window_start, e.t_event - 10 * kS);
      continue;
    }
    EXPECT_EQ(e.window_start, std::max(e.t_event - 10 * kS, e.t_lift));
    if (e.t_glance == 0) continue;
    ++glances;
    SCOPED_TRACE(ns_to_s(e.t_event));
    EXPECT_LT(e.t_glance, e.t_lift);
    // The written gaze meets the (future) place during the glance, before the lift.
    bool met = false;
    for (const auto& r : s.rays)
      if (r.t >= e.t_glance && r.t < e.t_lift) met |= intersect(r.origin, r.dir, e.target).primed();
    EXPECT_TRUE(met);
    EXPECT_TRUE(e.primed_before_lift);
    // The ground truth's prime, if any, lies after the lift.
    if (e.primed) EXPECT_GE(e.t_prime, e.t_lift);
    before_lift_only += !e.primed;
  }
  EXPECT_GE(glances, 4);
  EXPECT_GE(before_lift_only, 2);
}

}  // namespace
}  // namespace pr
