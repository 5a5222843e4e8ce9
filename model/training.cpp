#include "model/training.hpp"

#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <random>
#include <spdlog/spdlog.h>

#include "model/checkpoint_archive.hpp"
#include "model/motion_torch.hpp"
#include "nodes/bvh_reader.hpp"
#include "nodes/eval/dataset_io.hpp"
#include "nodes/io/atomic_file.hpp"
#include "nodes/io/csv.hpp"  // DataError
#include "nodes/io/npy.hpp"
#include "nodes/motion/motion.hpp"

namespace pr::model {

namespace fs = std::filesystem;
using torch::indexing::Slice;

std::uint64_t mix_seed(std::uint64_t seed, std::uint64_t k) {
  // splitmix64 of the pair: nearby (seed, k) give unrelated streams.
  std::uint64_t z = seed * 0x9E3779B97F4A7C15ull + k + 0x632BE59BD9B4E019ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return (z ^ (z >> 31)) & 0x7FFFFFFFFFFFFFFFull;
}

namespace {

torch::Tensor to_tensor(const motion::Features& f) {
  auto t = torch::empty({f.rows(), f.cols()}, torch::kFloat64);
  std::memcpy(t.data_ptr<double>(), f.data(), sizeof(double) * static_cast<std::size_t>(f.size()));
  return t.to(torch::kFloat32);
}

// A float .npy file as a float32 tensor; `shape` entries of −1 match any size.
torch::Tensor npy_tensor(const std::string& path, const std::vector<std::int64_t>& shape) {
  NpyArray a = read_npy(path);
  bool ok = a.shape.size() == shape.size();
  for (std::size_t k = 0; ok && k < shape.size(); ++k) ok = shape[k] < 0 || static_cast<std::int64_t>(a.shape[k]) == shape[k];
  if (!ok) {
    std::string want, got;
    for (auto d : shape) want += (want.empty() ? "" : ", ") + (d < 0 ? std::string("N") : std::to_string(d));
    for (auto d : a.shape) got += (got.empty() ? "" : ", ") + std::to_string(d);
    throw DataError(path, "expected shape (" + want + "), got (" + got + ")");
  }
  for (double v : a.data)
    if (!std::isfinite(v)) throw DataError(path, "a value is not finite");
  std::vector<std::int64_t> dims(a.shape.begin(), a.shape.end());
  return torch::tensor(a.data, torch::kFloat64).view(dims).to(torch::kFloat32);
}

// CMU cgspeed trial descriptions: "subject,trial,\"description\",...".
std::map<std::string, std::string> cmu_descriptions(const fs::path& csv) {
  std::map<std::string, std::string> out;
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    const auto c1 = line.find(','), q1 = line.find('"');
    if (c1 == std::string::npos || q1 == std::string::npos) continue;
    const auto c2 = line.find(',', c1 + 1), q2 = line.find('"', q1 + 1);
    if (c2 == std::string::npos || q2 == std::string::npos) continue;
    try {
      const int subject = std::stoi(line.substr(0, c1)), trial = std::stoi(line.substr(c1 + 1, c2 - c1 - 1));
      out[fmt::format("{:02d}_{:02d}", subject, trial)] = line.substr(q1 + 1, q2 - q1 - 1);
    } catch (const std::exception&) {
    }
  }
  return out;
}

std::string words_of(std::string s) {
  for (char& c : s)
    if (c == '-' || c == '_') c = ' ';
  return s;
}

}  // namespace

std::string bvh_caption(const std::string& path) {
  const fs::path p(path);
  const std::string stem = p.stem().string();
  // Bandai-Namco: dataset-N_<content>_<style>_<take>.
  if (stem.rfind("dataset-", 0) == 0) {
    std::vector<std::string> parts;
    std::size_t a = 0, b;
    while ((b = stem.find('_', a)) != std::string::npos) {
      parts.push_back(stem.substr(a, b - a));
      a = b + 1;
    }
    parts.push_back(stem.substr(a));
    if (parts.size() >= 4) return fmt::format("A person does {} in a {} style.", words_of(parts[1]), words_of(parts[2]));
  }
  const fs::path csv = p.parent_path() / "cmu_trial_descriptions.csv";
  if (fs::exists(csv)) {
    static std::map<std::string, std::map<std::string, std::string>> cache;
    auto& d = cache.try_emplace(csv.string(), cmu_descriptions(csv)).first->second;
    if (auto it = d.find(stem); it != d.end()) return "A person: " + it->second + ".";
  }
  return "";
}

std::vector<MotionItem> bvh_corpus(const std::vector<std::string>& paths, int* skipped) {
  std::vector<std::string> files;
  for (const auto& p : paths) {
    if (fs::is_directory(p)) {
      std::vector<std::string> in;
      for (const auto& e : fs::directory_iterator(p))
        if (e.path().extension() == ".bvh") in.push_back(e.path().string());
      std::sort(in.begin(), in.end());
      files.insert(files.end(), in.begin(), in.end());
    } else {
      files.push_back(p);
    }
  }
  std::vector<MotionItem> out;
  int bad = 0;
  for (const auto& f : files) {
    try {
      const auto frames = read_bvh_frames(f, 20.0);
      MotionItem m;
      m.id = fs::path(f).stem().string();
      m.caption = bvh_caption(f);
      if (m.caption.empty()) m.caption = "A person moves.";
      m.features = to_tensor(motion::joints_to_features(frames));
      out.push_back(std::move(m));
    } catch (const std::exception& e) {
      spdlog::warn("corpus: {}: {} (skipped)", f, e.what());
      ++bad;
    }
  }
  if (skipped) *skipped = bad;
  return out;
}

std::vector<MotionItem> curated_corpus(const std::string& dir, const std::string& split) {
  const eval::DatasetIndex idx = eval::read_index(dir);
  std::vector<MotionItem> out;
  for (const auto& e : idx.sequences) {
    if (split != "all" && e.split != split) continue;
    if (e.features.empty() || e.conditions.empty()) continue;  // no motion
    MotionItem m;
    m.id = e.id;
    m.caption = e.text;
    m.features = npy_tensor((fs::path(dir) / e.features).string(), {e.n_frames, kFeatureDim});
    m.conditions = npy_tensor((fs::path(dir) / e.conditions).string(), {201});
    out.push_back(std::move(m));
  }
  return out;
}

std::pair<torch::Tensor, torch::Tensor> feature_statistics(const std::vector<MotionItem>& items) {
  motion::FeatureStats stats;
  for (const auto& m : items) {
    auto f = m.features.to(torch::kFloat64).contiguous();
    motion::Features e(f.size(0), f.size(1));
    std::memcpy(e.data(), f.data_ptr<double>(), sizeof(double) * static_cast<std::size_t>(f.numel()));
    stats.add(e);
  }
  if (stats.rows() == 0) throw std::runtime_error("no motion to compute feature statistics from");
  return {torch::tensor(stats.mean(), torch::kFloat64).to(torch::kFloat32),
          torch::tensor(stats.std_grouped(), torch::kFloat64).to(torch::kFloat32)};
}

nlohmann::json TrainOptions::to_json() const {
  return {{"steps", steps},           {"batch", batch},          {"lr", lr},
          {"ema", ema},               {"ema_warmup", ema_warmup}, {"p_uncond", p_uncond},
          {"joint_loss", joint_loss}, {"velocity_loss", velocity_loss}, {"foot_loss", foot_loss},
          {"max_frames", max_frames}, {"random_crop", random_crop}, {"seed", seed}};
}

TrainingState new_training_state(const ModelConfig& config, Tokenizer tokenizer, torch::Tensor mean, torch::Tensor std,
                                 double lr, torch::Device device, std::uint64_t seed) {
  torch::manual_seed(mix_seed(seed, 0xC0FFEE));
  TrainingState s;
  s.config = config;
  s.tokenizer = std::move(tokenizer);
  s.device = device;
  s.mean = mean.to(device);
  s.std = std.to(device);
  s.model = Denoiser(config, static_cast<std::int64_t>(s.tokenizer.size()));
  s.ema = Denoiser(config, static_cast<std::int64_t>(s.tokenizer.size()));
  s.model->to(device);
  s.ema->to(device);
  copy_matching_parameters(*s.model, *s.ema);
  s.ema->eval();
  for (auto& p : s.ema->parameters()) p.set_requires_grad(false);
  s.optimizer = std::make_shared<torch::optim::AdamW>(
      s.model->parameters(), torch::optim::AdamWOptions(lr).betas({0.9, 0.999}).weight_decay(0));
  return s;
}

TrainingState fine_tuning_state(const TrainingState& pre, Condition condition, const std::vector<std::string>& captions,
                                double lr, std::uint64_t seed, bool time_to_arrival, Injection injection) {
  Tokenizer tok = pre.tokenizer;
  const int added = tok.extend(captions);
  ModelConfig c = pre.config;
  c.condition = condition;
  c.time_to_arrival = time_to_arrival;
  c.injection = injection;
  TrainingState s = new_training_state(c, tok, pre.mean, pre.std, lr, pre.device, seed);
  const auto fresh = copy_matching_parameters(*pre.ema, *s.model);
  copy_matching_parameters(*s.model, *s.ema);
  spdlog::info("fine-tuning from the pretrained EMA weights: {} new words, new parameters: {}", added,
               fresh.empty() ? "none" : fmt::format("{}", fmt::join(fresh, ", ")));
  s.info["parent"] = pre.info;
  return s;
}

GeometricLoss geometric_losses(const torch::Tensor& predicted, const torch::Tensor& truth, const torch::Tensor& mask) {
  using torch::indexing::Slice;
  const auto n = predicted.size(1);
  TORCH_CHECK(n >= 2 && truth.sizes() == predicted.sizes(), "geometric_losses: joints [B, N ≥ 2, 22, 3] of equal shape");
  auto pairs = mask.index({Slice(), Slice(1, n)}) * mask.index({Slice(), Slice(0, n - 1)});  // [B, N−1]
  auto pair_count = pairs.sum(1).clamp_min(1);
  auto dp = predicted.index({Slice(), Slice(1, n)}) - predicted.index({Slice(), Slice(0, n - 1)});  // [B, N−1, 22, 3]
  auto dg = truth.index({Slice(), Slice(1, n)}) - truth.index({Slice(), Slice(0, n - 1)});
  GeometricLoss out;
  out.velocity = (((dp - dg).pow(2).sum({2, 3}) * pairs).sum(1) / (pair_count * 66)).mean();
  auto feet = torch::tensor({7, 10, 8, 11}, torch::kInt64).to(predicted.device());
  auto fp = dp.index_select(2, feet), fg = dg.index_select(2, feet);  // [B, N−1, 4, 3]
  auto planted = (fg.norm(2, -1) <= 0.01).to(fp.dtype()) * pairs.unsqueeze(-1);  // [B, N−1, 4]
  out.foot = ((fp.pow(2).sum(-1) * planted).sum({1, 2}) / (pair_count * 12)).mean();
  return out;
}

namespace {

struct BatchLoss {
  torch::Tensor total, simple, joint, velocity, foot;
};

// The loss of the batch that `seed` draws (items, crops, text dropout, t, ε, dropout masks).
BatchLoss batch_loss(TrainingState& s, const std::vector<MotionItem>& items, const TrainOptions& o,
                     const Schedule& schedule, std::uint64_t seed) {
  if (items.empty()) throw std::runtime_error("nothing to train on");
  torch::manual_seed(seed);
  std::mt19937_64 rng(seed);

  // The batch: items drawn uniformly; MDM's crop (a multiple of 4 frames, one unit less with
  // probability 1/3, a random start) or the whole sequence.
  const int B = o.batch;
  std::vector<const MotionItem*> picked;
  std::vector<std::int64_t> start(B), len(B);
  std::uniform_int_distribution<std::size_t> pick(0, items.size() - 1);
  std::int64_t n_max = 1;
  for (int b = 0; b < B; ++b) {
    const MotionItem* m = &items[pick(rng)];
    picked.push_back(m);
    const std::int64_t n = m->features.size(0);
    std::int64_t l = std::min<std::int64_t>(n, o.max_frames);
    if (o.random_crop && l >= 8) {
      const bool shorter = std::uniform_int_distribution<int>(0, 2)(rng) == 0;
      l = (l / 4 - (shorter ? 1 : 0)) * 4;
    }
    start[b] = o.random_crop ? std::uniform_int_distribution<std::int64_t>(0, n - l)(rng) : 0;
    len[b] = l;
    n_max = std::max(n_max, l);
  }
  const auto dev = s.device;
  auto x0 = torch::zeros({B, n_max, kFeatureDim});
  std::vector<std::string> captions;
  torch::Tensor conds;
  const bool has_cond = condition_dim(s.config.condition) > 0;
  if (has_cond) conds = torch::zeros({B, 201});
  for (int b = 0; b < B; ++b) {
    x0[b].narrow(0, 0, len[b]).copy_(picked[b]->features.narrow(0, start[b], len[b]));
    captions.push_back(picked[b]->caption);
    if (has_cond) {
      if (!picked[b]->conditions.defined()) throw std::runtime_error(picked[b]->id + ": no P&R conditions");
      conds[b] = picked[b]->conditions;
    }
  }
  x0 = x0.to(dev);
  auto lengths = torch::tensor(len, torch::kInt64).to(dev);
  auto pad = torch::arange(n_max, lengths.options()).unsqueeze(0) >= lengths.unsqueeze(1);
  auto valid = (~pad).to(torch::kFloat32).unsqueeze(-1);  // [B, N, 1]
  x0 = ((x0 - s.mean) / s.std) * valid;

  auto tokens = tokenize(s.tokenizer, captions, s.config.max_text_tokens);
  auto drop = torch::rand({B}) < o.p_uncond;
  Conditioning c;
  c.text = s.model->encode_text(tokens, drop);
  c.text_pad = tokens.pad.to(dev);
  c.frame_pad = pad;
  if (has_cond) c.cond = condition_vector(conds, s.config.condition).to(dev);
  auto t = torch::randint(0, schedule.size(), {B}, torch::kInt64).to(dev);
  auto noise = torch::randn_like(x0);
  auto x_t = q_sample(schedule, x0, t, noise);
  auto pred = s.model->forward(x_t, t, c);

  auto frames = valid.sum({1, 2});  // [B]
  auto simple = (((pred - x0).pow(2) * valid).sum({1, 2}) / (frames * kFeatureDim)).mean();
  const auto zero = torch::zeros({}, simple.options());
  BatchLoss out{simple, simple, zero, zero, zero};
  if (!o.joint_loss && o.velocity_loss <= 0 && o.foot_loss <= 0) return out;
  auto jp = features_to_joints(pred * s.std + s.mean), jg = features_to_joints(x0 * s.std + s.mean);
  const auto mask = valid.squeeze(-1);  // [B, N]
  if (o.joint_loss) {
    out.joint = (((jp - jg).pow(2).sum({2, 3}) * mask).sum(1) / (frames * 66)).mean();
    out.total = out.total + out.joint;
  }
  if (o.velocity_loss > 0 || o.foot_loss > 0) {
    const GeometricLoss g = geometric_losses(jp, jg, mask);
    out.velocity = g.velocity;
    out.foot = g.foot;
    out.total = out.total + o.velocity_loss * g.velocity + o.foot_loss * g.foot;
  }
  return out;
}

}  // namespace

double evaluation_loss(TrainingState& s, const std::vector<MotionItem>& items, const TrainOptions& o,
                       const Schedule& schedule, std::uint64_t seed) {
  torch::NoGradGuard no_grad;
  const bool was = s.model->is_training();
  s.model->eval();
  const double l = batch_loss(s, items, o, schedule, seed).total.item<double>();
  s.model->train(was);
  return l;
}

StepLoss train_step(TrainingState& s, const std::vector<MotionItem>& items, const TrainOptions& o, const Schedule& schedule) {
  s.model->train();
  BatchLoss loss = batch_loss(s, items, o, schedule, mix_seed(o.seed, static_cast<std::uint64_t>(s.step)));
  s.optimizer->zero_grad();
  loss.total.backward();
  s.optimizer->step();
  {
    torch::NoGradGuard no_grad;
    const double k = static_cast<double>(s.step);
    const double beta = o.ema_warmup ? std::min(o.ema, (1 + k) / (10 + k)) : o.ema;
    auto ep = s.ema->parameters();
    auto mp = s.model->parameters();
    for (std::size_t i = 0; i < ep.size(); ++i) ep[i].mul_(beta).add_(mp[i], 1 - beta);
  }
  ++s.step;
  return {loss.total.item<double>(), loss.simple.item<double>(), loss.joint.item<double>(),
          loss.velocity.item<double>(), loss.foot.item<double>()};
}

void write_checkpoint_archive(const std::string& path, const std::string& meta, const torch::nn::Module& ema,
                              const torch::Tensor& mean, const torch::Tensor& std, const torch::nn::Module* model,
                              const torch::optim::Optimizer* optimizer) {
  torch::serialize::OutputArchive root, model_part, ema_part, optim_part;
  ema.save(ema_part);
  root.write("ema", ema_part);
  if (model) {
    model->save(model_part);
    root.write("model", model_part);
  }
  if (optimizer) {
    optimizer->save(optim_part);
    root.write("optimizer", optim_part);
  }
  root.write("meta", c10::IValue(meta));
  root.write("mean", mean);
  root.write("std", std);
  root.save_to(path);
}

void save_checkpoint(const std::string& path, const TrainingState& s, bool ema_only) {
  nlohmann::json meta = {{"format", "primereach-checkpoint"}, {"version", kCheckpointFormat},
                         {"model_code", kModelCode}, {"config", s.config.to_json()},
                         {"tokenizer", s.tokenizer.to_json()}, {"step", s.step}, {"info", s.info},
                         {"lr", s.optimizer->param_groups()[0].options().get_lr()},
                         {"ema_only", ema_only || s.ema_only}};
  if (fs::path(path).has_parent_path()) fs::create_directories(fs::path(path).parent_path());
  const std::string tmp = temp_name_for(path);
  write_checkpoint_archive(tmp, meta.dump(), *s.ema, s.mean.cpu(), s.std.cpu(), ema_only ? nullptr : s.model.get(),
                           ema_only ? nullptr : s.optimizer.get());
  fs::rename(tmp, path);
}

namespace {

// The shape and type of every tensor of a module, in order: what a loaded archive must match.
// (libtorch's Module::load replaces a parameter with whatever the archive holds, of any shape.)
std::vector<std::pair<std::string, torch::Tensor>> named_tensors(const torch::nn::Module& m) {
  std::vector<std::pair<std::string, torch::Tensor>> out;
  for (const auto& p : m.named_parameters()) out.emplace_back(p.key(), p.value());
  for (const auto& b : m.named_buffers()) out.emplace_back(b.key(), b.value());
  return out;
}

std::string shape_text(c10::IntArrayRef sizes) { return fmt::format("[{}]", fmt::join(sizes.begin(), sizes.end(), ", ")); }

std::string dtype_text(c10::ScalarType t) {
  return t == torch::kFloat32 ? "float32" : t == torch::kFloat64 ? "float64" : c10::toString(t);
}

struct TensorLayout {
  std::string name;
  std::vector<std::int64_t> sizes;
};

std::vector<TensorLayout> layout_of(const torch::nn::Module& m) {
  std::vector<TensorLayout> out;
  for (const auto& [name, t] : named_tensors(m)) out.push_back({name, t.sizes().vec()});
  return out;
}

// After Module::load: the same tensors as the config built, float32, finite.
void check_loaded(const torch::nn::Module& m, const std::vector<TensorLayout>& built, const char* part) {
  const auto loaded = named_tensors(m);
  for (std::size_t i = 0; i < built.size(); ++i) {
    const torch::Tensor& t = loaded[i].second;
    if (t.sizes().vec() != built[i].sizes || t.scalar_type() != torch::kFloat32)
      throw std::runtime_error(fmt::format("{} tensor {} is {} {}, the config needs float32 {}", part, built[i].name,
                                           dtype_text(t.scalar_type()), shape_text(t.sizes()), shape_text(built[i].sizes)));
    if (!torch::isfinite(t).all().item<bool>())
      throw std::runtime_error(fmt::format("{} tensor {} holds NaN or infinite values", part, built[i].name));
  }
}

// The optimiser's moments must have their parameter's shape (a resumed run steps with them).
void check_optimizer(torch::optim::AdamW& opt) {
  for (auto& group : opt.param_groups())
    for (auto& p : group.params()) {
      auto it = opt.state().find(c10::guts::to_string(p.unsafeGetTensorImpl()));
      if (it == opt.state().end()) continue;
      const auto& st = static_cast<const torch::optim::AdamWParamState&>(*it->second);
      for (const torch::Tensor* m : {&st.exp_avg(), &st.exp_avg_sq()})
        if (m->defined() && (m->sizes() != p.sizes() || m->scalar_type() != torch::kFloat32))
          throw std::runtime_error(fmt::format("optimizer state of shape {} for a parameter of shape {}",
                                               shape_text(m->sizes()), shape_text(p.sizes())));
    }
}

torch::Tensor feature_statistic(torch::serialize::InputArchive& root, const char* key) {
  torch::Tensor t;
  root.read(key, t);
  if (t.dim() != 1 || t.size(0) != kFeatureDim || t.scalar_type() != torch::kFloat32)
    throw std::runtime_error(fmt::format("'{}' is {} {}, not float32 [{}]", key, dtype_text(t.scalar_type()),
                                         shape_text(t.sizes()), kFeatureDim));
  if (!torch::isfinite(t).all().item<bool>()) throw std::runtime_error(fmt::format("'{}' holds NaN or infinite values", key));
  if (std::string(key) == "std" && !(t > 0).all().item<bool>()) throw std::runtime_error("'std' has a value that is not positive");
  return t;
}

}  // namespace

CheckpointMeta parse_checkpoint_meta(const std::string& path, const std::string& text) {
  nlohmann::json meta;
  try {
    meta = nlohmann::json::parse(text);
    if (!meta.is_object() || meta.value("format", "") != "primereach-checkpoint")
      throw std::runtime_error("not a primereach checkpoint");
  } catch (const std::exception& e) {
    throw DataError(path, "not a readable checkpoint (" + std::string(e.what()).substr(0, 200) + ")");
  }
  const auto version = [&](const char* key, int absent) {
    const nlohmann::json& v = meta.contains(key) ? meta[key] : nlohmann::json(absent);
    return v.is_number_integer() ? v.get<int>() : -1;
  };
  if (const int f = version("version", -1); f != kCheckpointFormat)
    throw DataError(path, fmt::format("checkpoint format version {}, this primereach reads version {}: "
                                      "use the primereach that wrote it, or train again",
                                      f, kCheckpointFormat));
  if (const int m = version("model_code", 1); m != kModelCode)
    throw DataError(path, fmt::format("model code version {}, this primereach's model code is version {}: the "
                                      "weights belong to a different network; use the primereach that wrote it, "
                                      "or train again",
                                      m, kModelCode));
  try {
    CheckpointMeta out;
    out.config = ModelConfig::from_json(meta.at("config"));
    out.tokenizer = Tokenizer::from_json(meta.at("tokenizer"));
    const nlohmann::json& step = meta.at("step");
    if (!step.is_number_integer() || step.get<std::int64_t>() < 0) throw std::runtime_error("its step is not a count");
    out.step = step.get<std::int64_t>();
    const nlohmann::json lr = meta.value("lr", nlohmann::json(1e-4));
    if (!lr.is_number() || !(lr.get<double>() > 0 && lr.get<double>() < 1)) throw std::runtime_error("its lr is not in (0, 1)");
    out.lr = lr.get<double>();
    out.ema_only = meta.value("ema_only", false);
    out.info = meta.value("info", nlohmann::json::object());
    if (out.info.is_null()) out.info = nlohmann::json::object();  // a state that was never given any
    if (!out.info.is_object()) throw std::runtime_error("its info is not an object");
    return out;
  } catch (const std::exception& e) {  // nlohmann's type errors, ModelConfig::check, the checks above
    throw DataError(path, "not a usable checkpoint: " + std::string(e.what()).substr(0, 300));
  }
}

// Everything a checkpoint says is checked before it sizes anything: a damaged or hostile file is a
// DataError naming it (exit 65), never an allocation the file does not justify (fuzz/checkpoint_fuzz.cpp).
TrainingState load_checkpoint(const std::string& path, torch::Device device) {
  std::error_code ec;
  const auto bytes = fs::file_size(path, ec);
  if (ec) throw DataError(path, "no such checkpoint (" + ec.message() + ")");
  check_checkpoint_archive(path);  // before libtorch, which crashes on some damaged archives
  torch::serialize::InputArchive root;
  std::string text;
  try {
    root.load_from(path, device);  // a checkpoint saved on another device loads onto this one
    c10::IValue m;
    root.read("meta", m);
    if (!m.isString()) throw std::runtime_error("its meta is not text");
    text = m.toStringRef();
  } catch (const std::exception& e) {
    throw DataError(path, "not a readable checkpoint (" + std::string(e.what()).substr(0, 200) + ")");
  }
  return state_from_checkpoint(path, parse_checkpoint_meta(path, text), root, bytes, device);
}

TrainingState state_from_checkpoint(const std::string& path, CheckpointMeta meta, torch::serialize::InputArchive& root,
                                    std::uintmax_t bytes, torch::Device device) {
  try {
    const double needed = 4 * meta.config.stored_values_lower_bound(static_cast<std::int64_t>(meta.tokenizer.size()));
    if (needed > static_cast<double>(bytes))
      throw std::runtime_error(fmt::format("its config describes a network of at least {:.0f} bytes of weights, the "
                                           "file has {} bytes",
                                           needed, bytes));
    const torch::Tensor mean = feature_statistic(root, "mean"), std = feature_statistic(root, "std");
    TrainingState s = new_training_state(meta.config, std::move(meta.tokenizer), mean, std, meta.lr, device);
    const auto built = layout_of(*s.ema);
    torch::serialize::InputArchive model, ema, optim;
    s.ema_only = meta.ema_only;
    root.read("ema", ema);
    s.ema->load(ema);
    check_loaded(*s.ema, built, "ema");
    if (s.ema_only) {
      copy_matching_parameters(*s.ema, *s.model);
    } else {
      root.read("model", model);
      root.read("optimizer", optim);
      s.model->load(model);
      check_loaded(*s.model, built, "model");
      s.optimizer->load(optim);
      check_optimizer(*s.optimizer);
    }
    s.model->to(device);
    s.ema->to(device);
    for (auto& p : s.ema->parameters()) p.set_requires_grad(false);
    s.step = meta.step;
    s.info = std::move(meta.info);
    return s;
  } catch (const DataError&) {
    throw;
  } catch (const std::exception& e) {  // libtorch's c10::Error, the checks above
    throw DataError(path, "not a usable checkpoint: " + std::string(e.what()).substr(0, 300));
  }
}

torch::Tensor joints_from_normalised(const torch::Tensor& x, const TrainingState& s) {
  return features_to_joints(x * s.std + s.mean);
}

}  // namespace pr::model
