#include "model/dno.hpp"

#include <cmath>

#include "model/motion_torch.hpp"

namespace pr::model {

using torch::indexing::None;
using torch::indexing::Slice;

torch::Tensor frame_padding(const torch::Tensor& lengths, std::int64_t n) {
  auto idx = torch::arange(n, lengths.options()).unsqueeze(0);
  return idx >= lengths.unsqueeze(1);
}

DnoTargets DnoTargets::select(const torch::Tensor& rows) const {
  DnoTargets t = *this;
  t.start_pose = start_pose.index_select(0, rows);
  if (goal_pose.defined()) t.goal_pose = goal_pose.index_select(0, rows);
  if (location.defined()) t.location = location.index_select(0, rows);
  t.lengths = lengths.index_select(0, rows);
  return t;
}

DnoLosses dno_losses(const torch::Tensor& X, const DnoTargets& t, double jerk_weight, bool either_wrist) {
  const auto b = X.size(0), n = X.size(1);
  auto lengths = t.lengths.to(X.device());
  auto last = X.index({torch::arange(b, lengths.options()), lengths - 1});  // [B, 22, 3]
  DnoLosses l;
  l.init = (X.index({Slice(), 0}) - t.start_pose).pow(2).mean({1, 2});
  if (t.goal == Condition::goal_pose) {
    l.goal = (last - t.goal_pose).pow(2).mean({1, 2});
    l.goal_distance = (last - t.goal_pose).norm(2, -1).mean(-1).detach();
  } else {
    auto d = t.location - last.index({Slice(), 21});
    l.goal = d.pow(2).sum(-1);
    if (either_wrist) l.goal = torch::minimum(l.goal, (t.location - last.index({Slice(), 20})).pow(2).sum(-1));
    l.goal_distance = l.goal.detach().sqrt();
  }
  if (n >= 4) {
    auto v = X.index({Slice(), Slice(1, None)}) - X.index({Slice(), Slice(0, -1)});
    auto a = v.index({Slice(), Slice(1, None)}) - v.index({Slice(), Slice(0, -1)});
    auto j = (a.index({Slice(), Slice(1, None)}) - a.index({Slice(), Slice(0, -1)})).norm(2, -1);  // [B, N−3, 22]
    auto valid = torch::arange(n - 3, lengths.options()).unsqueeze(0) < (lengths - 3).unsqueeze(1);
    j = j * valid.unsqueeze(-1).to(j.dtype());
    l.jerk = std::get<0>(j.flatten(1).max(-1));
  } else {
    l.jerk = torch::zeros({b}, X.options());
  }
  l.total = l.init + l.goal + jerk_weight * l.jerk;
  return l;
}

torch::Tensor decorrelation(const torch::Tensor& z_in) {
  auto z = z_in;
  auto n = z.size(1);
  std::int64_t p2 = 1;
  while (p2 < n) p2 *= 2;
  if (p2 != n) z = torch::cat({z, torch::randn({z.size(0), p2 - n}, z.options())}, 1);
  auto loss = torch::zeros({}, z.options());
  while (true) {
    loss = loss + (z * torch::roll(z, 1, 1)).mean().pow(2);
    if (z.size(1) <= 2) break;
    z = z.view({z.size(0), z.size(1) / 2, 2}).mean(-1);
  }
  return loss;
}

namespace {

// Temporarily freezes a model: eval mode, no weight gradients.
class Frozen {
 public:
  explicit Frozen(Denoiser m) : m_(std::move(m)), training_(m_->is_training()) {
    for (auto& p : m_->parameters()) {
      flags_.push_back(p.requires_grad());
      p.set_requires_grad(false);
    }
    m_->eval();
  }
  ~Frozen() {
    auto ps = m_->parameters();
    for (std::size_t i = 0; i < ps.size(); ++i) ps[i].set_requires_grad(flags_[i]);
    m_->train(training_);
  }

 private:
  Denoiser m_;
  bool training_;
  std::vector<bool> flags_;
};

torch::Tensor joints_of(const torch::Tensor& x, const DnoTargets& t) {
  return features_to_joints(x * t.std + t.mean);
}

}  // namespace

DnoResult optimise_noise(Denoiser model, const Schedule& model_schedule, const Conditioning& cond_in, torch::Tensor z0,
                         const DnoTargets& targets_in, const DnoOptions& o) {
  Frozen frozen(model);
  const Schedule s = model_schedule.respaced(std::min(o.steps, model_schedule.size()));
  const auto B = z0.size(0), N = z0.size(1);
  const auto device = z0.device();
  Conditioning cond = cond_in;
  DnoTargets targets = targets_in;
  targets.lengths = targets.lengths.to(device);
  cond.frame_pad = frame_padding(targets.lengths, N);
  auto lengths = targets.lengths.cpu();

  torch::Tensor z = z0.detach().clone();
  auto m = torch::zeros_like(z), v = torch::zeros_like(z);
  torch::Tensor x_out = torch::zeros_like(z);
  std::vector<bool> done(B, false);
  DnoResult r;
  r.iterations.assign(B, 0);
  r.goal_before.assign(B, 0);
  r.goal_after.assign(B, 0);
  const double b1 = 0.9, b2 = 0.999, eps = 1e-8;
  // DNO warms up over 50 of its 500 iterations; shorter runs keep that tenth.
  const int warmup = std::min(o.warmup, std::max(1, o.iterations / 10));

  for (int k = 0; k < o.iterations; ++k) {
    std::vector<std::int64_t> active;
    for (std::int64_t b = 0; b < B; ++b)
      if (!done[b]) active.push_back(b);
    if (active.empty()) break;
    auto rows = torch::tensor(active, torch::TensorOptions().dtype(torch::kInt64).device(device));
    const Conditioning c = cond.select(rows);
    const DnoTargets t = targets.select(rows);
    Guided guided(model, s, c, o.guidance);
    const DenoiseFn f = guided.fn();
    auto za = z.index_select(0, rows);

    // Forward through every DDIM step; then the loss on the joints of the result.
    torch::Tensor x, grad;
    DnoLosses losses;
    if (o.checkpoint) {
      std::vector<torch::Tensor> inputs;
      {
        torch::NoGradGuard no_grad;
        x = za;
        for (int i = s.size() - 1; i >= 0; --i) {
          inputs.push_back(x);
          x = ddim_step(f, s, x, i);
        }
      }
      auto leaf = x.detach().requires_grad_(true);
      losses = dno_losses(joints_of(leaf, t), t, o.jerk_weight, o.either_wrist);
      grad = torch::autograd::grad({losses.total.sum()}, {leaf})[0];
      // Backward step by step, recomputing each step's forward (memory of one step at a time).
      for (int i = 0; i < s.size(); ++i) {
        auto in = inputs[s.size() - 1 - i].detach().requires_grad_(true);
        auto out = ddim_step(f, s, in, i);
        grad = torch::autograd::grad({out}, {in}, {grad})[0];
      }
    } else {
      auto leaf = za.detach().requires_grad_(true);
      auto xg = ddim_sample(f, s, leaf);
      losses = dno_losses(joints_of(xg, t), t, o.jerk_weight, o.either_wrist);
      grad = torch::autograd::grad({losses.total.sum()}, {leaf})[0];
      x = xg.detach();
    }
    // The decorrelation term on each sample's valid frames.
    auto zleaf = za.detach().requires_grad_(true);
    auto reg = torch::zeros({}, z.options());
    for (std::size_t a = 0; a < active.size(); ++a) {
      const auto len = lengths[active[a]].item<std::int64_t>();
      reg = reg + decorrelation(zleaf[a].narrow(0, 0, len).transpose(0, 1));
    }
    grad = grad + torch::autograd::grad({o.decorrelation * reg}, {zleaf})[0];

    // Record, stop samples whose goal is met, normalise and step the rest.
    auto dist = losses.goal_distance.cpu();
    std::vector<std::int64_t> keep;
    for (std::size_t a = 0; a < active.size(); ++a) {
      const auto b = active[a];
      x_out[b] = x[a];
      r.iterations[b] = k + 1;
      r.goal_after[b] = dist[a].item<double>();
      if (k == 0) r.goal_before[b] = r.goal_after[b];
      if (o.stop_distance > 0 && r.goal_after[b] < o.stop_distance) done[b] = true;
      else keep.push_back(static_cast<std::int64_t>(a));
    }
    if (o.progress) o.progress(k, static_cast<int>(active.size()), dist.mean().item<double>());
    if (keep.empty()) continue;
    auto keep_t = torch::tensor(keep, torch::TensorOptions().dtype(torch::kInt64).device(device));
    auto g = grad.index_select(0, keep_t);
    g = g / g.flatten(1).norm(2, 1).clamp_min(1e-12).view({-1, 1, 1});
    auto idx = rows.index_select(0, keep_t);
    const double lr = o.lr * std::min(1.0, warmup > 0 ? double(k) / warmup : 1.0) *
                      0.5 * (std::cos(M_PI * k / o.iterations) + 1);
    const double step = k + 1;
    auto mb = b1 * m.index_select(0, idx) + (1 - b1) * g;
    auto vb = b2 * v.index_select(0, idx) + (1 - b2) * g * g;
    m.index_copy_(0, idx, mb);
    v.index_copy_(0, idx, vb);
    auto update = (mb / (1 - std::pow(b1, step))) / ((vb / (1 - std::pow(b2, step))).sqrt() + eps);
    z.index_copy_(0, idx, z.index_select(0, idx) - lr * update);
  }

  // Samples that ran every iteration: the motion of their final noise (dno.md's recommendation).
  std::vector<std::int64_t> rest;
  for (std::int64_t b = 0; b < B; ++b)
    if (!done[b]) rest.push_back(b);
  if (!rest.empty()) {
    torch::NoGradGuard no_grad;
    auto rows = torch::tensor(rest, torch::TensorOptions().dtype(torch::kInt64).device(device));
    const DnoTargets t = targets.select(rows);
    Guided guided(model, s, cond.select(rows), o.guidance);
    auto x = ddim_sample(guided.fn(), s, z.index_select(0, rows));
    auto d = dno_losses(joints_of(x, t), t, o.jerk_weight, o.either_wrist).goal_distance.cpu();
    for (std::size_t a = 0; a < rest.size(); ++a) {
      x_out[rest[a]] = x[static_cast<std::int64_t>(a)];
      r.goal_after[rest[a]] = d[static_cast<std::int64_t>(a)].item<double>();
    }
  }
  r.x0 = x_out;
  {
    torch::NoGradGuard no_grad;
    r.joints = joints_of(x_out, targets);
  }
  return r;
}

}  // namespace pr::model
