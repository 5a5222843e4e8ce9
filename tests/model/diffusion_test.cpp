// The diffusion model at a tiny size: schedule values (diffusion-model.md §5), mask plumbing,
// guidance, DDIM determinism, training, checkpoints and resuming, and DNO (dno.md).
#include <cstring>
#include <filesystem>
#include <functional>
#include <fstream>
#include <limits>
#include <gtest/gtest.h>
#include <zip.h>

#include "model/fast_ops.hpp"
#include "model/denoiser.hpp"
#include "model/diffusion.hpp"
#include "model/dno.hpp"
#include "model/training.hpp"
#include "util/test_util.hpp"

namespace pr::model {
namespace diffusion_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

namespace fs = std::filesystem;

// A few random "motions" (normalised features) with captions and conditions.
std::vector<MotionItem> toy_corpus(int n = 6) {
  torch::manual_seed(7);
  std::vector<MotionItem> items;
  for (int i = 0; i < n; ++i) {
    MotionItem m;
    m.id = "m" + std::to_string(i);
    m.caption = i % 2 ? "The person moves across and picks an object." : "The person moves across and puts an object.";
    const int len = 12 + 2 * i;
    auto base = torch::linspace(0, 1, len).unsqueeze(1) * torch::randn({1, kFeatureDim});
    m.features = (0.1 * base + 0.05 * torch::randn({len, kFeatureDim})).to(torch::kFloat32);
    m.conditions = 0.3 * torch::randn({201});
    items.push_back(m);
  }
  return items;
}

TrainingState tiny_state(Condition c = Condition::none, const std::vector<MotionItem>& items = toy_corpus()) {
  ModelConfig cfg = ModelConfig::named("tiny");
  cfg.condition = c;
  Tokenizer tok;
  std::vector<std::string> caps;
  for (const auto& m : items) caps.push_back(m.caption);
  tok.extend(caps);
  return new_training_state(cfg, tok, torch::zeros({kFeatureDim}), torch::ones({kFeatureDim}), 1e-3, torch::kCPU);
}

TrainOptions tiny_options() {
  TrainOptions o;
  o.batch = 4;
  o.max_frames = 24;
  o.seed = 3;
  return o;
}

Conditioning conditioning_for(TrainingState& s, int b, std::int64_t n) {
  std::vector<std::string> caps(b, "The person moves across and picks an object.");
  auto tokens = tokenize(s.tokenizer, caps, s.config.max_text_tokens);
  Conditioning c;
  c.text = s.model->encode_text(tokens);
  c.text_pad = tokens.pad;
  c.frame_pad = torch::zeros({b, n}, torch::kBool);
  if (condition_dim(s.config.condition) > 0) c.cond = 0.2 * torch::randn({b, condition_dim(s.config.condition)});
  return c;
}

TEST(Diffusion, BatchedMatmulMatchesLibtorchWithGradients) {
  EXPECT_TRUE(fast_batched_matmul_available());
  EXPECT_EQ(matmul_backend(), "onednn");  // the default (PRIMEREACH_GEMM unset)
  torch::manual_seed(4);
  for (bool tb : {false, true}) {
    auto a = torch::randn({2, 3, 5, 7}, torch::requires_grad());
    auto b = torch::randn(tb ? std::vector<std::int64_t>{2, 3, 4, 7} : std::vector<std::int64_t>{2, 3, 7, 4},
                          torch::requires_grad());
    auto w = torch::randn({2, 3, 5, 4});
    const double scale = tb ? 0.25 : 1.0;  // attention's 1/√d_h, inside the product
    auto ours = batched_matmul(a, b, tb, scale);
    auto ref = scale * torch::matmul(a, tb ? b.transpose(-2, -1) : b);
    EXPECT_LT((ours - ref).abs().max().item<double>(), 1e-5);
    auto ga = torch::autograd::grad({(ours * w).sum()}, {a, b});
    auto gr = torch::autograd::grad({(ref * w).sum()}, {a, b});
    EXPECT_LT((ga[0] - gr[0]).abs().max().item<double>(), 1e-5);
    EXPECT_LT((ga[1] - gr[1]).abs().max().item<double>(), 1e-5);
  }
}

TEST(Diffusion, LinearMatchesLibtorchWithTheGradientsItsInputsNeed) {
  torch::manual_seed(6);
  auto x = torch::randn({3, 5, 7}, torch::requires_grad());
  auto weight = torch::randn({4, 7}, torch::requires_grad());
  auto bias = torch::randn({4}, torch::requires_grad());
  auto w = torch::randn({3, 5, 4});
  auto ours = linear(x, weight, bias);
  auto ref = torch::nn::functional::linear(x, weight, bias);
  ASSERT_EQ(ours.sizes(), ref.sizes());
  EXPECT_LT((ours - ref).abs().max().item<double>(), 1e-5);
  auto go = torch::autograd::grad({(ours * w).sum()}, {x, weight, bias});
  auto gr = torch::autograd::grad({(ref * w).sum()}, {x, weight, bias});
  for (int i = 0; i < 3; ++i) EXPECT_LT((go[i] - gr[i]).abs().max().item<double>(), 1e-4) << i;
  // A frozen layer (DNO): only the input's gradient, the same.
  auto frozen = weight.detach();
  auto gx = torch::autograd::grad({(linear(x, frozen, bias.detach()) * w).sum()}, {x})[0];
  EXPECT_LT((gx - gr[0]).abs().max().item<double>(), 1e-4);
  // No bias, and a non-contiguous input.
  auto xt = torch::randn({7, 6}).t();
  EXPECT_LT((linear(xt, frozen, torch::Tensor()) - torch::matmul(xt, frozen.t())).abs().max().item<double>(), 1e-5);
}

TEST(Diffusion, CosineScheduleMatchesTheSpecValues) {
  const Schedule s = Schedule::cosine(50);
  EXPECT_NEAR(s.betas[0], 0.0017475135, 1e-10);
  EXPECT_NEAR(s.betas[1], 0.0036889547, 1e-10);
  EXPECT_NEAR(s.betas[24], 0.0593536643, 1e-10);
  EXPECT_NEAR(s.betas[48], 0.7497570035, 1e-10);
  EXPECT_DOUBLE_EQ(s.betas[49], 0.999);
  EXPECT_NEAR(s.alphas_cumprod[0], 0.9982524865, 1e-10);
  EXPECT_NEAR(s.alphas_cumprod[24], 0.4938435904, 1e-10);
  EXPECT_NEAR(s.alphas_cumprod[49], 9.7119302987e-07, 1e-16);
  EXPECT_NEAR(std::exp(s.log_variance(1)), 1.1871956675e-03, 1e-12);
  EXPECT_DOUBLE_EQ(s.log_variance(0), s.log_variance(1));
  EXPECT_NEAR(s.c1(0), 1.0, 1e-12);
  EXPECT_NEAR(s.c2(0), 0.0, 1e-12);
  EXPECT_DOUBLE_EQ(s.alphas_cumprod_prev[0], 1.0);
}

TEST(Diffusion, RespacingKeepsTheStridedStepsAndTheirAlphaBars) {
  const Schedule s = Schedule::cosine(50);
  const Schedule r = s.respaced(10);
  ASSERT_EQ(r.size(), 10);
  for (int k = 0; k < 10; ++k) {
    EXPECT_EQ(r.steps[k], 5 * k);
    EXPECT_NEAR(r.alphas_cumprod[k], s.alphas_cumprod[5 * k], 1e-12);
  }
  const Schedule same = s.respaced(50);
  for (int k = 0; k < 50; ++k) EXPECT_NEAR(same.betas[k], s.betas[k], 1e-12);
  EXPECT_EQ(s.respaced(7).size(), 7);  // no stride gives 7 of 50: evenly spaced
  EXPECT_THROW(s.respaced(51), std::invalid_argument);
}

TEST(Diffusion, TokenizerSplitsWordsAndPunctuation) {
  Tokenizer t;
  EXPECT_EQ(t.extend({"The person picks an object."}), 6);
  EXPECT_EQ(Tokenizer::words("A person: Start Walk-Stop."),
            (std::vector<std::string>{"a", "person", ":", "start", "walk", "-", "stop", "."}));
  const auto ids = t.encode("the person jumps", 32);
  ASSERT_EQ(ids.size(), 5u);
  EXPECT_EQ(ids.front(), Tokenizer::kCls);
  EXPECT_EQ(ids[3], Tokenizer::kUnk);
  EXPECT_EQ(ids.back(), Tokenizer::kSep);
  EXPECT_EQ(Tokenizer::from_json(t.to_json()).encode("the person jumps", 32), ids);
}

TEST(Diffusion, ReferenceSizeHasThePapersParameterCount) {
  ModelConfig c = ModelConfig::reference();
  c.condition = Condition::goal_pose;
  Denoiser m(c, 100);
  const double millions = m->denoiser_parameters() / 1e6;
  EXPECT_GT(millions, 26.0);
  EXPECT_LT(millions, 26.7);
}

TEST(Diffusion, ConditionVectorsAreTheSpecSlices) {
  auto c = torch::arange(201, torch::kFloat32).unsqueeze(0);
  auto g = condition_vector(c, Condition::goal_pose);
  auto o = condition_vector(c, Condition::object_location);
  ASSERT_EQ(g.size(1), 198);
  ASSERT_EQ(o.size(1), 135);
  EXPECT_EQ(g[0][197].item<float>(), 197);
  EXPECT_EQ(o[0][131].item<float>(), 131);
  EXPECT_EQ(o[0][132].item<float>(), 198);
}

TEST(Diffusion, OneTextTokenEqualsTheSameTokenPaddedAndMasked) {
  TrainingState s = tiny_state(Condition::object_location);
  s.model->eval();
  torch::manual_seed(1);
  const int b = 2, n = 10;
  auto x = torch::randn({b, n, kFeatureDim});
  auto t = torch::tensor({3, 40}, torch::kInt64);
  Conditioning one;
  one.text = torch::randn({b, 1, s.config.text_dim});
  one.text_pad = torch::zeros({b, 1}, torch::kBool);
  one.cond = torch::randn({b, 135});
  Conditioning padded = one;
  padded.text = torch::cat({one.text, 5 * torch::randn({b, 3, s.config.text_dim})}, 1);
  padded.text_pad = torch::cat({one.text_pad, torch::ones({b, 3}, torch::kBool)}, 1);
  torch::NoGradGuard ng;
  auto a = s.model->forward(x, t, one), c = s.model->forward(x, t, padded);
  EXPECT_LT((a - c).abs().max().item<double>(), 1e-5);
  // Padded frames do not change the valid ones either.
  Conditioning framed = one;
  framed.frame_pad = torch::cat({torch::zeros({b, n}, torch::kBool), torch::ones({b, 4}, torch::kBool)}, 1);
  auto longer = s.model->forward(torch::cat({x, torch::randn({b, 4, kFeatureDim})}, 1), t, framed);
  EXPECT_LT((longer.narrow(1, 0, n) - a).abs().max().item<double>(), 1e-5);
}

TEST(Diffusion, GuidanceScaleOneEqualsTheConditionalModel) {
  TrainingState s = tiny_state(Condition::goal_pose);
  s.model->eval();
  torch::NoGradGuard ng;
  const Schedule sch = Schedule::cosine(50);
  Conditioning c = conditioning_for(s, 3, 8);
  auto x = torch::randn({3, 8, kFeatureDim});
  Guided g1(s.model, sch, c, 1.0), g0(s.model, sch, c, 0.0);
  auto t = torch::full({3}, 20, torch::kInt64);
  auto cond = s.model->forward(x, t, c);
  EXPECT_LT((g1(x, 20) - cond).abs().max().item<double>(), 1e-5);
  Conditioning u = c;
  u.text = torch::zeros_like(c.text);
  EXPECT_LT((g0(x, 20) - s.model->forward(x, t, u)).abs().max().item<double>(), 1e-5);
  EXPECT_GT((g0(x, 20) - cond).abs().max().item<double>(), 1e-4);  // the two passes differ
}

TEST(Diffusion, DdimIsDeterministicAndDdpmFollowsTheSeed) {
  TrainingState s = tiny_state();
  s.model->eval();
  torch::NoGradGuard ng;
  const Schedule sch = Schedule::cosine(50);
  Conditioning c = conditioning_for(s, 2, 8);
  Guided g(s.model, sch, c, 2.5);
  auto z = torch::randn({2, 8, kFeatureDim});
  auto a = ddim_sample(g.fn(), sch, z), b = ddim_sample(g.fn(), sch, z);
  EXPECT_TRUE(torch::equal(a, b));
  EXPECT_TRUE(torch::isfinite(a).all().item<bool>());
  torch::manual_seed(5);
  auto p = ddpm_sample(g.fn(), sch.respaced(10), z);
  torch::manual_seed(5);
  auto q = ddpm_sample(g.fn(), sch.respaced(10), z);
  EXPECT_TRUE(torch::equal(p, q));
  EXPECT_FALSE(torch::equal(p, a));
}

// Fine-tuning's options on the tiny model: L_joint, whole sequences.
TrainOptions tiny_fine_tuning_options() {
  TrainOptions o = tiny_options();
  o.joint_loss = true;
  o.random_crop = false;
  return o;
}

TEST(Diffusion, TrainingLowersTheLoss) {
  const auto items = toy_corpus();
  TrainingState s = tiny_state(Condition::object_location, items);
  const TrainOptions o = tiny_fine_tuning_options();
  const Schedule sch = Schedule::cosine(50);
  double before = 0, after = 0;
  for (std::uint64_t k = 0; k < 4; ++k) before += evaluation_loss(s, items, o, sch, 100 + k);
  for (int i = 0; i < 60; ++i) {
    const StepLoss l = train_step(s, items, o, sch);
    ASSERT_TRUE(std::isfinite(l.total));
    EXPECT_NEAR(l.total, l.simple + l.joint, 1e-5);
  }
  for (std::uint64_t k = 0; k < 4; ++k) after += evaluation_loss(s, items, o, sch, 100 + k);
  EXPECT_LT(after, 0.7 * before) << before << " → " << after;
  EXPECT_EQ(s.step, 60);
}

TEST(Diffusion, GeometricLossesByHand) {
  // Ground truth: two people standing still, but sequence 0's left ankle (7) steps 5 cm a frame.
  auto truth = torch::zeros({2, 4, 22, 3});
  for (int k = 0; k < 4; ++k) truth[0][k][7][0] = 0.05 * k;
  auto pred = truth.clone();
  pred[0][2][0][1] += 0.3;    // a single-frame outlier of the root: two pairs of (0.3 m)²
  pred[1][1][10][2] += 0.02;  // a planted toe slides 2 cm at frame 1 and back: two pairs of (2 cm)²
  pred[1][3] += 5.0;          // sequence 1 has 3 valid frames: its frame 3 counts in no pair
  auto mask = torch::ones({2, 4});
  mask[1][3] = 0;
  const GeometricLoss g = geometric_losses(pred, truth, mask);
  const double v0 = 2 * 0.09 / (3 * 66), v1 = 2 * 0.0004 / (2 * 66);
  EXPECT_NEAR(g.velocity.item<double>(), (v0 + v1) / 2, 1e-7);
  // Sequence 0: the stepping ankle is not planted and nothing else of the feet moves.
  EXPECT_NEAR(g.foot.item<double>(), (0 + 2 * 0.0004 / (2 * 12)) / 2, 1e-7);
  // The prediction equal to the truth: both zero.
  const GeometricLoss same = geometric_losses(truth, truth, mask);
  EXPECT_EQ(same.velocity.item<double>(), 0);
  EXPECT_EQ(same.foot.item<double>(), 0);
}

TEST(Diffusion, GeometricLossesAreWeightedIntoTheTotal) {
  const auto items = toy_corpus();
  TrainingState s = tiny_state(Condition::object_location, items);
  TrainOptions o = tiny_fine_tuning_options();
  o.velocity_loss = 2;
  o.foot_loss = 3;
  const Schedule sch = Schedule::cosine(50);
  for (int i = 0; i < 3; ++i) {
    const StepLoss l = train_step(s, items, o, sch);
    EXPECT_GT(l.velocity, 0);
    EXPECT_GE(l.foot, 0);
    EXPECT_NEAR(l.total, l.simple + l.joint + 2 * l.velocity + 3 * l.foot, 1e-5);
  }
  EXPECT_EQ(o.to_json().at("velocity_loss"), 2.0);
  EXPECT_EQ(o.to_json().at("foot_loss"), 3.0);
}

TEST(Diffusion, SaveLoadGivesIdenticalOutputs) {
  const auto items = toy_corpus();
  TrainingState s = tiny_state(Condition::goal_pose, items);
  const Schedule sch = Schedule::cosine(50);
  for (int i = 0; i < 3; ++i) train_step(s, items, tiny_options(), sch);
  s.info["stage"] = "test";
  const std::string path = test::temp_dir("ckpt") + "/model.pt";
  save_checkpoint(path, s);
  TrainingState r = load_checkpoint(path);
  EXPECT_EQ(r.step, 3);
  EXPECT_EQ(r.info["stage"], "test");
  EXPECT_EQ(r.config.to_json(), s.config.to_json());
  EXPECT_EQ(r.tokenizer.to_json(), s.tokenizer.to_json());
  torch::NoGradGuard ng;
  s.ema->eval();
  Conditioning c = conditioning_for(s, 2, 9);
  auto x = torch::randn({2, 9, kFeatureDim});
  auto t = torch::tensor({1, 30}, torch::kInt64);
  EXPECT_TRUE(torch::equal(s.ema->forward(x, t, c), r.ema->forward(x, t, c)));
  s.model->eval();
  r.model->eval();
  EXPECT_TRUE(torch::equal(s.model->forward(x, t, c), r.model->forward(x, t, c)));
  // Not a checkpoint: a clear error naming the file.
  const std::string bad = test::temp_dir("ckpt") + "/bad.pt";
  std::ofstream(bad) << "not a checkpoint";
  try {
    load_checkpoint(bad);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.pt"), std::string::npos);
  }
}

// A checkpoint whose meta says another format or model-code version is refused, naming both.
TEST(Diffusion, CheckpointOfAnotherVersionIsRefusedClearly) {
  const auto items = toy_corpus();
  TrainingState s = tiny_state(Condition::object_location, items);
  const std::string dir = test::temp_dir("ckpt-version"), good = dir + "/good.pt";
  save_checkpoint(good, s);
  EXPECT_EQ(load_checkpoint(good).step, 0);
  // good.pt's parts written again, as save_checkpoint lays them out, with one meta field changed
  // (or removed): what another primereach's checkpoint would look like.
  auto rewrite = [&](const std::string& out, const std::string& key, const nlohmann::json* value) {
    torch::serialize::InputArchive in;
    in.load_from(good);
    c10::IValue m;
    in.read("meta", m);
    nlohmann::json meta = nlohmann::json::parse(m.toStringRef());
    if (value) meta[key] = *value; else meta.erase(key);
    write_checkpoint_archive(out, meta.dump(), *s.ema, s.mean, s.std, s.model.get(), s.optimizer.get());
  };
  const nlohmann::json two = 2;
  rewrite(dir + "/format2.pt", "version", &two);
  rewrite(dir + "/code2.pt", "model_code", &two);
  rewrite(dir + "/code-absent.pt", "model_code", nullptr);
  const std::string format_error = test::error_of<std::runtime_error>([&] { load_checkpoint(dir + "/format2.pt"); }, "runtime_error");
  EXPECT_TRUE(test::contains(format_error, "format2.pt: checkpoint format version 2, this primereach reads version 1")) << format_error;
  const std::string code_error = test::error_of<std::runtime_error>([&] { load_checkpoint(dir + "/code2.pt"); }, "runtime_error");
  EXPECT_TRUE(test::contains(code_error, "code2.pt: model code version 2, this primereach's model code is version 1")) << code_error;
  // Before the field existed every checkpoint was model code 1: still loads.
  EXPECT_NO_THROW(load_checkpoint(dir + "/code-absent.pt"));
}

// What a checkpoint says is checked before it sizes anything, and what it holds must fit what it
// says: each a DataError naming the file (the checkpoint fuzz harness's findings, docs/reliability.md).
TEST(Diffusion, ACheckpointWhoseContentsDoNotHoldIsRefusedNamingTheFile) {
  const auto items = toy_corpus();
  TrainingState s = tiny_state(Condition::none, items);
  const std::string dir = test::temp_dir("ckpt-hostile");
  // s's parts as save_checkpoint lays them out (EMA only), with the meta and tensors given.
  auto write = [&](const std::string& name, const nlohmann::json& meta, const torch::nn::Module& ema_module,
                   const torch::Tensor& mean, const torch::Tensor& std) {
    write_checkpoint_archive(dir + "/" + name, meta.dump(), ema_module, mean, std);
    return dir + "/" + name;
  };
  const nlohmann::json meta = {{"format", "primereach-checkpoint"}, {"version", kCheckpointFormat},
                               {"model_code", kModelCode},          {"config", s.config.to_json()},
                               {"tokenizer", s.tokenizer.to_json()}, {"step", 0},
                               {"ema_only", true}};
  const auto mean = torch::zeros({kFeatureDim}), std = torch::ones({kFeatureDim});
  EXPECT_NO_THROW(load_checkpoint(write("good.pt", meta, *s.ema, mean, std)));
  const auto refusal = [&](const std::string& file) {
    return test::error_of<DataError>([&] { load_checkpoint(file); }, "DataError");
  };
  // A config far larger than the file: refused before the network is built (64 layers of width
  // 8192 would be ~138 GB of float32 weights, twice over for the model and its EMA copy).
  nlohmann::json huge = meta;
  huge["config"]["latent"] = 8192;
  huge["config"]["layers"] = 64;
  const std::string huge_error = refusal(write("huge.pt", huge, *s.ema, mean, std));
  EXPECT_TRUE(test::contains(huge_error, "huge.pt: not a usable checkpoint: its config describes a network of at least")) << huge_error;
  // A field out of range, a field of the wrong type.
  nlohmann::json frames = meta;
  frames["config"]["max_frames"] = 1'000'000'000;
  const std::string frames_error = refusal(write("frames.pt", frames, *s.ema, mean, std));
  EXPECT_TRUE(test::contains(frames_error, "frames.pt: not a usable checkpoint: config max_frames = 1000000000 is outside")) << frames_error;
  nlohmann::json fractional = meta;
  fractional["config"]["heads"] = 2.5;
  EXPECT_TRUE(test::contains(refusal(write("heads.pt", fractional, *s.ema, mean, std)), "config heads = 2.5 is not an integer"));
  // A text table too short for [CLS] [SEP]: it used to load and then fail at the first caption with
  // an error that named no file (the checkpoint fuzz harness's finding; fuzz/corpus/checkpoint/max-text-tokens-1).
  nlohmann::json one_token = meta;
  one_token["config"]["max_text_tokens"] = 1;
  const std::string one_token_error = refusal(write("one-token.pt", one_token, *s.ema, mean, std));
  EXPECT_TRUE(test::contains(one_token_error, "one-token.pt: not a usable checkpoint: config max_text_tokens = 1 is outside [2, "))
      << one_token_error;
  nlohmann::json step = meta;
  step["step"] = "many";
  EXPECT_TRUE(test::contains(refusal(write("step.pt", step, *s.ema, mean, std)), "its step is not a count"));
  // Weights of another network under this config's names.
  ModelConfig wider = s.config;
  wider.ff *= 2;
  Denoiser other(wider, static_cast<std::int64_t>(s.tokenizer.size()));
  const std::string shape_error = refusal(write("shape.pt", meta, *other, mean, std));
  EXPECT_TRUE(test::contains(shape_error, "shape.pt: not a usable checkpoint: ema tensor")) << shape_error;
  EXPECT_TRUE(test::contains(shape_error, "the config needs float32")) << shape_error;
  // A NaN weight; statistics of the wrong shape or not positive.
  TrainingState poisoned = tiny_state(Condition::none, items);
  {
    torch::NoGradGuard ng;
    poisoned.ema->parameters()[0].view(-1)[0] = std::numeric_limits<float>::quiet_NaN();
  }
  EXPECT_TRUE(test::contains(refusal(write("nan.pt", meta, *poisoned.ema, mean, std)), "holds NaN or infinite values"));
  EXPECT_TRUE(test::contains(refusal(write("mean.pt", meta, *s.ema, torch::zeros({12}), std)), "'mean' is float32 [12], not float32 [263]"));
  EXPECT_TRUE(test::contains(refusal(write("std.pt", meta, *s.ema, mean, torch::zeros({kFeatureDim}))), "'std' has a value that is not positive"));
  // Not there at all.
  EXPECT_TRUE(test::contains(refusal(dir + "/absent.pt"), "absent.pt: no such checkpoint"));
}

// The fuzz harness gives refused metadata to parse_checkpoint_meta alone: it must refuse exactly
// what load_checkpoint refuses from the same text, with the same message, and read the rest.
TEST(Diffusion, TheMetadataCheckRefusesWhatTheLoaderRefusesWithTheSameMessage) {
  const auto items = toy_corpus();
  TrainingState s = tiny_state(Condition::none, items);
  const std::string dir = test::temp_dir("ckpt-meta");
  const nlohmann::json good = {{"format", "primereach-checkpoint"}, {"version", kCheckpointFormat},
                               {"model_code", kModelCode},          {"config", s.config.to_json()},
                               {"tokenizer", s.tokenizer.to_json()}, {"step", 12},
                               {"lr", 3e-5},                         {"ema_only", true},
                               {"info", {{"stage", "test"}}}};
  const CheckpointMeta read = parse_checkpoint_meta("x.pt", good.dump());
  EXPECT_EQ(read.config.to_json(), s.config.to_json());
  EXPECT_EQ(read.tokenizer.size(), s.tokenizer.size());
  EXPECT_EQ(read.step, 12);
  EXPECT_DOUBLE_EQ(read.lr, 3e-5);
  EXPECT_TRUE(read.ema_only);
  EXPECT_EQ(read.info["stage"], "test");

  std::vector<std::string> bad = {"{", "[]", R"({"format": "other"})"};
  for (const auto& [key, value] : std::vector<std::pair<std::string, nlohmann::json>>{
           {"version", 2}, {"model_code", "1"}, {"step", -1}, {"lr", 1.5}, {"ema_only", "yes"}, {"info", 3}}) {
    nlohmann::json m = good;
    m[key] = value;
    bad.push_back(m.dump());
  }
  nlohmann::json heads = good;
  heads["config"]["heads"] = 0;
  bad.push_back(heads.dump());
  nlohmann::json no_tokenizer = good;
  no_tokenizer.erase("tokenizer");
  bad.push_back(no_tokenizer.dump());
  for (std::size_t i = 0; i < bad.size(); ++i) {
    const std::string file = dir + "/bad" + std::to_string(i) + ".pt";
    write_checkpoint_archive(file, bad[i], *s.ema, torch::zeros({kFeatureDim}), torch::ones({kFeatureDim}));
    const std::string alone = test::error_of<DataError>([&] { parse_checkpoint_meta(file, bad[i]); }, "DataError");
    const std::string loaded = test::error_of<DataError>([&] { load_checkpoint(file); }, "DataError");
    EXPECT_EQ(alone, loaded) << bad[i];
    EXPECT_TRUE(test::contains(alone, file + ": ")) << alone;
  }
}

// libtorch 1.13 does not check the zip's CRC-32s and its TorchScript reader crashed (SIGSEGV in
// ScriptTypeParser) on the fuzz harness's damaged checkpoint; the container is now checked first.
TEST(Diffusion, ADamagedCheckpointIsADataErrorNamingTheFileAndTheMember) {
  const std::string dir = test::temp_dir("ckpt-damaged");
  // The input that crashed fuzz/checkpoint_fuzz.cpp: its first byte is the harness's mode.
  std::ifstream in(std::string(PR_TESTDATA_DIR) + "/../../fuzz/corpus/checkpoint/segv-in-torchscript-reader", std::ios::binary);
  ASSERT_TRUE(in);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::ofstream(dir + "/crashed.pt", std::ios::binary) << bytes.substr(1);
  const std::string crash_error = test::error_of<DataError>([&] { load_checkpoint(dir + "/crashed.pt"); }, "DataError");
  EXPECT_TRUE(test::contains(crash_error, "crashed.pt: not a readable checkpoint (its zip container: Zip archive inconsistent)"))
      << crash_error;
  // One flipped byte anywhere in a tensor's data: named, with the member.
  TrainingState s = tiny_state();
  save_checkpoint(dir + "/good.pt", s, true);
  std::ifstream good(dir + "/good.pt", std::ios::binary);
  std::string file((std::istreambuf_iterator<char>(good)), std::istreambuf_iterator<char>());
  const std::size_t at = file.size() / 2;  // tensors are most of the file
  file[at] = static_cast<char>(file[at] ^ 0x5a);
  std::ofstream(dir + "/flipped.pt", std::ios::binary) << file;
  const std::string flip_error = test::error_of<DataError>([&] { load_checkpoint(dir + "/flipped.pt"); }, "DataError");
  EXPECT_TRUE(test::contains(flip_error, "flipped.pt: not a readable checkpoint (zip member good.pt/data/")) << flip_error;
  EXPECT_TRUE(test::contains(flip_error, "CRC error")) << flip_error;
  // Cut short.
  std::ofstream(dir + "/truncated.pt", std::ios::binary) << file.substr(0, file.size() / 3);
  EXPECT_TRUE(test::contains(test::error_of<DataError>([&] { load_checkpoint(dir + "/truncated.pt"); }, "DataError"),
                             "truncated.pt: not a readable checkpoint (its zip container:"));
  // The zip64 end record and the classic one must agree: libzip reads one, libtorch's reader the
  // other. The fuzz harness's input, whose zip64 record says 0 members (libtorch then threw and
  // leaked its reader), and the same edit made on a good file.
  const std::string leaked =
      test::read_text(std::string(PR_TESTDATA_DIR) + "/../../fuzz/corpus/checkpoint/zip64-end-record-says-no-members");
  ASSERT_GT(leaked.size(), 1000u);
  std::ofstream(dir + "/zip64.pt", std::ios::binary) << leaked.substr(1);
  const std::string zip64_error = test::error_of<DataError>([&] { load_checkpoint(dir + "/zip64.pt"); }, "DataError");
  EXPECT_TRUE(test::contains(zip64_error, "zip64.pt: not a readable checkpoint (its zip container: the end records disagree: 0 members"))
      << zip64_error;
  std::string edited = test::read_text(dir + "/good.pt");
  const std::size_t record = edited.rfind(std::string("PK\x06\x06", 4));
  ASSERT_NE(record, std::string::npos) << "libtorch writes a zip64 end record";
  for (std::size_t i = 24; i < 56; ++i) edited[record + i] = 0;  // no members, no central directory
  std::ofstream(dir + "/edited.pt", std::ios::binary) << edited;
  const std::string edited_error = test::error_of<DataError>([&] { load_checkpoint(dir + "/edited.pt"); }, "DataError");
  EXPECT_TRUE(test::contains(edited_error, "edited.pt: not a readable checkpoint (its zip container: the end records disagree"))
      << edited_error;
}

// What libtorch's reader throws on once it has opened the zip is refused before it, because where
// it throws it leaks its half-built reader: a file version it does not read, no version record,
// a first member outside a folder. Each archive is a good one edited with libzip (CRCs correct).
TEST(Diffusion, ACheckpointLaidOutOtherwiseThanLibtorchReadsIsRefusedBeforeIt) {
  const std::string dir = test::temp_dir("ckpt-layout");
  TrainingState s = tiny_state();
  save_checkpoint(dir + "/good.pt", s, true);
  // A copy of good.pt edited by `edit`, and what loading it says.
  const auto copy_edited = [&](const std::string& name, const std::function<void(zip_t*)>& edit) {
    const std::string file = dir + "/" + name;
    fs::copy_file(dir + "/good.pt", file);
    int code = 0;
    zip_t* z = zip_open(file.c_str(), 0, &code);
    EXPECT_NE(z, nullptr) << code;
    if (z) {
      edit(z);
      EXPECT_EQ(zip_close(z), 0) << zip_strerror(z);
    }
    return file;
  };
  const auto edited = [&](const std::string& name, const std::function<void(zip_t*)>& edit) {
    const std::string file = copy_edited(name, edit);
    return test::error_of<DataError>([&] { load_checkpoint(file); }, "DataError");
  };
  const auto version = [](const char* text) {
    return [text](zip_t* z) {
      const zip_int64_t i = zip_name_locate(z, "good.pt/version", 0);
      ASSERT_GE(i, 0);
      zip_source_t* src = zip_source_buffer(z, text, std::strlen(text), 0);
      ASSERT_EQ(zip_file_replace(z, static_cast<zip_uint64_t>(i), src, 0), 0) << zip_strerror(z);
    };
  };
  for (const auto& [name, text] : std::vector<std::pair<std::string, const char*>>{{"v11.pt", "11\n"}, {"v0.pt", "0\n"}, {"vx.pt", "x"}}) {
    const std::string error = edited(name, version(text));
    EXPECT_TRUE(test::contains(error, ".pt: not a readable checkpoint (its libtorch file version is not one of 1..10")) << error;
  }
  const std::string missing = edited("unversioned.pt", [](zip_t* z) {
    ASSERT_EQ(zip_delete(z, static_cast<zip_uint64_t>(zip_name_locate(z, "good.pt/version", 0))), 0);
  });
  EXPECT_TRUE(test::contains(missing, "unversioned.pt: not a readable checkpoint (zip member good.pt/version is missing)")) << missing;
  const std::string loose = edited("loose.pt", [](zip_t* z) { ASSERT_EQ(zip_file_rename(z, 0, "loose", 0), 0); });
  EXPECT_TRUE(test::contains(loose, "loose.pt: not a readable checkpoint (zip member loose is not in a folder")) << loose;
  // The same edit writing the version libtorch wrote (3) loads: the edits, not libzip's rewrite, are refused.
  EXPECT_NO_THROW(load_checkpoint(copy_edited("rewritten.pt", version("3\n"))));
}

// The timestep token is PE[t] from the frames' positional table: a config of max_frames 1 (the
// checkpoint fuzz harness's input) loaded and then failed at t = 1 with "index out of range".
TEST(Diffusion, TheTimestepTokenHasARowForEveryStepWhateverMaxFramesSays) {
  ModelConfig cfg = ModelConfig::named("tiny");
  cfg.max_frames = 1;
  Tokenizer tok;
  tok.extend({"The person moves across and picks an object."});
  TrainingState s = new_training_state(cfg, tok, torch::zeros({kFeatureDim}), torch::ones({kFeatureDim}), 1e-3, torch::kCPU);
  torch::NoGradGuard ng;
  const Conditioning c = conditioning_for(s, 1, 1);
  EXPECT_NO_THROW(s.model->forward(torch::zeros({1, 1, kFeatureDim}), torch::full({1}, 49, torch::kInt64), c));
  const Conditioning two = conditioning_for(s, 1, 2);
  try {
    s.model->forward(torch::zeros({1, 2, kFeatureDim}), torch::full({1}, 49, torch::kInt64), two);
    ADD_FAILURE() << "two frames in a model of max_frames 1";
  } catch (const std::exception& e) {
    EXPECT_TRUE(test::contains(e.what(), "at most 1 frames")) << e.what();
  }
  // A row depends on its index only: the longer table changes no output of a longer max_frames.
  EXPECT_TRUE(torch::equal(sinusoidal_table(60, 16), sinusoidal_table(1000, 16).slice(0, 0, 60)));
}

TEST(Diffusion, ResumeContinuesIdentically) {
  const auto items = toy_corpus();
  const Schedule sch = Schedule::cosine(50);
  const TrainOptions o = tiny_options();
  TrainingState straight = tiny_state(Condition::none, items);
  for (int i = 0; i < 6; ++i) train_step(straight, items, o, sch);

  TrainingState first = tiny_state(Condition::none, items);
  for (int i = 0; i < 3; ++i) train_step(first, items, o, sch);
  const std::string path = test::temp_dir("resume") + "/model.pt";
  save_checkpoint(path, first);
  TrainingState resumed = load_checkpoint(path);
  for (const auto& p : first.model->named_parameters())
    ASSERT_TRUE(torch::equal(p.value(), resumed.model->named_parameters()[p.key()])) << "loaded " << p.key();
  train_step(first, items, o, sch);
  train_step(resumed, items, o, sch);
  for (const auto& p : first.model->named_parameters())
    ASSERT_TRUE(torch::equal(p.value(), resumed.model->named_parameters()[p.key()])) << "one step " << p.key();
  for (int i = 0; i < 2; ++i) train_step(resumed, items, o, sch);

  auto a = straight.model->named_parameters(), b = resumed.model->named_parameters();
  for (const auto& p : a) EXPECT_TRUE(torch::equal(p.value(), b[p.key()])) << p.key();
  auto ea = straight.ema->named_parameters(), eb = resumed.ema->named_parameters();
  for (const auto& p : ea) EXPECT_TRUE(torch::equal(p.value(), eb[p.key()])) << p.key();
}

TEST(Diffusion, FineTuningStartsAtThePretrainedModel) {
  const auto items = toy_corpus();
  TrainingState pre = tiny_state(Condition::none, items);
  const Schedule sch = Schedule::cosine(50);
  for (int i = 0; i < 3; ++i) train_step(pre, items, tiny_options(), sch);
  TrainingState ft = fine_tuning_state(pre, Condition::object_location, {"A person jumps over a box."}, 5e-5);
  EXPECT_GT(ft.tokenizer.size(), pre.tokenizer.size());
  torch::NoGradGuard ng;
  pre.ema->eval();
  ft.model->eval();
  Conditioning c = conditioning_for(pre, 2, 7);
  Conditioning cf = c;
  cf.cond = torch::randn({2, 135});
  auto x = torch::randn({2, 7, kFeatureDim});
  auto t = torch::tensor({4, 44}, torch::kInt64);
  EXPECT_LT((pre.ema->forward(x, t, c) - ft.model->forward(x, t, cf)).abs().max().item<double>(), 1e-6);
}

// The frames-to-the-end embedding (a deviation, ModelConfig::time_to_arrival): zero-initialised,
// so fine-tuning still starts at the pretrained model; once learned it changes the output, padding
// stays ignored, and it is saved with the config (older checkpoints load without it).
TEST(Diffusion, TimeToArrivalStartsAtZeroIsUsedAndSaved) {
  const auto items = toy_corpus();
  TrainingState pre = tiny_state(Condition::none, items);
  TrainingState ft = fine_tuning_state(pre, Condition::goal_pose, {}, 5e-5, 1, /*time_to_arrival=*/true);
  ASSERT_TRUE(ft.config.time_to_arrival);
  torch::NoGradGuard ng;
  pre.ema->eval();
  ft.model->eval();
  Conditioning c = conditioning_for(pre, 2, 9);
  c.frame_pad.index_put_({1, torch::indexing::Slice(6, torch::indexing::None)}, true);  // lengths 9 and 6
  Conditioning cf = c;
  cf.cond = torch::randn({2, 198});
  auto x = torch::randn({2, 9, kFeatureDim});
  auto t = torch::tensor({4, 44}, torch::kInt64);
  EXPECT_LT((pre.ema->forward(x, t, c) - ft.model->forward(x, t, cf)).abs().max().item<double>(), 1e-6);

  const auto before = ft.model->forward(x, t, cf);
  for (auto& p : ft.model->named_parameters())
    if (p.key().rfind("embed_time_to_arrival.", 0) == 0) p.value().normal_(0, 0.5);
  const auto with_end = ft.model->forward(x, t, cf);
  EXPECT_GT((with_end - before).abs().max().item<double>(), 1e-3);  // the embedding is used
  // Padding stays ignored: the padded frames' input does not change the valid frames.
  auto x2 = x.clone();
  x2.index_put_({1, torch::indexing::Slice(6, torch::indexing::None)}, 5.0);
  const auto padded = ft.model->forward(x2, t, cf);
  EXPECT_LT((with_end[1].narrow(0, 0, 6) - padded[1].narrow(0, 0, 6)).abs().max().item<double>(), 1e-5);
  const std::string path = test::temp_dir("tta") + "/ft.pt";
  ft.info["stage"] = "test";
  save_checkpoint(path, ft);
  TrainingState r = load_checkpoint(path);
  EXPECT_TRUE(r.config.time_to_arrival);
  r.model->eval();
  EXPECT_TRUE(torch::equal(r.model->forward(x, t, cf), with_end));
  // Checkpoints written before the embedding existed load without it.
  nlohmann::json old = ft.config.to_json();
  old.erase("time_to_arrival");
  EXPECT_FALSE(ModelConfig::from_json(old).time_to_arrival);
}

// The supplementary's CA injection (ModelConfig::injection): z̃ = z + DecoderLayer(z, memory = p).
// It starts at the pretrained model (its output LayerNorm is zeroed), the condition reaches the
// output through it once it has weights, and it is saved with the config.
TEST(Diffusion, CrossAttentionInjectionStartsAtThePretrainedModelAndCarriesTheCondition) {
  const auto items = toy_corpus();
  TrainingState pre = tiny_state(Condition::none, items);
  TrainingState ft = fine_tuning_state(pre, Condition::object_location, {}, 5e-5, 1, false, Injection::cross_attention);
  ASSERT_EQ(ft.config.injection, Injection::cross_attention);
  bool has_layer = false;
  for (const auto& p : ft.model->named_parameters()) has_layer |= p.key().rfind("condition_injection.", 0) == 0;
  EXPECT_TRUE(has_layer);
  torch::NoGradGuard ng;
  pre.ema->eval();
  ft.model->eval();
  Conditioning c = conditioning_for(pre, 2, 7);
  Conditioning cf = c;
  cf.cond = torch::randn({2, 135});
  auto x = torch::randn({2, 7, kFeatureDim});
  auto t = torch::tensor({4, 44}, torch::kInt64);
  EXPECT_LT((pre.ema->forward(x, t, c) - ft.model->forward(x, t, cf)).abs().max().item<double>(), 1e-6);

  for (auto& p : ft.model->named_parameters())
    if (p.key().rfind("condition_injection.", 0) == 0 || p.key().rfind("embed_condition.", 0) == 0)
      p.value().normal_(0, 0.3);
  const auto a = ft.model->forward(x, t, cf);
  Conditioning other = cf;
  other.cond = cf.cond + 1.0;
  EXPECT_GT((ft.model->forward(x, t, other) - a).abs().max().item<double>(), 1e-3);  // c reaches the output
  // Through the layer, not added: the same weights with plain addition give something else.
  ModelConfig added = ft.config;
  added.injection = Injection::add;
  Denoiser plain(added, ft.tokenizer.size());
  copy_matching_parameters(*ft.model, *plain);
  plain->eval();
  EXPECT_GT((plain->forward(x, t, cf) - a).abs().max().item<double>(), 1e-3);

  const std::string path = test::temp_dir("ca") + "/ft.pt";
  ft.info["stage"] = "test";
  save_checkpoint(path, ft);
  TrainingState r = load_checkpoint(path);
  EXPECT_EQ(r.config.injection, Injection::cross_attention);
  r.model->eval();
  EXPECT_TRUE(torch::equal(r.model->forward(x, t, cf), a));
  EXPECT_EQ(injection_from_name("ca"), Injection::cross_attention);
  EXPECT_THROW(injection_from_name("concat"), std::invalid_argument);
}

TEST(Dno, DecorrelationOfAConstantNoiseCountsEveryLevel) {
  // Length 4: levels of length 4 and 2, each contributes mean(z·roll z)² = 1.
  EXPECT_NEAR(decorrelation(torch::ones({3, 4})).item<double>(), 2.0, 1e-12);
  EXPECT_NEAR(decorrelation(torch::ones({3, 8})).item<double>(), 3.0, 1e-12);
  // White noise is nearly uncorrelated.
  torch::manual_seed(2);
  EXPECT_LT(decorrelation(torch::randn({263, 64})).item<double>(), 1e-3);
}

TEST(Dno, JerkAndGoalLossesByHand) {
  // One sample of 6 valid frames (of 8): the right wrist moves by k³ cm along x, so the third
  // difference is a constant 6 cm; the goal is 10 cm from the last valid frame's wrist.
  auto X = torch::zeros({1, 8, 22, 3});
  for (int k = 0; k < 8; ++k) X[0][k][21][0] = 0.01 * k * k * k;
  X[0][7][21][0] = 100;  // a padded frame: ignored
  DnoTargets t;
  t.goal = Condition::object_location;
  t.start_pose = torch::zeros({1, 22, 3});
  t.location = torch::tensor({{1.25 + 0.1, 0.0, 0.0}});
  t.lengths = torch::tensor({6}, torch::kInt64);
  const DnoLosses l = dno_losses(X, t, 0.5);
  EXPECT_NEAR(l.init.item<double>(), 0.0, 1e-9);
  EXPECT_NEAR(l.goal_distance.item<double>(), 0.1, 1e-6);
  EXPECT_NEAR(l.goal.item<double>(), 0.01, 1e-6);
  EXPECT_NEAR(l.jerk.item<double>(), 0.06, 1e-6);
  EXPECT_NEAR(l.total.item<double>(), 0.01 + 0.03, 1e-6);
  // The nearer-wrist goal: the left wrist (joint 20) 3 cm from the object wins over the right.
  X[0][5][20][0] = 1.35 + 0.03;
  const DnoLosses e = dno_losses(X, t, 0.5, true);
  EXPECT_NEAR(e.goal_distance.item<double>(), 0.03, 1e-6);
  EXPECT_NEAR(e.goal.item<double>(), 0.0009, 1e-7);
  EXPECT_NEAR(dno_losses(X, t, 0.5, false).goal_distance.item<double>(), 0.1, 1e-6);  // the paper's right wrist
}

TEST(Dno, LowersTheGoalLossOnAFixedModel) {
  TrainingState s = tiny_state(Condition::object_location);
  const Schedule sch = Schedule::cosine(50);
  torch::manual_seed(11);
  const int b = 2, n = 12;
  Conditioning c = conditioning_for(s, b, n);
  c.text = c.text.detach();
  DnoTargets t;
  t.goal = Condition::object_location;
  t.start_pose = torch::zeros({b, 22, 3});
  t.location = torch::tensor({{0.3, 0.9, 0.5}, {-0.2, 1.0, 0.4}});
  t.lengths = torch::tensor({12, 9}, torch::kInt64);
  t.mean = s.mean;
  t.std = s.std;
  DnoOptions o;
  o.iterations = 30;
  o.warmup = 5;
  o.steps = 5;
  o.lr = 0.1;
  auto z = torch::randn({b, n, kFeatureDim});
  const DnoResult r = optimise_noise(s.model, sch, c, z, t, o);
  ASSERT_EQ(r.joints.sizes(), (std::vector<std::int64_t>{b, n, 22, 3}));
  for (int k = 0; k < b; ++k) {
    EXPECT_LT(r.goal_after[k], 0.8 * r.goal_before[k]) << k;
    EXPECT_EQ(r.iterations[k], 30);
  }
  // Checkpointed and plain back-propagation give the same optimisation.
  o.iterations = 3;
  o.checkpoint = true;
  torch::manual_seed(5);  // the decorrelation pads with fresh noise
  const DnoResult a = optimise_noise(s.model, sch, c, z, t, o);
  o.checkpoint = false;
  torch::manual_seed(5);
  const DnoResult p = optimise_noise(s.model, sch, c, z, t, o);
  EXPECT_LT((a.x0 - p.x0).abs().max().item<double>(), 1e-4);
  // Stopping at a distance met from the start runs one iteration only.
  o.stop_distance = 100;
  const DnoResult stop = optimise_noise(s.model, sch, c, z, t, o);
  EXPECT_EQ(stop.iterations, (std::vector<int>{1, 1}));
  EXPECT_TRUE(s.model->parameters()[0].requires_grad());  // the model is unfrozen afterwards
}

}  // namespace diffusion_test
}  // namespace pr::model
