#include "model/motion_torch.hpp"

namespace pr::model {

using torch::indexing::Slice;

torch::Tensor qinv(const torch::Tensor& q) {
  auto mask = torch::tensor({1.0, -1.0, -1.0, -1.0}, q.options());
  return q * mask;
}

torch::Tensor qrot(const torch::Tensor& q, const torch::Tensor& v) {
  // v + 2·(w·(u×v) + u×(u×v)), u = (x, y, z)
  auto u = q.index({"...", Slice(1, 4)});
  auto w = q.index({"...", Slice(0, 1)});
  auto uv = torch::cross(u, v, -1);
  auto uuv = torch::cross(u, uv, -1);
  return v + 2.0 * (w * uv + uuv);
}

torch::Tensor qmul(const torch::Tensor& a, const torch::Tensor& b) {
  auto aw = a.index({"...", 0}), ax = a.index({"...", 1}), ay = a.index({"...", 2}), az = a.index({"...", 3});
  auto bw = b.index({"...", 0}), bx = b.index({"...", 1}), by = b.index({"...", 2}), bz = b.index({"...", 3});
  return torch::stack({aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                       aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw},
                      -1);
}

torch::Tensor qbetween(const torch::Tensor& a, const torch::Tensor& b) {
  auto v = torch::cross(a, b, -1);
  auto w = torch::sqrt((a * a).sum(-1, true) * (b * b).sum(-1, true)) + (a * b).sum(-1, true);
  auto q = torch::cat({w, v}, -1);
  auto n = q.norm(2, -1, true);
  // Antiparallel: half a turn about a × x̂ (or a × ŷ), as the Eigen version.
  auto ax = torch::cross(a, torch::tensor({1.0, 0.0, 0.0}, a.options()).expand_as(a), -1);
  auto ay = torch::cross(a, torch::tensor({0.0, 1.0, 0.0}, a.options()).expand_as(a), -1);
  auto a2 = (a * a).sum(-1, true);
  auto axis = torch::where((ax * ax).sum(-1, true) < 1e-12 * a2, ay, ax);
  axis = axis / axis.norm(2, -1, true).clamp_min(1e-300);
  auto half_turn = torch::cat({torch::zeros_like(w), axis}, -1);
  auto degenerate = n < 1e-12 * (a2 + (b * b).sum(-1, true)) + 1e-300;
  return torch::where(degenerate, half_turn, q / n.clamp_min(1e-300));
}

torch::Tensor features_to_joints(const torch::Tensor& f) {
  TORCH_CHECK(f.size(-1) == 263, "features_to_joints: the last dimension must be 263, got ", f.size(-1));
  const auto n = f.size(-2);
  // θ_n = Σ_{k<n} ω_k (exclusive cumulative sum), q_n = (cos θ, 0, sin θ, 0).
  auto omega = f.index({"...", 0});
  auto shifted = torch::cat({torch::zeros_like(omega.index({"...", Slice(0, 1)})), omega.index({"...", Slice(0, n - 1)})}, -1);
  auto theta = torch::cumsum(shifted, -1);
  auto zeros = torch::zeros_like(theta);
  auto q = torch::stack({torch::cos(theta), zeros, torch::sin(theta), zeros}, -1);  // [..., N, 4]
  auto qi = qinv(q);
  // Root: d_n = qrot(q_n⁻¹, (v_{n−1,x}, 0, v_{n−1,z})) for n ≥ 1, summed; height from the feature.
  auto vel = f.index({"...", Slice(0, n - 1), Slice(1, 3)});
  auto vel3 = torch::stack({vel.index({"...", 0}), torch::zeros_like(vel.index({"...", 0})), vel.index({"...", 1})}, -1);
  auto step = qrot(qi.index({"...", Slice(1, n), Slice()}), vel3);
  auto root_xz = torch::cumsum(torch::cat({torch::zeros_like(step.index({"...", Slice(0, 1), Slice()})), step}, -2), -2);
  auto root = torch::stack({root_xz.index({"...", 0}), f.index({"...", 3}), root_xz.index({"...", 2})}, -1);  // [..., N, 3]
  // Joints: RIC positions rotated back, plus the root in the ground plane.
  std::vector<int64_t> shape(f.sizes().begin(), f.sizes().end() - 1);
  shape.push_back(21);
  shape.push_back(3);
  auto ric = f.index({"...", Slice(4, 67)}).reshape(shape);                        // [..., N, 21, 3]
  std::vector<int64_t> qshape(shape.begin(), shape.end() - 1);
  qshape.push_back(4);
  auto joints = qrot(qi.unsqueeze(-2).expand(qshape), ric);
  auto offset = torch::stack({root.index({"...", 0}), torch::zeros_like(root.index({"...", 0})), root.index({"...", 2})}, -1);
  joints = joints + offset.unsqueeze(-2);
  return torch::cat({root.unsqueeze(-2), joints}, -2);  // [..., N, 22, 3]
}

namespace {

const int kChains[5][6] = {{0, 2, 5, 8, 11, -1}, {0, 1, 4, 7, 10, -1}, {0, 3, 6, 9, 12, 15},
                           {9, 14, 17, 19, 21, -1}, {9, 13, 16, 18, 20, -1}};
const float kRaw[22][3] = {{0, 0, 0},  {1, 0, 0},  {-1, 0, 0}, {0, 1, 0},  {0, -1, 0}, {0, -1, 0}, {0, 1, 0},  {0, -1, 0},
                           {0, -1, 0}, {0, 1, 0},  {0, 0, 1},  {0, 0, 1},  {0, 1, 0},  {1, 0, 0},  {-1, 0, 0}, {0, 0, 1},
                           {0, -1, 0}, {0, -1, 0}, {0, -1, 0}, {0, -1, 0}, {0, -1, 0}, {0, -1, 0}};

torch::Tensor joint(const torch::Tensor& p, int j) { return p.index({Slice(), Slice(), j}); }  // [B, T, 3]

}  // namespace

torch::Tensor joints_to_features(const torch::Tensor& joints, bool fix_facing_bug, double foot_threshold) {
  TORCH_CHECK(joints.dim() == 4 && joints.size(2) == 22 && joints.size(3) == 3, "joints_to_features: expected [B, T, 22, 3]");
  const auto B = joints.size(0), T = joints.size(1);
  TORCH_CHECK(T >= 2, "joints_to_features: need at least 2 frames");
  auto opt = joints.options();
  auto unit_y = torch::tensor({0.0, 1.0, 0.0}, opt).expand({B, T, 3});
  auto unit_z = torch::tensor({0.0, 0.0, 1.0}, opt);
  // Canonicalise (§3.1): floor, root xz of frame 0, facing of frame 0 → +Z.
  auto floor = std::get<0>(joints.index({"...", 1}).flatten(1).min(1));                      // [B]
  auto origin = torch::stack({joints.index({Slice(), 0, 0, 0}), floor, joints.index({Slice(), 0, 0, 2})}, -1);  // [B, 3]
  auto p = joints - origin.view({B, 1, 1, 3});
  auto f0 = p.index({Slice(), 0});                                                              // [B, 22, 3]
  auto across0 = (f0.index({Slice(), 2}) - f0.index({Slice(), 1})) + (f0.index({Slice(), 17}) - f0.index({Slice(), 16}));
  across0 = across0 / across0.norm(2, -1, true);
  auto fwd0 = torch::cross(unit_y.index({Slice(), 0}), across0, -1);
  fwd0 = fwd0 / fwd0.norm(2, -1, true);
  auto q0 = qbetween(fwd0, unit_z.expand({B, 3}));                                             // [B, 4]
  auto g = qrot(q0.view({B, 1, 1, 4}).expand({B, T, 22, 4}), p);                               // global positions

  // Facing per frame (§3.3), smoothed with the σ = 20 Gaussian (edge replication).
  auto across = fix_facing_bug ? (joint(g, 2) - joint(g, 1)) + (joint(g, 17) - joint(g, 16))
                               : (joint(g, 1) - joint(g, 2)) + (joint(g, 17) - joint(g, 16));
  across = across / across.norm(2, -1, true);
  auto fwd = torch::cross(unit_y, across, -1);                                                 // [B, T, 3]
  const int radius = 80;
  auto k = torch::arange(-radius, radius + 1, opt);
  auto kernel = torch::exp(-0.5 * k * k / 400.0);
  kernel = (kernel / kernel.sum()).view({1, 1, -1}).repeat({3, 1, 1});
  auto x = fwd.permute({0, 2, 1});                                                              // [B, 3, T]
  auto padded = torch::cat({x.index({"...", Slice(0, 1)}).expand({B, 3, radius}), x,
                            x.index({"...", Slice(T - 1, T)}).expand({B, 3, radius})},
                           -1);
  const std::vector<int64_t> one{1}, none{0};
  fwd = torch::conv1d(padded, kernel, torch::Tensor(), one, none, one, /*groups=*/3).permute({0, 2, 1});  // [B, T, 3]
  fwd = fwd / fwd.norm(2, -1, true);
  auto r = qbetween(fwd, unit_z.expand({B, T, 3}));                                            // [B, T, 4]
  auto identity = torch::tensor({1.0, 0.0, 0.0, 0.0}, opt).expand({B, 1, 4});
  r = torch::cat({identity, r.index({Slice(), Slice(1, T)})}, 1);
  // qfix: keep the sign continuous along time (a running product of the dot-product signs).
  auto dots = (r.index({Slice(), Slice(1, T)}) * r.index({Slice(), Slice(0, T - 1)})).sum(-1);
  auto flips = torch::where(dots < 0, -torch::ones_like(dots), torch::ones_like(dots));
  auto sign = torch::cat({torch::ones({B, 1}, opt), torch::cumprod(flips, 1)}, 1);
  r = r * sign.unsqueeze(-1);

  // Swing-only IK per chain (§3.5) → 6-D rotations of joints 1..21.
  std::vector<torch::Tensor> local(22);
  for (const auto& chain : kChains) {
    auto R = r;
    for (int i = 0; i + 1 < 6 && chain[i + 1] >= 0; ++i) {
      const int c = chain[i + 1];
      auto u = torch::tensor({kRaw[c][0], kRaw[c][1], kRaw[c][2]}, opt).expand({B, T, 3});
      auto v = joint(g, c) - joint(g, chain[i]);
      v = v / v.norm(2, -1, true);
      auto L = qmul(qinv(R), qbetween(u, v));
      local[c] = L;
      R = qmul(R, L);
    }
  }
  std::vector<torch::Tensor> rot6;
  for (int j = 1; j < 22; ++j) {
    auto q = local[j];
    auto w = q.index({"...", 0}), qx = q.index({"...", 1}), qy = q.index({"...", 2}), qz = q.index({"...", 3});
    auto s = 2.0 / (q * q).sum(-1);
    rot6.push_back(torch::stack({1 - s * (qy * qy + qz * qz), s * (qx * qy + qz * w), s * (qx * qz - qy * w),
                                 s * (qx * qy - qz * w), 1 - s * (qx * qx + qz * qz), s * (qy * qz + qx * w)},
                                -1));
  }
  auto r_t = r.index({Slice(), Slice(0, T - 1)}), r_next = r.index({Slice(), Slice(1, T)});
  auto dq = qmul(r_next, qinv(r_t));
  auto omega = torch::asin(dq.index({"...", 2}).clamp(-1, 1)).unsqueeze(-1);                  // [B, T−1, 1]
  auto vel = qrot(r_next, joint(g, 0).index({Slice(), Slice(1, T)}) - joint(g, 0).index({Slice(), Slice(0, T - 1)}));
  auto root_y = joint(g, 0).index({Slice(), Slice(0, T - 1), Slice(1, 2)});
  auto gt = g.index({Slice(), Slice(0, T - 1)});                                              // [B, T−1, 22, 3]
  auto root_xz = gt.index({Slice(), Slice(), Slice(0, 1)}) * torch::tensor({1.0, 0.0, 1.0}, opt);
  auto r_exp = r_t.unsqueeze(2).expand({B, T - 1, 22, 4});
  auto ric = qrot(r_exp, gt - root_xz).index({Slice(), Slice(), Slice(1, 22)}).reshape({B, T - 1, 63});
  auto rot = torch::stack(rot6, 2).index({Slice(), Slice(0, T - 1)}).reshape({B, T - 1, 126});
  auto lvel = qrot(r_exp, g.index({Slice(), Slice(1, T)}) - gt).reshape({B, T - 1, 66});
  const int feet[4] = {7, 10, 8, 11};
  std::vector<torch::Tensor> contacts;
  for (int fj : feet) {
    auto d = joint(g, fj).index({Slice(), Slice(1, T)}) - joint(g, fj).index({Slice(), Slice(0, T - 1)});
    contacts.push_back(((d * d).sum(-1) < foot_threshold).to(opt.dtype()));
  }
  return torch::cat({omega, vel.index({"...", Slice(0, 1)}), vel.index({"...", Slice(2, 3)}), root_y, ric, rot, lvel,
                     torch::stack(contacts, -1)},
                    -1);
}

}  // namespace pr::model
