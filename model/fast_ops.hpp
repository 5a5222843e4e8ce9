#pragma once
// Faster CPU paths for the denoiser's two hot operations on Debian's libtorch 1.13 (BLAS_INFO=generic):
// - bmm runs as a serial loop ~12x slower than calling BLAS sgemm once per matrix; batched_matmul
//   calls the sgemm of the process's libblas.so.3 (the one libtorch uses) from a parallel loop,
//   with its own backward;
// - F::linear (addmm) is ~3x slower than matmul followed by an in-place bias add at d = 128.
// Other devices and dtypes use the plain libtorch ops.
#include <torch/torch.h>

namespace pr::model {

/// a [..., M, K] · b [..., K, N] → [..., M, N] (same leading dimensions), differentiable;
/// transpose_b: a · bᵀ with b [..., N, K].
torch::Tensor batched_matmul(const torch::Tensor& a, const torch::Tensor& b, bool transpose_b = false);

/// x [..., in] · Wᵀ + b (of a Linear module), differentiable.
torch::Tensor linear(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias);
torch::Tensor linear(const torch::Tensor& x, const torch::nn::Linear& l);

/// Whether the sgemm path is in use (float32 CPU tensors and a BLAS sgemm_ in the process).
bool fast_batched_matmul_available();

}  // namespace pr::model
