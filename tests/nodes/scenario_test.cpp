// The scenario generator writes the situations it claims, read back through the ADT reader as a
// user's curation would: hover set-downs, regrasps, glances before the lift, bounded pose jitter.
// Its other layouts are the same scene: HOT3D (Z up, time code, wrists, its own object library) and
// BVH (the body alone), each curated with its own --format.
#include "nodes/sim/scenario.hpp"

#include <gtest/gtest.h>

#include <fmt/format.h>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "nodes/adt_reader.hpp"
#include "nodes/algo/intersect.hpp"
#include "nodes/bvh_reader.hpp"
#include "nodes/gaze_projector.hpp"
#include "nodes/hot3d_reader.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace scenario_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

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
    if (e.primed) {
      EXPECT_GE(e.t_prime, e.t_lift);
    }
    before_lift_only += !e.primed;
  }
  EXPECT_GE(glances, 4);
  EXPECT_GE(before_lift_only, 2);
}

// ---------------------------------------------------------------------------- other layouts

sim::ScenarioOptions small(std::uint64_t seed, sim::ScenarioLayout layout = sim::ScenarioLayout::kAdt) {
  sim::ScenarioOptions o;
  o.duration_s = 40;
  o.objects = 4;
  o.seed = seed;
  o.layout = layout;
  return o;
}

Vec3 zup(const Vec3& p) { return {p.x(), -p.z(), p.y()}; }

std::vector<Envelope> read_projected(std::vector<Recording> recs) {
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<GazeProjector>());
  return test::run_nodes(test::read_all(recs.at(0)), std::move(nodes));
}

TEST(Scenario, TheHot3dLayoutIsTheAdtSceneTurnedZUpOnHot3dsClocks) {
  const std::string root = test::temp_dir("scenario-hot3d-reader");
  const std::string adt = test::scenario_in(root, "rec_adt", small(1));
  const std::string hot = test::scenario_in(root, "rec_hot3d", small(1, sim::ScenarioLayout::kHot3d));
  // The reader's clock alignment recovers the time-code offset exactly.
  double residual = 1;
  EXPECT_EQ(estimate_timecode_offset(hot + "/headset_trajectory.csv", hot + "/mps/slam/closed_loop_trajectory.csv", &residual),
            sim::kHot3dTimeCodeOffsetNs);
  EXPECT_EQ(residual, 0);

  Params pa, ph;
  pa.set("path", adt);
  ph.set("path", hot);
  auto hot_recs = open_hot3d(ph);
  ASSERT_EQ(hot_recs.size(), 1u);
  EXPECT_EQ(hot_recs[0].info.world_up, 'z');
  const auto a = read_projected(open_adt(pa)), h = read_projected(std::move(hot_recs));
  EXPECT_TRUE(test::payloads<ErrorReport>(h).empty());
  // Names from the recording's own object library.
  const auto catalogue = test::payloads<ObjectInfoBatch>(h);
  ASSERT_EQ(catalogue.size(), 1u);
  std::set<std::string> names;
  for (const auto& o : catalogue[0]->objects) names.insert(o.name);
  EXPECT_EQ(names, (std::set<std::string>{"object_00", "object_01", "object_02", "object_03"}));

  // Gaze rays: the ADT rays turned Z up, at the same device times.
  const auto ra = test::samples<GazeRayBatch>(a), rh = test::samples<GazeRayBatch>(h);
  ASSERT_EQ(ra.size(), rh.size());
  ASSERT_GT(ra.size(), 1000u);
  for (std::size_t i = 0; i < ra.size(); ++i) {
    ASSERT_EQ(ra[i].t, rh[i].t);
    ASSERT_LT((zup(ra[i].origin) - rh[i].origin).norm(), 1e-9) << i;
    ASSERT_LT((zup(ra[i].dir) - rh[i].dir).norm(), 1e-9) << i;
  }
  // Objects: the same rows on the device clock, origin at the box centre, turned Z up.
  std::map<std::uint64_t, Vec3> centre;
  for (const auto* c : test::payloads<ObjectInfoBatch>(a))
    for (const auto& o : c->objects) centre[o.uid] = 0.5 * (o.box_min + o.box_max);
  const auto oa = test::samples<ObjectStateBatch>(a), oh = test::samples<ObjectStateBatch>(h);
  ASSERT_EQ(oa.size(), oh.size());
  for (std::size_t i = 0; i < oa.size(); ++i) {
    ASSERT_EQ(oa[i].t, oh[i].t);
    ASSERT_EQ(oa[i].uid, oh[i].uid);
    ASSERT_LT((zup(oa[i].world_T_object.apply(centre.at(oa[i].uid))) - oh[i].world_T_object.t).norm(), 1e-9) << i;
  }
  // Hands: the body's wrists (SMPL 20 left, 21 right) at the body's times.
  const auto body = test::samples<BodyBatch>(a);
  const auto hands = test::samples<HandBatch>(h);
  ASSERT_EQ(body.size(), hands.size());
  for (std::size_t i = 0; i < body.size(); ++i) {
    ASSERT_EQ(body[i].t, hands[i].t);
    ASSERT_TRUE(hands[i].left_valid && hands[i].right_valid);
    ASSERT_LT((zup(body[i].joints[20]) - hands[i].left_wrist).norm(), 1e-9) << i;
    ASSERT_LT((zup(body[i].joints[21]) - hands[i].right_wrist).norm(), 1e-9) << i;
  }
  // The ground truth: the same events, boxes in the Z-up frame, said so in the file.
  const auto ta = sim::read_ground_truth(adt), th = sim::read_ground_truth(hot);
  ASSERT_EQ(ta.size(), th.size());
  for (std::size_t i = 0; i < ta.size(); ++i) {
    EXPECT_EQ(ta[i].t_event, th[i].t_event);
    EXPECT_EQ(ta[i].t_prime, th[i].t_prime);
    const Target& x = ta[i].target;
    EXPECT_EQ(th[i].target.min, Vec3(x.min.x(), -x.max.z(), x.min.y()));
    EXPECT_EQ(th[i].target.max, Vec3(x.max.x(), -x.min.z(), x.max.y()));
  }
  const auto truth = nlohmann::json::parse(test::read_text(hot + "/ground_truth.json"));
  EXPECT_EQ(truth.at("world_up"), "z");
  EXPECT_EQ(truth.at("layout"), "hot3d");
  EXPECT_EQ(truth.at("time_code_offset_ns").get<TimeNs>(), sim::kHot3dTimeCodeOffsetNs);
}

TEST(Scenario, Hot3dRecordingsSideBySideEachReadTheirOwnObjectLibrary) {
  // Generated recordings share a folder; a library next to them (the HOT3D download's place) is
  // not theirs.
  const std::string root = test::temp_dir("scenario-hot3d-side-by-side");
  test::write_text(root + "/object_library/instance.json", R"({"100000007919": {"instance_name": "decoy"}})");
  auto o = small(2, sim::ScenarioLayout::kHot3d);
  const std::string four = test::scenario_in(root, "four", o);
  o.objects = 5;
  const std::string five = test::scenario_in(root, "five", o);
  for (const auto& [dir, n] : {std::pair{four, 4}, std::pair{five, 5}}) {
    Params p;
    p.set("path", dir);
    auto recs = open_hot3d(p);
    const auto catalogue = test::payloads<ObjectInfoBatch>(recs.at(0).preamble);
    ASSERT_EQ(catalogue.size(), 1u) << dir;
    ASSERT_EQ(catalogue[0]->objects.size(), static_cast<std::size_t>(n)) << dir;
    for (const auto& x : catalogue[0]->objects) EXPECT_NE(x.name, "decoy");
  }
  // object_library= still wins.
  Params p;
  p.set("path", four);
  p.set("object_library", root + "/object_library");
  auto recs = open_hot3d(p);
  const auto catalogue = test::payloads<ObjectInfoBatch>(recs.at(0).preamble);
  ASSERT_EQ(catalogue.size(), 1u);
  ASSERT_EQ(catalogue[0]->objects.size(), 1u);
  EXPECT_EQ(catalogue[0]->objects[0].name, "decoy");
}

// Every event a curated folder reports: kept (index.json) or dropped (discarded.csv).
struct Curated {
  struct Seq {
    std::uint64_t uid;
    std::string action;
    double t_event, t_prime;
    bool has_motion;
  };
  std::vector<Seq> sequences;
  struct Dropped {
    std::string action, reason;
    double t_event;
  };
  std::vector<Dropped> discarded;
  std::map<std::string, int> events;                           // per action, kept + dropped
};

Curated curate(const std::string& format, const std::string& path, const std::string& out) {
  Curated c;
  EXPECT_EQ(test::run_binary(fmt::format("curate --format {} {} --out {}", format, path, out), out + ".log"), 0)
      << test::read_text(out + ".log");
  const auto index = nlohmann::json::parse(test::read_text(out + "/index.json"));
  for (const auto& s : index.at("sequences")) {
    c.sequences.push_back({s.value("object_uid", std::uint64_t{0}), s.at("action").get<std::string>(),
                           s.at("t_event").get<double>(), s.at("t_prime").get<double>(), s.at("has_motion").get<bool>()});
    ++c.events[c.sequences.back().action];
  }
  for (const auto& f : test::discarded_rows(out)) {
    c.discarded.push_back({f.at(3), f.at(6), std::stod(f.at(4))});
    ++c.events[f.at(3)];
  }
  return c;
}

TEST(Scenario, AHot3dLayoutCuratesToTheAdtLayoutsEvents) {
  const std::string root = test::temp_dir("scenario-hot3d-curate");
  const std::string adt = test::scenario_in(root, "adt", small(1));
  const std::string hot = test::scenario_in(root, "hot3d", small(1, sim::ScenarioLayout::kHot3d));
  const Curated a = curate("adt", adt, root + "/ds-adt"), h = curate("hot3d", hot, root + "/ds-hot3d");
  // The same picks and puts (kept + discarded).
  EXPECT_EQ(a.events, h.events);
  EXPECT_GE(a.events.at("pick"), 2);
  EXPECT_GE(a.events.at("put"), 2);
  // HOT3D's point targets (the box centres) prime no event the boxes would not: every HOT3D sequence
  // is an ADT sequence, at the same t_event (within a frame) and no earlier prime. Seed 1 loses none.
  ASSERT_FALSE(h.sequences.empty());
  EXPECT_EQ(h.sequences.size(), a.sequences.size());
  for (const auto& s : h.sequences) {
    EXPECT_FALSE(s.has_motion);  // HOT3D has no body
    const Curated::Seq* match = nullptr;
    for (const auto& x : a.sequences)
      if (x.uid == s.uid && x.action == s.action && std::abs(x.t_event - s.t_event) <= 1.0 / 30) match = &x;
    ASSERT_NE(match, nullptr) << s.action << " at " << s.t_event;
    EXPECT_GE(s.t_prime, match->t_prime - 1e-6);
    EXPECT_LE(s.t_prime, match->t_prime + 1.0 / 30);
  }
}

TEST(Scenario, ABvhLayoutIsTheBodyAndCuratesByReaches) {
  const std::string root = test::temp_dir("scenario-bvh");
  const std::string adt = test::scenario_in(root, "adt", small(6));
  const std::string bvh = test::scenario_in(root, "body", small(6, sim::ScenarioLayout::kBvh));
  EXPECT_EQ(bvh, root + "/body.bvh");
  // The ADT layout's body (its frames 4.3 ms later: interpolated to the BVH's instants), Y up,
  // metres, as a primereach skeleton.
  Params pa, pb;
  pa.set("path", adt);
  pb.set("path", bvh);
  auto recs = open_bvh(pb);
  ASSERT_EQ(recs.size(), 1u);
  EXPECT_EQ(recs[0].info.dataset, "primereach");
  const auto b = test::samples<BodyBatch>(test::read_all(recs[0]));
  auto adt_recs = open_adt(pa);
  const auto a = test::samples<BodyBatch>(test::read_all(adt_recs.at(0)));
  ASSERT_EQ(b.size(), 1200u);
  ASSERT_EQ(a.size(), 1199u);
  // BVH keeps one length per bone, and so does the generator's body. What remains is the linear
  // interpolation between ADT frames of fast joints (a swinging foot moves at up to ~6 m/s, the
  // pelvis's drop in the stride has kinks): the legs come back within 3 cm, the rest within 1 cm.
  double legs = 0, rest = 0;
  for (std::size_t k = 1; k < a.size(); ++k) {
    const double w = 1 - 4.3e-3 * 30;  // BVH frame k lies this far from ADT frame k − 1 toward k
    for (int j = 0; j < kBodyJoints; ++j) {
      const double e = (a[k - 1].joints[j] + w * (a[k].joints[j] - a[k - 1].joints[j]) - b[k].joints[j]).norm();
      double& worst = (j == 4 || j == 5 || j == 7 || j == 8 || j == 10 || j == 11) ? legs : rest;
      worst = std::max(worst, e);
    }
  }
  EXPECT_LT(legs, 0.03);
  EXPECT_LT(rest, 0.01);

  // Curated as mocap: the reach detector finds one reach per pick and per put (the wrist coming to
  // rest at the object: ~0.3 s before a lift, just after a set-down). The head-forward gaze proxy
  // primes only some (the eyes look 15-30° below the head, as input-formats.md §5 flags).
  const Curated c = curate("bvh", bvh, root + "/ds");
  const auto truth = sim::read_ground_truth(adt);
  std::vector<double> reaches;
  for (const auto& s : c.sequences) reaches.push_back(s.t_event);
  for (const auto& d : c.discarded) {
    EXPECT_EQ(d.reason, "not primed");
    reaches.push_back(d.t_event);
  }
  EXPECT_EQ(c.events.size(), 1u);  // picks only: a reach has no put
  EXPECT_EQ(c.events.begin()->first, "pick");
  EXPECT_EQ(c.events.begin()->second, static_cast<int>(truth.size()));
  EXPECT_GE(c.sequences.size(), 1u);
  for (const auto& s : c.sequences) EXPECT_TRUE(s.has_motion);
  for (const auto& e : truth) {
    const double te = ns_to_s(e.t_event - sim::kScenarioClockStartNs);  // the BVH's clock starts there
    int near = 0;
    for (double t : reaches) near += std::abs(t - te) < 0.5;
    EXPECT_EQ(near, 1) << to_string(e.action) << " at " << te << " s";
  }
}

TEST(Scenario, TheCommandWritesEachLayoutAsTheLibraryDoes) {
  const std::string root = test::temp_dir("scenario-cmd");
  for (const char* as : {"adt", "hot3d", "bvh"}) {
    SCOPED_TRACE(as);
    const auto o = small(4, sim::parse_layout(as));
    const std::string lib = test::scenario_in(root + "/lib", "rec", o);
    const std::string cmd = root + "/cmd/" + (o.layout == sim::ScenarioLayout::kBvh ? "rec.bvh" : "rec");
    ASSERT_EQ(test::run_binary(fmt::format("scenario --as {} --out {} --duration 40 --objects 4 --seed 4", as, cmd),
                               root + "/" + as + ".log"),
              0);
    if (o.layout == sim::ScenarioLayout::kBvh) EXPECT_TRUE(test::read_text(lib) == test::read_text(cmd));
    else test::expect_same_folder(lib, cmd);
  }
  EXPECT_NE(test::run_binary("scenario --as vrs --out " + root + "/x", root + "/bad.log"), 0);
}

}  // namespace scenario_test
}  // namespace pr
