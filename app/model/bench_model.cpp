// primereach bench model — the denoiser's speed at the reference and the small size: ms per
// forward (batch 1 and 32, N frames), s per guided 50-step sample, s and peak memory per DNO
// iteration and per full L_opt generation, and s per training step (batch 64, L_simple + L_joint).
//
// `--compare OTHER` runs another build's `bench model` and this one's alternately, A B A B, as
// child processes with the same options, and prints each figure's medians and the ratio B / A
// (B = this build), with the largest difference between the two builds' guided samples from the
// same seed. Figures of different runs of this machine vary by up to 50 %: only ratios measured
// side by side mean anything (docs/benchmarks.md).
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include "app/blas_check.hpp"
#include "app/model/commands.hpp"
#include "app/model/common.hpp"
#include "model/dno.hpp"
#include "model/fast_ops.hpp"
#include "model/training.hpp"
#include "nodes/io/npy.hpp"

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
  std::string json, motion_out, compare;
  int frames = 150, threads = 0, dno_steps = 10, dno_iters = 40, dno_batch = 8;
  int train_batch = 64, train_frames = 196, rounds = 2;
  bool quick = false;
  // Which parts run (--only): all by default; one alone is what a profiler wants (docs/benchmarks.md).
  static inline const std::vector<std::string> kEveryPart{"forward", "sample", "dno", "train"};
  std::vector<std::string> only = kEveryPart;
  bool runs(const char* part) const { return std::find(only.begin(), only.end(), part) != only.end(); }
};

// A fine-tuning corpus of smooth random motions, train_frames + 1 frames each (the features
// of a sequence hold one frame more than its joints): timing needs shapes, not meaning.
std::vector<model::MotionItem> bench_corpus(int n, int frames) {
  torch::manual_seed(7);
  std::vector<model::MotionItem> items;
  for (int i = 0; i < n; ++i) {
    model::MotionItem m;
    m.id = "bench" + std::to_string(i);
    m.caption = "The person moves across and picks an object.";
    auto ramp = torch::linspace(0, 1, frames + 1).unsqueeze(1) * torch::randn({1, model::kFeatureDim});
    m.features = (0.1 * ramp + 0.05 * torch::randn({frames + 1, model::kFeatureDim})).to(torch::kFloat32);
    m.conditions = 0.3 * torch::randn({201});
    items.push_back(m);
  }
  return items;
}

// The sgemm behind every linear layer, oneDNN's against the process's BLAS, on this size's shapes:
// y [M, out] = x [M, in] · Wᵀ for the fused QKV, the d×d and the two feed-forward layers, with M
// the frames of one motion, of a guided pair, of batch 32 and of a training batch.
nlohmann::ordered_json bench_gemm(const model::ModelConfig& cfg, const BenchArgs& a) {
  const std::int64_t d = cfg.latent, ff = cfg.ff, n = a.frames;
  const std::vector<std::pair<std::string, std::array<std::int64_t, 2>>> layers = {
      {"qkv", {3 * d, d}}, {"d×d", {d, d}}, {"ff1", {ff, d}}, {"ff2", {d, ff}}};
  const std::vector<std::pair<std::string, std::int64_t>> rows = {
      {"b1", n}, {"guided b1", 2 * n}, {"b32", 32 * n}, {"training", std::int64_t{a.train_batch} * a.train_frames}};
  nlohmann::ordered_json out = nlohmann::json::array();
  for (const auto& [row_name, m] : rows)
    for (const auto& [layer, nk] : layers) {
      // Plain copies, not structured bindings: clang 14 cannot capture those in the lambda below.
      const std::int64_t M = m, N = nk[0], K = nk[1];
      auto x = torch::randn({M, K}), w = torch::randn({N, K});
      auto y = torch::empty({M, N});
      nlohmann::ordered_json r = {{"rows", row_name}, {"layer", layer}, {"M", M}, {"N", N}, {"K", K}};
      for (const char* backend : {"onednn", "blas"}) {
        const auto product = [&] {
          model::sgemm_with(backend, false, true, M, N, K, x.data_ptr<float>(), K, w.data_ptr<float>(), K,
                            y.data_ptr<float>(), N);
        };
        try {
          product();
        } catch (const std::invalid_argument&) {
          continue;  // no BLAS sgemm_ in this process
        }
        r[std::string(backend) + "_gflops"] = 2.0 * M * N * K / median_seconds(product, 3, a.quick ? 0.05 : 0.3) / 1e9;
      }
      std::cerr << fmt::format("bench model gemm: {} {} [{} × {}] · [{} × {}]ᵀ: oneDNN {:.0f} GFLOP/s, BLAS {} GFLOP/s\n",
                               row_name, layer, M, K, N, K, r["onednn_gflops"].get<double>(),
                               r.contains("blas_gflops") ? fmt::format("{:.0f}", r["blas_gflops"].get<double>()) : "—");
      out.push_back(r);
    }
  return out;
}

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
  if (a.runs("gemm")) r["gemm"] = bench_gemm(cfg, a);
  const double budget = a.quick ? 0.5 : 3.0;
  if (a.runs("forward")) {
    torch::NoGradGuard ng;
    for (std::int64_t b : {1, 32}) {
      auto c = conditioning(b);
      auto x = torch::randn({b, N, model::kFeatureDim});
      auto t = torch::full({b}, 25, torch::kInt64);
      const double s1 = median_seconds([&] { net->forward(x, t, c); }, 3, budget);
      r[b == 1 ? "forward_b1_ms" : "forward_b32_ms"] = 1000 * s1;
      std::cerr << fmt::format("bench model {}: forward batch {} N {}: {:.1f} ms\n", size, b, N, 1000 * s1);
    }
  }
  if (a.runs("sample")) {
    torch::NoGradGuard ng;
    torch::manual_seed(11);  // the same noise in every build: --motion-out compares the motions
    auto c = conditioning(1);
    model::Guided g(net, sch, c, 2.5);
    auto z = torch::randn({1, N, model::kFeatureDim});
    const double t0 = now_s();
    const torch::Tensor motion = model::ddpm_sample(g.fn(), sch, z).contiguous();
    r["sample_s"] = now_s() - t0;
    std::cerr << fmt::format("bench model {}: guided 50-step sample: {:.2f} s\n", size, r["sample_s"].get<double>());
    if (!a.motion_out.empty()) {
      const std::string path = a.motion_out + "." + size + ".npy";
      write_npy_f32(path, {static_cast<std::size_t>(N), static_cast<std::size_t>(model::kFeatureDim)}, motion.data_ptr<float>());
      r["motion_npy"] = path;
    }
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
  if (a.runs("dno")) {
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
  if (a.runs("train")) {
    // Last, as it changes the weights. One optimisation step as fine-tuning takes it: batch 64
    // whole sequences of N ≤ 196 frames, L_simple + L_joint through g, AdamW, the EMA update.
    const int batch = a.quick ? 8 : a.train_batch;
    const auto items = bench_corpus(batch, a.train_frames);
    model::TrainOptions o;
    o.batch = batch;
    o.max_frames = a.train_frames;
    o.random_crop = false;
    o.joint_loss = true;
    o.seed = 5;
    const double s1 = median_seconds([&] { model::train_step(s, items, o, sch); }, a.quick ? 1 : 3, a.quick ? 0.5 : 10.0);
    r["train_batch"] = batch;
    r["train_frames"] = a.train_frames;
    r["train_step_s"] = s1;
    std::cerr << fmt::format("bench model {}: training step, batch {} × {} frames, L_simple + L_joint: {:.2f} s\n", size,
                             batch, a.train_frames, s1);
  }
  return r;
}

// The figures --compare puts side by side (a build that lacks one shows "—").
const std::vector<std::pair<const char*, const char*>> kCompared = {
    {"forward_b1_ms", "forward b1 (ms)"},       {"forward_b32_ms", "forward b32 (ms)"},
    {"sample_s", "guided 50-step sample (s)"},   {"dno_iter_s", "L_opt iteration, K steps (s)"},
    {"dno_iter50_s", "L_opt iteration, 50 steps (s)"}, {"dno_full_s", "L_opt generation per seq. (s)"},
    {"train_step_s", "training step (s)"}};

std::string quoted(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

double median_of(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? std::nan("") : v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

// The options a build's `bench model` knows (an older build may lack the newer ones).
std::string bench_help(const std::string& bin) {
  std::string out;
  if (FILE* f = ::popen((quoted(bin) + " bench model --help 2>/dev/null").c_str(), "r")) {
    char buf[4096];
    while (std::size_t n = std::fread(buf, 1, sizeof buf, f)) out.append(buf, n);
    ::pclose(f);
  }
  return out;
}

// This binary, for the B side: /proc/self/exe (primereach-model when `primereach` handed over).
std::string self_binary() { return std::filesystem::read_symlink("/proc/self/exe").string(); }

int compare_builds(const BenchArgs& a) {
  const std::string other = a.compare, self = self_binary();
  if (!std::filesystem::exists(other)) throw std::invalid_argument("--compare: no such binary " + other);
  const std::string dir = fmt::format("{}/primereach-bench-compare-{}", std::filesystem::temp_directory_path().string(), ::getpid());
  std::filesystem::create_directories(dir);
  std::string common = fmt::format(" bench model --frames {} --threads {} --dno-steps {} --dno-iters {} --dno-batch {} --sizes",
                                   a.frames, a.threads, a.dno_steps, a.dno_iters, a.dno_batch);
  for (const auto& size : a.sizes) common += " " + quoted(size);
  if (a.quick) common += " --quick";
  const std::map<char, std::string> help = {{'A', bench_help(other)}, {'B', bench_help(self)}};
  // side -> round -> figures; A is the other build, B this one.
  std::map<char, std::vector<nlohmann::json>> runs;
  for (int round = 1; round <= a.rounds; ++round)
    for (char side : {'A', 'B'}) {
      const std::string bin = side == 'A' ? other : self;
      const std::string json = fmt::format("{}/{}{}.json", dir, side, round), motion = fmt::format("{}/{}{}", dir, side, round);
      std::string cmd = quoted(bin) + common + " --json " + quoted(json);
      if (help.at(side).find("--motion-out") != std::string::npos) cmd += " --motion-out " + quoted(motion);
      if (a.only != BenchArgs::kEveryPart && help.at(side).find("--only") != std::string::npos)  // an older build runs every part
        for (const auto& part : a.only) cmd += " --only " + part;
      if (help.at(side).find("--train-batch") != std::string::npos)
        cmd += fmt::format(" --train-batch {} --train-frames {}", a.train_batch, a.train_frames);
      spdlog::info("bench model --compare: round {} of {}, {} ({})", round, a.rounds, side, bin);
      if (std::system((cmd + " >/dev/null").c_str()) != 0)
        throw std::runtime_error("--compare: this failed: " + cmd);
      std::ifstream in(json);
      runs[side].push_back(nlohmann::json::parse(in));
    }
  std::cout << fmt::format("\nbench model --compare: A = {}, B = {} (this build); {} rounds, A B A B; N = {}; libtorch "
                           "threads: {}{}\n",
                           other, self, a.rounds, a.frames, a.threads > 0 ? std::to_string(a.threads) : "all cores",
                           a.quick ? "; --quick (short runs: a smoke test, not figures)" : "");
  for (const auto& size : a.sizes) {
    std::cout << fmt::format("\n{}:\n\n| figure | A per round | B per round | A median | B median | B / A |\n|---|---|---|---|---|---|\n", size);
    for (const auto& [key, label] : kCompared) {
      std::vector<double> va, vb;
      for (const auto& r : runs['A'])
        if (r.contains(size) && r[size].contains(key)) va.push_back(r[size][key].get<double>());
      for (const auto& r : runs['B'])
        if (r.contains(size) && r[size].contains(key)) vb.push_back(r[size][key].get<double>());
      const auto list = [](const std::vector<double>& v) {
        if (v.empty()) return std::string("—");
        std::string t;
        for (double x : v) t += (t.empty() ? "" : ", ") + fmt::format("{:.4g}", x);
        return t;
      };
      const double ma = median_of(va), mb = median_of(vb);
      std::cout << fmt::format("| {} | {} | {} | {} | {} | {} |\n", label, list(va), list(vb),
                               va.empty() ? "—" : fmt::format("{:.4g}", ma), vb.empty() ? "—" : fmt::format("{:.4g}", mb),
                               va.empty() || vb.empty() ? "—" : fmt::format("**{:.3f}**", mb / ma));
    }
    // The same seed's guided sample from each build (first round): the largest difference.
    const auto motion_path = [&](char side) {
      const auto& r = runs[side].front();
      return r.contains(size) && r[size].contains("motion_npy") ? r[size]["motion_npy"].get<std::string>() : std::string();
    };
    const std::string pa = motion_path('A'), pb = motion_path('B');
    if (!pa.empty() && !pb.empty()) {
      const NpyArray ma = read_npy(pa), mb = read_npy(pb);
      double worst = ma.data.size() == mb.data.size() ? 0 : std::numeric_limits<double>::infinity();
      for (std::size_t i = 0; i < ma.data.size() && i < mb.data.size(); ++i)
        worst = std::max(worst, std::abs(ma.data[i] - mb.data[i]));
      std::cout << fmt::format("\nthe same seed's guided sample, A against B: largest difference {:.3g} (features, float32)\n", worst);
    } else {
      std::cout << "\nthe same seed's guided sample: not compared (a build without --motion-out)\n";
    }
  }
  std::filesystem::remove_all(dir);
  return kOk;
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
  cmd->add_option("--train-batch", a->train_batch, "training step: batch size")->capture_default_str();
  cmd->add_option("--train-frames", a->train_frames, "training step: frames per sequence")->capture_default_str();
  cmd->add_option("--only", a->only,
                  "run only these parts: forward, sample, dno, train (a profiler's run), or gemm (not run by "
                  "default): the linear layers' sgemm, oneDNN's against the BLAS, per shape")
      ->check(CLI::IsMember({"forward", "sample", "dno", "train", "gemm"}));
  cmd->add_option("--motion-out", a->motion_out, "write each size's guided sample (fixed seed) as PREFIX.SIZE.npy");
  cmd->add_option("--compare", a->compare,
                  "another build's primereach or primereach-model: run it and this one alternately (A B A B) "
                  "and print the ratios");
  cmd->add_option("--rounds", a->rounds, "--compare: rounds of A then B")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->callback([a, &rc] {
    if (!a->compare.empty()) {
      rc = run_reporting("bench model --compare", [&] { return compare_builds(*a); });
      return;
    }
    const BlasCheck blas = warn_if_blas_slow();
    setup_device("cpu", a->threads);
    torch::manual_seed(1);
    nlohmann::ordered_json all;
    for (const auto& size : a->sizes) all[size] = bench_size(size, *a);
    std::cout << fmt::format("\nbench model: N = {} frames, {} libtorch thread(s), BLAS {} ({:.0f} GFLOP/s)\n\n", a->frames,
                             at::get_num_threads(), blas.library, blas.gflops);
    std::cout << "| size | params (M) | forward b1 (ms) | forward b32 (ms) | guided sample (s) | DNO iter, K steps (s) | "
                 "DNO iter, 50 steps (s) | L_opt generation per seq. (s) | peak (MB) | training step (s) |\n"
                 "|---|---|---|---|---|---|---|---|---|---|\n";
    for (const auto& [size, r] : all.items()) {
      // A part left out by --only shows "—".
      const auto fig = [&r = r](const char* key, const char* spec) {
        return r.contains(key) ? fmt::format(fmt::runtime(spec), r[key].get<double>()) : std::string("—");
      };
      const std::string dno = r.contains("dno_steps") ? fmt::format(" (K={})", r["dno_steps"].get<int>()) : "";
      const std::string gen = r.contains("dno_iters") ? fmt::format(" ({}×{} steps, batch {})", r["dno_iters"].get<int>(),
                                                                    r["dno_steps"].get<int>(), r["dno_batch"].get<int>())
                                                      : "";
      const std::string train = r.contains("train_batch")
                                    ? fmt::format(" (batch {} × {})", r["train_batch"].get<int>(), r["train_frames"].get<int>())
                                    : "";
      std::cout << fmt::format("| {} | {} | {} | {} | {} | {}{} | {} | {}{} | {} | {}{} |\n", size,
                               fig("denoiser_parameters_m", "{:.2f}"), fig("forward_b1_ms", "{:.1f}"),
                               fig("forward_b32_ms", "{:.1f}"), fig("sample_s", "{:.2f}"), fig("dno_iter_s", "{:.2f}"), dno,
                               fig("dno_iter50_s", "{:.2f}"), fig("dno_full_s", "{:.1f}"), gen, fig("dno_peak_mb", "{:.0f}"),
                               fig("train_step_s", "{:.2f}"), train);
    }
    for (const auto& [size, r] : all.items()) {
      if (!r.contains("gemm")) continue;
      std::cout << fmt::format("\n{}: the linear layers' sgemm, y [M, out] = x [M, in] · Wᵀ, {} thread(s)\n\n"
                               "| rows | layer | M | out | in | oneDNN (GFLOP/s) | BLAS (GFLOP/s) | BLAS time / oneDNN time |\n"
                               "|---|---|---|---|---|---|---|---|\n",
                               size, at::get_num_threads());
      for (const auto& g : r["gemm"]) {
        const bool blas = g.contains("blas_gflops");
        std::cout << fmt::format("| {} | {} | {} | {} | {} | {:.0f} | {} | {} |\n", g["rows"].get<std::string>(),
                                 g["layer"].get<std::string>(), g["M"].get<std::int64_t>(), g["N"].get<std::int64_t>(),
                                 g["K"].get<std::int64_t>(), g["onednn_gflops"].get<double>(),
                                 blas ? fmt::format("{:.0f}", g["blas_gflops"].get<double>()) : "—",
                                 blas ? fmt::format("{:.2f}", g["onednn_gflops"].get<double>() / g["blas_gflops"].get<double>())
                                      : "—");
      }
    }
    if (!a->json.empty()) std::ofstream(a->json) << all.dump(2) << "\n";
    rc = kOk;
  });
}

}  // namespace pr::model_cli
