#pragma once
// Diffusion noise optimisation, P&R's L_opt (dno.md §2): Adam on the initial noise through a
// deterministic DDIM sampler, per-sample unit-norm gradients, the decorrelation regulariser and
// L_init + L_goal + α·L_jerk on the recovered joints.
//
// CPU levers beyond the spec (all options, see DnoOptions): fewer DDIM steps inside the
// optimisation (the paper's ablation), per-step gradient checkpointing (memory ∝ one step), frozen
// weights (no weight gradients are computed) and stopping a sample once its goal is met.
#include <functional>
#include <torch/torch.h>
#include <vector>

#include "model/diffusion.hpp"

namespace pr::model {

struct DnoOptions {
  int iterations = 400;         // M
  double lr = 0.05;             // initial learning rate
  int warmup = 50;              // lr·k/warmup for k < warmup (at most a tenth of the iterations)
  int steps = 50;               // DDIM steps inside the optimisation (respaced from the model's)
  double guidance = 2.5;        // CFG scale of the sampler
  double decorrelation = 1000;  // weight of the noise decorrelation term
  double jerk_weight = 0.5;     // α
  /// Location goal: the right wrist (joint 21, as the paper writes L_goal), or whichever wrist
  /// is nearer the object at the last frame (a deviation: people reach with either hand, and
  /// Reach Success accepts either wrist).
  bool either_wrist = false;
  bool checkpoint = true;       // recompute each step in the backward pass instead of keeping its graph
  /// Stop optimising a sample once its goal is met: location — right wrist within this distance
  /// (m) of the object at the last frame; goal pose — mean joint error of the last frame below it.
  /// 0 runs every iteration.
  double stop_distance = 0;
  std::function<void(int iteration, int active, double mean_goal_loss)> progress;
};

/// The targets in the canonical frame (metres): start pose x¹ [B, 22, 3], and the goal pose x^N
/// [B, 22, 3] or the object location o [B, 3]; lengths [B] (valid frames of each sample).
struct DnoTargets {
  Condition goal = Condition::object_location;
  torch::Tensor start_pose, goal_pose, location, lengths;
  torch::Tensor mean, std;  // [263] de-normalisation
  DnoTargets select(const torch::Tensor& rows) const;
};

struct DnoLosses {
  torch::Tensor init, goal, jerk, total;  // [B]
  torch::Tensor goal_distance;            // [B] metres (wrist-object distance, or last-frame mean joint error)
};
/// The per-sample losses of joints X [B, N, 22, 3] (variable lengths). `either_wrist`: the
/// location goal is the nearer wrist's (see DnoOptions).
DnoLosses dno_losses(const torch::Tensor& joints, const DnoTargets& t, double jerk_weight, bool either_wrist = false);

/// The decorrelation regulariser of noise z [C, n] (one sample's valid frames), DNO's definition.
torch::Tensor decorrelation(const torch::Tensor& z);

struct DnoResult {
  torch::Tensor x0;      // [B, N, 263] normalised features of the final motion
  torch::Tensor joints;  // [B, N, 22, 3]
  std::vector<int> iterations;              // per sample, how many were run
  std::vector<double> goal_before, goal_after;  // goal distance (m) of the first and the returned motion
};

/// Optimises z0 [B, N, 263] for `model` (frozen while it runs) under `cond` (frame padding set from
/// the lengths). The model's own schedule `schedule` is respaced to options.steps.
DnoResult optimise_noise(Denoiser model, const Schedule& schedule, const Conditioning& cond, torch::Tensor z0,
                         const DnoTargets& targets, const DnoOptions& options);

/// Frame padding [B, N] (true = pad) for lengths [B].
torch::Tensor frame_padding(const torch::Tensor& lengths, std::int64_t n);

}  // namespace pr::model
