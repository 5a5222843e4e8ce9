// primereach bench features — throughput of g⁻¹ (joints → 263-dim features) and g (features →
// joints), in Eigen (the pipeline's) and libtorch (the model's), at batch 1 and 64.
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <thread>

#include "app/blas_check.hpp"
#include "app/model/commands.hpp"
#include "model/motion_torch.hpp"
#include "nodes/io/npy.hpp"
#include "nodes/motion/motion.hpp"

namespace pr::model_cli {
namespace {

// A clip to convert: HumanML3D's 012314 when the data path has it, else a walking rest pose.
motion::Frames clip(const std::string& data) {
  const std::string path = data + "/humanml3d/new_joints/012314.npy";
  motion::Frames f;
  if (std::filesystem::exists(path)) {
    auto a = read_npy(path);
    f.resize(a.shape[0]);
    for (std::size_t t = 0; t < f.size(); ++t)
      for (int j = 0; j < 22; ++j) f[t][j] = Vec3(a.data[(t * 22 + j) * 3], a.data[(t * 22 + j) * 3 + 1], a.data[(t * 22 + j) * 3 + 2]);
    return f;
  }
  BodyPose rest;
  rest[0] = Vec3(0, 0.93, 0);
  for (const auto& chain : motion::kChains)
    for (std::size_t k = 1; k < chain.size(); ++k) rest[chain[k]] = rest[chain[k - 1]] + motion::kTargetOffsets[chain[k]];
  for (int t = 0; t < 170; ++t) {
    BodyPose p = rest;
    const double a = 0.02 * t;
    for (auto& j : p) j = Eigen::AngleAxisd(a, Vec3::UnitY()) * j + Vec3(0.03 * t, 0.01 * std::sin(0.3 * t), 0);
    p[20].z() += 0.2 * std::sin(0.1 * t);
    f.push_back(p);
  }
  return f;
}

// Calls f until 0.3 s have passed; returns calls per second.
double rate(const std::function<void()>& f) {
  f();  // warm-up
  int n = 0;
  auto t0 = std::chrono::steady_clock::now();
  double s = 0;
  do {
    f();
    ++n;
    s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  } while (s < 0.3);
  return n / s;
}

}  // namespace

void add_bench_features(CLI::App& bench, int& rc) {
  auto* cmd = bench.add_subcommand("features", "throughput of joints → features and features → joints");
  struct Opts {
    std::string data = "../shared/data", json;
    int threads = 0;
  };
  auto o = std::make_shared<Opts>();
  if (const char* d = std::getenv("PRIMEREACH_DATA")) o->data = d;
  cmd->add_option("--data", o->data, "data path (HumanML3D clip 012314)")->capture_default_str();
  cmd->add_option("--threads", o->threads, "libtorch intra-op threads (0 = all cores)");
  cmd->add_option("--json", o->json, "also write the figures as JSON");
  cmd->callback([o, &rc] {
    warn_if_blas_slow();
    const int threads = o->threads > 0 ? o->threads : static_cast<int>(std::thread::hardware_concurrency());
    at::set_num_threads(threads);
    const motion::Frames one = clip(o->data);
    const std::size_t T = one.size();
    const motion::Features feats = motion::joints_to_features(one);
    nlohmann::ordered_json j;
    std::cout << fmt::format("bench features: clips of {} frames ({} feature rows); Eigen on 1 thread, libtorch float32 on {} "
                             "thread{}\n\n",
                             T, T - 1, threads, threads == 1 ? "" : "s");
    std::cout << "| direction | implementation | batch | frames/s | ms per batch |\n|---|---|---|---|---|\n";
    auto report = [&](const char* dir, const char* impl, int batch, double calls_per_s, std::size_t frames) {
      const double fps = calls_per_s * batch * static_cast<double>(frames);
      std::cout << fmt::format("| {} | {} | {} | {:.0f} | {:.3f} |\n", dir, impl, batch, fps, 1000.0 / calls_per_s);
      j["runs"].push_back({{"direction", dir}, {"implementation", impl}, {"batch", batch}, {"frames_per_s", fps}});
    };
    for (int batch : {1, 64}) {
      report("joints → features", "Eigen", batch, rate([&] {
               for (int b = 0; b < batch; ++b) motion::joints_to_features(one);
             }), T);
      report("features → joints", "Eigen", batch, rate([&] {
               for (int b = 0; b < batch; ++b) motion::features_to_joints(feats);
             }), T - 1);
    }
    torch::NoGradGuard no_grad;
    auto joints = torch::empty({static_cast<int64_t>(T), 22, 3}, torch::kFloat32);
    auto a = joints.accessor<float, 3>();
    for (std::size_t t = 0; t < T; ++t)
      for (int jj = 0; jj < 22; ++jj)
        for (int k = 0; k < 3; ++k) a[static_cast<int64_t>(t)][jj][k] = static_cast<float>(one[t][jj][k]);
    for (int batch : {1, 64}) {
      auto jb = joints.unsqueeze(0).expand({batch, -1, -1, -1}).contiguous();
      auto fb = model::joints_to_features(jb);
      report("joints → features", "libtorch", batch, rate([&] { model::joints_to_features(jb); }), T);
      report("features → joints", "libtorch", batch, rate([&] { model::features_to_joints(fb); }), T - 1);
    }
    if (!o->json.empty()) std::ofstream(o->json) << j.dump(2) << "\n";
    rc = 0;
  });
}

}  // namespace pr::model_cli
