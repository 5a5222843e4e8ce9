// primereach generate — motion for a curated dataset's test split from a checkpoint: DDPM (or
// DDIM) sampling with classifier-free guidance, optionally followed by noise optimisation (L_opt).
// Writes PRED/<id>.npy (N, 22, 3), the layout `primereach evaluate --pred` reads, and
// PRED/generation.json with everything that made it.
#include <chrono>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <numeric>
#include <spdlog/spdlog.h>

#include "app/blas_check.hpp"
#include "app/model/commands.hpp"
#include "app/model/common.hpp"
#include "model/generation.hpp"

namespace fs = std::filesystem;

namespace pr::model_cli {

namespace {

struct GenArgs {
  std::string checkpoint, dataset, out, condition, split = "test", method, sampler = "ddpm", device = "cpu";
  std::string wrist = "right";
  model::GenerateOptions g;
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
  a.g.dno.either_wrist = a.wrist == "either";
  const auto items = model::curated_corpus(a.dataset, a.split);
  if (items.empty()) spdlog::warn("generate: no {} sequences with motion in {}", a.split, a.dataset);
  spdlog::info("generate: {} sequences of {} ({} split) with {} (step {}, model condition {}), goal {}, {}{}", items.size(),
               a.dataset, a.split, a.checkpoint, state.step, model::condition_name(model_cond),
               model::condition_name(a.g.goal), a.g.dno.iterations > 0 ? "DDIM + L_opt" : a.sampler,
               a.g.dno.iterations > 0 ? fmt::format(" ({} iterations, {} steps)", a.g.dno.iterations, a.g.dno.steps) : "");
  ProgressBar bar(a.g.dno.iterations > 0 ? "L_opt" : "generate", 1);
  const auto motions = model::generate_motions(state, items, a.g, [&](long done, long total, const std::string& detail) {
    bar.set_total(total);
    bar.update(done, detail);
  });
  bar.finish(fmt::format("{} sequences", items.size()));
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  nlohmann::json info = a.g.to_json();
  info.update({{"method", a.method},
               {"checkpoint", fs::absolute(a.checkpoint).string()},
               {"checkpoint_step", state.step},
               {"checkpoint_stage", state.info.value("stage", "")},
               {"model_condition", model::condition_name(model_cond)},
               {"dataset", fs::absolute(a.dataset).string()},
               {"split", a.split},
               {"seconds", seconds}});
  model::write_predictions(a.out, motions, info);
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
  cmd->add_option("--dno-decorrelation", a->g.dno.decorrelation, "weight of the noise decorrelation term")
      ->capture_default_str();
  cmd->add_option("--dno-jerk", a->g.dno.jerk_weight, "weight α of the max-jerk term")->capture_default_str();
  cmd->add_option("--dno-wrist", a->wrist, "location goal: right (the paper's joint 21) or either (the nearer wrist)")
      ->check(CLI::IsMember({"right", "either"}))
      ->capture_default_str();
  cmd->add_option("--dno-checkpoint", a->g.dno.checkpoint, "recompute each step in the backward pass (less memory)")
      ->capture_default_str();
  cmd->add_option("--device", a->device, "cpu or cuda")->capture_default_str();
  cmd->add_option("--threads", a->threads, "libtorch threads (0 = all cores)");
  cmd->callback([a, &rc] { rc = run_reporting("generate", [&] { return run_generate(*a); }); });
}

}  // namespace pr::model_cli
