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
  int pretrain_steps = 1500, pretrain_batch = 32, pretrain_frames = 96;
  int finetune_steps = 600, finetune_batch = 16;
  int dno_iters = 30, dno_steps = 10;
  double dno_stop = 0.05;
  int threads = 0;
  unsigned long seed = 1;
};

/// Pretrain → fine-tune (text, goal pose, object location) → generate every method → evaluate;
/// prints the table. Returns an exit code; throws std::runtime_error when a stage fails.
int run_model_stage(const ModelStageOptions& options);

}  // namespace pr::cli
