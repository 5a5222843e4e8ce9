#include "model/blas_check.hpp"

#include <chrono>
#include <filesystem>
#include <spdlog/spdlog.h>
#include <torch/torch.h>

namespace pr {

BlasCheck check_blas(double slow_below_gflops) {
  BlasCheck r;
  torch::NoGradGuard no_grad;
  auto a = torch::randn({150, 512});
  auto b = torch::randn({512, 1024});
  auto c = torch::mm(a, b);  // warm-up
  const int reps = 8;
  auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < reps; ++i) c = torch::mm(a, b);
  double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.gflops = 2.0 * 150 * 512 * 1024 * reps / s / 1e9;
  r.slow = r.gflops < slow_below_gflops;
  std::error_code ec;
  auto target = std::filesystem::canonical("/usr/lib/x86_64-linux-gnu/libblas.so.3", ec);
  if (!ec) r.library = target.string();
  return r;
}

BlasCheck warn_if_blas_slow() {
  BlasCheck r = check_blas();
  if (r.slow)
    spdlog::warn("BLAS is slow: {:.1f} GFLOP/s for a float32 matmul ({}). libtorch is using the reference "
                 "BLAS; install libopenblas0-openmp (scripts/install-deps.sh does) for ~30x faster models.",
                 r.gflops, r.library.empty() ? "libblas.so.3" : r.library);
  else
    spdlog::debug("BLAS: {:.1f} GFLOP/s ({})", r.gflops, r.library);
  return r;
}

}  // namespace pr
