// A node of your own in a primereach graph: counts, per object, how often the wearer's gaze ray
// hits it while it rests (a tiny "attention" map), and prints the table at the end.
//
//   ./build/example_custom_node runs/scene           # a folder written by `primereach scenario`
//
// The node is a plain class (process / finish); the graph line places it after the projector.
#include <cstdio>
#include <map>

#include "graphs/graph_spec.hpp"
#include "graphs/registry.hpp"
#include "graphs/runner.hpp"
#include "nodes/algo/intersect.hpp"

namespace {

class GazeHits : public pr::Node {
 public:
  explicit GazeHits(const pr::Params& p) : near_m_(p.real("near_miss_m", 0.05)) { p.check_all_used(type()); }
  std::string type() const override { return "gaze_hits"; }
  pr::Placement placement() const override { return pr::Placement::kShared; }  // one table for all streams

  void process(const pr::Envelope& in, pr::Emitter& out) override {
    if (const auto* info = in.get<pr::ObjectInfoBatch>())
      for (const auto& o : info->objects) names_[o.uid] = o.name;
    if (const auto* states = in.get<pr::ObjectStateBatch>())
      for (const auto& s : states->samples) {
        if (!names_.count(s.uid)) continue;
        boxes_[s.uid] = pr::Target::point(s.world_T_object.t);  // object location as a point target
      }
    if (const auto* rays = in.get<pr::GazeRayBatch>())
      for (const auto& r : rays->samples)
        for (const auto& [uid, target] : boxes_)
          if (pr::intersect(r.origin, r.dir, target, near_m_).primed()) ++hits_[uid];
    out.emit(in);
  }

  void finish(pr::Emitter&) override {
    std::printf("%-14s %s\n", "object", "gaze samples within reach of its location");
    for (const auto& [uid, n] : hits_) std::printf("%-14s %lld\n", names_[uid].c_str(), static_cast<long long>(n));
  }

 private:
  double near_m_;
  std::map<std::uint64_t, std::string> names_;
  std::map<std::uint64_t, pr::Target> boxes_;
  std::map<std::uint64_t, std::int64_t> hits_;
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s RECORDING_FOLDER (ADT format, e.g. from `primereach scenario`)\n", argv[0]);
    return 64;
  }
  pr::Registry::register_node({"gaze_hits", "", "counts gaze samples near each object", "GazeRayBatch, ObjectStateBatch",
                               "everything", {{"near_miss_m", "0.05"}}},
                              [](const pr::Params& p) { return std::make_unique<GazeHits>(p); });
  auto graph = pr::parse_graph_line(std::string("adt_reader path=") + argv[1] + " ! gaze_projector ! gaze_hits near_miss_m=0.05");
  pr::RunStats stats = pr::run_graph(graph);
  std::fprintf(stderr, "%lld recordings in %.2f s\n", static_cast<long long>(stats.recordings), stats.seconds);
  return 0;
}
