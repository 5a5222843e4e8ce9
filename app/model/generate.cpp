// primereach generate — motion for a curated dataset's test split from a checkpoint: DDPM (or
// DDIM) sampling with classifier-free guidance, optionally followed by noise optimisation (L_opt).
// Writes PRED/<id>.npy (N, 22, 3), the layout `primereach evaluate --pred` reads, and
// PRED/generation.json with everything that made it.
#include <ATen/CPUGeneratorImpl.h>
#include <chrono>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <numeric>
#include <spdlog/spdlog.h>

#include "app/blas_check.hpp"
#include "app/model/commands.hpp"
#include "app/model/common.hpp"
#include "app/model/generation.hpp"
#include "model/dno.hpp"
#include "model/training.hpp"
#include "nodes/io/atomic_file.hpp"
#include "nodes/io/npy.hpp"

namespace fs = std::filesystem;

namespace pr::model_cli {

namespace {
std::uint64_t fnv1a(const std::string& s) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}
}  // namespace

std::vector<GeneratedMotion> generate_motions(model::TrainingState& state, const std::vector<model::MotionItem>& items,
                                              const GenerateOptions& g, const std::function<void(const std::string&)>& log) {
  model::Denoiser net = state.ema;
  net->eval();
  torch::NoGradGuard no_grad;
  const torch::Device dev = state.device;
  const model::Condition model_cond = state.config.condition;
  const model::Schedule full = model::Schedule::cosine(50);
  const model::Schedule sampling = full.respaced(g.steps > 0 ? g.steps : full.size());

  // Batches of similar length (less padding); the order does not change any motion.
  std::vector<std::size_t> order(items.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return items[a].features.size(0) < items[b].features.size(0); });
  std::vector<GeneratedMotion> out(items.size());
  const int batch = std::max(1, g.batch);
  // Progress in sequences, or with L_opt in iterations over all batches.
  const long batches = (static_cast<long>(items.size()) + batch - 1) / batch;
  const bool lopt = g.dno.iterations > 0;
  ProgressBar bar(lopt ? "L_opt" : "generate", lopt ? batches * g.dno.iterations : static_cast<long>(items.size()));
  long done = 0;
  for (std::size_t k0 = 0; k0 < order.size(); k0 += batch) {
    const std::size_t k1 = std::min(order.size(), k0 + batch);
    const auto B = static_cast<std::int64_t>(k1 - k0);
    std::int64_t n = 1;
    for (std::size_t k = k0; k < k1; ++k) n = std::max(n, items[order[k]].features.size(0));
    // Each sequence's noise comes from its own generator (seed, id): batching does not change it.
    auto z = torch::zeros({B, n, model::kFeatureDim});
    std::vector<std::int64_t> lengths;
    std::vector<std::string> captions;
    auto conds = torch::zeros({B, 201});
    for (std::size_t k = k0; k < k1; ++k) {
      const auto& m = items[order[k]];
      const auto b = static_cast<std::int64_t>(k - k0);
      auto gen = at::make_generator<at::CPUGeneratorImpl>(model::mix_seed(g.seed, fnv1a(m.id)));
      z[b].narrow(0, 0, m.features.size(0)).copy_(torch::randn({m.features.size(0), model::kFeatureDim}, gen));
      lengths.push_back(m.features.size(0));
      captions.push_back(m.caption);
      if (m.conditions.defined()) conds[b] = m.conditions;
    }
    z = z.to(dev);
    conds = conds.to(dev);
    auto len_t = torch::tensor(lengths, torch::kInt64).to(dev);
    auto tokens = model::tokenize(state.tokenizer, captions, state.config.max_text_tokens);
    model::Conditioning c;
    c.text = net->encode_text(tokens);
    c.text_pad = tokens.pad.to(dev);
    c.frame_pad = model::frame_padding(len_t, n);
    if (model::condition_dim(model_cond) > 0) c.cond = model::condition_vector(conds, model_cond);

    torch::Tensor joints;
    model::DnoResult dno;
    if (g.dno.iterations > 0) {
      model::DnoTargets t;
      t.goal = g.goal;
      t.start_pose = conds.narrow(1, 0, 66).view({B, 22, 3});
      t.goal_pose = conds.narrow(1, 132, 66).view({B, 22, 3});
      t.location = conds.narrow(1, 198, 3);
      t.lengths = len_t;
      t.mean = state.mean;
      t.std = state.std;
      model::DnoOptions o = g.dno;
      o.guidance = g.guidance;
      const long base = static_cast<long>(k0 / batch) * o.iterations;
      o.progress = [&](int it, int active, double goal) {
        bar.update(base + it + 1, fmt::format("sequences {}-{}: {} optimising, mean goal distance {:.3f} m", k0 + 1, k1,
                                              active, goal));
      };
      torch::manual_seed(model::mix_seed(g.seed, 0xD0 + k0));
      {
        torch::AutoGradMode grad(true);
        dno = model::optimise_noise(net, full, c, z, t, o);
      }
      joints = dno.joints;
    } else {
      model::Guided guided(net, sampling, c, g.guidance);
      torch::manual_seed(model::mix_seed(g.seed, 0xDD + k0));
      auto x = g.sampler == "ddim" ? model::ddim_sample(guided.fn(), sampling, z) : model::ddpm_sample(guided.fn(), sampling, z);
      joints = model::joints_from_normalised(x, state);
    }
    joints = joints.to(torch::kCPU).to(torch::kFloat32).contiguous();
    for (std::size_t k = k0; k < k1; ++k) {
      const auto b = static_cast<std::int64_t>(k - k0);
      GeneratedMotion& r = out[order[k]];
      r.id = items[order[k]].id;
      r.joints = joints[b].narrow(0, 0, lengths[b]).clone();
      if (g.dno.iterations > 0) {
        r.dno_iterations = dno.iterations[b];
        r.goal_before = dno.goal_before[b];
        r.goal_after = dno.goal_after[b];
      }
    }
    done += B;
    if (!lopt) bar.update(done, fmt::format("{} sequences", done));
  }
  bar.finish(fmt::format("{} sequences", items.size()));
  if (log) log(fmt::format("generated {} sequences", items.size()));
  return out;
}

void write_predictions(const std::string& out_dir, const std::vector<GeneratedMotion>& motions, const nlohmann::json& info) {
  const std::string staging = staging_folder_for(out_dir);
  fs::remove_all(staging);
  fs::create_directories(staging);
  nlohmann::json meta = info;
  meta["sequences"] = nlohmann::json::array();
  for (const auto& m : motions) {
    write_npy_f32((fs::path(staging) / (m.id + ".npy")).string(),
                  {static_cast<std::size_t>(m.joints.size(0)), 22, 3}, m.joints.data_ptr<float>());
    nlohmann::json s = {{"id", m.id}, {"frames", m.joints.size(0)}};
    if (m.dno_iterations >= 0)
      s.update({{"dno_iterations", m.dno_iterations}, {"goal_before_m", m.goal_before}, {"goal_after_m", m.goal_after}});
    meta["sequences"].push_back(s);
  }
  write_file_atomic((fs::path(staging) / "generation.json").string(), meta.dump(2) + "\n");
  replace_folder(staging, out_dir);
}

namespace {

struct GenArgs {
  std::string checkpoint, dataset, out, condition, split = "test", method, sampler = "ddpm", device = "cpu";
  GenerateOptions g;
  int threads = 0;
};

int run_generate(GenArgs a) {
  warn_if_blas_slow();
  const auto t0 = std::chrono::steady_clock::now();
  const torch::Device dev = setup_device(a.device, a.threads);
  model::TrainingState state = model::load_checkpoint(a.checkpoint, dev);
  const model::Condition model_cond = state.config.condition;
  a.g.goal = a.condition.empty() ? model_cond : model::condition_from_name(a.condition);
  if (a.g.dno.iterations > 0 && a.g.goal == model::Condition::none)
    throw std::invalid_argument("noise optimisation needs a goal: give --condition goal-pose or object-location");
  if (a.sampler != "ddpm" && a.sampler != "ddim") throw std::invalid_argument("--sampler must be ddpm or ddim");
  a.g.sampler = a.sampler;
  const auto items = model::curated_corpus(a.dataset, a.split);
  if (items.empty()) spdlog::warn("generate: no {} sequences with motion in {}", a.split, a.dataset);
  spdlog::info("generate: {} sequences of {} ({} split) with {} (step {}, model condition {}), goal {}, {}{}", items.size(),
               a.dataset, a.split, a.checkpoint, state.step, model::condition_name(model_cond),
               model::condition_name(a.g.goal), a.g.dno.iterations > 0 ? "DDIM + L_opt" : a.sampler,
               a.g.dno.iterations > 0 ? fmt::format(" ({} iterations, {} steps)", a.g.dno.iterations, a.g.dno.steps) : "");
  const auto motions = generate_motions(state, items, a.g, nullptr);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  nlohmann::json info = {{"method", a.method},
                         {"condition", model::condition_name(a.g.goal)},
                         {"seed", a.g.seed},
                         {"checkpoint", fs::absolute(a.checkpoint).string()},
                         {"checkpoint_step", state.step},
                         {"checkpoint_stage", state.info.value("stage", "")},
                         {"model_condition", model::condition_name(model_cond)},
                         {"dataset", fs::absolute(a.dataset).string()},
                         {"split", a.split},
                         {"sampler", a.g.dno.iterations > 0 ? "ddim" : a.sampler},
                         {"steps", a.g.dno.iterations > 0 ? a.g.dno.steps : (a.g.steps > 0 ? a.g.steps : 50)},
                         {"guidance", a.g.guidance},
                         {"seconds", seconds}};
  if (a.g.dno.iterations > 0)
    info["dno"] = {{"iterations", a.g.dno.iterations}, {"lr", a.g.dno.lr},          {"warmup", a.g.dno.warmup},
                   {"steps", a.g.dno.steps},           {"stop_distance_m", a.g.dno.stop_distance},
                   {"decorrelation", a.g.dno.decorrelation}, {"jerk_weight", a.g.dno.jerk_weight},
                   {"checkpoint_steps", a.g.dno.checkpoint}};
  write_predictions(a.out, motions, info);
  spdlog::info("generate: wrote {} motions to {} ({})", motions.size(), a.out, format_duration(seconds));
  return kOk;
}

}  // namespace

void add_generate(CLI::App& app, int& rc) {
  auto* cmd = app.add_subcommand("generate", "generate the test split of a curated dataset from a checkpoint");
  auto a = std::make_shared<GenArgs>();
  cmd->add_option("--checkpoint", a->checkpoint, "checkpoint (primereach train)")->required();
  cmd->add_option("--dataset", a->dataset, "curated dataset folder")->required();
  cmd->add_option("--out", a->out, "prediction folder to write: <id>.npy and generation.json")->required();
  cmd->add_option("--condition", a->condition,
                  "goal-pose or object-location: the goal of L_opt and the table block (default: the model's)");
  cmd->add_option("--split", a->split, "test, train or all")->capture_default_str();
  cmd->add_option("--method", a->method, "method name recorded in generation.json");
  cmd->add_option("--sampler", a->sampler, "ddpm or ddim (without L_opt)")->capture_default_str();
  cmd->add_option("--steps", a->g.steps, "sampling steps (respaced from 50; 0 = 50)")->capture_default_str();
  cmd->add_option("--guidance", a->g.guidance, "classifier-free guidance scale")->capture_default_str();
  cmd->add_option("--batch", a->g.batch, "sequences per batch")->capture_default_str();
  cmd->add_option("--seed", a->g.seed, "seed of the initial noise")->capture_default_str();
  cmd->add_option("--dno-iters", a->g.dno.iterations, "L_opt iterations (0 = no noise optimisation)")->capture_default_str();
  cmd->add_option("--dno-steps", a->g.dno.steps, "DDIM steps inside the optimisation")->capture_default_str();
  cmd->add_option("--dno-lr", a->g.dno.lr, "initial learning rate")->capture_default_str();
  cmd->add_option("--dno-stop", a->g.dno.stop_distance, "stop a sequence once its goal is within this many metres (0 = never)")
      ->capture_default_str();
  cmd->add_option("--dno-checkpoint", a->g.dno.checkpoint, "recompute each step in the backward pass (less memory)")
      ->capture_default_str();
  cmd->add_option("--device", a->device, "cpu or cuda")->capture_default_str();
  cmd->add_option("--threads", a->threads, "libtorch threads (0 = all cores)");
  cmd->callback([a, &rc] { rc = run_reporting("generate", [&] { return run_generate(*a); }); });
}

}  // namespace pr::model_cli
