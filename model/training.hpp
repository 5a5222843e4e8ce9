#pragma once
// Training the denoiser (diffusion-model.md §6): text-motion corpora, batches with frame masks,
// L_simple (+ L_joint through the differentiable g), AdamW, EMA, and checkpoints that carry their
// whole configuration. Every step's randomness is seeded from (seed, step), so a resumed run
// continues exactly as an uninterrupted one.
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <torch/torch.h>
#include <vector>

#include "model/denoiser.hpp"
#include "model/diffusion.hpp"

namespace pr::model {

/// One training motion: de-normalised features [n, 263] (float32), its caption and, for curated
/// P&R sequences, the 201-dim conditions row.
struct MotionItem {
  std::string id, caption;
  torch::Tensor features, conditions;
};

/// The text-motion corpus for pretraining from BVH files or folders (Bandai-Namco: captions from
/// the content and style labels of the file name; CMU: the trial description of
/// cmu_trial_descriptions.csv beside the files). Clips go through g⁻¹ at 20 fps. Files that cannot
/// be read are logged and skipped; `skipped` counts them.
std::vector<MotionItem> bvh_corpus(const std::vector<std::string>& paths, int* skipped = nullptr);
/// The caption a BVH file gets ("" when none is known).
std::string bvh_caption(const std::string& path);

/// The sequences of a curated dataset with features (`split`: train, test or all).
std::vector<MotionItem> curated_corpus(const std::string& dataset_dir, const std::string& split);

/// Feature mean and HumanML3D-grouped std over a corpus, [263] float32 each.
std::pair<torch::Tensor, torch::Tensor> feature_statistics(const std::vector<MotionItem>& items);

struct TrainOptions {
  int steps = 1000, batch = 64;
  double lr = 1e-4;
  double ema = 0.9999;      // β_ema; with ema_warmup the step-k decay is min(β, (1+k)/(10+k))
  bool ema_warmup = true;   // deviation for short runs: a 0.9999 EMA barely moves in a few thousand steps
  double p_uncond = 0.2;    // text dropped per sample (CFG)
  bool joint_loss = false;  // L_joint (fine-tuning)
  // MDM's geometric losses (diffusion-model.md §6), weights 0 = off. Both are taken on the joints
  // g(x̂0) that L_joint uses, not on the features (a deviation, README): λ_vel on the frame-to-frame
  // joint displacements against the ground truth's; λ_foot on the predicted displacement of joints
  // 7, 10, 8, 11 wherever the ground truth's moves ≤ 1 cm (the foot is planted).
  double velocity_loss = 0, foot_loss = 0;
  int max_frames = 150;     // N for pretraining crops; fine-tuning sequences longer than this are cut
  bool random_crop = true;  // MDM's crop (pretraining); false: whole sequences (fine-tuning)
  std::uint64_t seed = 1;
  nlohmann::json to_json() const;
};

/// MDM's geometric losses on joints [B, N, 22, 3] (predicted, ground truth) over the frame pairs
/// whose two frames are valid (mask [B, N], 1 = valid): velocity = mean over pairs and the 66
/// coordinates of (Δp − Δg)²; foot = mean over pairs and the 12 coordinates of joints 7, 10, 8, 11
/// of Δp², counted where |Δg| ≤ 1 cm; each a per-sequence mean, then the batch's.
struct GeometricLoss {
  torch::Tensor velocity, foot;
};
GeometricLoss geometric_losses(const torch::Tensor& predicted, const torch::Tensor& truth, const torch::Tensor& mask);

/// Everything a checkpoint holds.
struct TrainingState {
  ModelConfig config;
  Tokenizer tokenizer;
  torch::Tensor mean, std;  // [263] float32, the normalisation the model was trained with
  Denoiser model{nullptr}, ema{nullptr};
  std::shared_ptr<torch::optim::AdamW> optimizer;
  std::int64_t step = 0;
  nlohmann::json info;  // stage, options, corpus and parent checkpoints (free-form, saved as JSON)
  torch::Device device = torch::kCPU;
  bool ema_only = false;  // loaded from a released checkpoint: model = the EMA weights, no optimiser state
};

/// A fresh model (and its EMA copy and optimiser) for `config`, initialised from `seed`.
TrainingState new_training_state(const ModelConfig& config, Tokenizer tokenizer, torch::Tensor mean, torch::Tensor std,
                                 double lr, torch::Device device, std::uint64_t seed = 1);
/// A fine-tuning state from a (pretrained) checkpoint: the pretrained EMA weights, a condition
/// projection for `condition` (zero-initialised), the vocabulary extended by `captions`, a new optimiser;
/// `time_to_arrival` adds the (zero-initialised) frames-to-the-end embedding (ModelConfig);
/// `injection` is how the condition reaches the memory (Injection::cross_attention: the CA ablation).
TrainingState fine_tuning_state(const TrainingState& pretrained, Condition condition,
                                const std::vector<std::string>& captions, double lr, std::uint64_t seed = 1,
                                bool time_to_arrival = false, Injection injection = Injection::add);

/// One optimisation step on a batch drawn from `items` (seeded by options.seed and state.step).
/// Returns the losses (total = simple + joint + λ_vel·velocity + λ_foot·foot; the parts unweighted).
struct StepLoss {
  double total = 0, simple = 0, joint = 0, velocity = 0, foot = 0;
};
StepLoss train_step(TrainingState& state, const std::vector<MotionItem>& items, const TrainOptions& options,
                    const Schedule& schedule);

/// The loss (no update, eval mode) of the batch `seed` draws: a fixed yardstick for progress.
double evaluation_loss(TrainingState& state, const std::vector<MotionItem>& items, const TrainOptions& options,
                       const Schedule& schedule, std::uint64_t seed);

/// A checkpoint records two versions, and a checkpoint of any other is refused with a message
/// that names the file and both versions (rather than loaded into a network it does not fit):
/// the format (the archive's parts: model, ema, optimizer, meta, mean, std) and the model code
/// (what the weights mean to denoiser.cpp: bump it with any change to the parameter layout or the
/// forward pass that old weights would silently get wrong).
inline constexpr int kCheckpointFormat = 1, kModelCode = 1;

/// Writes the checkpoint atomically (temporary file, then rename). `ema_only`: a released model,
/// the EMA weights with the config, tokenizer, statistics and info but without the raw weights and
/// the optimiser's state (a third of the size); it generates and can be fine-tuned from (--init)
/// but not resumed.
void save_checkpoint(const std::string& path, const TrainingState& state, bool ema_only = false);
/// The archive save_checkpoint writes (not atomically), from its parts: the metadata text, the EMA
/// weights, the statistics, and the raw weights and optimiser state when given. Also for the tests
/// and the fuzz harness, which write checkpoints of other versions or with contents that do not fit.
void write_checkpoint_archive(const std::string& path, const std::string& meta, const torch::nn::Module& ema,
                              const torch::Tensor& mean, const torch::Tensor& std, const torch::nn::Module* model = nullptr,
                              const torch::optim::Optimizer* optimizer = nullptr);
/// Reads a checkpoint; throws DataError naming the file when it is not one, when its format or
/// model-code version is not this build's (checkpoints from before the model-code field count as
/// model code 1), or when what it says does not hold: a config out of range (ModelConfig::check) or
/// larger than the file's bytes can hold, a tensor of another shape or type than the config's, NaN
/// or infinite weights or statistics, optimiser moments that do not fit their parameters.
TrainingState load_checkpoint(const std::string& path, torch::Device device = torch::kCPU);

/// What a checkpoint's metadata text says, checked: the first half of load_checkpoint, which reads
/// the text out of the archive and then calls this. Throws DataError naming `path` (the file the
/// text came from) on what load_checkpoint refuses before it reads any tensor: text that is not a
/// primereach checkpoint's, another format or model-code version, a config out of range, a bad
/// tokenizer, step or lr. (The size bound needs the file and stays in load_checkpoint.) Separate so
/// that the fuzz harness can give metadata that fails here to this alone, without libtorch
/// writing and reading a whole archive around it (fuzz/checkpoint_fuzz.cpp).
struct CheckpointMeta {
  ModelConfig config;
  Tokenizer tokenizer;
  std::int64_t step = 0;
  double lr = 1e-4;
  bool ema_only = false;
  nlohmann::json info;
};
CheckpointMeta parse_checkpoint_meta(const std::string& path, const std::string& text);
/// The second half of load_checkpoint: the state `meta` describes, built from the tensors of `root`,
/// an archive opened from `path` (`bytes`: its file's size, the bound on the network a config may
/// ask for). Throws DataError naming `path` when they do not hold (load_checkpoint's list above).
/// The fuzz harness calls it with its one good archive, opened once, under each metadata text.
TrainingState state_from_checkpoint(const std::string& path, CheckpointMeta meta, torch::serialize::InputArchive& root,
                                    std::uintmax_t bytes, torch::Device device = torch::kCPU);

/// Normalised features → joints [.., N, 22, 3] with a state's statistics.
torch::Tensor joints_from_normalised(const torch::Tensor& x, const TrainingState& state);

/// Deterministic per-(seed, k) value for seeding generators.
std::uint64_t mix_seed(std::uint64_t seed, std::uint64_t k);

}  // namespace pr::model
