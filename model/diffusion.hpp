#pragma once
// Gaussian diffusion with x0 prediction (diffusion-model.md §5): the cosine schedule, respacing,
// q(x_t | x0), classifier-free guidance, DDPM and DDIM (η = 0) sampling.
#include <functional>
#include <torch/torch.h>
#include <vector>

#include "model/denoiser.hpp"

namespace pr::model {

/// A (possibly respaced) schedule. Index i runs over the kept steps; steps[i] is the original step
/// index the network is fed.
struct Schedule {
  std::vector<double> betas, alphas_cumprod, alphas_cumprod_prev;
  std::vector<std::int64_t> steps;

  static Schedule cosine(int T = 50);
  /// K kept steps: MDM's "ddimK" (a stride s with len(range(0, T, s)) == K) where one exists,
  /// else K evenly spaced steps; K = T is the identity.
  Schedule respaced(int K) const;
  int size() const { return static_cast<int>(betas.size()); }
  // Posterior q(x_{t−1} | x_t, x0) = N(c1·x0 + c2·x_t, exp(log_variance)).
  double c1(int i) const;
  double c2(int i) const;
  double log_variance(int i) const;  // index 0 uses index 1's (clipped), as MDM
};

/// x_t = √ᾱ_t·x0 + √(1−ᾱ_t)·ε, t [B] schedule indices.
torch::Tensor q_sample(const Schedule& s, const torch::Tensor& x0, const torch::Tensor& t, const torch::Tensor& noise);

/// x̂0 of one denoising call at schedule index i.
using DenoiseFn = std::function<torch::Tensor(const torch::Tensor& x_t, int i)>;

/// Classifier-free guidance: x̂0 = x̂0_u + s·(x̂0_c − x̂0_u), both passes as one batch of 2B. The
/// unconditional pass has zero text features (the same padding) and keeps the P&R condition.
class Guided {
 public:
  Guided(Denoiser model, const Schedule& schedule, Conditioning cond, double scale);
  torch::Tensor operator()(const torch::Tensor& x_t, int i) const;
  DenoiseFn fn() const;

 private:
  mutable Denoiser model_;
  const Schedule& schedule_;
  Conditioning both_;
  double scale_;
};

/// DDPM ancestral sampling from x_T (the noise comes from the current torch generator).
torch::Tensor ddpm_sample(const DenoiseFn& f, const Schedule& s, const torch::Tensor& x_T);
/// One DDIM (η = 0) step from schedule index i; the last step (i = 0) returns x̂0.
torch::Tensor ddim_step(const DenoiseFn& f, const Schedule& s, const torch::Tensor& x_t, int i);
/// Deterministic DDIM (η = 0) from x_T through every step of `s`.
torch::Tensor ddim_sample(const DenoiseFn& f, const Schedule& s, const torch::Tensor& x_T);

}  // namespace pr::model
