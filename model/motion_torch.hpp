#pragma once
// g (HumanML3D recover_from_ric) in libtorch: batched and differentiable, for training losses and
// noise optimisation. Agrees with nodes/motion/motion.hpp's Eigen g (tests check both).
#include <torch/torch.h>

namespace pr::model {

/// Quaternion ops on [..., 4] (w, x, y, z) and [..., 3] tensors, broadcasting like HumanML3D's.
torch::Tensor qinv(const torch::Tensor& q);
torch::Tensor qrot(const torch::Tensor& q, const torch::Tensor& v);
torch::Tensor qmul(const torch::Tensor& a, const torch::Tensor& b);
torch::Tensor qbetween(const torch::Tensor& a, const torch::Tensor& b);

/// De-normalised features [..., N, 263] → joints [..., N, 22, 3] in the canonical frame.
torch::Tensor features_to_joints(const torch::Tensor& features);

/// g⁻¹, batched: world joints [B, T, 22, 3] (Y-up, 20 fps) → features [B, T−1, 263] of each
/// clip's canonicalised motion (the Eigen joints_to_features, without retargeting).
torch::Tensor joints_to_features(const torch::Tensor& joints, bool fix_facing_bug = false,
                                 double foot_threshold = 0.002);

}  // namespace pr::model
