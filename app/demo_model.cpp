// The main job's model stage: pretrain on text-motion data, fine-tune on the curated P&R
// sequences, generate the test split with every method of the paper's table, and evaluate them.
// Training and generation run in primereach-model (libtorch), started as child processes.
#include <algorithm>
#include <filesystem>
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <sys/wait.h>
#include <unistd.h>

#include "app/cli.hpp"
#include "app/demo_model.hpp"

namespace fs = std::filesystem;

namespace pr::cli {

int run_model_command(const std::vector<std::string>& args) {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  const std::string bin = (ec ? fs::path(".") : self.parent_path()) / "primereach-model";
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(bin.c_str()));
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  std::string line = "primereach";
  for (const auto& a : args) line += " " + a;
  spdlog::info("demo: {}", line);
  const pid_t pid = fork();
  if (pid < 0) return kSoftware;
  if (pid == 0) {
    execv(bin.c_str(), argv.data());
    std::fprintf(stderr, "primereach: cannot run %s (%s)\n", bin.c_str(), std::strerror(errno));
    _exit(kSoftware);
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return kSoftware;
  return WIFEXITED(status) ? WEXITSTATUS(status) : kSoftware;
}

std::vector<GeneratedMethod> generated_methods(const std::string& out, const std::string& released) {
  const std::string models = out + "/models", pre = models + "/pretrained.pt";
  std::vector<GeneratedMethod> methods{{"mdm-zero-shot", "MDM (zero-shot)", pre, "", false},
                                       {"mdm-fine-tuned", "MDM (fine-tuned)", models + "/finetuned-none.pt", "", false}};
  for (const std::string cond : {"goal-pose", "object-location"}) {
    methods.push_back({"dno-zero-shot-" + cond, "DNO (zero-shot)", pre, cond, true});
    methods.push_back({"pr-" + cond, "P&R w/o L_opt", models + "/finetuned-" + cond + ".pt", cond, false});
    methods.push_back({"pr-lopt-" + cond, "P&R w/ L_opt", models + "/finetuned-" + cond + ".pt", cond, true});
  }
  // The supplementary's condition-injection ablation: CA instead of addition, object location.
  methods.push_back({"pr-ca-object-location", "P&R (CA) w/o L_opt", models + "/finetuned-object-location-ca.pt",
                     "object-location", false});
  if (released.empty()) return methods;
  if (const std::string text = released + "/small-text.pt"; fs::exists(text))
    methods.push_back({"released-mdm-fine-tuned", "MDM (fine-tuned, released)", text, "", false});
  for (const std::string cond : {"goal-pose", "object-location"}) {
    const std::string model = released + "/small-" + cond + ".pt";
    if (!fs::exists(model)) continue;
    methods.push_back({"released-pr-" + cond, "P&R w/o L_opt (released)", model, cond, false});
    methods.push_back({"released-pr-lopt-" + cond, "P&R w/ L_opt (released)", model, cond, true});
  }
  return methods;
}

int run_model_stage(const ModelStageOptions& o) {
  const std::string models = o.out + "/models", preds = o.out + "/predictions", evals = o.out + "/eval";
  fs::create_directories(models);
  const std::string size = o.size, threads = std::to_string(o.threads);
  auto run = [&](std::vector<std::string> args) {
    if (o.threads > 0) {
      args.push_back("--threads");
      args.push_back(threads);
    }
    const int rc = run_model_command(args);
    if (rc != 0) throw std::runtime_error(fmt::format("primereach {} failed (exit {})", args[0], rc));
  };
  // 1. Text pretraining: the bundled BVH with captions, or the curated sequences' own text.
  const std::string pre = models + "/pretrained.pt";
  std::vector<std::string> args{"train", "--out", pre, "--size", size, "--steps", std::to_string(o.pretrain_steps),
                                "--batch", std::to_string(o.pretrain_batch), "--max-frames", std::to_string(o.pretrain_frames),
                                "--lr", fmt::format("{}", o.pretrain_lr), "--seed", std::to_string(o.seed)};
  if (!o.bvh.empty()) {
    args.push_back("--bvh");
    args.insert(args.end(), o.bvh.begin(), o.bvh.end());
  } else {
    spdlog::warn("demo: no BVH corpus: pretraining on the curated training sequences and their captions");
    args.push_back("--dataset");
    args.insert(args.end(), o.train_datasets.begin(), o.train_datasets.end());
  }
  run(args);
  // 2. Fine-tuning: text only (MDM fine-tuned), goal pose and object location (P&R), and object
  // location with the CA injection (the ablation's row).
  struct FineTune {
    std::string condition, injection, file;
  };
  for (const FineTune& f : {FineTune{"none", "add", "finetuned-none.pt"}, FineTune{"goal-pose", "add", "finetuned-goal-pose.pt"},
                            FineTune{"object-location", "add", "finetuned-object-location.pt"},
                            FineTune{"object-location", "ca", "finetuned-object-location-ca.pt"}}) {
    std::vector<std::string> a{"train", "--init", pre, "--condition", f.condition, "--injection", f.injection, "--out",
                               models + "/" + f.file, "--steps", std::to_string(o.finetune_steps), "--batch",
                               std::to_string(o.finetune_batch), "--lr", fmt::format("{}", o.finetune_lr), "--seed",
                               std::to_string(o.seed)};
    a.push_back("--dataset");
    a.insert(a.end(), o.train_datasets.begin(), o.train_datasets.end());
    run(a);
  }
  // 3. Generation of the test split, one folder per method.
  const std::vector<GeneratedMethod> methods = generated_methods(o.out, o.released);
  if (std::none_of(methods.begin(), methods.end(), [](const GeneratedMethod& m) { return m.slug.rfind("released-", 0) == 0; }))
    spdlog::info("demo: no released models in {} (scripts/train-release.sh makes them)", o.released);
  for (const GeneratedMethod& m : methods) {
    std::vector<std::string> a{"generate", "--checkpoint", m.checkpoint, "--dataset", o.eval_dataset, "--out",
                               preds + "/" + m.slug, "--method", m.name, "--seed", std::to_string(o.seed), "--batch",
                               std::to_string(o.generate_batch)};
    if (!m.condition.empty()) {
      a.push_back("--condition");
      a.push_back(m.condition);
    }
    if (m.dno) {
      for (const std::string& s : {std::string("--dno-iters"), std::to_string(o.dno_iters), std::string("--dno-steps"),
                                   std::to_string(o.dno_steps), std::string("--dno-stop"), fmt::format("{}", o.dno_stop),
                                   std::string("--dno-lr"), fmt::format("{}", o.dno_lr), std::string("--dno-jerk"),
                                   fmt::format("{}", o.dno_jerk), std::string("--dno-wrist"), o.dno_wrist,
                                   std::string("--dno-checkpoint"), std::string(o.dno_checkpoint ? "1" : "0")})
        a.push_back(s);
    }
    run(a);
  }
  // 4. Evaluation: each method alone (eval/<method>/metrics.json), then all of them in one table.
  std::vector<Prediction> all;
  for (const GeneratedMethod& m : methods) {
    std::vector<Prediction> mine;
    for (const std::string cond : {"goal-pose", "object-location"})
      if (m.condition.empty() || m.condition == cond) mine.push_back({preds + "/" + m.slug, m.name, cond});
    all.insert(all.end(), mine.begin(), mine.end());
    if (evaluate_dataset(o.eval_dataset, evals + "/" + m.slug, "test", mine) != kOk)
      throw std::runtime_error("evaluating " + m.slug + " failed");
  }
  std::cout << fmt::format("\nGeneration on the test split of {} — every method, ground truth and Static "
                           "(the table is also in {}/all/table.{{md,csv,tex}})\n\n",
                           fs::path(o.eval_dataset).filename().string(), evals)
            << std::flush;
  return evaluate_dataset(o.eval_dataset, evals + "/all", "test", all);
}

}  // namespace pr::cli
