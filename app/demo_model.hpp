#pragma once
// The main job's model stage (see demo_model.cpp).
#include <string>
#include <vector>

namespace pr::cli {

struct ModelStageOptions {
  std::string out, size = "small";
  std::vector<std::string> bvh;             // the pretraining corpus (empty: the curated training text)
  std::vector<std::string> train_datasets;  // curated folders whose train split fine-tunes
  std::string eval_dataset;                 // the curated folder whose test split is generated
  // Sized for about 20 minutes on 2 cores: far shorter schedules than the paper's (600K and 250K
  // steps), so the learning rates are higher than its 1e-4 and 5e-5.
  int pretrain_steps = 300, pretrain_batch = 32, pretrain_frames = 96;
  int finetune_steps = 250, finetune_batch = 16;
  double pretrain_lr = 3e-4, finetune_lr = 3e-4;
  // L_opt: 128 iterations of 2 DDIM steps, a sequence stops once its wrist is within 8 cm (Reach
  // counts 10 cm); batches of 12 sequences of similar length pad less than one batch of all.
  // No max-jerk term and the nearer wrist (README: deviations): the small model's motion has
  // frame-to-frame spikes whose jerk would take the whole unit-norm gradient. No gradient
  // checkpointing: the small model's graph fits in memory and the recomputation costs 40 %.
  int dno_iters = 128, dno_steps = 2, generate_batch = 12;
  double dno_lr = 0.1, dno_stop = 0.08, dno_jerk = 0;
  std::string dno_wrist = "either";
  bool dno_checkpoint = false;
  int threads = 0;
  unsigned long seed = 1;
  // Released models (scripts/train-release.sh: small-text.pt, small-goal-pose.pt,
  // small-object-location.pt), evaluated beside the minutes-trained ones when they are there.
  std::string released = "models";
};

/// A method of the paper's table as the model stage generates it: its predictions are in
/// OUT/predictions/<slug>; condition is its table block (empty: both, as MDM's). With `released`,
/// also the released models found there (rows marked "(released)").
struct GeneratedMethod {
  std::string slug, name, checkpoint, condition;
  bool dno = false;
};
std::vector<GeneratedMethod> generated_methods(const std::string& out, const std::string& released = "");

/// Pretrain → fine-tune (text, goal pose, object location) → generate every method → evaluate;
/// prints the table. Returns an exit code; throws std::runtime_error when a stage fails.
int run_model_stage(const ModelStageOptions& options);

}  // namespace pr::cli
