// A custom graph built in code, with a node of your own: one reader, a tee, and two branches —
// one curates a dataset, the other reports each prime as it is found (how long before the pick or
// put the wearer looked at its target) — the same graph as the line
//
//   adt_reader path=REC ! gaze_projector ! in_hand_detector ! prime_detector ! t: tee
//     ! sequence_cutter ! feature_encoder ! dataset_writer out=OUT   t. ! prime_report
//
//   ./build/example_custom_graph runs/scene runs/custom-ds    # a folder from `primereach scenario`
//
// GraphBuilder (graphs/graph_builder.hpp) adds elements and links them, as oneTBB's make_edge or
// Holoscan's add_flow do; the result is an ordinary GraphSpec, printed here as its graph line.
#include <cstdio>
#include <map>

#include "graphs/graph_builder.hpp"
#include "graphs/registry.hpp"

namespace {

/// prime_report: one line per Prime (object, action, prime gap), a summary per action at the end.
class PrimeReport : public pr::Node {
 public:
  explicit PrimeReport(const pr::Params& p) { p.check_all_used(type()); }
  std::string type() const override { return "prime_report"; }
  pr::Placement placement() const override { return pr::Placement::kShared; }  // one report for all streams

  void process(const pr::Envelope& in, pr::Emitter& out) override {
    if (const auto* p = in.get<pr::Prime>()) {
      const double gap_s = pr::ns_to_s(p->event.t_event - p->t_prime);
      std::printf("%-5s %-14s primed %.2f s before (%s)\n", pr::to_string(p->event.action), p->event.object.c_str(),
                  gap_s, p->kind.c_str());
      auto& [n, sum] = by_action_[pr::to_string(p->event.action)];
      ++n;
      sum += gap_s;
    }
    out.emit(in);
  }

  void finish(pr::Emitter&) override {
    for (const auto& [action, ns] : by_action_)
      std::printf("%s: %d primed, mean prime gap %.2f s\n", action.c_str(), ns.first, ns.second / ns.first);
  }

 private:
  std::map<std::string, std::pair<int, double>> by_action_;
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s RECORDING_FOLDER OUT_DATASET (ADT format, e.g. from `primereach scenario`)\n",
                 argv[0]);
    return 64;
  }
  pr::Registry::register_node({"prime_report", "", "prints each prime and the mean prime gap per action", "Prime",
                               "everything (pass-through)", {}},
                              [](const pr::Params& p) { return std::make_unique<PrimeReport>(p); });
  pr::GraphBuilder g;
  auto reader = g.add("adt_reader", {{"path", argv[1]}});
  auto projector = g.add("gaze_projector");
  auto in_hand = g.add("in_hand_detector");
  auto primes = g.add("prime_detector");
  g.link(reader, projector).link(projector, in_hand).link(in_hand, primes);
  auto t = g.tee(primes, "t");
  auto cutter = g.add("sequence_cutter");
  auto encoder = g.add("feature_encoder");
  auto writer = g.add("dataset_writer", {{"out", argv[2]}, {"print", "false"}});
  auto report = g.add("prime_report");
  g.link(t, cutter).link(cutter, encoder).link(encoder, writer).link(t, report);
  std::fprintf(stderr, "graph: %s\n", g.spec().to_line().c_str());
  try {
    const pr::RunStats stats = g.run();
    std::fprintf(stderr, "%lld recordings, %lld sequences written to %s in %.2f s\n",
                 static_cast<long long>(stats.recordings), static_cast<long long>(stats.sequences), argv[2],
                 stats.seconds);
    return stats.fatal_errors ? 70 : 0;
  } catch (const pr::ConfigError& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 64;
  }
}
