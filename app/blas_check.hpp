#pragma once
// libtorch runs its matmuls on whatever libblas.so.3 Debian's alternatives point at; the default
// reference BLAS is ~30x slower than OpenBLAS. This times sgemm from that same library (loaded
// with dlopen, so the check costs no libtorch start-up) and warns.
#include <string>

namespace pr {

struct BlasCheck {
  bool found = false;
  double gflops = 0;     // float32 matmul rate on one thread
  bool slow = false;     // below what any optimised BLAS reaches
  std::string library;   // resolved libblas.so.3
};

/// Times a 150x512 by 512x1024 sgemm (the denoiser's feed-forward shape). The reference BLAS
/// runs it at about 3.5 GFLOP/s (design/BUILD-NOTES.md), OpenBLAS at 17-21 on an idle core here
/// and at 13 on a busy one (it warned there when the bound was 15): the bound sits between.
BlasCheck check_blas(double slow_below_gflops = 6.0);

/// Runs check_blas and logs a warning to stderr when BLAS is slow or missing.
BlasCheck warn_if_blas_slow();

}  // namespace pr
