#include "model/fast_ops.hpp"

#include <ATen/Parallel.h>
#include <dlfcn.h>

namespace pr::model {
namespace {

using Sgemm = void (*)(const char*, const char*, const int*, const int*, const int*, const float*, const float*,
                       const int*, const float*, const int*, const float*, float*, const int*);

Sgemm sgemm() {
  static const Sgemm f = [] {
    if (std::getenv("PRIMEREACH_TORCH_BMM")) return Sgemm{nullptr};  // compare with libtorch's own bmm
    return reinterpret_cast<Sgemm>(dlsym(RTLD_DEFAULT, "sgemm_"));
  }();
  return f;
}

// C[g] = op(A[g]) · op(B[g]) for row-major float32 matrices: A is [G, M, K] ([G, K, M] if ta),
// B is [G, K, N] ([G, N, K] if tb). Column-major BLAS computes Cᵀ = op(B)ᵀ · op(A)ᵀ.
torch::Tensor gemm_batch(const torch::Tensor& a_in, const torch::Tensor& b_in, bool ta, bool tb) {
  const auto a = a_in.contiguous(), b = b_in.contiguous();
  const std::int64_t G = a.size(0);
  const int M = static_cast<int>(ta ? a.size(2) : a.size(1)), K = static_cast<int>(ta ? a.size(1) : a.size(2));
  const int N = static_cast<int>(tb ? b.size(1) : b.size(2));
  auto c = torch::empty({G, M, N}, a.options());
  const float* pa = a.data_ptr<float>();
  const float* pb = b.data_ptr<float>();
  float* pc = c.data_ptr<float>();
  const char opa = ta ? 'T' : 'N', opb = tb ? 'T' : 'N';
  const int lda = ta ? M : K, ldb = tb ? K : N;
  const float one = 1, zero = 0;
  const Sgemm f = sgemm();
  // Inside the parallel region an OpenMP OpenBLAS runs each call on one thread.
  at::parallel_for(0, G, 1, [&](std::int64_t g0, std::int64_t g1) {
    for (std::int64_t g = g0; g < g1; ++g)
      f(&opb, &opa, &N, &M, &K, &one, pb + g * static_cast<std::int64_t>(K) * N, &ldb, pa + g * static_cast<std::int64_t>(M) * K,
        &lda, &zero, pc + g * static_cast<std::int64_t>(M) * N, &N);
  });
  return c;
}

// C = A·B, or A·Bᵀ when transpose_b (B then [G, N, K]).
struct BatchedMatmulFn : public torch::autograd::Function<BatchedMatmulFn> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& a, const torch::Tensor& b,
                               bool transpose_b) {
    ctx->save_for_backward({a, b});
    ctx->saved_data["transpose_b"] = transpose_b;
    return gemm_batch(a, b, false, transpose_b);
  }
  static torch::autograd::tensor_list backward(torch::autograd::AutogradContext* ctx, torch::autograd::tensor_list g) {
    const auto saved = ctx->get_saved_variables();
    const auto& a = saved[0];
    const auto& b = saved[1];
    const auto go = g[0].contiguous();
    if (ctx->saved_data["transpose_b"].toBool())  // C = A·Bᵀ: dA = G·B, dB = Gᵀ·A
      return {gemm_batch(go, b, false, false), gemm_batch(go, a, true, false), torch::Tensor()};
    return {gemm_batch(go, b, false, true), gemm_batch(a, go, true, false), torch::Tensor()};
  }
};

}  // namespace

torch::Tensor linear(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias) {
  auto y = torch::matmul(x, weight.t());
  if (!bias.defined()) return y;
  if (!x.device().is_cpu()) return y + bias;
  return y.add_(bias);  // in place: matmul's backward does not need its output
}

torch::Tensor linear(const torch::Tensor& x, const torch::nn::Linear& l) { return linear(x, l->weight, l->bias); }

bool fast_batched_matmul_available() { return sgemm() != nullptr; }

torch::Tensor batched_matmul(const torch::Tensor& a, const torch::Tensor& b, bool transpose_b) {
  if (!sgemm() || !a.device().is_cpu() || a.scalar_type() != torch::kFloat32 || b.scalar_type() != torch::kFloat32 ||
      a.dim() < 3 || a.dim() != b.dim())
    return torch::matmul(a, transpose_b ? b.transpose(-2, -1) : b);
  std::vector<std::int64_t> lead(a.sizes().begin(), a.sizes().end() - 2);
  const auto M = a.size(-2), K = a.size(-1), N = transpose_b ? b.size(-2) : b.size(-1);
  TORCH_CHECK((transpose_b ? b.size(-1) : b.size(-2)) == K, "batched_matmul: inner sizes differ");
  auto out = BatchedMatmulFn::apply(a.reshape({-1, M, K}), transpose_b ? b.reshape({-1, N, K}) : b.reshape({-1, K, N}),
                                    transpose_b);
  lead.push_back(M);
  lead.push_back(N);
  return out.view(lead);
}

}  // namespace pr::model
