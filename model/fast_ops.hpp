#pragma once
// Faster CPU paths for the denoiser's matrix products on Debian's libtorch 1.13 (BLAS_INFO=generic).
// Every float32 CPU product of the model (linear layers and attention) goes through one row-major
// sgemm, oneDNN's by default:
// - libtorch's own bmm runs as a serial loop ~12x slower than one sgemm per matrix, and its addmm
//   is ~3x slower than matmul plus an in-place bias at d = 128;
// - Debian's OpenBLAS 0.3.21 runs its AVX2 (Haswell) kernels on this machine's AVX-512 cores:
//   160-210 GFLOP/s on 2 threads at the model's shapes, where oneDNN 2.6's sgemm (libdnnl, which
//   libtorch links too), JIT-compiled for AVX-512, reaches 205-440 (`bench model --only gemm`,
//   docs/benchmarks.md "oneDNN's sgemm for every product").
// PRIMEREACH_GEMM=blas uses the process's BLAS sgemm_ instead (libtorch's ops if it has none),
// =torch libtorch's own ops: to compare; the three differ in float rounding only. Other devices
// and dtypes use libtorch's ops.
#include <string>
#include <torch/torch.h>

namespace pr::model {

/// a [..., M, K] · b [..., K, N] → [..., M, N] (same leading dimensions), differentiable;
/// transpose_b: a · bᵀ with b [..., N, K]; `scale` multiplies the product (attention's 1/√d_h,
/// applied inside the sgemm instead of as a pass over a).
torch::Tensor batched_matmul(const torch::Tensor& a, const torch::Tensor& b, bool transpose_b = false, double scale = 1.0);

/// x [..., in] · Wᵀ + b (of a Linear module), differentiable.
torch::Tensor linear(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias);
torch::Tensor linear(const torch::Tensor& x, const torch::nn::Linear& l);

/// Which sgemm the float32 CPU products use: "onednn", "blas" or "torch" (libtorch's ops).
std::string matmul_backend();

/// C [M, N] = op(A) · op(B) row-major through one named sgemm, "onednn" or "blas" (the process's
/// sgemm_), whatever PRIMEREACH_GEMM says: `bench model --only gemm` times the two on the
/// model's shapes. Throws std::invalid_argument for another name or a missing BLAS.
void sgemm_with(const std::string& backend, bool ta, bool tb, std::int64_t M, std::int64_t N, std::int64_t K,
                const float* A, std::int64_t lda, const float* B, std::int64_t ldb, float* C, std::int64_t ldc);
/// Whether the sgemm path is in use (a oneDNN or BLAS sgemm in the process, not PRIMEREACH_GEMM=torch).
bool fast_batched_matmul_available();

}  // namespace pr::model
