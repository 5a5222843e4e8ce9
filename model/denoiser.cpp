#include "model/denoiser.hpp"

#include <fmt/format.h>

#include "model/fast_ops.hpp"

#include <cctype>
#include <cstdint>
#include <cmath>
#include <stdexcept>

namespace pr::model {

using torch::indexing::None;
using torch::indexing::Slice;

Condition condition_from_name(const std::string& name) {
  if (name == "none" || name == "text") return Condition::none;
  if (name == "goal-pose") return Condition::goal_pose;
  if (name == "object-location") return Condition::object_location;
  throw std::invalid_argument("unknown condition '" + name + "' (none, goal-pose, object-location)");
}

std::string condition_name(Condition c) {
  switch (c) {
    case Condition::goal_pose: return "goal-pose";
    case Condition::object_location: return "object-location";
    default: return "none";
  }
}

int condition_dim(Condition c) {
  switch (c) {
    case Condition::goal_pose: return 198;
    case Condition::object_location: return 135;
    default: return 0;
  }
}

torch::Tensor condition_vector(const torch::Tensor& c201, Condition c) {
  TORCH_CHECK(c201.size(-1) == 201, "conditions must have 201 values, got ", c201.size(-1));
  switch (c) {
    case Condition::goal_pose: return c201.index({"...", Slice(0, 198)});
    case Condition::object_location:
      return torch::cat({c201.index({"...", Slice(0, 132)}), c201.index({"...", Slice(198, 201)})}, -1);
    default: return {};
  }
}

ModelConfig ModelConfig::reference() { return ModelConfig{}; }

ModelConfig ModelConfig::small() {
  ModelConfig c;
  c.latent = 128;
  c.layers = 4;
  c.heads = 4;
  c.ff = 256;
  c.text_dim = 128;
  c.text_layers = 1;
  c.text_heads = 4;
  c.text_ff = 256;
  return c;
}

Injection injection_from_name(const std::string& name) {
  if (name == "add") return Injection::add;
  if (name == "ca") return Injection::cross_attention;
  throw std::invalid_argument("unknown condition injection '" + name + "' (add, ca)");
}

std::string injection_name(Injection i) { return i == Injection::add ? "add" : "ca"; }

ModelConfig ModelConfig::named(const std::string& size) {
  if (size == "reference") return reference();
  if (size == "small") return small();
  if (size == "tiny") {  // unit tests
    ModelConfig c = small();
    c.latent = 32;
    c.layers = 2;
    c.ff = 64;
    c.text_dim = 32;
    c.text_ff = 64;
    return c;
  }
  throw std::invalid_argument("unknown model size '" + size + "' (reference, small, tiny)");
}

nlohmann::json ModelConfig::to_json() const {
  return {{"latent", latent},         {"layers", layers},       {"heads", heads},
          {"ff", ff},                 {"dropout", dropout},     {"text_dim", text_dim},
          {"text_layers", text_layers}, {"text_heads", text_heads}, {"text_ff", text_ff},
          {"max_text_tokens", max_text_tokens}, {"max_frames", max_frames}, {"condition", condition_name(condition)},
          {"time_to_arrival", time_to_arrival}, {"injection", injection_name(injection)}};
}

ModelConfig ModelConfig::from_json(const nlohmann::json& j) {
  // Integers only, in int's range: nlohmann would cast 1e30 or 3.7 to int without a word.
  const auto integer = [&](const char* key) {
    const nlohmann::json& v = j.at(key);
    if (!v.is_number_integer() || v.get<std::int64_t>() < INT32_MIN || v.get<std::int64_t>() > INT32_MAX)
      throw std::invalid_argument(fmt::format("config {} = {} is not an integer", key, v.dump().substr(0, 40)));
    return static_cast<int>(v.get<std::int64_t>());
  };
  ModelConfig c;
  c.latent = integer("latent");
  c.layers = integer("layers");
  c.heads = integer("heads");
  c.ff = integer("ff");
  if (!j.at("dropout").is_number()) throw std::invalid_argument("config dropout is not a number");
  c.dropout = j.at("dropout").get<double>();
  c.text_dim = integer("text_dim");
  c.text_layers = integer("text_layers");
  c.text_heads = integer("text_heads");
  c.text_ff = integer("text_ff");
  c.max_text_tokens = integer("max_text_tokens");
  c.max_frames = integer("max_frames");
  c.condition = condition_from_name(j.at("condition"));
  c.time_to_arrival = j.value("time_to_arrival", false);  // absent in checkpoints before it existed
  c.injection = injection_from_name(j.value("injection", "add"));  // likewise
  c.check();
  return c;
}

void ModelConfig::check() const {
  const auto in = [](const char* what, long v, long lo, long hi) {
    if (v < lo || v > hi) throw std::invalid_argument(fmt::format("config {} = {} is outside [{}, {}]", what, v, lo, hi));
  };
  in("latent", latent, 1, kMaxModelWidth);
  in("layers", layers, 1, kMaxModelLayers);
  in("heads", heads, 1, latent);
  in("ff", ff, 1, 4 * kMaxModelWidth);
  in("text_dim", text_dim, 1, kMaxModelWidth);
  in("text_layers", text_layers, 0, kMaxModelLayers);
  in("text_heads", text_heads, 1, text_dim);
  in("text_ff", text_ff, 1, 4 * kMaxModelWidth);
  // Every caption is at least [CLS] [SEP]: a table of one position loaded, then failed at first use
  // (the checkpoint fuzz harness, docs/reliability.md).
  in("max_text_tokens", max_text_tokens, 2, kMaxTextTokens);
  in("max_frames", max_frames, 1, kMaxModelFrames);
  if (latent % heads != 0) throw std::invalid_argument(fmt::format("config latent {} is not a multiple of heads {}", latent, heads));
  if (text_dim % text_heads != 0)
    throw std::invalid_argument(fmt::format("config text_dim {} is not a multiple of text_heads {}", text_dim, text_heads));
  if (!(dropout >= 0 && dropout < 1)) throw std::invalid_argument(fmt::format("config dropout {} is outside [0, 1)", dropout));
}

double ModelConfig::stored_values_lower_bound(std::int64_t vocab) const {
  const double d = latent, t = text_dim;
  const double io = 2.0 * kFeatureDim * d + 2 * d * d + t * d;        // input/output process, time embedding, embed_text
  const double decoder = layers * (8 * d * d + 2 * d * ff);           // self- and cross-attention, feed-forward
  const double text = static_cast<double>(vocab) * t + text_layers * (4 * t * t + 2 * t * text_ff);
  return io + decoder + text;
}

// ---------------------------------------------------------------------------------------------
Tokenizer::Tokenizer() {
  for (const char* w : {"[PAD]", "[UNK]", "[CLS]", "[SEP]"}) {
    ids_[w] = static_cast<std::int64_t>(vocab_.size());
    vocab_.push_back(w);
  }
}

std::vector<std::string> Tokenizer::words(const std::string& caption) {
  std::vector<std::string> out;
  std::string cur;
  auto flush = [&] {
    if (!cur.empty()) out.push_back(cur);
    cur.clear();
  };
  for (unsigned char ch : caption) {
    if (std::isspace(ch)) {
      flush();
    } else if (std::ispunct(ch)) {
      flush();
      out.push_back(std::string(1, static_cast<char>(ch)));
    } else {
      cur.push_back(static_cast<char>(std::tolower(ch)));
    }
  }
  flush();
  return out;
}

int Tokenizer::extend(const std::vector<std::string>& captions) {
  int added = 0;
  for (const auto& c : captions)
    for (const auto& w : words(c))
      if (ids_.emplace(w, static_cast<std::int64_t>(vocab_.size())).second) {
        vocab_.push_back(w);
        ++added;
      }
  return added;
}

std::vector<std::int64_t> Tokenizer::encode(const std::string& caption, int max_tokens) const {
  std::vector<std::int64_t> ids{kCls};
  for (const auto& w : words(caption)) {
    if (static_cast<int>(ids.size()) + 1 >= max_tokens) break;  // keep room for [SEP]
    auto it = ids_.find(w);
    ids.push_back(it == ids_.end() ? kUnk : it->second);
  }
  ids.push_back(kSep);
  return ids;
}

Tokenizer Tokenizer::from_json(const nlohmann::json& j) {
  Tokenizer t;
  const auto words = j.get<std::vector<std::string>>();
  if (words.size() < 4 || words[0] != "[PAD]" || words[1] != "[UNK]" || words[2] != "[CLS]" || words[3] != "[SEP]")
    throw std::runtime_error("tokenizer vocabulary must start with [PAD], [UNK], [CLS], [SEP]");
  for (std::size_t i = 4; i < words.size(); ++i)
    if (t.ids_.emplace(words[i], static_cast<std::int64_t>(t.vocab_.size())).second) t.vocab_.push_back(words[i]);
  if (t.vocab_.size() != words.size()) throw std::runtime_error("tokenizer vocabulary has repeated words");
  return t;
}

TokenBatch tokenize(const Tokenizer& tok, const std::vector<std::string>& captions, int max_tokens) {
  std::vector<std::vector<std::int64_t>> rows;
  std::size_t len = 1;
  for (const auto& c : captions) {
    rows.push_back(tok.encode(c, max_tokens));
    len = std::max(len, rows.back().size());
  }
  const auto b = static_cast<std::int64_t>(rows.size()), l = static_cast<std::int64_t>(len);
  auto ids = torch::full({b, l}, Tokenizer::kPad, torch::kInt64);
  auto pad = torch::ones({b, l}, torch::kBool);
  auto a = ids.accessor<std::int64_t, 2>();
  auto p = pad.accessor<bool, 2>();
  for (std::int64_t i = 0; i < b; ++i)
    for (std::size_t k = 0; k < rows[i].size(); ++k) {
      a[i][static_cast<std::int64_t>(k)] = rows[i][k];
      p[i][static_cast<std::int64_t>(k)] = false;
    }
  return {ids, pad};
}

torch::Tensor sinusoidal_table(int max_len, int d) {
  auto pos = torch::arange(max_len, torch::kFloat64).unsqueeze(1);
  auto div = torch::exp(torch::arange(0, d, 2, torch::kFloat64) * (-std::log(10000.0) / d));
  auto pe = torch::zeros({max_len, d}, torch::kFloat64);
  pe.index_put_({Slice(), Slice(0, None, 2)}, torch::sin(pos * div));
  pe.index_put_({Slice(), Slice(1, None, 2)}, torch::cos(pos * div));
  return pe.to(torch::kFloat32);
}

// ---------------------------------------------------------------------------------------------
AttentionImpl::AttentionImpl(int d, int heads, double dropout) : d_(d), heads_(heads), dropout_(dropout) {
  if (d % heads != 0) throw std::invalid_argument("latent size must be a multiple of the heads");
  // PyTorch's MultiheadAttention initialisation: Xavier-uniform in-projection, zero biases.
  in_weight_ = register_parameter("in_proj_weight", torch::empty({3 * d, d}));
  torch::nn::init::xavier_uniform_(in_weight_);
  in_bias_ = register_parameter("in_proj_bias", torch::zeros({3 * d}));
  out_ = register_module("out_proj", torch::nn::Linear(d, d));
  torch::nn::init::zeros_(out_->bias);
}

torch::Tensor AttentionImpl::forward(const torch::Tensor& query, const torch::Tensor& memory, const torch::Tensor& key_pad,
                                     bool self_attention) {
  const std::int64_t b = query.size(0), nq = query.size(1), dh = d_ / heads_;
  torch::Tensor q, k, v;
  if (self_attention) {
    auto qkv = linear(query, in_weight_, in_bias_).chunk(3, -1);
    q = qkv[0], k = qkv[1], v = qkv[2];
  } else {
    q = linear(query, in_weight_.index({Slice(0, d_)}), in_bias_.index({Slice(0, d_)}));
    auto kv = linear(memory, in_weight_.index({Slice(d_, None)}), in_bias_.index({Slice(d_, None)}))
                  .chunk(2, -1);
    k = kv[0], v = kv[1];
  }
  const auto nk = k.size(1);
  q = q.view({b, nq, heads_, dh}).transpose(1, 2);  // [B, H, Nq, dh]
  k = k.view({b, nk, heads_, dh}).transpose(1, 2);
  v = v.view({b, nk, heads_, dh}).transpose(1, 2);
  auto scores = batched_matmul(q, k, true, 1.0 / std::sqrt(static_cast<double>(dh)));  // [B, H, Nq, Nk]
  if (key_pad.defined())
    scores = scores.masked_fill(key_pad.view({b, 1, 1, nk}), -std::numeric_limits<float>::infinity());
  auto w = torch::_softmax(scores, -1, false);  // softmax without its dtype dispatch (2x faster here)
  if (is_training() && dropout_ > 0) w = torch::dropout(w, dropout_, true);
  auto out = batched_matmul(w, v).transpose(1, 2).reshape({b, nq, d_});
  return linear(out, out_);
}

DecoderLayerImpl::DecoderLayerImpl(int d, int heads, int ff, double dropout) {
  self_ = register_module("self_attn", Attention(d, heads, dropout));
  cross_ = register_module("cross_attn", Attention(d, heads, dropout));
  ff1_ = register_module("linear1", torch::nn::Linear(d, ff));
  ff2_ = register_module("linear2", torch::nn::Linear(ff, d));
  norm1_ = register_module("norm1", torch::nn::LayerNorm(torch::nn::LayerNormOptions({d}).eps(1e-5)));
  norm2_ = register_module("norm2", torch::nn::LayerNorm(torch::nn::LayerNormOptions({d}).eps(1e-5)));
  norm3_ = register_module("norm3", torch::nn::LayerNorm(torch::nn::LayerNormOptions({d}).eps(1e-5)));
  drop_ = register_module("dropout", torch::nn::Dropout(dropout));
}

torch::Tensor DecoderLayerImpl::forward(torch::Tensor x, const torch::Tensor& frame_pad, const torch::Tensor& memory,
                                        const torch::Tensor& memory_pad) {
  x = norm1_(x + drop_(self_(x, x, frame_pad, true)));
  x = norm2_(x + drop_(cross_(x, memory, memory_pad, false)));
  return norm3_(x + drop_(linear(drop_(torch::gelu(linear(x, ff1_))), ff2_)));
}

void DecoderLayerImpl::zero_output() {
  torch::NoGradGuard no_grad;
  norm3_->weight.zero_();
  norm3_->bias.zero_();
}

EncoderLayerImpl::EncoderLayerImpl(int d, int heads, int ff, double dropout) {
  self_ = register_module("self_attn", Attention(d, heads, dropout));
  ff1_ = register_module("linear1", torch::nn::Linear(d, ff));
  ff2_ = register_module("linear2", torch::nn::Linear(ff, d));
  norm1_ = register_module("norm1", torch::nn::LayerNorm(torch::nn::LayerNormOptions({d}).eps(1e-5)));
  norm2_ = register_module("norm2", torch::nn::LayerNorm(torch::nn::LayerNormOptions({d}).eps(1e-5)));
  drop_ = register_module("dropout", torch::nn::Dropout(dropout));
}

torch::Tensor EncoderLayerImpl::forward(torch::Tensor x, const torch::Tensor& pad) {
  x = norm1_(x + drop_(self_(x, x, pad, true)));
  return norm2_(x + drop_(linear(drop_(torch::gelu(linear(x, ff1_))), ff2_)));
}

TextEncoderImpl::TextEncoderImpl(const ModelConfig& c, std::int64_t vocab) : dim_(c.text_dim) {
  embed_ = register_module("embedding", torch::nn::Embedding(vocab, c.text_dim));
  layers_ = register_module("layers", torch::nn::ModuleList());
  for (int i = 0; i < c.text_layers; ++i) layers_->push_back(EncoderLayer(c.text_dim, c.text_heads, c.text_ff, c.dropout));
  pe_ = sinusoidal_table(c.max_text_tokens, c.text_dim);
}

torch::Tensor TextEncoderImpl::forward(const torch::Tensor& ids, const torch::Tensor& pad) {
  TORCH_CHECK(ids.size(1) <= pe_.size(0), "captions are limited to ", pe_.size(0), " tokens");
  if (pe_.device() != ids.device()) pe_ = pe_.to(ids.device());
  auto x = embed_(ids) + pe_.index({Slice(0, ids.size(1))}).unsqueeze(0);
  for (const auto& layer : *layers_) x = layer->as<EncoderLayer>()->forward(x, pad);
  return x;
}

void TextEncoderImpl::grow_vocabulary(std::int64_t vocab) {
  const auto old = embed_->weight.size(0);
  if (vocab <= old) return;
  torch::NoGradGuard no_grad;
  auto bigger = torch::nn::Embedding(vocab, dim_);
  bigger->to(embed_->weight.device());
  bigger->weight.index({Slice(0, old)}).copy_(embed_->weight);
  embed_ = replace_module("embedding", bigger);
}

// ---------------------------------------------------------------------------------------------
Conditioning Conditioning::select(const torch::Tensor& index) const {
  Conditioning c;
  c.text = text.index_select(0, index);
  c.text_pad = text_pad.index_select(0, index);
  if (cond.defined()) c.cond = cond.index_select(0, index);
  if (frame_pad.defined()) c.frame_pad = frame_pad.index_select(0, index);
  return c;
}

Conditioning Conditioning::concat(const Conditioning& o) const {
  Conditioning c;
  c.text = torch::cat({text, o.text});
  c.text_pad = torch::cat({text_pad, o.text_pad});
  if (cond.defined()) c.cond = torch::cat({cond, o.cond});
  if (frame_pad.defined()) c.frame_pad = torch::cat({frame_pad, o.frame_pad});
  return c;
}

DenoiserImpl::DenoiserImpl(const ModelConfig& c, std::int64_t vocab) : config_(c) {
  const int d = c.latent;
  text_ = register_module("text_encoder", TextEncoder(c, vocab));
  input_ = register_module("input_process", torch::nn::Linear(kFeatureDim, d));
  time1_ = register_module("time_embed1", torch::nn::Linear(d, d));
  time2_ = register_module("time_embed2", torch::nn::Linear(d, d));
  text_proj_ = register_module("embed_text", torch::nn::Linear(c.text_dim, d));
  if (condition_dim(c.condition) > 0) {
    // Zero-initialised so fine-tuning starts exactly at the pretrained model (spec §4's recommendation).
    cond_proj_ = register_module("embed_condition", torch::nn::Linear(condition_dim(c.condition), d));
    torch::NoGradGuard no_grad;
    cond_proj_->weight.zero_();
    cond_proj_->bias.zero_();
    if (c.injection == Injection::cross_attention) {
      // Its output starts at 0 too, so z̃ = z at the first fine-tuning step as with `add`.
      condition_layer_ = register_module("condition_injection", DecoderLayer(d, c.heads, c.ff, c.dropout));
      condition_layer_->zero_output();
    }
  }
  if (c.time_to_arrival) {
    // Zero-initialised like the condition: fine-tuning starts at the pretrained model.
    arrival_proj_ = register_module("embed_time_to_arrival", torch::nn::Linear(d, d));
    torch::NoGradGuard no_grad;
    arrival_proj_->weight.zero_();
    arrival_proj_->bias.zero_();
  }
  layers_ = register_module("decoder", torch::nn::ModuleList());
  for (int i = 0; i < c.layers; ++i) layers_->push_back(DecoderLayer(d, c.heads, c.ff, c.dropout));
  output_ = register_module("output_process", torch::nn::Linear(d, kFeatureDim));
  pos_drop_ = register_module("position_dropout", torch::nn::Dropout(c.dropout));
  // Not a parameter: not learned, not saved. The same table gives the timestep token PE[t] (MDM),
  // so it has a row for every step whatever max_frames says: a config of max_frames 1 loaded and
  // then failed at the first step past 0 (the checkpoint fuzz harness). A row depends only on its
  // index, so a longer table changes no output.
  constexpr int kTimestepRows = 1000;  // T is 50
  max_frames_ = c.max_frames;
  pe_ = sinusoidal_table(std::max(c.max_frames, kTimestepRows), d);
}

torch::Tensor DenoiserImpl::encode_text(const TokenBatch& tokens, const torch::Tensor& drop) {
  const auto device = input_->weight.device();
  auto feats = text_(tokens.ids.to(device), tokens.pad.to(device));
  if (drop.defined()) feats = feats * (~drop.to(device)).to(feats.dtype()).view({-1, 1, 1});
  return feats;
}

torch::Tensor DenoiserImpl::forward(const torch::Tensor& x_t, const torch::Tensor& t, const Conditioning& c) {
  const auto n = x_t.size(1);
  TORCH_CHECK(x_t.size(2) == kFeatureDim, "motion must be [B, N, 263]");
  TORCH_CHECK(n <= max_frames_, "at most ", max_frames_, " frames");
  if (pe_.device() != x_t.device()) pe_ = pe_.to(x_t.device());
  // Timestep token e_t = MLP(PE[t]); memory z_t = text_proj(text) + e_t, then z̃_t = z_t + p with
  // p = Linear(c) (add), or z̃_t = z_t + DecoderLayer(z_t, memory = p) (the CA ablation).
  auto e_t = linear(torch::silu(linear(pe_.index_select(0, t), time1_)), time2_);  // [B, d]
  auto bias = e_t;
  torch::Tensor p;
  if (cond_proj_) {
    TORCH_CHECK(c.cond.defined() && c.cond.size(1) == cond_proj_->weight.size(1), "the model needs a ",
                cond_proj_->weight.size(1), "-dim condition vector");
    p = linear(c.cond.to(e_t.dtype()), cond_proj_);  // [B, d]
    if (!condition_layer_) bias = bias + p;
  }
  auto memory = linear(c.text, text_proj_) + bias.unsqueeze(1);
  if (condition_layer_) memory = memory + condition_layer_->forward(memory, c.text_pad, p.unsqueeze(1), {});
  auto h = linear(x_t, input_) + pe_.index({Slice(0, n)}).unsqueeze(0);
  if (arrival_proj_) {
    // Frames left to each sequence's last valid frame (0 there and on the padding after it).
    const auto b = x_t.size(0);
    auto lengths = c.frame_pad.defined() ? (~c.frame_pad).sum(1) : torch::full({b}, n, torch::kInt64);
    auto left = (lengths.to(x_t.device()).unsqueeze(1) - 1 - torch::arange(n, t.options()).unsqueeze(0)).clamp_min(0);
    h = h + linear(pe_.index_select(0, left.flatten()).view({b, n, -1}), arrival_proj_);
  }
  h = pos_drop_(h);
  // A mask that masks nothing (every sequence of the batch full length, as when sampling one
  // motion) is left out: each attention would otherwise fill its scores through it. Only checked
  // on the CPU: on a GPU, reading the answer back would wait for the device at every call.
  const auto needed = [](const torch::Tensor& m) {
    return m.defined() && (!m.device().is_cpu() || m.any().item<bool>());
  };
  const torch::Tensor frame_pad = needed(c.frame_pad) ? c.frame_pad : torch::Tensor();
  const torch::Tensor text_pad = needed(c.text_pad) ? c.text_pad : torch::Tensor();
  for (const auto& layer : *layers_) h = layer->as<DecoderLayer>()->forward(h, frame_pad, memory, text_pad);
  return linear(h, output_);
}

std::int64_t DenoiserImpl::denoiser_parameters() const {
  std::int64_t n = 0;
  for (const auto& p : named_parameters())
    if (p.key().rfind("text_encoder.", 0) != 0) n += p.value().numel();
  return n;
}

std::vector<std::string> copy_matching_parameters(const torch::nn::Module& from, torch::nn::Module& to) {
  torch::NoGradGuard no_grad;
  auto src = from.named_parameters();
  std::vector<std::string> untouched;
  for (auto& p : to.named_parameters()) {
    const auto* s = src.find(p.key());
    if (s && s->sizes() == p.value().sizes()) {
      p.value().copy_(*s);
    } else if (s && s->dim() == 2 && p.value().dim() == 2 && s->size(1) == p.value().size(1) &&
               s->size(0) < p.value().size(0)) {
      p.value().index({Slice(0, s->size(0))}).copy_(*s);  // a grown vocabulary: the known words' rows
    } else {
      untouched.push_back(p.key());
    }
  }
  return untouched;
}

}  // namespace pr::model
