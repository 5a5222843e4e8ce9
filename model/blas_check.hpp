#pragma once
// libtorch runs its matmuls on whatever libblas.so.3 the system provides; Debian's default is the
// reference BLAS, about 30x slower than OpenBLAS. Measure once and warn.
#include <string>

namespace pr {

struct BlasCheck {
  double gflops = 0;   // measured single-precision matmul rate
  bool slow = false;   // below what OpenBLAS reaches on one core
  std::string library; // resolved libblas.so.3 target, if found
};

/// Times a 150x512 by 512x1024 matmul (the denoiser's feed-forward shape) on the calling thread.
BlasCheck check_blas(double slow_below_gflops = 15.0);

/// Runs check_blas and logs a warning to stderr when BLAS is slow. Returns the check.
BlasCheck warn_if_blas_slow();

}  // namespace pr
