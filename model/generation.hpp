#pragma once
// Generating motion for curated sequences — shared by `primereach generate` and the generator
// graph node: guided DDPM/DDIM sampling, or DDIM with noise optimisation (L_opt), in batches of
// similar length. Each sequence's initial noise comes from its own (seed, id) generator, so a
// motion does not depend on the batch it was generated in.
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "model/dno.hpp"
#include "model/training.hpp"

namespace pr::model {

struct GenerateOptions {
  std::string sampler = "ddpm";  // without L_opt: ddpm | ddim
  int steps = 0;                 // sampling steps (0 = the model's 50)
  double guidance = 2.5;
  int batch = 32;
  std::uint64_t seed = 1;
  Condition goal = Condition::none;         // L_opt's goal
  DnoOptions dno = no_noise_optimisation();  // iterations > 0: DDIM + noise optimisation

  static DnoOptions no_noise_optimisation() {
    DnoOptions o;
    o.iterations = 0;
    return o;
  }
  /// The settings as generation.json records them.
  nlohmann::json to_json() const;
};

struct GeneratedMotion {
  std::string id;
  torch::Tensor joints;  // [N, 22, 3] float32, canonical frame
  int dno_iterations = -1;
  double goal_before = 0, goal_after = 0;
};

/// Progress: units done of the total (sequences, or L_opt iterations over all batches), and a detail.
using GenerationProgress = std::function<void(long done, long total, const std::string& detail)>;

/// Motion for each item (its caption, length and conditions) with the state's EMA model.
/// Throws std::invalid_argument when L_opt is asked for without a goal.
std::vector<GeneratedMotion> generate_motions(TrainingState& state, const std::vector<MotionItem>& items,
                                              const GenerateOptions& options, const GenerationProgress& progress = {});

/// The torch device `name` (cpu | cuda) with `threads` intra-op threads (0 = every core; inter-op
/// stays at one: the batches are the parallelism). Throws std::invalid_argument for a device this
/// build cannot use.
torch::Device torch_device(const std::string& name, int threads);

/// Writes OUT/<id>.npy and OUT/generation.json (`info` plus a per-sequence list), atomically as a folder.
void write_predictions(const std::string& out_dir, const std::vector<GeneratedMotion>& motions, const nlohmann::json& info);

}  // namespace pr::model
