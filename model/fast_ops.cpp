#include "model/fast_ops.hpp"

#include <ATen/Parallel.h>
#include <cstdlib>
#include <dlfcn.h>
#include <dnnl.h>
#include <stdexcept>

namespace pr::model {
namespace {

using BlasSgemm = void (*)(const char*, const char*, const int*, const int*, const int*, const float*, const float*,
                           const int*, const float*, const int*, const float*, float*, const int*);

enum class Backend { onednn, blas, torch };

struct GemmChoice {
  Backend backend = Backend::torch;
  BlasSgemm blas = nullptr;
};

const GemmChoice& gemm_choice() {
  static const GemmChoice c = [] {
    GemmChoice g;
    g.blas = reinterpret_cast<BlasSgemm>(dlsym(RTLD_DEFAULT, "sgemm_"));
    const char* env = std::getenv("PRIMEREACH_GEMM");
    const std::string want = env ? env : "onednn";
    if (want == "torch") g.backend = Backend::torch;
    else if (want == "blas") g.backend = g.blas ? Backend::blas : Backend::torch;
    else if (want == "onednn") g.backend = Backend::onednn;
    else throw std::invalid_argument("PRIMEREACH_GEMM must be onednn, blas or torch, not '" + want + "'");
    return g;
  }();
  return c;
}

bool fast_path(const torch::Tensor& t) {
  return fast_batched_matmul_available() && t.device().is_cpu() && t.scalar_type() == torch::kFloat32;
}

// C[M, N] = alpha · op(A) · op(B) + beta · C, row-major with leading dimensions: op(A) is [M, K]
// (A [K, M] when ta), op(B) is [K, N] (B [N, K] when tb). Threads: oneDNN's and OpenBLAS's OpenMP
// team, the calling thread's libtorch count; one thread inside a parallel region.
void sgemm_on(Backend backend, bool ta, bool tb, std::int64_t M, std::int64_t N, std::int64_t K, float alpha,
              const float* A, std::int64_t lda, const float* B, std::int64_t ldb, float beta, float* C, std::int64_t ldc) {
  if (M == 0 || N == 0) return;
  at::internal::lazy_init_num_threads();  // this thread's OpenMP team size = libtorch's thread count
  if (backend == Backend::onednn) {
    const dnnl_status_t st = dnnl_sgemm(ta ? 'T' : 'N', tb ? 'T' : 'N', M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
    TORCH_CHECK(st == dnnl_success, "oneDNN sgemm failed (status ", static_cast<int>(st), ")");
    return;
  }
  // Column-major BLAS computes Cᵀ = op(B)ᵀ · op(A)ᵀ.
  const char opa = ta ? 'T' : 'N', opb = tb ? 'T' : 'N';
  const int m = static_cast<int>(M), n = static_cast<int>(N), k = static_cast<int>(K);
  const int la = static_cast<int>(lda), lb = static_cast<int>(ldb), lc = static_cast<int>(ldc);
  gemm_choice().blas(&opb, &opa, &n, &m, &k, &alpha, B, &lb, A, &la, &beta, C, &lc);
}

void sgemm(bool ta, bool tb, std::int64_t M, std::int64_t N, std::int64_t K, float alpha, const float* A, std::int64_t lda,
           const float* B, std::int64_t ldb, float beta, float* C, std::int64_t ldc) {
  sgemm_on(gemm_choice().backend, ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
}

// C[g] = scale · op(A[g]) · op(B[g]) for contiguous [G, ., .] float32 tensors: A is [G, M, K]
// ([G, K, M] if ta), B is [G, K, N] ([G, N, K] if tb).
torch::Tensor gemm_batch(const torch::Tensor& a_in, const torch::Tensor& b_in, bool ta, bool tb, double scale) {
  const auto a = a_in.contiguous(), b = b_in.contiguous();
  const std::int64_t G = a.size(0);
  const std::int64_t M = ta ? a.size(2) : a.size(1), K = ta ? a.size(1) : a.size(2), N = tb ? b.size(1) : b.size(2);
  auto c = torch::empty({G, M, N}, a.options());
  const float* pa = a.data_ptr<float>();
  const float* pb = b.data_ptr<float>();
  float* pc = c.data_ptr<float>();
  const std::int64_t lda = ta ? M : K, ldb = tb ? K : N;
  at::parallel_for(0, G, 1, [&](std::int64_t g0, std::int64_t g1) {
    for (std::int64_t g = g0; g < g1; ++g)
      sgemm(ta, tb, M, N, K, static_cast<float>(scale), pa + g * M * K, lda, pb + g * K * N, ldb, 0.0f, pc + g * M * N, N);
  });
  return c;
}

// C = s·A·B, or s·A·Bᵀ when transpose_b (B then [G, N, K]).
struct BatchedMatmulFn : public torch::autograd::Function<BatchedMatmulFn> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& a, const torch::Tensor& b,
                               bool transpose_b, double scale) {
    ctx->save_for_backward({a, b});
    ctx->saved_data["transpose_b"] = transpose_b;
    ctx->saved_data["scale"] = scale;
    return gemm_batch(a, b, false, transpose_b, scale);
  }
  static torch::autograd::tensor_list backward(torch::autograd::AutogradContext* ctx, torch::autograd::tensor_list g) {
    const auto saved = ctx->get_saved_variables();
    const auto& a = saved[0];
    const auto& b = saved[1];
    const auto go = g[0].contiguous();
    const double s = ctx->saved_data["scale"].toDouble();
    torch::Tensor da, db;
    if (ctx->saved_data["transpose_b"].toBool()) {  // C = s·A·Bᵀ: dA = s·G·B, dB = s·Gᵀ·A
      if (ctx->needs_input_grad(0)) da = gemm_batch(go, b, false, false, s);
      if (ctx->needs_input_grad(1)) db = gemm_batch(go, a, true, false, s);
    } else {  // C = s·A·B: dA = s·G·Bᵀ, dB = s·Aᵀ·G
      if (ctx->needs_input_grad(0)) da = gemm_batch(go, b, false, true, s);
      if (ctx->needs_input_grad(1)) db = gemm_batch(a, go, true, false, s);
    }
    return {da, db, torch::Tensor(), torch::Tensor()};
  }
};

// y [M, N] = x [M, K] · Wᵀ (W [N, K]), with the gradients each input needs (the bias is added
// outside, in place: autograd handles it, and this function's backward does not need y).
struct LinearFn : public torch::autograd::Function<LinearFn> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& x_in, const torch::Tensor& w_in) {
    const auto x = x_in.contiguous(), w = w_in.contiguous();
    const std::int64_t M = x.size(0), K = x.size(1), N = w.size(0);
    auto y = torch::empty({M, N}, x.options());
    sgemm(false, true, M, N, K, 1.0f, x.data_ptr<float>(), K, w.data_ptr<float>(), K, 0.0f, y.data_ptr<float>(), N);
    ctx->save_for_backward({x, w});
    return y;
  }
  static torch::autograd::tensor_list backward(torch::autograd::AutogradContext* ctx, torch::autograd::tensor_list g) {
    const auto saved = ctx->get_saved_variables();
    const auto& x = saved[0];
    const auto& w = saved[1];
    const auto go = g[0].contiguous();
    const std::int64_t M = x.size(0), K = x.size(1), N = w.size(0);
    torch::Tensor dx, dw;
    if (ctx->needs_input_grad(0)) {  // dx = G · W
      dx = torch::empty({M, K}, go.options());
      sgemm(false, false, M, K, N, 1.0f, go.data_ptr<float>(), N, w.data_ptr<float>(), K, 0.0f, dx.data_ptr<float>(), K);
    }
    if (ctx->needs_input_grad(1)) {  // dW = Gᵀ · x
      dw = torch::empty({N, K}, go.options());
      sgemm(true, false, N, K, M, 1.0f, go.data_ptr<float>(), N, x.data_ptr<float>(), K, 0.0f, dw.data_ptr<float>(), K);
    }
    return {dx, dw};
  }
};

}  // namespace

std::string matmul_backend() {
  switch (gemm_choice().backend) {
    case Backend::onednn: return "onednn";
    case Backend::blas: return "blas";
    default: return "torch";
  }
}

bool fast_batched_matmul_available() { return gemm_choice().backend != Backend::torch; }

void sgemm_with(const std::string& backend, bool ta, bool tb, std::int64_t M, std::int64_t N, std::int64_t K,
                const float* A, std::int64_t lda, const float* B, std::int64_t ldb, float* C, std::int64_t ldc) {
  if (backend == "onednn") return sgemm_on(Backend::onednn, ta, tb, M, N, K, 1.0f, A, lda, B, ldb, 0.0f, C, ldc);
  if (backend == "blas" && gemm_choice().blas)
    return sgemm_on(Backend::blas, ta, tb, M, N, K, 1.0f, A, lda, B, ldb, 0.0f, C, ldc);
  throw std::invalid_argument("no sgemm '" + backend + "' (onednn, or blas when the process has one)");
}

torch::Tensor linear(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias) {
  if (!fast_path(x) || weight.scalar_type() != torch::kFloat32) {
    auto y = torch::matmul(x, weight.t());
    if (!bias.defined()) return y;
    if (!x.device().is_cpu()) return y + bias;
    return y.add_(bias);  // in place: matmul's backward does not need its output
  }
  std::vector<std::int64_t> shape(x.sizes().begin(), x.sizes().end());
  shape.back() = weight.size(0);
  auto y = LinearFn::apply(x.reshape({-1, x.size(-1)}), weight);
  if (bias.defined()) y.add_(bias);
  return y.view(shape);
}

torch::Tensor linear(const torch::Tensor& x, const torch::nn::Linear& l) { return linear(x, l->weight, l->bias); }

torch::Tensor batched_matmul(const torch::Tensor& a, const torch::Tensor& b, bool transpose_b, double scale) {
  if (!fast_path(a) || b.scalar_type() != torch::kFloat32 || a.dim() < 3 || a.dim() != b.dim()) {
    auto out = torch::matmul(a, transpose_b ? b.transpose(-2, -1) : b);
    return scale == 1.0 ? out : out * scale;
  }
  std::vector<std::int64_t> lead(a.sizes().begin(), a.sizes().end() - 2);
  const auto M = a.size(-2), K = a.size(-1), N = transpose_b ? b.size(-2) : b.size(-1);
  TORCH_CHECK((transpose_b ? b.size(-1) : b.size(-2)) == K, "batched_matmul: inner sizes differ");
  auto out = BatchedMatmulFn::apply(a.reshape({-1, M, K}), transpose_b ? b.reshape({-1, N, K}) : b.reshape({-1, K, N}),
                                    transpose_b, scale);
  lead.push_back(M);
  lead.push_back(N);
  return out.view(lead);
}

}  // namespace pr::model
