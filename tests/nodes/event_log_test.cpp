// event_log: JSON lines of the kinds asked for, passing everything on; the per-stream instances of
// one run that name the same file share it, so every stream's lines are there, whole.
#include <gtest/gtest.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <sstream>

#include "graphs/graph_spec.hpp"
#include "graphs/runner.hpp"
#include "nodes/event_log.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace event_log_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

std::vector<nlohmann::json> lines_of(const std::string& path) {
  std::vector<nlohmann::json> out;
  std::istringstream in(test::read_text(path));
  for (std::string line; std::getline(in, line);) out.push_back(nlohmann::json::parse(line));  // throws if torn
  return out;
}

TEST(EventLog, WritesTheKindsAskedForAndForwardsEverything) {
  const std::string file = test::temp_dir("event-log") + "/e.jsonl";
  Params p;
  p.set("file", file);
  p.set("kinds", "prime");
  EventBatch ev;
  Event e;
  e.t_event = s_to_ns(3);
  e.object = "cup";
  ev.events.push_back(e);
  Prime pr;
  pr.event = e;
  pr.t_prime = s_to_ns(1);
  pr.kind = "hit";
  std::vector<Envelope> in = {test::env(ev, 4, 0), test::env(pr, 4, 1)};
  {
    std::vector<std::unique_ptr<Node>> nodes;
    nodes.push_back(std::make_unique<EventLog>(p));
    EXPECT_EQ(test::run_nodes(in, std::move(nodes)).size(), 2u);
  }
  const auto lines = lines_of(file);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0]["kind"], "prime");
  EXPECT_EQ(lines[0]["stream"], 4);
  EXPECT_EQ(lines[0]["object"], "cup");
  EXPECT_DOUBLE_EQ(lines[0]["t_prime"].get<double>(), 1.0);
}

TEST(EventLog, InstancesOfOneRunShareTheirFile) {
  const std::string dir = test::temp_dir("event-log-shared");
  const std::string a = test::scenario("event-log-a", 40, 4, 41), b = test::scenario("event-log-b", 40, 4, 42);
  auto events = [&](const std::string& paths, const std::string& file) {
    run_graph(parse_graph_line(fmt::format(
        "adt_reader path={} ! gaze_projector ! in_hand_detector ! event_log file={} kinds=event", paths, file)));
    return lines_of(file);
  };
  const auto alone_a = events(a, dir + "/a.jsonl"), alone_b = events(b, dir + "/b.jsonl");
  const auto both = events(a + "," + b, dir + "/both.jsonl");
  ASSERT_GT(alone_a.size(), 0u);
  ASSERT_GT(alone_b.size(), 0u);
  EXPECT_EQ(both.size(), alone_a.size() + alone_b.size());
  std::map<int, std::size_t> per_stream;
  for (const auto& l : both) ++per_stream[l["stream"].get<int>()];
  EXPECT_EQ(per_stream[1], alone_a.size());
  EXPECT_EQ(per_stream[2], alone_b.size());
  // A second run of the same graph starts the file afresh.
  EXPECT_EQ(events(a + "," + b, dir + "/both.jsonl").size(), both.size());
}

}  // namespace event_log_test
}  // namespace pr
