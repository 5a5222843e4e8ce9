#include "model/generation.hpp"

#include <ATen/CPUGeneratorImpl.h>
#include <filesystem>
#include <fmt/format.h>
#include <mutex>
#include <numeric>
#include <thread>

#include "nodes/algo/fnv1a.hpp"
#include "nodes/io/atomic_file.hpp"
#include "nodes/io/npy.hpp"

namespace fs = std::filesystem;

namespace pr::model {

torch::Device torch_device(const std::string& device, int threads) {
  const int n = threads > 0 ? threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  at::set_num_threads(n);
  static std::once_flag interop;  // may only be set once, before any inter-op work
  std::call_once(interop, [] { at::set_num_interop_threads(1); });
  if (device == "cpu") return torch::kCPU;
  if (device == "cuda") {
    if (!torch::cuda::is_available()) throw std::invalid_argument("device cuda: this libtorch build has no usable CUDA device");
    return torch::kCUDA;
  }
  throw std::invalid_argument("device must be cpu or cuda, got '" + device + "'");
}

nlohmann::json GenerateOptions::to_json() const {
  const bool lopt = dno.iterations > 0;
  nlohmann::json j = {{"condition", condition_name(goal)},
                      {"seed", seed},
                      {"sampler", lopt ? "ddim" : sampler},
                      {"steps", lopt ? dno.steps : (steps > 0 ? steps : 50)},
                      {"guidance", guidance}};
  if (lopt)
    j["dno"] = {{"iterations", dno.iterations},   {"lr", dno.lr},
                {"warmup", dno.warmup},           {"steps", dno.steps},
                {"stop_distance_m", dno.stop_distance}, {"decorrelation", dno.decorrelation},
                {"jerk_weight", dno.jerk_weight}, {"checkpoint_steps", dno.checkpoint},
                {"wrist", dno.either_wrist ? "either" : "right"}};
  return j;
}

std::vector<GeneratedMotion> generate_motions(TrainingState& state, const std::vector<MotionItem>& items,
                                              const GenerateOptions& g, const GenerationProgress& progress) {
  if (g.dno.iterations > 0 && g.goal == Condition::none)
    throw std::invalid_argument("noise optimisation needs a goal: goal-pose or object-location");
  Denoiser net = state.ema;
  net->eval();
  torch::NoGradGuard no_grad;
  const torch::Device dev = state.device;
  const Condition model_cond = state.config.condition;
  const Schedule full = Schedule::cosine(50);
  const Schedule sampling = full.respaced(g.steps > 0 ? g.steps : full.size());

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
  const long total = lopt ? batches * g.dno.iterations : static_cast<long>(items.size());
  long done = 0;
  for (std::size_t k0 = 0; k0 < order.size(); k0 += batch) {
    const std::size_t k1 = std::min(order.size(), k0 + batch);
    const auto B = static_cast<std::int64_t>(k1 - k0);
    std::int64_t n = 1;
    for (std::size_t k = k0; k < k1; ++k) n = std::max(n, items[order[k]].features.size(0));
    // Each sequence's noise comes from its own generator (seed, id): batching does not change it.
    auto z = torch::zeros({B, n, kFeatureDim});
    std::vector<std::int64_t> lengths;
    std::vector<std::string> captions;
    auto conds = torch::zeros({B, 201});
    for (std::size_t k = k0; k < k1; ++k) {
      const auto& m = items[order[k]];
      const auto b = static_cast<std::int64_t>(k - k0);
      auto gen = at::make_generator<at::CPUGeneratorImpl>(mix_seed(g.seed, fnv1a64(m.id)));
      z[b].narrow(0, 0, m.features.size(0)).copy_(torch::randn({m.features.size(0), kFeatureDim}, gen));
      lengths.push_back(m.features.size(0));
      captions.push_back(m.caption);
      if (m.conditions.defined()) conds[b] = m.conditions;
    }
    z = z.to(dev);
    conds = conds.to(dev);
    auto len_t = torch::tensor(lengths, torch::kInt64).to(dev);
    auto tokens = tokenize(state.tokenizer, captions, state.config.max_text_tokens);
    Conditioning c;
    c.text = net->encode_text(tokens);
    c.text_pad = tokens.pad.to(dev);
    c.frame_pad = frame_padding(len_t, n);
    if (condition_dim(model_cond) > 0) c.cond = condition_vector(conds, model_cond);

    torch::Tensor joints;
    DnoResult dno;
    if (lopt) {
      DnoTargets t;
      t.goal = g.goal;
      t.start_pose = conds.narrow(1, 0, 66).view({B, 22, 3});
      t.goal_pose = conds.narrow(1, 132, 66).view({B, 22, 3});
      t.location = conds.narrow(1, 198, 3);
      t.lengths = len_t;
      t.mean = state.mean;
      t.std = state.std;
      DnoOptions o = g.dno;
      o.guidance = g.guidance;
      const long base = static_cast<long>(k0 / batch) * o.iterations;
      if (progress)
        o.progress = [&](int it, int active, double goal) {
          progress(base + it + 1, total,
                   fmt::format("sequences {}-{}: {} optimising, mean goal distance {:.3f} m", k0 + 1, k1, active, goal));
        };
      torch::manual_seed(mix_seed(g.seed, 0xD0 + k0));
      {
        torch::AutoGradMode grad(true);
        dno = optimise_noise(net, full, c, z, t, o);
      }
      joints = dno.joints;
    } else {
      Guided guided(net, sampling, c, g.guidance);
      torch::manual_seed(mix_seed(g.seed, 0xDD + k0));
      auto x = g.sampler == "ddim" ? ddim_sample(guided.fn(), sampling, z) : ddpm_sample(guided.fn(), sampling, z);
      joints = joints_from_normalised(x, state);
    }
    joints = joints.to(torch::kCPU).to(torch::kFloat32).contiguous();
    for (std::size_t k = k0; k < k1; ++k) {
      const auto b = static_cast<std::int64_t>(k - k0);
      GeneratedMotion& r = out[order[k]];
      r.id = items[order[k]].id;
      r.joints = joints[b].narrow(0, 0, lengths[b]).clone();
      if (lopt) {
        r.dno_iterations = dno.iterations[b];
        r.goal_before = dno.goal_before[b];
        r.goal_after = dno.goal_after[b];
      }
    }
    done += B;
    if (progress && !lopt) progress(done, total, fmt::format("{} sequences", done));
  }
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

}  // namespace pr::model
