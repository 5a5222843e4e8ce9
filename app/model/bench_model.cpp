// primereach bench model — the denoiser's speed at the reference and the small size: ms per
// forward (batch 1 and 32, N frames), s per guided 50-step sample, and s and peak memory per DNO
// iteration and per full L_opt generation.
#include <chrono>
#include <fmt/format.h>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "app/blas_check.hpp"
#include "app/model/commands.hpp"
#include "app/model/common.hpp"
#include "model/dno.hpp"
#include "model/training.hpp"

namespace pr::model_cli {
namespace {

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Peak resident memory since the last reset (Linux VmHWM; reset through clear_refs).
void reset_peak_memory() { std::ofstream("/proc/self/clear_refs") << "5"; }
double peak_memory_mb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  return 0;
}

// Median seconds of `f` over at least `min_runs` calls and about `budget_s` seconds.
template <class F>
double median_seconds(F&& f, int min_runs, double budget_s) {
  f();  // warm-up
  std::vector<double> t;
  const double start = now_s();
  while (static_cast<int>(t.size()) < min_runs || (now_s() - start < budget_s && t.size() < 50)) {
    const double a = now_s();
    f();
    t.push_back(now_s() - a);
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

struct BenchArgs {
  std::vector<std::string> sizes{"reference", "small"};
  std::string json;
  int frames = 150, threads = 0, dno_steps = 10, dno_iters = 40, dno_batch = 8;
  bool quick = false;
};

nlohmann::ordered_json bench_size(const std::string& size, const BenchArgs& a) {
  model::ModelConfig cfg = model::ModelConfig::named(size);
  cfg.condition = model::Condition::object_location;
  model::Tokenizer tok;
  const std::string caption = "The person moves across and picks an object.";
  tok.extend({caption});
  model::TrainingState s =
      model::new_training_state(cfg, tok, torch::zeros({model::kFeatureDim}), torch::ones({model::kFeatureDim}), 1e-4, torch::kCPU);
  model::Denoiser net = s.ema;
  net->eval();
  const model::Schedule sch = model::Schedule::cosine(50);
  const std::int64_t N = a.frames;
  auto conditioning = [&](std::int64_t b) {
    auto tokens = model::tokenize(tok, std::vector<std::string>(b, caption), cfg.max_text_tokens);
    model::Conditioning c;
    torch::NoGradGuard ng;
    c.text = net->encode_text(tokens);
    c.text_pad = tokens.pad;
    c.cond = 0.3 * torch::randn({b, 135});
    c.frame_pad = torch::zeros({b, N}, torch::kBool);
    return c;
  };
  nlohmann::ordered_json r;
  r["denoiser_parameters_m"] = net->denoiser_parameters() / 1e6;
  const double budget = a.quick ? 0.5 : 3.0;
  {
    torch::NoGradGuard ng;
    for (std::int64_t b : {1, 32}) {
      auto c = conditioning(b);
      auto x = torch::randn({b, N, model::kFeatureDim});
      auto t = torch::full({b}, 25, torch::kInt64);
      const double s1 = median_seconds([&] { net->forward(x, t, c); }, 3, budget);
      r[b == 1 ? "forward_b1_ms" : "forward_b32_ms"] = 1000 * s1;
      std::cerr << fmt::format("bench model {}: forward batch {} N {}: {:.1f} ms\n", size, b, N, 1000 * s1);
    }
    auto c = conditioning(1);
    model::Guided g(net, sch, c, 2.5);
    auto z = torch::randn({1, N, model::kFeatureDim});
    const double t0 = now_s();
    model::ddpm_sample(g.fn(), sch, z);
    r["sample_s"] = now_s() - t0;
    std::cerr << fmt::format("bench model {}: guided 50-step sample: {:.2f} s\n", size, r["sample_s"].get<double>());
  }
  // DNO: targets somewhere in front of the start pose; the weights are untrained, so no early stop.
  auto dno_run = [&](std::int64_t b, int steps, int iters) {
    model::DnoTargets t;
    t.goal = model::Condition::object_location;
    t.start_pose = torch::zeros({b, 22, 3});
    t.location = torch::tensor({0.3, 0.9, 0.6}).repeat({b, 1});
    t.lengths = torch::full({b}, N, torch::kInt64);
    t.mean = s.mean;
    t.std = s.std;
    model::DnoOptions o;
    o.iterations = iters;
    o.steps = steps;
    o.warmup = std::min(50, iters);
    reset_peak_memory();
    const double t0 = now_s();
    model::optimise_noise(net, sch, conditioning(b), torch::randn({b, N, model::kFeatureDim}), t, o);
    return std::pair<double, double>{now_s() - t0, peak_memory_mb()};
  };
  {
    auto [s1, mb1] = dno_run(1, a.dno_steps, 1);
    r["dno_steps"] = a.dno_steps;
    r["dno_iter_s"] = s1;
    r["dno_iter_peak_mb"] = mb1;
    std::cerr << fmt::format("bench model {}: one DNO iteration ({} steps, batch 1): {:.2f} s, peak {:.0f} MB\n", size,
                             a.dno_steps, s1, mb1);
    auto [s50, mb50] = dno_run(1, 50, 1);
    r["dno_iter50_s"] = s50;
    r["dno_iter50_peak_mb"] = mb50;
    std::cerr << fmt::format("bench model {}: one DNO iteration (50 steps, batch 1): {:.2f} s, peak {:.0f} MB\n", size, s50, mb50);
    const int iters = a.quick ? 2 : a.dno_iters;
    auto [sf, mbf] = dno_run(a.dno_batch, a.dno_steps, iters);
    r["dno_iters"] = iters;
    r["dno_batch"] = a.dno_batch;
    r["dno_batch_s"] = sf;
    r["dno_full_s"] = sf / a.dno_batch;  // per sequence, optimised together with the rest of its batch
    r["dno_peak_mb"] = mbf;
    std::cerr << fmt::format("bench model {}: L_opt generation, {} iterations × {} steps, {} sequences together: {:.1f} s "
                             "({:.1f} s per sequence), peak {:.0f} MB\n",
                             size, iters, a.dno_steps, a.dno_batch, sf, sf / a.dno_batch, mbf);
  }
  return r;
}

}  // namespace

void add_bench_model(CLI::App& bench, int& rc) {
  auto* cmd = bench.add_subcommand("model", "denoiser speed: forward, guided sample, DNO iteration and generation");
  auto a = std::make_shared<BenchArgs>();
  cmd->add_option("--sizes", a->sizes, "model sizes to measure")->capture_default_str();
  cmd->add_option("--frames", a->frames, "frames per motion (N)")->capture_default_str();
  cmd->add_option("--dno-steps", a->dno_steps, "DDIM steps inside the optimisation")->capture_default_str();
  cmd->add_option("--dno-iters", a->dno_iters, "iterations of the full L_opt generation")->capture_default_str();
  cmd->add_option("--dno-batch", a->dno_batch, "sequences optimised together")->capture_default_str();
  cmd->add_option("--threads", a->threads, "libtorch threads (0 = all cores)");
  cmd->add_flag("--quick", a->quick, "short runs (a smoke test, not figures)");
  cmd->add_option("--json", a->json, "also write the figures as JSON");
  cmd->callback([a, &rc] {
    const BlasCheck blas = warn_if_blas_slow();
    setup_device("cpu", a->threads);
    torch::manual_seed(1);
    nlohmann::ordered_json all;
    for (const auto& size : a->sizes) all[size] = bench_size(size, *a);
    std::cout << fmt::format("\nbench model: N = {} frames, {} libtorch thread(s), BLAS {} ({:.0f} GFLOP/s)\n\n", a->frames,
                             at::get_num_threads(), blas.library, blas.gflops);
    std::cout << "| size | params (M) | forward b1 (ms) | forward b32 (ms) | guided sample (s) | DNO iter, K steps (s) | "
                 "DNO iter, 50 steps (s) | L_opt generation per seq. (s) | peak (MB) |\n|---|---|---|---|---|---|---|---|---|\n";
    for (const auto& [size, r] : all.items())
      std::cout << fmt::format("| {} | {:.2f} | {:.1f} | {:.1f} | {:.2f} | {:.2f} (K={}) | {:.2f} | {:.1f} ({}×{} steps, batch {}) | {:.0f} |\n",
                               size, r["denoiser_parameters_m"].get<double>(), r["forward_b1_ms"].get<double>(),
                               r["forward_b32_ms"].get<double>(), r["sample_s"].get<double>(), r["dno_iter_s"].get<double>(),
                               r["dno_steps"].get<int>(), r["dno_iter50_s"].get<double>(), r["dno_full_s"].get<double>(),
                               r["dno_iters"].get<int>(), r["dno_steps"].get<int>(), r["dno_batch"].get<int>(),
                               r["dno_peak_mb"].get<double>());
    if (!a->json.empty()) std::ofstream(a->json) << all.dump(2) << "\n";
    rc = kOk;
  });
}

}  // namespace pr::model_cli
