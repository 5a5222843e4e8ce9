#pragma once
// Generating motion for curated sequences (shared by `generate`, the generator node and the bench).
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "model/dno.hpp"
#include "model/training.hpp"

namespace pr::model_cli {

struct GenerateOptions {
  std::string sampler = "ddpm";  // without L_opt: ddpm | ddim
  int steps = 0;                 // sampling steps (0 = the model's 50)
  double guidance = 2.5;
  int batch = 32;
  std::uint64_t seed = 1;
  model::Condition goal = model::Condition::none;  // L_opt's goal
  model::DnoOptions dno = no_noise_optimisation();  // iterations > 0: DDIM + noise optimisation

  static model::DnoOptions no_noise_optimisation() {
    model::DnoOptions o;
    o.iterations = 0;
    return o;
  }
};

struct GeneratedMotion {
  std::string id;
  torch::Tensor joints;  // [N, 22, 3] float32, canonical frame
  int dno_iterations = -1;
  double goal_before = 0, goal_after = 0;
};

/// Motion for each item (its caption, length and conditions) with the state's EMA model.
std::vector<GeneratedMotion> generate_motions(model::TrainingState& state, const std::vector<model::MotionItem>& items,
                                              const GenerateOptions& options,
                                              const std::function<void(const std::string&)>& log);

/// Writes OUT/<id>.npy and OUT/generation.json (`info` plus a per-sequence list), atomically as a folder.
void write_predictions(const std::string& out_dir, const std::vector<GeneratedMotion>& motions, const nlohmann::json& info);

}  // namespace pr::model_cli
