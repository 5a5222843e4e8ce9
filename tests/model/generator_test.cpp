// generator node: one GeneratedSequence per curated sequence, the same motion as the generate
// command's code path (whatever the batch), the predictions folder, the test split at the end,
// and bad input reported without stopping the stream.
#include "nodes/generator.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "graphs/graph_spec.hpp"
#include "graphs/registry.hpp"
#include "nodes/dataset_writer.hpp"  // split_recordings
#include "nodes/io/npy.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr {
namespace generator_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

// Curated, canonical sequences of two generated recordings, as envelopes in stream order.
const std::vector<Envelope>& curated() {
  static const std::vector<Envelope> envs = [] {
    std::vector<Envelope> out;
    StreamId stream = 1;
    for (int r = 1; r <= 2; ++r) {
      const std::string path = test::scenario("generator_rec" + std::to_string(r), 90, 5, 20 + r);
      const GraphSpec g = parse_graph_line("adt_reader path=" + path +
                                           " ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter ! "
                                           "feature_encoder");
      auto recs = Registry::instance().open(g.nodes[0].type, g.nodes[0].params);
      std::vector<std::unique_ptr<Node>> chain;
      for (std::size_t i = 1; i < g.nodes.size(); ++i) chain.push_back(Registry::instance().make(g.nodes[i].type, g.nodes[i].params));
      const auto in = test::read_all(recs.at(0), stream++);
      const auto o = test::run_nodes(in, std::move(chain));
      out.insert(out.end(), o.begin(), o.end());
    }
    return out;
  }();
  return envs;
}

std::vector<const Sequence*> with_motion(const std::vector<Envelope>& envs) {
  std::vector<const Sequence*> out;
  for (const auto* s : test::payloads<Sequence>(envs))
    if (s->canonical && !s->features.empty()) out.push_back(s);
  return out;
}

// An untrained tiny object-location model (its weights are seeded) saved as a checkpoint.
const std::string& checkpoint() {
  static const std::string path = [] {
    model::ModelConfig cfg = model::ModelConfig::named("tiny");
    cfg.condition = model::Condition::object_location;
    model::Tokenizer tok;
    std::vector<std::string> captions;
    for (const auto* s : with_motion(curated())) captions.push_back(s->text);
    tok.extend(captions);
    auto state = model::new_training_state(cfg, tok, torch::zeros({model::kFeatureDim}), torch::ones({model::kFeatureDim}),
                                           1e-3, torch::kCPU, 7);
    // Non-zero condition weights, so the goal reaches the output.
    torch::NoGradGuard no_grad;
    for (auto& item : state.ema->named_parameters())
      if (item.key().find("embed_condition") != std::string::npos) item.value().normal_(0, 0.02);
    const std::string file = test::temp_dir("generator_ckpt") + "/tiny.pt";
    model::save_checkpoint(file, state);
    return file;
  }();
  return path;
}

Params params(std::map<std::string, std::string> kv) {
  kv.emplace("checkpoint", checkpoint());
  kv.emplace("threads", "1");
  return Params(kv);
}

std::vector<Envelope> run_generator(const Params& p, const std::vector<Envelope>& in = curated()) {
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<Generator>(p));
  return test::run_nodes(in, std::move(nodes));
}

std::vector<model::MotionItem> items_of(const std::vector<const Sequence*>& sequences) {
  std::vector<model::MotionItem> items;
  for (const auto* s : sequences) {
    model::MotionItem m;
    m.id = s->id;
    m.caption = s->text;
    m.features = torch::tensor(s->features, torch::kFloat64).view({s->n_frames, model::kFeatureDim}).to(torch::kFloat32);
    m.conditions = torch::tensor(s->conditions, torch::kFloat64).to(torch::kFloat32);
    items.push_back(m);
  }
  return items;
}

double max_difference(const GeneratedSequence& a, const torch::Tensor& b) {
  const auto e = b.accessor<float, 3>();
  double worst = 0;
  for (std::size_t f = 0; f < a.joints.size(); ++f)
    for (int j = 0; j < kBodyJoints; ++j)
      for (int k = 0; k < 3; ++k) worst = std::max(worst, std::abs(a.joints[f][j][k] - e[f][j][k]));
  return worst;
}

// Deterministic DDIM: each sequence's noise is its own, so the node's batches of two as the
// sequences arrive give the motion the command's one batch gives.
TEST(Generator, OneMotionPerSequenceAsTheGenerateCommandMakesIt) {
  const auto sequences = with_motion(curated());
  ASSERT_GE(sequences.size(), 3u);
  const std::string out_dir = test::temp_dir("generator_out") + "/pred";
  const auto out = run_generator(params({{"sampler", "ddim"}, {"steps", "4"}, {"batch", "2"}, {"seed", "5"}, {"out", out_dir}}));
  EXPECT_EQ(test::payloads<Sequence>(out).size(), test::payloads<Sequence>(curated()).size());  // forwarded
  const auto generated = test::payloads<GeneratedSequence>(out);
  ASSERT_EQ(generated.size(), sequences.size());

  // The command's code path on the same sequences.
  model::TrainingState state = model::load_checkpoint(checkpoint());
  model::GenerateOptions g;
  g.sampler = "ddim";
  g.steps = 4;
  g.seed = 5;
  g.batch = static_cast<int>(sequences.size());
  const auto expected = model::generate_motions(state, items_of(sequences), g);

  for (std::size_t i = 0; i < sequences.size(); ++i) {
    const GeneratedSequence& m = *generated[i];
    EXPECT_EQ(m.id, sequences[i]->id);  // in the order the sequences came
    EXPECT_EQ(m.method, "P&R w/o L_opt");
    EXPECT_EQ(m.condition, "object-location");
    EXPECT_EQ(m.dno_iterations, -1);
    ASSERT_EQ(m.joints.size(), static_cast<std::size_t>(sequences[i]->n_frames));
    // Float32 sums over other batch shapes, integrated along the root trajectory: well under a mm.
    EXPECT_LT(max_difference(m, expected[i].joints), 1e-3) << m.id;
    // The predictions folder holds the same motion.
    const NpyArray a = read_npy(out_dir + "/" + m.id + ".npy");
    ASSERT_EQ(a.shape, (std::vector<std::size_t>{m.joints.size(), 22, 3}));
    EXPECT_FLOAT_EQ(static_cast<float>(a.data[3 * 21]), static_cast<float>(m.joints[0][21].x()));
  }
  std::ifstream in(out_dir + "/generation.json");
  const json info = json::parse(in);
  EXPECT_EQ(info["seed"], 5);
  EXPECT_EQ(info["method"], "P&R w/o L_opt");
  EXPECT_EQ(info["sampler"], "ddim");
  EXPECT_EQ(info["sequences"].size(), sequences.size());
}

TEST(Generator, TestSplitIsGeneratedAtTheEnd) {
  const auto sequences = with_motion(curated());
  std::set<std::string> recordings;
  for (const auto* i : test::payloads<StreamInfo>(curated())) recordings.insert(i->recording);
  const auto split = split_recordings({recordings.begin(), recordings.end()}, 0, 0.5);
  std::set<std::string> test_ids;
  for (const auto* s : sequences)
    if (split.at(s->recording) == "test") test_ids.insert(s->id);
  ASSERT_FALSE(test_ids.empty());
  ASSERT_LT(test_ids.size(), sequences.size());

  const auto out = run_generator(params({{"split", "test"}, {"train_fraction", "0.5"}, {"dno_iters", "2"},
                                         {"dno_steps", "2"}, {"batch", "2"}}));
  // L_opt on the test sequences, as the generate command runs it on the dataset's test split.
  std::vector<const Sequence*> test_sequences;
  for (const auto* s : sequences)
    if (test_ids.count(s->id)) test_sequences.push_back(s);
  model::TrainingState state = model::load_checkpoint(checkpoint());
  model::GenerateOptions g;
  g.goal = model::Condition::object_location;
  g.batch = 2;
  g.dno.iterations = 2;
  g.dno.steps = 2;
  const auto expected = model::generate_motions(state, items_of(test_sequences), g);
  std::set<std::string> got;
  for (const auto* m : test::payloads<GeneratedSequence>(out)) {
    got.insert(m->id);
    EXPECT_EQ(m->method, "P&R w/ L_opt");
    EXPECT_EQ(m->dno_iterations, 2);
    for (const auto& e : expected) {
      if (e.id == m->id) {
        EXPECT_LT(max_difference(*m, e.joints), 1e-6) << m->id;
      }
    }
  }
  EXPECT_EQ(got, test_ids);
  // Everything else came first: the motion follows the ends of the streams.
  std::size_t last_end = 0, first_generated = out.size();
  for (std::size_t i = 0; i < out.size(); ++i) {
    if (out[i].type() == MsgType::kEndOfStream) last_end = i;
    if (out[i].type() == MsgType::kGenerated) first_generated = std::min(first_generated, i);
  }
  EXPECT_GT(first_generated, last_end);
}

TEST(Generator, BadSequencesAreReportedAndTheRestGenerated) {
  std::vector<Envelope> in;
  int broken = 0;
  for (const auto& e : curated()) {
    const Sequence* s = e.get<Sequence>();
    if (s && s->canonical && !s->features.empty() && broken == 0) {
      Sequence bad = *s;
      bad.features[10] = std::nan("");
      in.push_back(make_envelope(e.header.stream, e.header.seq, e.header.t_capture, std::move(bad)));
      ++broken;
      continue;
    }
    in.push_back(e);
  }
  const auto out = run_generator(params({{"steps", "2"}}), in);
  const auto errors = test::payloads<ErrorReport>(out);
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0]->node, "generator");
  EXPECT_TRUE(test::contains(errors[0]->message, "non-finite"));
  EXPECT_TRUE(test::contains(errors[0]->where, "stream"));
  EXPECT_EQ(test::payloads<GeneratedSequence>(out).size(), with_motion(curated()).size() - 1);
}

TEST(Generator, RejectsBadParameters) {
  EXPECT_THROW(Generator(Params(std::map<std::string, std::string>{{"checkpoint", "/nonexistent/model.pt"}})), ConfigError);
  try {
    Generator(Params(std::map<std::string, std::string>{{"checkpoint", "/nonexistent/model.pt"}}));
  } catch (const ConfigError& e) {
    EXPECT_TRUE(test::contains(e.what(), "/nonexistent/model.pt"));
  }
  EXPECT_THROW(Generator(params({{"split", "train"}})), ConfigError);
  EXPECT_THROW(Generator(params({{"sampler", "euler"}})), ConfigError);
  EXPECT_THROW(Generator(params({{"device", "tpu"}})), ConfigError);
  EXPECT_THROW(Generator(params({{"dno_iters", "2"}, {"condition", "none"}})), ConfigError);  // L_opt needs a goal
  EXPECT_THROW(Generator(params({{"unknown", "1"}})), ConfigError);
}

}  // namespace generator_test
}  // namespace pr
