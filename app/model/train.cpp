// primereach train — text pretraining on a text-motion corpus, fine-tuning a pretrained
// checkpoint on curated P&R datasets, and resuming either (diffusion-model.md §6).
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <optional>
#include <spdlog/spdlog.h>

#include "app/blas_check.hpp"
#include "app/model/commands.hpp"
#include "app/model/common.hpp"
#include "model/training.hpp"
#include "nodes/io/atomic_file.hpp"

namespace fs = std::filesystem;

namespace pr::model_cli {
namespace {

struct TrainArgs {
  std::string out, init, resume, condition = "none", size = "small", device = "cpu", injection = "add";
  std::vector<std::string> bvh, datasets;
  std::optional<int> steps, batch, max_frames, checkpoint_every;
  std::optional<double> lr, ema, p_uncond, velocity_loss, foot_loss;
  std::optional<bool> joint_loss, time_to_arrival, renormalise;
  std::uint64_t seed = 1;
  int threads = 0;
};

// The corpus a stage trains on, from the sources it names.
std::vector<model::MotionItem> load_corpus(const nlohmann::json& sources) {
  std::vector<model::MotionItem> items;
  const auto bvh = sources.value("bvh", std::vector<std::string>{});
  if (!bvh.empty()) {
    int skipped = 0;
    items = model::bvh_corpus(bvh, &skipped);
    spdlog::info("train: {} BVH clips ({} skipped)", items.size(), skipped);
  }
  for (const std::string& d : sources.value("datasets", std::vector<std::string>{})) {
    auto more = model::curated_corpus(d, "train");
    spdlog::info("train: {} training sequences with motion from {}", more.size(), d);
    items.insert(items.end(), std::make_move_iterator(more.begin()), std::make_move_iterator(more.end()));
  }
  return items;
}

model::TrainOptions options_from(const nlohmann::json& j) {
  model::TrainOptions o;
  o.steps = j.at("steps");
  o.batch = j.at("batch");
  o.lr = j.at("lr");
  o.ema = j.at("ema");
  o.ema_warmup = j.at("ema_warmup");
  o.p_uncond = j.at("p_uncond");
  o.joint_loss = j.at("joint_loss");
  o.velocity_loss = j.value("velocity_loss", 0.0);  // absent in checkpoints from before these losses
  o.foot_loss = j.value("foot_loss", 0.0);
  o.max_frames = j.at("max_frames");
  o.random_crop = j.at("random_crop");
  o.seed = j.at("seed");
  return o;
}

int run_train(const TrainArgs& a) {
  warn_if_blas_slow();
  const torch::Device device = setup_device(a.device, a.threads);
  model::TrainingState state;
  model::TrainOptions o;
  nlohmann::json sources;
  std::string stage;
  if (!a.resume.empty()) {
    state = model::load_checkpoint(a.resume, device);
    if (state.ema_only)
      throw std::runtime_error(a.resume + ": a released (EMA-only) checkpoint has no optimiser state to resume from; "
                               "fine-tune from it with --init");
    o = options_from(state.info.at("options"));
    sources = state.info.at("sources");
    stage = state.info.at("stage");
    if (a.steps) o.steps = *a.steps;
    spdlog::info("train: resuming {} ({}) at step {} of {}", a.resume, stage, state.step, o.steps);
  } else {
    const bool fine_tune = !a.init.empty();
    stage = fine_tune ? "finetune" : "pretrain";
    sources = {{"bvh", a.bvh}, {"datasets", a.datasets}};
    // The paper's settings per stage (lr 1e-4 / 5e-5, L_joint when fine-tuning), scaled-down defaults
    // for steps and batch.
    o.steps = a.steps.value_or(2000);
    o.batch = a.batch.value_or(64);
    o.lr = a.lr.value_or(fine_tune ? 5e-5 : 1e-4);
    o.ema = a.ema.value_or(0.9999);
    o.p_uncond = a.p_uncond.value_or(0.2);
    o.joint_loss = a.joint_loss.value_or(fine_tune);
    o.velocity_loss = a.velocity_loss.value_or(0);
    o.foot_loss = a.foot_loss.value_or(0);
    o.max_frames = a.max_frames.value_or(fine_tune ? 256 : 150);
    o.random_crop = !fine_tune;
    o.seed = a.seed;
  }
  const auto items = load_corpus(sources);
  if (items.empty()) throw std::runtime_error("nothing to train on: give --bvh files or --dataset folders with motion");
  if (a.resume.empty()) {
    std::vector<std::string> captions;
    for (const auto& m : items) captions.push_back(m.caption);
    if (!a.init.empty()) {
      const model::TrainingState pre = model::load_checkpoint(a.init, device);
      const auto condition = model::condition_from_name(a.condition);
      state = model::fine_tuning_state(pre, condition, captions, o.lr, o.seed,
                                       a.time_to_arrival.value_or(condition != model::Condition::none),
                                       model::injection_from_name(a.injection));
      state.info["parent_checkpoint"] = fs::absolute(a.init).string();
      // The pretraining corpus (BVH) and the curated sequences differ in body size and motion, so
      // the pretrained statistics put the new data far from N(0, 1); the model trains much faster in
      // the fine-tuning data's own statistics (README: deviations).
      if (a.renormalise.value_or(true)) {
        auto [mean, std] = model::feature_statistics(items);
        state.mean = mean.to(device);
        state.std = std.to(device);
      }
      state.info["normalisation"] = a.renormalise.value_or(true) ? "fine-tuning data" : "pretrained";
    } else {
      model::ModelConfig cfg = model::ModelConfig::named(a.size);
      cfg.condition = model::condition_from_name(a.condition);
      cfg.time_to_arrival = a.time_to_arrival.value_or(cfg.condition != model::Condition::none);
      cfg.injection = model::injection_from_name(a.injection);
      model::Tokenizer tok;
      tok.extend(captions);
      auto [mean, std] = model::feature_statistics(items);
      state = model::new_training_state(cfg, tok, mean, std, o.lr, device, o.seed);
    }
    state.info["stage"] = stage;
    state.info["options"] = o.to_json();
    state.info["sources"] = sources;
    state.info["size"] = a.size;
    state.info["history"] = nlohmann::json::array();
  }
  if (state.info.contains("options")) state.info["options"]["steps"] = o.steps;
  state.info["corpus"] = {{"motions", items.size()}};
  const model::Schedule schedule = model::Schedule::cosine(50);
  spdlog::info("train: {} of a {} model ({:.2f} M denoiser parameters, condition {}) on {} motions, batch {}, lr {}, "
               "{} steps, seed {}, {} thread(s)",
               stage, state.info.value("size", "?"), state.model->denoiser_parameters() / 1e6,
               model::condition_name(state.config.condition), items.size(), o.batch, o.lr, o.steps, o.seed,
               at::get_num_threads());
  const int every = a.checkpoint_every.value_or(std::max(100, o.steps / 10));
  ProgressBar bar("train", o.steps);
  double avg = 0;
  int avg_n = 0;
  for (; state.step < o.steps;) {
    const model::StepLoss l = model::train_step(state, items, o, schedule);
    if (!std::isfinite(l.total)) throw std::runtime_error(fmt::format("the loss is not finite at step {}", state.step));
    avg = avg_n == 0 ? l.total : 0.98 * avg + 0.02 * l.total;
    ++avg_n;
    if (state.step % 50 == 0 || state.step == o.steps)
      state.info["history"].push_back({{"step", state.step},
                                       {"loss", avg},
                                       {"simple", l.simple},
                                       {"joint", l.joint},
                                       {"velocity", l.velocity},
                                       {"foot", l.foot}});
    bar.update(state.step, fmt::format("loss {:.4f}", avg));
    if (state.step % every == 0 && state.step < o.steps) model::save_checkpoint(a.out, state);
  }
  bar.finish(fmt::format("loss {:.4f}", avg));
  model::save_checkpoint(a.out, state);
  // The loss curve as CSV beside the checkpoint.
  std::string csv = "step,loss,simple,joint,velocity,foot\n";
  for (const auto& h : state.info["history"])
    csv += fmt::format("{},{},{},{},{},{}\n", h["step"].get<long>(), h["loss"].get<double>(), h["simple"].get<double>(),
                       h["joint"].get<double>(), h.value("velocity", 0.0), h.value("foot", 0.0));
  write_file_atomic(a.out + ".loss.csv", csv);
  spdlog::info("train: wrote {} (step {}) and {}.loss.csv", a.out, state.step, a.out);
  return kOk;
}

}  // namespace

void add_train(CLI::App& app, int& rc) {
  auto* cmd = app.add_subcommand("train", "pretrain on text-motion data, fine-tune on a curated P&R dataset, or resume");
  auto a = std::make_shared<TrainArgs>();
  cmd->add_option("--out", a->out, "checkpoint to write")->required();
  cmd->add_option("--bvh", a->bvh, "BVH files or folders: the text-motion pretraining corpus");
  cmd->add_option("--dataset", a->datasets, "curated dataset folders (their train split)");
  cmd->add_option("--init", a->init, "fine-tune from this (pretrained) checkpoint");
  cmd->add_option("--resume", a->resume, "continue this checkpoint's run (same corpus and options)");
  cmd->add_option("--condition", a->condition, "none, goal-pose or object-location")->capture_default_str();
  cmd->add_option("--size", a->size, "model size for pretraining: small, reference or tiny")->capture_default_str();
  cmd->add_option("--steps", a->steps, "total optimisation steps (default 2000)");
  cmd->add_option("--batch", a->batch, "batch size (default 64)");
  cmd->add_option("--lr", a->lr, "AdamW learning rate (default 1e-4 pretraining, 5e-5 fine-tuning)");
  cmd->add_option("--ema", a->ema, "EMA decay (default 0.9999, warmed up)");
  cmd->add_option("--p-uncond", a->p_uncond, "probability of dropping the text (default 0.2)");
  cmd->add_option("--joint-loss", a->joint_loss, "add L_joint (default: when fine-tuning)");
  cmd->add_option("--velocity-loss", a->velocity_loss,
                  "weight λ_vel of MDM's velocity loss on the joints' frame-to-frame displacements (default 0: off)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--foot-loss", a->foot_loss,
                  "weight λ_foot of MDM's foot-contact loss: planted feet of the ground truth stay still (default 0: off)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--time-to-arrival", a->time_to_arrival,
                  "fine-tuning: add the frames-to-the-end embedding (default: with a P&R condition; a deviation, README)");
  cmd->add_option("--injection", a->injection,
                  "how the P&R condition reaches the memory: add (the paper) or ca (the supplementary's "
                  "cross-attention ablation)")
      ->check(CLI::IsMember({"add", "ca"}))
      ->capture_default_str();
  cmd->add_option("--renormalise", a->renormalise,
                  "fine-tuning: normalise with the fine-tuning data's statistics, not the pretrained ones (default true)");
  cmd->add_option("--max-frames", a->max_frames, "frames per motion (default 150 pretraining, 256 fine-tuning)");
  cmd->add_option("--checkpoint-every", a->checkpoint_every, "write the checkpoint every K steps");
  cmd->add_option("--seed", a->seed, "seed of initialisation and every step")->capture_default_str();
  cmd->add_option("--device", a->device, "cpu or cuda")->capture_default_str();
  cmd->add_option("--threads", a->threads, "libtorch threads (0 = all cores)");
  cmd->callback([a, &rc] {
    if (!a->init.empty() && !a->resume.empty()) {
      spdlog::error("train: give --init or --resume, not both");
      rc = kUsage;
      return;
    }
    rc = run_reporting("train", [&] { return run_train(*a); });
  });
}

void add_release(CLI::App& app, int& rc) {
  struct Args {
    std::string checkpoint, out;
    std::vector<std::string> notes;
  };
  auto a = std::make_shared<Args>();
  auto* cmd = app.add_subcommand(
      "release", "write a model to publish: a checkpoint's EMA weights, config, tokenizer, statistics and "
                 "provenance, without the optimiser state");
  cmd->add_option("checkpoint", a->checkpoint, "checkpoint that train wrote")->required();
  cmd->add_option("--out", a->out, "released checkpoint to write (and its provenance, OUT with .json)")->required();
  cmd->add_option("--note", a->notes, "KEY=VALUE added to its provenance (info.release), e.g. corpus_sha256=...");
  cmd->callback([a, &rc] {
    rc = run_reporting("release", [&] {
      model::TrainingState s = model::load_checkpoint(a->checkpoint);
      nlohmann::json release = {{"from", fs::absolute(a->checkpoint).string()}, {"step", s.step}};
      for (const std::string& n : a->notes) {
        const auto eq = n.find('=');
        if (eq == std::string::npos || eq == 0) throw std::invalid_argument("--note " + n + ": expected KEY=VALUE");
        release[n.substr(0, eq)] = n.substr(eq + 1);
      }
      s.info["release"] = release;
      model::save_checkpoint(a->out, s, /*ema_only=*/true);
      // Beside it, its provenance for people and scripts: OUT with .json for its extension.
      const nlohmann::json provenance = {{"model", fs::path(a->out).filename().string()},
                                         {"step", s.step},
                                         {"config", s.config.to_json()},
                                         {"info", s.info}};
      write_file_atomic(fs::path(a->out).replace_extension(".json").string(), provenance.dump(2) + "\n");
      spdlog::info("release: {} (step {}, EMA weights only) → {} ({:.1f} MB)", a->checkpoint, s.step, a->out,
                   fs::file_size(a->out) / 1e6);
      return kOk;
    });
  });
}

}  // namespace pr::model_cli
