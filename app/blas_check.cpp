#include "app/blas_check.hpp"

#include <chrono>
#include <cstdlib>
#include <dlfcn.h>
#include <filesystem>
#include <link.h>
#include <spdlog/spdlog.h>
#include <vector>

namespace pr {

namespace {
using Sgemm = void (*)(const char*, const char*, const int*, const int*, const int*, const float*, const float*,
                       const int*, const float*, const int*, const float*, float*, const int*);
}

BlasCheck check_blas(double slow_below_gflops) {
  BlasCheck r;
  // OpenBLAS would otherwise start one thread per core for this one measurement.
  setenv("OPENBLAS_NUM_THREADS", "1", 0);
  // Never dlclose: OpenBLAS-OpenMP worker threads outlive the call and would crash.
  void* lib = dlopen("libblas.so.3", RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
  if (!lib) return r;
  auto sgemm = reinterpret_cast<Sgemm>(dlsym(lib, "sgemm_"));
  if (!sgemm) return r;
  link_map* map = nullptr;
  if (dlinfo(lib, RTLD_DI_LINKMAP, &map) == 0 && map && map->l_name) {
    std::error_code ec;
    auto real = std::filesystem::canonical(map->l_name, ec);
    r.library = ec ? std::string(map->l_name) : real.string();
  }
  const int m = 1024, n = 150, k = 512;  // column-major: C(m×n) = A(m×k)·B(k×n)
  std::vector<float> a(static_cast<std::size_t>(m) * k, 0.5f), b(static_cast<std::size_t>(k) * n, 0.25f),
      c(static_cast<std::size_t>(m) * n);
  const float one = 1, zero = 0;
  sgemm("N", "N", &m, &n, &k, &one, a.data(), &m, b.data(), &k, &zero, c.data(), &m);  // warm-up
  int reps = 0;
  auto t0 = std::chrono::steady_clock::now();
  double s = 0;
  do {
    sgemm("N", "N", &m, &n, &k, &one, a.data(), &m, b.data(), &k, &zero, c.data(), &m);
    ++reps;
    s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  } while (s < 0.05 && reps < 1000);
  r.found = true;
  r.gflops = 2.0 * m * n * k * reps / s / 1e9;
  r.slow = r.gflops < slow_below_gflops;
  return r;
}

BlasCheck warn_if_blas_slow() {
  BlasCheck r = check_blas();
  if (!r.found)
    spdlog::warn("no libblas.so.3 found: libtorch will not run; install libopenblas0-openmp (scripts/install-deps.sh)");
  else if (r.slow)
    spdlog::warn("BLAS is slow: {:.1f} GFLOP/s float32 matmul from {} (the reference BLAS?). libtorch will be ~30x "
                 "slower than with OpenBLAS: install libopenblas0-openmp (scripts/install-deps.sh does).",
                 r.gflops, r.library);
  else
    spdlog::info("BLAS: {:.1f} GFLOP/s float32 matmul on one thread ({})", r.gflops, r.library);
  return r;
}

}  // namespace pr
