#pragma once
// The MDM-style transformer-decoder denoiser (diffusion-model.md §2) and its offline text encoder
// (§7): a tokenizer built from the training captions and a small learned transformer encoder with
// DistilBERT's interface (per-token features + padding mask).
//
// Layout: motion tensors are batch-first [B, N, 263] here (MDM uses [B, 263, 1, N]); the network is
// the same per frame and per token, only the memory layout differs.
#include <nlohmann/json.hpp>
#include <string>
#include <torch/torch.h>
#include <vector>

namespace pr::model {

inline constexpr int kFeatureDim = 263;

/// Which P&R condition vector the model is given (diffusion-model.md §4).
enum class Condition { none, goal_pose, object_location };
Condition condition_from_name(const std::string& name);  // "none"|"text", "goal-pose", "object-location"
std::string condition_name(Condition c);
int condition_dim(Condition c);  // 0, 198, 135
/// The model's condition vector from a curated sequence's 201-dim conditions row
/// ([x¹ 66, x¹−x⁰ 66, x^N 66, o 3]): [x¹, x¹−x⁰, x^N] or [x¹, x¹−x⁰, o]. [.., 201] → [.., D_c].
torch::Tensor condition_vector(const torch::Tensor& conditions201, Condition c);

/// How the P&R condition p = Linear(c) reaches the memory (diffusion-model.md §2): added to every
/// memory token (the paper's model), or the supplementary's "CA" ablation, z̃ = z + DecoderLayer(z,
/// memory = p), one decoder layer over the memory tokens that cross-attends to p.
enum class Injection { add, cross_attention };
Injection injection_from_name(const std::string& name);  // "add", "ca"
std::string injection_name(Injection i);

struct ModelConfig {
  int latent = 512, layers = 8, heads = 4, ff = 1024;
  double dropout = 0.1;
  int text_dim = 768, text_layers = 2, text_heads = 8, text_ff = 2048, max_text_tokens = 32;
  int max_frames = 5000;  // positional-encoding table length
  Condition condition = Condition::none;
  // A deviation from MDM (README): frames also get Linear(PE[n−1−i]), the frames left to the
  // sequence's end (the "time-to-arrival" embedding of Harvey et al. 2020), zero-initialised.
  // P&R's goal is at the last frame, which MDM's positions from the start do not mark; the demo's
  // minutes-trained model ended most motions upright instead of reaching without it.
  bool time_to_arrival = false;
  Injection injection = Injection::add;

  static ModelConfig reference();  // the paper's size: 26.3 M parameters without the text encoder
  static ModelConfig small();      // a CPU size for tests and the demo
  static ModelConfig named(const std::string& size);  // "reference" | "small" | "tiny"
  nlohmann::json to_json() const;
  /// Reads a config written by to_json and checks it (check()); throws std::invalid_argument.
  static ModelConfig from_json(const nlohmann::json& j);
  /// Throws std::invalid_argument naming the first field out of range. The limits bound what a
  /// checkpoint's metadata can make the loader allocate (docs/reliability.md, Limits).
  void check() const;
  /// A lower bound on the float32 values a checkpoint's EMA part holds for this config and a
  /// vocabulary of `vocab` words (the weight matrices alone): a file smaller than 4× this cannot be
  /// one, so its config is refused before the network is built.
  double stored_values_lower_bound(std::int64_t vocab) const;
};
inline constexpr int kMaxModelWidth = 8192, kMaxModelLayers = 64, kMaxModelFrames = 20000, kMaxTextTokens = 1024;

/// Lower-cased words and punctuation marks, with [CLS] … [SEP]; the vocabulary grows only when asked.
class Tokenizer {
 public:
  static constexpr std::int64_t kPad = 0, kUnk = 1, kCls = 2, kSep = 3;
  Tokenizer();
  static std::vector<std::string> words(const std::string& caption);
  /// Adds the words of `captions` not yet known; returns how many were added.
  int extend(const std::vector<std::string>& captions);
  std::vector<std::int64_t> encode(const std::string& caption, int max_tokens) const;
  std::size_t size() const { return vocab_.size(); }
  nlohmann::json to_json() const { return vocab_; }
  static Tokenizer from_json(const nlohmann::json& j);

 private:
  std::vector<std::string> vocab_;
  std::unordered_map<std::string, std::int64_t> ids_;
};

/// Token ids [B, L] (int64) and the padding mask [B, L] (bool, true = pad), L = longest caption.
struct TokenBatch {
  torch::Tensor ids, pad;
};
TokenBatch tokenize(const Tokenizer& tok, const std::vector<std::string>& captions, int max_tokens);

/// Sinusoidal table PE[p, 2i] = sin(p·10000^(−2i/d)), PE[p, 2i+1] = cos(…), [max_len, d] float32.
torch::Tensor sinusoidal_table(int max_len, int d);

/// Multi-head attention as PyTorch's (packed in-projection, dropout on the weights), batch-first.
class AttentionImpl : public torch::nn::Module {
 public:
  AttentionImpl(int d, int heads, double dropout);
  /// query [B, Nq, d], memory [B, Nk, d], key_pad [B, Nk] bool (true = ignore) or undefined.
  torch::Tensor forward(const torch::Tensor& query, const torch::Tensor& memory, const torch::Tensor& key_pad,
                        bool self_attention);

 private:
  int d_, heads_;
  double dropout_;
  torch::Tensor in_weight_, in_bias_;
  torch::nn::Linear out_{nullptr};
};
TORCH_MODULE(Attention);

/// Post-norm decoder layer: self-attention, cross-attention to the memory, GELU feed-forward.
class DecoderLayerImpl : public torch::nn::Module {
 public:
  DecoderLayerImpl(int d, int heads, int ff, double dropout);
  torch::Tensor forward(torch::Tensor x, const torch::Tensor& frame_pad, const torch::Tensor& memory,
                        const torch::Tensor& memory_pad);
  /// Zeroes the last LayerNorm's gain and bias, so the layer's output starts at 0 (used where the
  /// layer's output is added to something that must start unchanged: the CA injection).
  void zero_output();

 private:
  Attention self_{nullptr}, cross_{nullptr};
  torch::nn::Linear ff1_{nullptr}, ff2_{nullptr};
  torch::nn::LayerNorm norm1_{nullptr}, norm2_{nullptr}, norm3_{nullptr};
  torch::nn::Dropout drop_{nullptr};
};
TORCH_MODULE(DecoderLayer);

/// Post-norm encoder layer (the text encoder's).
class EncoderLayerImpl : public torch::nn::Module {
 public:
  EncoderLayerImpl(int d, int heads, int ff, double dropout);
  torch::Tensor forward(torch::Tensor x, const torch::Tensor& pad);

 private:
  Attention self_{nullptr};
  torch::nn::Linear ff1_{nullptr}, ff2_{nullptr};
  torch::nn::LayerNorm norm1_{nullptr}, norm2_{nullptr};
  torch::nn::Dropout drop_{nullptr};
};
TORCH_MODULE(EncoderLayer);

/// The learned text encoder: embedding + sinusoidal positions + transformer encoder → [B, L, text_dim].
class TextEncoderImpl : public torch::nn::Module {
 public:
  TextEncoderImpl(const ModelConfig& c, std::int64_t vocab);
  torch::Tensor forward(const torch::Tensor& ids, const torch::Tensor& pad);
  /// Grows the vocabulary to `vocab` rows, keeping the learned ones (fine-tuning adds new words).
  void grow_vocabulary(std::int64_t vocab);
  std::int64_t vocabulary() const { return embed_->weight.size(0); }

 private:
  int dim_;
  torch::nn::Embedding embed_{nullptr};
  torch::nn::ModuleList layers_;
  torch::Tensor pe_;
};
TORCH_MODULE(TextEncoder);

/// What conditions one batch of denoising calls: text features (after the encoder, before the
/// projection; zeros = the unconditional text), their padding, the P&R condition vector c
/// ([B, D_c], metres, canonical frame; undefined when the model has none) and the frame padding.
struct Conditioning {
  torch::Tensor text, text_pad, cond, frame_pad;
  std::int64_t batch() const { return text.size(0); }
  /// The rows `index` of every tensor.
  Conditioning select(const torch::Tensor& index) const;
  /// This conditioning followed by `o` along the batch.
  Conditioning concat(const Conditioning& o) const;
};

class DenoiserImpl : public torch::nn::Module {
 public:
  DenoiserImpl(const ModelConfig& c, std::int64_t vocab);
  /// x̂0 = f(x_t, t, conditioning): x_t [B, N, 263], t [B] int64 (the original step index).
  torch::Tensor forward(const torch::Tensor& x_t, const torch::Tensor& t, const Conditioning& c);
  /// Text features for captions' tokens, [B, L, text_dim]; `drop` [B] bool zeroes a row (CFG).
  torch::Tensor encode_text(const TokenBatch& tokens, const torch::Tensor& drop = {});
  const ModelConfig& config() const { return config_; }
  TextEncoder text_encoder() const { return text_; }
  /// Parameters outside the text encoder (the figure the paper quotes).
  std::int64_t denoiser_parameters() const;

 private:
  ModelConfig config_;
  TextEncoder text_{nullptr};
  torch::nn::Linear input_{nullptr}, time1_{nullptr}, time2_{nullptr}, text_proj_{nullptr}, cond_proj_{nullptr},
      arrival_proj_{nullptr}, output_{nullptr};
  DecoderLayer condition_layer_{nullptr};  // Injection::cross_attention only
  torch::nn::ModuleList layers_;
  torch::nn::Dropout pos_drop_{nullptr};
  torch::Tensor pe_;  // rows: max(max_frames, kTimestepRows)
  std::int64_t max_frames_ = 0;
};
TORCH_MODULE(Denoiser);

/// Copies every parameter and buffer of `from` whose name and shape `to` has; returns the names
/// of `to`'s parameters left untouched (e.g. a new condition projection).
std::vector<std::string> copy_matching_parameters(const torch::nn::Module& from, torch::nn::Module& to);

}  // namespace pr::model
