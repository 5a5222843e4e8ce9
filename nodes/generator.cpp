#include "nodes/generator.hpp"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "graphs/registry.hpp"
#include "nodes/dataset_writer.hpp"  // split_recordings

namespace pr {
namespace fs = std::filesystem;

namespace {

// The table row a model and its settings stand for, as the paper names them.
std::string default_method(model::Condition model_condition, bool lopt) {
  if (model_condition == model::Condition::none) return lopt ? "DNO" : "MDM";
  return lopt ? "P&R w/ L_opt" : "P&R w/o L_opt";
}

}  // namespace

Generator::Generator(const Params& p)
    : checkpoint_(p.required("checkpoint")),
      split_(p.str("split", "all")),
      out_(p.str("out", "")),
      split_seed_(static_cast<std::uint64_t>(p.integer("split_seed", 0))),
      train_fraction_(p.real("train_fraction", 0.7)),
      batch_(static_cast<std::size_t>(std::max(1LL, p.integer("batch", 1)))) {
  if (split_ != "all" && split_ != "test") throw ConfigError("generator: split must be all or test, not '" + split_ + "'");
  model::GenerateOptions& g = options_;
  g.sampler = p.str("sampler", g.sampler);
  if (g.sampler != "ddpm" && g.sampler != "ddim") throw ConfigError("generator: sampler must be ddpm or ddim");
  g.steps = static_cast<int>(p.integer("steps", g.steps));
  g.guidance = p.real("guidance", g.guidance);
  g.seed = static_cast<std::uint64_t>(p.integer("seed", static_cast<long long>(g.seed)));
  g.batch = static_cast<int>(batch_);
  g.dno.iterations = static_cast<int>(p.integer("dno_iters", 0));
  g.dno.steps = static_cast<int>(p.integer("dno_steps", g.dno.steps));
  g.dno.lr = p.real("dno_lr", g.dno.lr);
  g.dno.stop_distance = p.real("dno_stop", g.dno.stop_distance);
  g.dno.jerk_weight = p.real("dno_jerk", g.dno.jerk_weight);
  const std::string wrist = p.str("dno_wrist", "right");
  if (wrist != "right" && wrist != "either") throw ConfigError("generator: dno_wrist must be right or either");
  g.dno.either_wrist = wrist == "either";
  g.dno.checkpoint = p.flag("dno_checkpoint", g.dno.checkpoint);
  const std::string device = p.str("device", "cpu");
  const int threads = static_cast<int>(p.integer("threads", 0));
  const std::string condition = p.str("condition", "");
  std::string method = p.str("method", "");
  p.check_all_used(type());

  torch::Device dev = torch::kCPU;
  try {
    dev = model::torch_device(device, threads);
    state_ = model::load_checkpoint(checkpoint_, dev);
    g.goal = condition.empty() ? state_.config.condition : model::condition_from_name(condition);
  } catch (const std::exception& e) {
    throw ConfigError(fmt::format("generator: {}", e.what()));
  }
  if (g.dno.iterations > 0 && g.goal == model::Condition::none)
    throw ConfigError("generator: noise optimisation (dno_iters) needs a goal: condition=goal-pose or object-location");
  method_ = method.empty() ? default_method(state_.config.condition, g.dno.iterations > 0) : method;
  condition_ = g.goal == model::Condition::none ? "unspecified" : model::condition_name(g.goal);
  spdlog::info("generator: {} (step {}, model condition {}) as '{}' ({}), {}", checkpoint_, state_.step,
               model::condition_name(state_.config.condition), method_, condition_,
               g.dno.iterations > 0 ? fmt::format("L_opt {} iterations × {} DDIM steps", g.dno.iterations, g.dno.steps)
                                    : g.sampler);
}

void Generator::process(const Envelope& in, Emitter& out) {
  if (in.type() == MsgType::kStreamInfo) {
    const auto& info = *in.get<StreamInfo>();
    recordings_[info.dataset].insert(info.recording);
  }
  out.emit(in);
  if (in.type() == MsgType::kSequence) {
    add(in, out);
    if (split_ == "all" && pending_.size() >= batch_) generate(pending_, out);
  } else if (in.type() == MsgType::kEndOfStream && split_ == "all" && !pending_.empty()) {
    generate(pending_, out);  // a partial batch: nothing more may come for a while
  }
}

void Generator::add(const Envelope& in, Emitter& out) {
  const Sequence& s = *in.get<Sequence>();
  recordings_[s.dataset].insert(s.recording);
  if (s.n_frames < 1 || s.features.empty()) return;  // no motion
  const std::size_t n = static_cast<std::size_t>(s.n_frames);
  std::string problem;
  if (!s.canonical) problem = "not canonical (no feature_encoder before the generator)";
  else if (s.features.size() != n * model::kFeatureDim)
    problem = fmt::format("{} feature values for {} frames", s.features.size(), n);
  else if (s.conditions.size() != 201) problem = fmt::format("{} condition values, not 201", s.conditions.size());
  else
    for (double v : s.features)
      if (!std::isfinite(v)) {
        problem = "non-finite features";
        break;
      }
  if (!problem.empty()) {
    const std::string where = fmt::format("stream {}:seq {}", in.header.stream, in.header.seq);
    spdlog::error("generator: {}: sequence {}: {} (not generated)", where, s.id, problem);
    out.emit(in.header.stream, in.header.t_capture, ErrorReport{type(), where, "sequence " + s.id + ": " + problem, false});
    return;
  }
  Pending p;
  p.stream = in.header.stream;
  p.t_capture = in.header.t_capture;
  p.dataset = s.dataset;
  p.recording = s.recording;
  p.item.id = s.id;
  p.item.caption = s.text;
  p.item.features = torch::tensor(s.features, torch::kFloat64).view({s.n_frames, model::kFeatureDim}).to(torch::kFloat32);
  p.item.conditions = torch::tensor(s.conditions, torch::kFloat64).to(torch::kFloat32);
  pending_.push_back(std::move(p));
}

void Generator::generate(std::vector<Pending>& batch, Emitter& out) {
  std::vector<model::MotionItem> items;
  for (const auto& p : batch) items.push_back(p.item);
  const auto t0 = std::chrono::steady_clock::now();
  auto last_log = t0;
  const auto motions = model::generate_motions(state_, items, options_, [&](long done, long total, const std::string& detail) {
    const auto now = std::chrono::steady_clock::now();
    if (std::chrono::duration<double>(now - last_log).count() < 10) return;
    last_log = now;
    spdlog::info("generator: {}/{} {}", done, total, detail);
  });
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  seconds_ += secs;
  spdlog::info("generator: {} sequence{} in {:.1f} s", items.size(), items.size() == 1 ? "" : "s", secs);
  for (std::size_t i = 0; i < batch.size(); ++i) {
    const model::GeneratedMotion& m = motions[i];
    GeneratedSequence g;
    g.id = m.id;
    g.dataset = batch[i].dataset;
    g.recording = batch[i].recording;
    g.method = method_;
    g.condition = condition_;
    const auto a = m.joints.accessor<float, 3>();
    g.joints.resize(static_cast<std::size_t>(a.size(0)));
    for (std::int64_t f = 0; f < a.size(0); ++f)
      for (int j = 0; j < kBodyJoints; ++j) g.joints[f][j] = Vec3(a[f][j][0], a[f][j][1], a[f][j][2]);
    g.dno_iterations = m.dno_iterations;
    g.goal_distance_m = m.goal_after;
    out.emit(batch[i].stream, batch[i].t_capture, std::move(g));
    if (!out_.empty()) generated_.push_back(m);
  }
  batch.clear();
}

void Generator::finish(Emitter& out) {
  if (split_ == "test") {
    std::map<std::string, std::map<std::string, std::string>> split;
    for (const auto& [d, recs] : recordings_) split[d] = split_recordings({recs.begin(), recs.end()}, split_seed_, train_fraction_);
    std::vector<Pending> test;
    for (auto& p : pending_)
      if (split[p.dataset][p.recording] == "test") test.push_back(std::move(p));
    pending_.clear();
    spdlog::info("generator: the test split has {} sequences with motion", test.size());
    if (!test.empty()) generate(test, out);  // batches of similar length, `batch` at a time
  } else if (!pending_.empty()) {
    generate(pending_, out);
  }
  if (out_.empty()) return;
  nlohmann::json info = options_.to_json();
  info.update({{"method", method_},
               {"checkpoint", fs::absolute(checkpoint_).string()},
               {"checkpoint_step", state_.step},
               {"checkpoint_stage", state_.info.is_object() ? state_.info.value("stage", "") : ""},
               {"model_condition", model::condition_name(state_.config.condition)},
               {"split", split_},
               {"source", "generator node"},
               {"seconds", seconds_}});
  model::write_predictions(out_, generated_, info);
  spdlog::info("generator: wrote {} motions to {}", generated_.size(), out_);
}

void register_generator_node() {
  Registry::register_node(
      {"generator", "", "motion for each curated sequence from a checkpoint: guided sampling, or L_opt towards its goal",
       "Sequence (canonical, with features and conditions)",
       "everything (pass-through), a GeneratedSequence per generated sequence; with out, the predictions folder",
       {{"checkpoint", "required — primereach train output"},
        {"condition", "the model's — goal-pose | object-location: L_opt's goal and the table block"},
        {"method", "from the model and L_opt — the table row"},
        {"dno_iters", "0 — L_opt iterations (0: no noise optimisation)"},
        {"dno_steps", "50 — DDIM steps inside L_opt"},
        {"dno_lr", "0.05"},
        {"dno_stop", "0 — stop a sequence once its goal is this close (m)"},
        {"dno_jerk", "0.5 — weight of the max-jerk term"},
        {"dno_wrist", "right — location goal: right (joint 21, the paper's) | either (the nearer wrist)"},
        {"dno_checkpoint", "true — recompute each DDIM step in the backward pass (false: faster, more memory)"},
        {"sampler", "ddpm — ddpm | ddim, without L_opt"},
        {"steps", "0 — sampling steps (0: 50)"},
        {"guidance", "2.5"},
        {"batch", "1 — sequences generated together"},
        {"seed", "1"},
        {"split", "all — all (as they arrive) | test (at the end, the dataset_writer's test split)"},
        {"split_seed", "0"},
        {"train_fraction", "0.7"},
        {"out", "predictions folder to write at the end (<id>.npy, generation.json)"},
        {"device", "cpu — cpu | cuda"},
        {"threads", "0 — libtorch threads (0: all cores)"}}},
      [](const Params& p) { return std::unique_ptr<Node>(new Generator(p)); });
}

}  // namespace pr
