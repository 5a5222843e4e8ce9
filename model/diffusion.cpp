#include "model/diffusion.hpp"

#include <cmath>
#include <set>
#include <stdexcept>

namespace pr::model {

namespace {
double cosine_alpha_bar(double s) {
  const double c = std::cos((s + 0.008) / 1.008 * M_PI / 2);
  return c * c;
}

Schedule from_betas(std::vector<double> betas, std::vector<std::int64_t> steps) {
  Schedule s;
  s.betas = std::move(betas);
  s.steps = std::move(steps);
  double prod = 1;
  for (double b : s.betas) {
    s.alphas_cumprod_prev.push_back(prod);
    prod *= 1 - b;
    s.alphas_cumprod.push_back(prod);
  }
  return s;
}

torch::Tensor gather(const std::vector<double>& v, const torch::Tensor& t, const torch::Tensor& like) {
  auto table = torch::tensor(v, torch::TensorOptions().dtype(torch::kFloat64)).to(like.device());
  auto g = table.index_select(0, t.to(like.device())).to(like.dtype());
  std::vector<std::int64_t> shape(like.dim(), 1);
  shape[0] = like.size(0);
  return g.view(shape);
}
}  // namespace

Schedule Schedule::cosine(int T) {
  if (T < 2) throw std::invalid_argument("a schedule needs at least 2 steps");
  std::vector<double> betas;
  std::vector<std::int64_t> steps;
  for (int i = 0; i < T; ++i) {
    betas.push_back(std::min(1 - cosine_alpha_bar(double(i + 1) / T) / cosine_alpha_bar(double(i) / T), 0.999));
    steps.push_back(i);
  }
  return from_betas(betas, steps);
}

Schedule Schedule::respaced(int K) const {
  const int T = size();
  if (K < 1 || K > T) throw std::invalid_argument("respacing to " + std::to_string(K) + " of " + std::to_string(T) + " steps");
  std::set<int> keep;
  for (int stride = 1; stride <= T && keep.empty(); ++stride)
    if ((T + stride - 1) / stride == K)
      for (int i = 0; i < T; i += stride) keep.insert(i);
  if (keep.empty()) {  // no exact stride: K evenly spaced steps including the first and last
    for (int k = 0; k < K; ++k) keep.insert(K == 1 ? 0 : static_cast<int>(std::lround(k * double(T - 1) / (K - 1))));
  }
  std::vector<double> betas;
  std::vector<std::int64_t> steps;
  double last = 1;
  for (int i = 0; i < T; ++i)
    if (keep.count(i)) {
      betas.push_back(1 - alphas_cumprod[i] / last);
      last = alphas_cumprod[i];
      steps.push_back(this->steps[i]);
    }
  return from_betas(betas, steps);
}

double Schedule::c1(int i) const { return betas[i] * std::sqrt(alphas_cumprod_prev[i]) / (1 - alphas_cumprod[i]); }
double Schedule::c2(int i) const {
  return (1 - alphas_cumprod_prev[i]) * std::sqrt(1 - betas[i]) / (1 - alphas_cumprod[i]);
}
double Schedule::log_variance(int i) const {
  const int k = (i == 0 && size() > 1) ? 1 : i;
  return std::log(betas[k] * (1 - alphas_cumprod_prev[k]) / (1 - alphas_cumprod[k]));
}

torch::Tensor q_sample(const Schedule& s, const torch::Tensor& x0, const torch::Tensor& t, const torch::Tensor& noise) {
  std::vector<double> a, b;
  for (double ab : s.alphas_cumprod) {
    a.push_back(std::sqrt(ab));
    b.push_back(std::sqrt(1 - ab));
  }
  return gather(a, t, x0) * x0 + gather(b, t, x0) * noise;
}

Guided::Guided(Denoiser model, const Schedule& schedule, Conditioning cond, double scale)
    : model_(std::move(model)), schedule_(schedule), scale_(scale) {
  Conditioning uncond = cond;
  uncond.text = torch::zeros_like(cond.text);
  both_ = cond.concat(uncond);
}

torch::Tensor Guided::operator()(const torch::Tensor& x_t, int i) const {
  const auto b = x_t.size(0);
  auto t = torch::full({2 * b}, schedule_.steps[i], torch::TensorOptions().dtype(torch::kInt64).device(x_t.device()));
  auto out = model_->forward(torch::cat({x_t, x_t}), t, both_);
  auto cond = out.narrow(0, 0, b), uncond = out.narrow(0, b, b);
  return uncond + scale_ * (cond - uncond);
}

DenoiseFn Guided::fn() const {
  return [this](const torch::Tensor& x, int i) { return (*this)(x, i); };
}

torch::Tensor ddpm_sample(const DenoiseFn& f, const Schedule& s, const torch::Tensor& x_T) {
  auto x = x_T;
  for (int i = s.size() - 1; i >= 0; --i) {
    auto x0 = f(x, i);
    auto mean = s.c1(i) * x0 + s.c2(i) * x;
    x = i > 0 ? mean + std::exp(0.5 * s.log_variance(i)) * torch::randn_like(x) : x0;
  }
  return x;
}

torch::Tensor ddim_step(const DenoiseFn& f, const Schedule& s, const torch::Tensor& x_t, int i) {
  auto x0 = f(x_t, i);
  if (i == 0) return x0;
  const double ab = s.alphas_cumprod[i], ab_prev = s.alphas_cumprod_prev[i];
  auto eps = (x_t / std::sqrt(ab) - x0) / std::sqrt(1 / ab - 1);
  return std::sqrt(ab_prev) * x0 + std::sqrt(1 - ab_prev) * eps;
}

torch::Tensor ddim_sample(const DenoiseFn& f, const Schedule& s, const torch::Tensor& x_T) {
  auto x = x_T;
  for (int i = s.size() - 1; i >= 0; --i) x = ddim_step(f, s, x, i);
  return x;
}

}  // namespace pr::model
