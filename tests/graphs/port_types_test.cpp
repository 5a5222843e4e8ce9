// Port types (graphs/port_types.hpp): every preset graph the project builds passes check_types;
// missing kinds are errors that name the element and the upstream ends of its input; joins take
// what any branch brings; user nodes without port info are unchecked.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fmt/format.h>
#include <sys/wait.h>

#include "graphs/graph_check.hpp"
#include "graphs/graph_spec.hpp"
#include "graphs/port_types.hpp"
#include "graphs/registry.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace port_types_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

using enum MsgType;

/// Runs the primereach binary; stdout goes to the returned text (empty when it exits non-zero).
std::string stdout_of(const std::string& args) {
  const std::string d = test::temp_dir("port_types_cli");
  const std::string cmd = fmt::format("{} {} >{}/out 2>{}/err", PR_BINARY, args, d, d);
  const int rc = std::system(cmd.c_str());
  if (!WIFEXITED(rc) || WEXITSTATUS(rc) != 0) {
    ADD_FAILURE() << args << ": exit " << rc << "\n" << test::read_text(d + "/err");
    return {};
  }
  return test::read_text(d + "/out");
}

/// The graph a command prints with --print-graph.
GraphSpec printed_graph(const std::string& args) {
  std::string line = stdout_of(args + " --print-graph");
  while (!line.empty() && line.back() == '\n') line.pop_back();
  EXPECT_FALSE(line.empty()) << args;
  return parse_graph_line(line);
}

std::string type_error(const GraphSpec& g) {
  try {
    check_types(g);
  } catch (const ConfigError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no type error for " << g.to_line();
  return {};
}

/// A chain built in code (positions unknown).
GraphSpec chain(std::initializer_list<const char*> types) {
  GraphSpec g;
  for (const char* t : types) {
    NodeSpec n;
    n.type = t;
    g.nodes.push_back(n);
  }
  return g;
}

TEST(PortTypes, KindSets) {
  const KindSet a{kPose, kGazeSample};
  EXPECT_TRUE(a.has(kPose));
  EXPECT_FALSE(a.has(kBody));
  EXPECT_EQ(kinds_text(a), "PoseBatch, GazeSampleBatch");
  EXPECT_EQ(kinds_text(KindSet::any()), "any");
  EXPECT_EQ(kinds_text({}), "nothing");
  EXPECT_TRUE((a - KindSet{kPose}) == KindSet{kGazeSample});
  EXPECT_TRUE((a & KindSet{kBody}).empty());
  EXPECT_TRUE(KindSet::any().is_any());
  EXPECT_EQ(KindSet::any().kinds().size(), all_kinds().size());
}

TEST(PortTypes, CurationPresetsOfEveryFormatPass) {
  for (const char* args : {"curate --format adt A B --out o", "curate --format hot3d A --out o",
                           "curate --format mps A --out o", "curate --format mps A --gaze g.csv --out o",
                           "curate --format hdepic A --out o", "curate --format bvh A.bvh B.bvh --out o",
                           "curate --format adt A --out o --gaze-out g.csv --eval ev",
                           "curate --format bvh A.bvh --out o --gaze-out g.csv", "curate adt:A bvh:B.bvh --out o",
                           "curate adt:A hot3d:B mps:C hdepic:D bvh:E.bvh --out o", "curate hdepic:A bvh:B.bvh --out o",
                           "curate mps:A bvh:B.bvh --out o"}) {
    SCOPED_TRACE(args);
    const GraphSpec g = printed_graph(args);
    EXPECT_NO_THROW(check_types(g));
    EXPECT_NO_THROW(check_graph(g));
  }
}

TEST(PortTypes, SendAndReceiveHalvesPass) {
  for (const char* split : {"gaze_projector", "in_hand_detector", "prime_detector", "sequence_cutter", "feature_encoder"}) {
    SCOPED_TRACE(split);
    const GraphSpec send = printed_graph(fmt::format("curate --format adt A --send tcp://h:5555 --split-after {}", split));
    EXPECT_EQ(send.nodes.back().type, "zmq_sink");
    EXPECT_NO_THROW(check_types(send));
    const GraphSpec receive =
        printed_graph(fmt::format("curate --receive tcp://*:5555 --senders 2 --out o --split-after {}", split));
    EXPECT_EQ(receive.nodes.front().type, "zmq_source");
    EXPECT_NO_THROW(check_types(receive));
  }
  EXPECT_NO_THROW(check_types(printed_graph("curate --format bvh A.bvh --send tcp://h:5555 --split-after reach_detector")));
}

TEST(PortTypes, LiveGraphPasses) {
  for (const char* args : {"live --listen tcp://*:5560 --out o",
                           "live --listen tcp://*:5560 --out o --publish tcp://*:5561 --events-jsonl e.jsonl"}) {
    SCOPED_TRACE(args);
    const GraphSpec g = printed_graph(args);
    EXPECT_EQ(g.nodes.front().type, "live_source");
    EXPECT_NO_THROW(check_types(g));
  }
}

// The graph lines of the tests, the README and the registered elements' examples.
TEST(PortTypes, TestReadmeAndExampleGraphsPass) {
  const std::string head = "adt_reader path=rec ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter";
  for (const std::string& line : std::vector<std::string>{
           head + " ! dataset_writer out=o print=false",
           head + " ! feature_encoder ! live_publisher jsonl=e.jsonl ! dataset_writer out=o",
           head + " ! feature_encoder",
           head + " ! feature_encoder ! generator checkpoint=m.pt split=test out=p ! metrics out=ev ! dataset_writer out=o",
           "adt_reader path=rec ! gaze_projector ! in_hand_detector ! prime_detector ! event_log",
           "adt_reader path=rec ! gaze_projector ! zmq_sink endpoint=tcp://127.0.0.1:5555 timeout_s=1",
           "hdepic_reader path=hd-epic ! gaze_projector ! prime_detector ! sequence_cutter ! dataset_writer out=o",
           "live_source listen=tcp://*:5560 stop_after=1 ! gaze_projector ! reach_detector ! prime_detector ! event_log",
           "zmq_source endpoint=tcp://*:5555 producers=2 ! dataset_writer out=o print=false",
           "mps_reader path=rec ! gaze_projector ! gaze_csv_writer file=rays.csv"}) {
    SCOPED_TRACE(line);
    const GraphSpec g = parse_graph_line(line);
    if (std::any_of(g.nodes.begin(), g.nodes.end(), [](const NodeSpec& n) { return !Registry::instance().doc(n.type); }))
      continue;  // the generator: registered in primereach-model only
    EXPECT_NO_THROW(check_types(g));
  }
  for (const NodeDoc& d : Registry::instance().docs()) {
    if (d.name.ends_with("_port_test")) continue;  // registered by the test below
    SCOPED_TRACE(d.name);
    ASSERT_FALSE(d.example.empty()) << d.name << " has no example";
    const GraphSpec g = parse_graph_line(d.example);
    EXPECT_TRUE(std::any_of(g.nodes.begin(), g.nodes.end(), [&](const NodeSpec& n) { return n.type == d.name; }))
        << d.example;
    EXPECT_NO_THROW(check_graph(g)) << d.example;
    EXPECT_TRUE(d.ports.known) << d.name << " declares no ports";
  }
}

TEST(PortTypes, PrimeDetectorWithoutEventsNamesBothEnds) {
  const GraphSpec g = parse_graph_line("adt_reader path=x ! gaze_projector ! prime_detector ! dataset_writer out=o");
  const std::string msg = type_error(g);
  EXPECT_TRUE(test::contains(msg, "line 1, column 38: prime_detector needs EventBatch, which nothing upstream emits"))
      << msg;
  EXPECT_TRUE(test::contains(msg, "its input: gaze_projector at column 21, from adt_reader at column 1")) << msg;
  EXPECT_TRUE(test::contains(msg, "put in_hand_detector or reach_detector before it")) << msg;

  // Without the projector too: both groups, each with its remedy.
  const std::string both = type_error(chain({"bvh_reader", "prime_detector", "dataset_writer"}));
  EXPECT_TRUE(test::contains(both, "element 2: prime_detector needs GazeRayBatch and EventBatch")) << both;
  EXPECT_TRUE(test::contains(both, "its input: bvh_reader (element 1)")) << both;
  EXPECT_TRUE(test::contains(both, "gaze_projector (for GazeRayBatch)")) << both;
}

TEST(PortTypes, SequenceCutterWithoutPrimesFails) {
  const std::string msg = type_error(chain({"bvh_reader", "gaze_projector", "reach_detector", "sequence_cutter", "dataset_writer"}));
  EXPECT_TRUE(test::contains(msg, "element 4: sequence_cutter needs Prime")) << msg;
  EXPECT_TRUE(test::contains(msg, "its input: reach_detector (element 3), from bvh_reader (element 1)")) << msg;
  EXPECT_TRUE(test::contains(msg, "put prime_detector before it")) << msg;
  // Only the first element that lacks something is named (it is taken to pass on what it lacked).
  const std::string w = type_error(chain({"adt_reader", "feature_encoder", "dataset_writer"}));
  EXPECT_TRUE(test::contains(w, "feature_encoder needs Sequence")) << w;
  EXPECT_FALSE(test::contains(w, "dataset_writer needs")) << w;
}

TEST(PortTypes, NamedElementsAndTheirNames) {
  GraphSpec g = chain({"adt_reader", "gaze_projector", "prime_detector"});
  g.nodes[2].name = "pd";
  EXPECT_TRUE(test::contains(type_error(g), "pd: prime_detector needs EventBatch"));
}

// adt_reader ─┐
//             ├─ j: gaze_projector ! prime_detector ! sequence_cutter ! dataset_writer
// hdepic ─────┘      (only HD-EPIC brings events, only ADT bodies: the join has both)
TEST(PortTypes, JoinTakesWhatAnyBranchBrings) {
  GraphSpec g = chain({"adt_reader", "hdepic_reader", "gaze_projector", "prime_detector", "sequence_cutter", "dataset_writer"});
  g.nodes[2].name = "j";
  g.edges = {{0, 2}, {1, 2}, {2, 3}, {3, 4}, {4, 5}};
  const PortReport r = analyse_ports(g);
  EXPECT_TRUE(r.errors.empty()) << r.errors.front();
  EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
  EXPECT_TRUE(r.in[2].has(kEvent) && r.in[2].has(kBody) && r.in[2].has(kObjectState));
  EXPECT_TRUE(r.out[2].has(kGazeRay));
  EXPECT_FALSE(r.out[2].has(kGazeSample));  // replaced by the projector

  // Neither branch brings events: both inputs and both sources are named.
  GraphSpec h = chain({"adt_reader", "gaze_projector", "bvh_reader", "gaze_projector", "prime_detector", "dataset_writer"});
  h.edges = {{0, 1}, {2, 3}, {1, 4}, {3, 4}, {4, 5}};
  const std::string msg = type_error(h);
  EXPECT_TRUE(test::contains(msg, "its inputs: gaze_projector (element 2) and gaze_projector (element 4), from "
                                  "adt_reader (element 1) and bvh_reader (element 3)"))
      << msg;

  // Branches: a kind added on one branch does not reach the other.
  GraphSpec b = chain({"adt_reader", "gaze_projector", "tee", "in_hand_detector", "prime_detector", "dataset_writer"});
  b.edges = {{0, 1}, {1, 2}, {2, 3}, {2, 4}, {3, 5}, {4, 5}};
  const std::string branch = type_error(b);
  EXPECT_TRUE(test::contains(branch, "element 5: prime_detector needs EventBatch")) << branch;
  EXPECT_TRUE(test::contains(branch, "its input: tee (element 3), from adt_reader (element 1)")) << branch;
}

TEST(PortTypes, UserNodesWithoutPortsAreUnchecked) {
  static bool registered = false;
  if (!registered) {
    Registry::register_node({"untyped_port_test", "", "test", "GazeRayBatch", "everything", {}},
                            [](const Params&) -> std::unique_ptr<Node> { return nullptr; });
    Registry::register_node({"typed_port_test", "", "test", "Sequence", "everything", {}, Placement::kPerStream,
                             "adt_reader path=r ! typed_port_test", Ports::node().need({kSequence})},
                            [](const Params&) -> std::unique_ptr<Node> { return nullptr; });
    registered = true;
  }
  EXPECT_EQ(ports_of("untyped_port_test"), nullptr);
  // Anything in (nothing it needs is missing), anything out (sequence_cutter's Prime is assumed).
  const PortReport r = analyse_ports(chain({"adt_reader", "untyped_port_test", "sequence_cutter", "dataset_writer"}));
  EXPECT_TRUE(r.errors.empty()) << r.errors.front();
  EXPECT_FALSE(r.checked[1]);
  EXPECT_TRUE(r.out[1].is_any());
  // A user node that declares ports is checked like a built-in one.
  EXPECT_TRUE(test::contains(type_error(chain({"adt_reader", "typed_port_test"})), "typed_port_test needs Sequence"));
}

// Aria MPS has no objects (and no body): its preset's in_hand_detector and sequence_cutter run but
// find nothing to do. That is a warning, not an error: the preset curates its gaze.
TEST(PortTypes, MpsPresetWarnsButPasses) {
  const GraphSpec g = printed_graph("curate --format mps A --out o");
  const PortReport r = analyse_ports(g);
  EXPECT_TRUE(r.errors.empty());
  ASSERT_EQ(r.warnings.size(), 2u);
  EXPECT_TRUE(test::contains(r.warnings[0], "in_hand_detector: no ObjectStateBatch reaches it")) << r.warnings[0];
  EXPECT_TRUE(test::contains(r.warnings[0], "from mps_reader at column 1")) << r.warnings[0];
  EXPECT_TRUE(test::contains(r.warnings[1], "sequence_cutter: no BodyBatch reaches it")) << r.warnings[1];
  EXPECT_FALSE(r.in[2].has(kObjectState));
  // ADT has what the in_hand_detector needs: no warning there.
  EXPECT_TRUE(analyse_ports(printed_graph("curate --format adt A --out o")).warnings.empty());
}

TEST(PortTypes, SourceParametersNarrowWhatTheyEmit) {
  auto one = [](const std::string& line) { return analyse_ports(parse_graph_line(line)); };
  // mixed_reader emits what its formats emit.
  EXPECT_FALSE(one("mixed_reader path=bvh:a.bvh,mps:b ! gaze_projector ! prime_detector ! dataset_writer out=o").errors.empty());
  EXPECT_TRUE(one("mixed_reader path=bvh:a.bvh,hdepic:b ! gaze_projector ! prime_detector ! dataset_writer out=o").errors.empty());
  EXPECT_FALSE(one("mixed_reader path=bvh:a.bvh ! x").out[0].has(kObjectState));
  // adt_reader body=false reads no body.
  EXPECT_TRUE(one("adt_reader path=a ! gaze_projector").out[0].has(kBody));
  EXPECT_FALSE(one("adt_reader path=a body=false ! gaze_projector").out[0].has(kBody));
  EXPECT_TRUE(one("adt_reader path=a body=maybe ! gaze_projector").out[0].has(kBody));  // its own error, later
  // zmq_source: anything.
  EXPECT_TRUE(one("zmq_source endpoint=tcp://*:1 ! event_log").out[0].is_any());
}

TEST(PortTypes, ReplacedKindsAreGone) {
  // The projector turns gaze samples into rays: a second one has no gaze samples (nor hands: ADT has none).
  const std::string msg = type_error(chain({"adt_reader", "gaze_projector", "gaze_projector"}));
  EXPECT_TRUE(test::contains(msg, "element 3: gaze_projector needs GazeSampleBatch or HandBatch")) << msg;
  // Writers at the end forward nothing.
  const PortReport r = analyse_ports(chain({"adt_reader", "zmq_sink"}));
  EXPECT_TRUE((r.out[1] - KindSet{kError}).empty());
}

}  // namespace port_types_test
}  // namespace pr
