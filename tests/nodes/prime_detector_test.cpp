// prime_detector: t_p = first gaze sample in [t_e − w, t_e] that hits or nearly hits the target.
#include "nodes/prime_detector.hpp"

#include <gtest/gtest.h>

#include "util/test_util.hpp"

namespace pr {
namespace prime_detector_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

constexpr TimeNs kS = 1'000'000'000;

// A 10 cm box centred at (0, 1, 2); the eye at the origin height 1 looks along ±x or at it.
const Target kBox = Target::box(Vec3(-0.05, 0.95, 1.95), Vec3(0.05, 1.05, 2.05));

GazeRay ray_at(TimeNs t, bool on_target) {
  const Vec3 o(0, 1, 0);
  return {t, o, on_target ? Vec3(0, 0, 1) : Vec3(1, 0, 0), 1};
}

// One ray per 100 ms over [from, to); on target in [on_from, on_to).
GazeRayBatch rays(TimeNs from, TimeNs to, TimeNs on_from, TimeNs on_to) {
  GazeRayBatch b;
  for (TimeNs t = from; t < to; t += kS / 10) b.samples.push_back(ray_at(t, t >= on_from && t < on_to));
  return b;
}

Event event_at(TimeNs t, Action a = Action::kPick) {
  Event e;
  e.t_event = t;
  e.action = a;
  e.object = "box";
  e.key = "k" + std::to_string(t);
  e.target = kBox;
  return e;
}

StreamInfo info(bool gaze = true) {
  StreamInfo s;
  s.dataset = "t";
  s.recording = "r";
  s.has_gaze = gaze;
  return s;
}

// The stream as a reader delivers it: rays in 1-s batches, each event right after the rays up to
// its time (readers merge by time; the in-hand detector answers within ~1 s).
std::vector<Envelope> stream(const GazeRayBatch& all, std::vector<Event> events, bool gaze = true) {
  std::vector<Envelope> out = {test::env(info(gaze))};
  GazeRayBatch batch;
  auto flush = [&] {
    if (!batch.samples.empty()) out.push_back(test::env(batch, 1, batch.samples.front().t));
    batch = {};
  };
  std::size_t next_event = 0;
  for (const auto& r : all.samples) {
    while (next_event < events.size() && events[next_event].t_event < r.t) {
      flush();
      out.push_back(test::env(EventBatch{{events[next_event]}}, 1, events[next_event].t_event));
      ++next_event;
    }
    if (!batch.samples.empty() && r.t - batch.samples.front().t >= kS) flush();
    batch.samples.push_back(r);
  }
  flush();
  for (; next_event < events.size(); ++next_event) out.push_back(test::env(EventBatch{{events[next_event]}}));
  out.push_back(test::env(EndOfStream{}));
  return out;
}

std::vector<Envelope> run(const std::vector<Envelope>& in, const Params& p = {}) {
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<PrimeDetector>(p));
  return test::run_nodes(in, std::move(nodes));
}

TEST(PrimeDetector, FirstIntersectingSampleInTheWindow) {
  auto out = run(stream(rays(0, 30 * kS, 15 * kS, 17 * kS), {event_at(20 * kS)}));
  auto primes = test::payloads<Prime>(out);
  ASSERT_EQ(primes.size(), 1u);
  EXPECT_EQ(primes[0]->t_prime, 15 * kS);
  EXPECT_EQ(primes[0]->kind, "hit");
}

TEST(PrimeDetector, LooksOnlyInsideTheWindow) {
  // Fixation 12 s before t_e: outside the 10 s window → not primed; with window_s=15 it is.
  std::vector<Envelope> in = stream(rays(0, 30 * kS, 8 * kS, 9 * kS), {event_at(20 * kS)});
  auto out = run(in);
  EXPECT_TRUE(test::payloads<Prime>(out).empty());
  auto d = test::payloads<Discard>(out);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0]->reason, "not primed");
  Params p;
  p.set("window_s", "15");
  p.set("margin_s", "5");
  auto out2 = run(in, p);
  ASSERT_EQ(test::payloads<Prime>(out2).size(), 1u);
  EXPECT_EQ(test::payloads<Prime>(out2)[0]->t_prime, 8 * kS);
}

TEST(PrimeDetector, WindowStartsAtTheEventsOwnStart) {
  // Puts (HD-EPIC's rule, and the in-hand detector's lift): the window starts at
  // max(t_e − 10, lift time). The place looked at only before the lift is "not primed".
  Event e = event_at(20 * kS, Action::kPut);
  e.window_start = 16 * kS;
  auto out = run(stream(rays(0, 30 * kS, 14 * kS, 15 * kS), {e}));
  EXPECT_TRUE(test::payloads<Prime>(out).empty());
  auto discards = test::payloads<Discard>(out);
  ASSERT_EQ(discards.size(), 1u);
  EXPECT_EQ(discards[0]->reason, "not primed");
  EXPECT_EQ(discards[0]->event.window_start, 16 * kS);  // the window searched travels with it
  // The same look after the lift primes it; a window start before t_e − 10 s is clipped to it.
  e.window_start = 14 * kS;
  out = run(stream(rays(0, 30 * kS, 14 * kS, 15 * kS), {e}));
  ASSERT_EQ(test::payloads<Prime>(out).size(), 1u);
  EXPECT_EQ(test::payloads<Prime>(out)[0]->t_prime, 14 * kS);
  EXPECT_EQ(test::payloads<Prime>(out)[0]->event.window_start, 14 * kS);
  e.window_start = 2 * kS;
  out = run(stream(rays(0, 30 * kS, 14 * kS, 15 * kS), {e}));
  ASSERT_EQ(test::payloads<Prime>(out).size(), 1u);
  EXPECT_EQ(test::payloads<Prime>(out)[0]->event.window_start, 10 * kS);
  // Without one, the window is [t_e − 10 s, t_e], and says so.
  out = run(stream(rays(0, 30 * kS, 14 * kS, 15 * kS), {event_at(20 * kS)}));
  ASSERT_EQ(test::payloads<Prime>(out).size(), 1u);
  EXPECT_EQ(test::payloads<Prime>(out)[0]->event.window_start, 10 * kS);
}

TEST(PrimeDetector, NearMissCountsAtFourCentimetresNotAtTen) {
  for (double gap : {0.02, 0.04, 0.08, 0.10}) {
    // Look at a point `gap` beside the box face at x = 0.05.
    GazeRayBatch b;
    const Vec3 o(0, 1, 0);
    for (int i = 0; i < 50; ++i) {
      const Vec3 look = i >= 20 && i < 25 ? Vec3(0.05 + gap, 1, 2) : Vec3(3, 1, 0);
      b.samples.push_back({i * kS / 10, o, (look - o).normalized(), 1});
    }
    auto out = run({test::env(info()), test::env(b), test::env(EventBatch{{event_at(4 * kS)}}, 1, 4 * kS),
                    test::env(EndOfStream{})});
    auto primes = test::payloads<Prime>(out);
    if (gap < 0.05) {
      ASSERT_EQ(primes.size(), 1u) << gap;
      EXPECT_EQ(primes[0]->kind, "near_miss");
      EXPECT_EQ(primes[0]->t_prime, 2 * kS);
      EXPECT_NEAR(primes[0]->delta_m, gap, 2e-3);
    } else {
      EXPECT_TRUE(primes.empty()) << gap;
    }
  }
}

TEST(PrimeDetector, AnswersAsSoonAsGazeCoversTheEvent) {
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<PrimeDetector>());
  SequentialPipeline p(std::move(nodes));
  p.push(test::env(info()));
  p.push(test::env(rays(0, 5 * kS, 6 * kS, 6 * kS)));  // never on target so far
  p.push(test::env(EventBatch{{event_at(6 * kS)}}, 1, 6 * kS));  // gaze only up to 4.9 s so far
  EXPECT_TRUE(test::payloads<Prime>(p.output()).empty());
  EXPECT_TRUE(test::payloads<Discard>(p.output()).empty());  // a later ray may still prime it
  p.push(test::env(rays(5 * kS, 7 * kS, 5'500'000'000, 6 * kS), 1, 5 * kS));
  ASSERT_EQ(test::payloads<Prime>(p.output()).size(), 1u);  // before the end of the stream
  EXPECT_EQ(test::payloads<Prime>(p.output())[0]->t_prime, 5'500'000'000);
}

TEST(PrimeDetector, AnswersAtOnceWhenARayAlreadyPrimesTheEvent) {
  // Live: an event may arrive before the rays up to its t_e. A priming ray already in its window
  // is t_p whatever follows (rays arrive in time order), so the answer need not wait.
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<PrimeDetector>());
  SequentialPipeline p(std::move(nodes));
  p.push(test::env(info()));
  p.push(test::env(rays(0, 5 * kS, 3 * kS, 4 * kS)));
  p.push(test::env(EventBatch{{event_at(6 * kS)}}, 1, 6 * kS));
  ASSERT_EQ(test::payloads<Prime>(p.output()).size(), 1u);
  EXPECT_EQ(test::payloads<Prime>(p.output())[0]->t_prime, 3 * kS);
  // The same answer as when the rays up to t_e were there first.
  auto offline = run(stream(rays(0, 7 * kS, 3 * kS, 4 * kS), {event_at(6 * kS)}));
  ASSERT_EQ(test::payloads<Prime>(offline).size(), 1u);
  EXPECT_EQ(*test::payloads<Prime>(offline)[0], *test::payloads<Prime>(p.output())[0]);
}

TEST(PrimeDetector, HistoryStaysBounded) {
  // A long stream: rays older than window + margin are dropped; a late event is reported.
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<PrimeDetector>());
  SequentialPipeline p(std::move(nodes));
  p.push(test::env(info()));
  for (int s = 0; s < 100; ++s) p.push(test::env(rays(s * kS, (s + 1) * kS, 0, 0), 1, s * kS));
  p.push(test::env(EventBatch{{event_at(50 * kS)}}, 1, 50 * kS));
  auto d = test::payloads<Discard>(p.output());
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0]->reason, "window no longer in history");
}

TEST(PrimeDetector, DiscardsWithoutLocationOrGaze) {
  Event no_loc = event_at(5 * kS);
  no_loc.has_location = false;
  auto out = run({test::env(info(false)), test::env(EventBatch{{no_loc, event_at(6 * kS)}}, 1, 5 * kS), test::env(EndOfStream{})});
  auto d = test::payloads<Discard>(out);
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(d[0]->reason, "no location");
  EXPECT_EQ(d[1]->reason, "no gaze");
  auto out2 = run({test::env(info()), test::env(EventBatch{{event_at(6 * kS)}}, 1, 6 * kS), test::env(EndOfStream{})});
  ASSERT_EQ(test::payloads<Discard>(out2).size(), 1u);
  EXPECT_EQ(test::payloads<Discard>(out2)[0]->reason, "no gaze in window");
}

TEST(PrimeDetector, UsesAnnotatedPrimes) {
  Event a = event_at(5 * kS), b = event_at(6 * kS);
  a.annotated_prime = 3 * kS;
  b.annotated_unprimed = true;
  auto out = run({test::env(info(false)), test::env(EventBatch{{a, b}}, 1, 5 * kS), test::env(EndOfStream{})});
  ASSERT_EQ(test::payloads<Prime>(out).size(), 1u);
  EXPECT_EQ(test::payloads<Prime>(out)[0]->t_prime, 3 * kS);
  EXPECT_EQ(test::payloads<Prime>(out)[0]->kind, "annotated");
  ASSERT_EQ(test::payloads<Discard>(out).size(), 1u);
  EXPECT_EQ(test::payloads<Discard>(out)[0]->reason, "not primed (annotation)");
}

TEST(PrimeDetector, CountsOnEndOfStream) {
  auto out = run(stream(rays(0, 30 * kS, 15 * kS, 17 * kS), {event_at(20 * kS), event_at(29 * kS)}));
  auto eos = test::payloads<EndOfStream>(out);
  ASSERT_EQ(eos.size(), 1u);
  EXPECT_EQ(eos[0]->counters.at("prime_detector.events"), 2);
  EXPECT_EQ(eos[0]->counters.at("prime_detector.primed"), 1);
}

}  // namespace prime_detector_test
}  // namespace pr
