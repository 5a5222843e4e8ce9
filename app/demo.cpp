// primereach demo — the main job, as far as the landed work reaches: generate recordings, curate
// them and, when the data path is there, the bundled real samples and mocap; print Table 1.
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "app/blas_check.hpp"
#include "app/cli.hpp"
#include "app/curation_graph.hpp"
#include "app/demo_model.hpp"
#include "app/demo_view.hpp"
#include "graphs/runner.hpp"
#include "nodes/sim/scenario.hpp"

namespace fs = std::filesystem;

namespace pr::cli {
namespace {

struct Job {
  std::string name, format;
  std::vector<std::string> paths;
  std::string gaze_out;
};

std::string cell(const nlohmann::json& m) {
  if (m["n"].get<int>() == 0) return "--";
  return fmt::format("{:.2f} ± {:.2f}", m["mean"].get<double>(), m["std"].get<double>());
}

}  // namespace

void add_demo(CLI::App& app, int& rc) {
  auto* cmd = app.add_subcommand("demo", "the main job: generate and curate recordings (and the bundled data), print Table 1");
  struct Opts {
    std::string out = "runs/demo";
    std::string data = default_data_dir();
    int recordings = 3, objects = 12, threads = 0;
    double minutes = 4;
    bool no_model = false;
    ModelStageOptions model;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--out", o->out, "output folder")->capture_default_str();
  cmd->add_option("--data", o->data, "data path (real samples and mocap, used when present)")->capture_default_str();
  cmd->add_option("--recordings", o->recordings, "generated recordings")->capture_default_str();
  cmd->add_option("--minutes", o->minutes, "length of each generated recording")->capture_default_str();
  cmd->add_option("--objects", o->objects, "objects per generated recording")->capture_default_str();
  cmd->add_option("--threads", o->threads, "worker threads (0 = all cores)");
  cmd->add_flag("--no-model", o->no_model, "curate and evaluate the ground truth only (no training or generation)");
  cmd->add_option("--size", o->model.size, "model size: small, tiny or reference")->capture_default_str();
  cmd->add_option("--pretrain-steps", o->model.pretrain_steps, "text pretraining steps")->capture_default_str();
  cmd->add_option("--finetune-steps", o->model.finetune_steps, "fine-tuning steps per condition")->capture_default_str();
  cmd->add_option("--dno-iters", o->model.dno_iters, "L_opt iterations (at most; a sequence stops at its goal)")->capture_default_str();
  cmd->add_option("--dno-steps", o->model.dno_steps, "DDIM steps inside L_opt")->capture_default_str();
  cmd->add_option("--dno-jerk", o->model.dno_jerk, "weight of L_opt's max-jerk term (the paper: 0.5)")->capture_default_str();
  cmd->add_option("--dno-wrist", o->model.dno_wrist, "L_opt's location goal: right (the paper) or either")
      ->check(CLI::IsMember({"right", "either"}))
      ->capture_default_str();
  cmd->add_option("--seed", o->model.seed, "seed of training and generation")->capture_default_str();
  cmd->add_option("--released", o->model.released,
                  "folder of released models (small-text.pt, small-goal-pose.pt, small-object-location.pt) evaluated "
                  "beside the ones the demo trains, when present")
      ->capture_default_str();
  cmd->callback([o, &rc] {
    auto t0 = std::chrono::steady_clock::now();
    warn_if_blas_slow();
    fs::create_directories(o->out);
    std::vector<Job> jobs;
    // 1. Recordings the project generates itself (ADT format, known ground truth).
    Job gen{"generated", "adt", {}, ""};
    for (int i = 0; i < o->recordings; ++i) {
      sim::ScenarioOptions s;
      s.out_dir = fmt::format("{}/recordings/scene-{}", o->out, i + 1);
      s.duration_s = o->minutes * 60;
      s.objects = o->objects;
      s.seed = static_cast<std::uint64_t>(i + 1);
      auto sum = sim::write_scenario(s);
      spdlog::info("demo: generated {} ({} events, {} gaze samples)", s.out_dir, sum.events.size(), sum.gaze_samples);
      gen.paths.push_back(s.out_dir);
    }
    jobs.push_back(gen);
    // 2. The bundled real data, when it is there.
    const std::string d = o->data;
    if (fs::exists(d + "/README.md")) {
      jobs.push_back({"adt", "adt", {d + "/aria/adt_test"}, o->out + "/gaze/adt_test.csv"});
      jobs.push_back({"hot3d", "hot3d", {d + "/hot3d/P0003_c701bd11"}, o->out + "/gaze/hot3d_P0003.csv"});
      jobs.push_back({"mps", "mps", {d + "/aria/mps_sample"}, o->out + "/gaze/mps_sample.csv"});
      jobs.push_back({"hdepic", "hdepic", {d + "/hd-epic"}, ""});
      jobs.push_back({"mocap", "bvh", {d + "/mocap/bandai/dataset-1/data", d + "/mocap/cmu"}, ""});
    } else {
      spdlog::warn("demo: no data at {} — curating generated recordings only", d);
    }
    std::string table =
        "| Dataset | #P&R seq. | train/test | Sequence duration (s) | Prime gap (s) | Body movement (m) | Hand movement (m) | "
        "no motion | discarded | errors |\n|---|---|---|---|---|---|---|---|---|---|\n";
    int failures = 0;
    struct Curated {
      std::string name, dir;
      nlohmann::json stats;
    };
    std::vector<Curated> evaluations;
    for (const auto& j : jobs) {
      CurateOptions c;
      c.format = j.format;
      c.paths = j.paths;
      c.out = o->out + "/datasets/" + j.name;
      c.gaze_out = j.gaze_out;
      spdlog::info("demo: curating {} ({} input{})", j.name, j.paths.size(), j.paths.size() == 1 ? "" : "s");
      RunOptions opt;
      opt.threads = o->threads;
      opt.progress_interval_s = 2;
      try {
        GraphSpec g = curation_graph(c);
        for (auto& n : g.nodes)
          if (n.type == "dataset_writer") n.params.set("print", "false");
        RunStats s = run_graph(g, opt);
        auto stats = nlohmann::json::parse(std::ifstream(c.out + "/stats.json"));
        for (const auto& [ds, m] : stats["datasets"].items()) {
          if (ds == "all") continue;
          table += fmt::format("| {} | {} | {}/{} | {} | {} | {} | {} | {} | {} | {} |\n", ds, m["sequences"].get<int>(),
                               m["train"].get<int>(), m["test"].get<int>(), cell(m["duration_s"]), cell(m["prime_gap_s"]),
                               cell(m["body_movement_m"]), cell(m["hand_movement_m"]), m["no_motion"].get<int>(),
                               m["discarded"].get<int>(), s.errors);
        }
        if (stats["datasets"].size() <= 1)  // nothing curated: still show the row
          table += fmt::format("| {} | 0 | 0/0 | -- | -- | -- | -- | 0 | {} | {} |\n", j.name, s.discarded, s.errors);
        evaluations.push_back({j.name, c.out, stats});
      } catch (const std::exception& e) {
        spdlog::error("demo: {}: {}", j.name, e.what());
        ++failures;
      }
    }
    std::cout << "\nPrime & Reach sequences curated (mean ± std; paper Table 1 columns)\n\n" << table;
    std::ofstream(o->out + "/table1.md") << table;
    // Evaluation of what was curated: the ground truth (the ceiling of each metric) and the Static
    // baseline, on the test split — or on every sequence where one recording made it all train.
    std::cout << "\nEvaluation (metrics.md): ground truth and the Static baseline\n\n" << std::flush;
    for (const Curated& c : evaluations) {
      const auto& all = c.stats["datasets"]["all"];
      if (!all.is_object() || all["sequences"].get<int>() == all["no_motion"].get<int>()) continue;  // no motion
      const std::string split = all["test"].get<int>() > 0 ? "test" : "all";
      if (split == "all") std::cout << fmt::format("({}: one recording, no test split: every sequence)\n", c.name);
      if (evaluate_dataset(c.dir, o->out + "/evaluation/" + c.name, split) != kOk) ++failures;
    }
    // The model: pretrain, fine-tune on every curated training split with motion, generate and
    // evaluate the generated recordings' test split (the only dataset here with a real one).
    if (!o->no_model && failures == 0) {
      ModelStageOptions m = o->model;
      m.out = o->out;
      m.threads = o->threads;
      m.eval_dataset = o->out + "/datasets/generated";
      for (const Curated& c : evaluations) {
        const auto& all = c.stats["datasets"]["all"];
        if (all.is_object() && all["train"].get<int>() > 0 && all["sequences"].get<int>() > all["no_motion"].get<int>())
          m.train_datasets.push_back(c.dir);
      }
      if (fs::exists(d + "/mocap/bandai/dataset-1/data")) m.bvh = {d + "/mocap/bandai/dataset-1/data", d + "/mocap/cmu"};
      try {
        if (run_model_stage(m) != kOk) ++failures;
      } catch (const std::exception& e) {
        spdlog::error("demo: {}", e.what());
        ++failures;
      }
    }
    // What people look at: the viewer page of the generated recordings (with every generated method
    // once the model stage ran) and renders of a few test sequences, ground truth vs P&R vs MDM;
    // a page for each other curated dataset with motion.
    const bool with_model = !o->no_model && failures == 0;
    DemoViewOptions views;
    views.dataset = o->out + "/datasets/generated";
    views.page = o->out + "/view.html";
    views.renders = o->out + "/renders";
    if (with_model) {
      views.split = "test";  // the split that was generated
      for (const GeneratedMethod& g : generated_methods(o->out, o->model.released)) {
        const ShownMethod shown{o->out + "/predictions/" + g.slug,
                                g.condition.empty() ? g.name : fmt::format("{} ({})", g.name, g.condition)};
        views.methods.push_back(shown);
        if (g.slug == "pr-lopt-object-location" || g.slug == "mdm-fine-tuned") views.render_methods.push_back(shown);
      }
      std::reverse(views.render_methods.begin(), views.render_methods.end());  // ground truth, P&R, MDM
    }
    if (write_demo_views(views) != 0) ++failures;
    for (const Curated& c : evaluations) {
      const auto& all = c.stats["datasets"]["all"];
      if (c.name == "generated" || !all.is_object() || all["sequences"].get<int>() == all["no_motion"].get<int>()) continue;
      DemoViewOptions other;
      other.dataset = c.dir;
      other.page = o->out + "/views/" + c.name + ".html";
      fs::create_directories(o->out + "/views");
      if (write_demo_views(other) != 0) ++failures;
    }
    std::cout << fmt::format("\ndatasets under {0}/datasets, Table 1 in {0}/table1.md, evaluations under {0}/evaluation{2}; "
                             "open {0}/view.html in a browser (renders under {0}/renders) ({1:.1f} s)\n",
                             o->out, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(),
                             o->no_model ? "" : fmt::format(", models under {0}/models, predictions under {0}/predictions, "
                                                            "their evaluations under {0}/eval", o->out));
    rc = failures ? kSoftware : kOk;
  });
}

}  // namespace pr::cli
