// The checkpoint loader (model::load_checkpoint) on damaged and hostile checkpoints.
//
// The input's first byte picks how the rest is used:
//   even: the rest is the checkpoint file itself (libtorch's zip archive and pickles, then ours);
//   odd:  the rest is the checkpoint's metadata JSON, given with a good micro model's tensors to
//         the loader's two halves (parse_checkpoint_meta, state_from_checkpoint). The loader checks
//         the zip's CRCs first, so byte mutations of a whole file rarely get past the container;
//         this way every input reaches the checks after it (versions, config ranges, the size
//         bound, shapes, finiteness).
// The only error the loader promises is a DataError naming the file. A checkpoint that loads must
// then run one forward pass: what the loader accepts, the model can use.
//
// Built in C++17 (clang 14 cannot compile Debian's libtorch 1.13 headers as C++20), with the
// model sources it needs (fuzz/CMakeLists.txt). Seeds: PR_FUZZ_WRITE_SEEDS=DIR checkpoint_fuzz
// writes one of each kind to DIR and exits (fuzz/corpus/checkpoint holds them).
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <spdlog/spdlog.h>
#include <string>
#include <torch/torch.h>
#include <unistd.h>

#include "model/training.hpp"
#include "nodes/io/csv.hpp"  // DataError

namespace {

using namespace pr;
using namespace pr::model;

// Small enough that a whole released checkpoint fits the fuzz inputs' limit (64 KiB).
ModelConfig micro_config() {
  ModelConfig c;
  c.latent = 4;
  c.layers = 1;
  c.heads = 2;
  c.ff = 4;
  c.dropout = 0;
  c.text_dim = 4;
  c.text_layers = 1;
  c.text_heads = 2;
  c.text_ff = 4;
  c.max_text_tokens = 8;
  c.max_frames = 16;
  c.condition = Condition::object_location;
  return c;
}

struct Base {
  TrainingState state;
  std::string path;  // this process's scratch checkpoint
};

Base& base() {
  static Base b = [] {
    Tokenizer tok;
    tok.extend({"the person picks the cup"});
    Base out{new_training_state(micro_config(), tok, torch::zeros({kFeatureDim}), torch::ones({kFeatureDim}), 1e-4,
                                torch::kCPU),
             ""};
    const char* shm = std::filesystem::exists("/dev/shm") ? "/dev/shm" : "/tmp";
    out.path = std::string(shm) + "/primereach-fuzz-checkpoint-" + std::to_string(::getpid()) + ".pt";
    return out;
  }();
  return b;
}

nlohmann::json base_meta() {
  const TrainingState& s = base().state;
  return {{"format", "primereach-checkpoint"}, {"version", kCheckpointFormat},   {"model_code", kModelCode},
          {"config", s.config.to_json()},     {"tokenizer", s.tokenizer.to_json()}, {"step", 7},
          {"info", nlohmann::json::object()}, {"lr", 1e-4},                      {"ema_only", false}};
}

// The base model's parts with `meta` as the metadata text: all of them (the resumable path), or the
// EMA weights alone (a released checkpoint).
void write_archive(const std::string& path, const std::string& meta, bool all_parts) {
  const TrainingState& s = base().state;
  write_checkpoint_archive(path, meta, *s.ema, s.mean, s.std, all_parts ? s.model.get() : nullptr,
                           all_parts ? s.optimizer.get() : nullptr);
}

void write_bytes(const std::string& path, const char* data, std::size_t size) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(data, static_cast<std::streamsize>(size));
  if (!out) std::abort();  // the harness's own failure
}

void use(TrainingState& s) {
  torch::NoGradGuard ng;
  s.ema->eval();
  const std::int64_t n = std::min<std::int64_t>(4, s.config.max_frames);
  auto tokens = tokenize(s.tokenizer, {"the person picks the cup"}, s.config.max_text_tokens);
  Conditioning c;
  c.text = s.ema->encode_text(tokens);
  c.text_pad = tokens.pad;
  c.frame_pad = torch::zeros({1, n}, torch::kBool);
  if (condition_dim(s.config.condition) > 0) c.cond = torch::zeros({1, condition_dim(s.config.condition)});
  const auto out = s.ema->forward(torch::zeros({1, n, kFeatureDim}), torch::ones({1}, torch::kInt64), c);
  if (out.sizes() != torch::IntArrayRef({1, n, kFeatureDim})) std::abort();
}

// The base model's archive (all parts), opened once: odd inputs' metadata is given its tensors.
struct GoodArchive {
  torch::serialize::InputArchive root;
  std::uintmax_t bytes = 0;
};

GoodArchive& good_archive() {
  static GoodArchive good;
  static const bool opened = [] {
    write_archive(base().path, base_meta().dump(), true);
    good.bytes = std::filesystem::file_size(base().path);
    good.root.load_from(base().path);
    std::filesystem::remove(base().path);
    return true;
  }();
  (void)opened;
  return good;
}

// Only the DataError naming the file is promised.
template <class F>
void expect_only_data_errors(F&& f) {
  try {
    f();
  } catch (const DataError&) {
  } catch (const std::exception& e) {
    std::fprintf(stderr, "checkpoint: an exception the loader does not promise: %s\n", e.what());
    std::abort();
  }
}

}  // namespace

// libtorch allocates thousands of small blocks per load: ASan's default 30-frame stack for each
// was a quarter of the time. Shorter allocation stacks (the crash's own stack stays whole).
extern "C" const char* __asan_default_options() { return "malloc_context_size=4"; }

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  spdlog::set_level(spdlog::level::off);
  torch::set_num_threads(1);
  if (const char* dir = std::getenv("PR_FUZZ_WRITE_SEEDS")) {
    std::filesystem::create_directories(dir);
    const std::string file = std::string(dir) + "/whole-checkpoint", meta = std::string(dir) + "/meta-json";
    nlohmann::json released = base_meta();
    released["ema_only"] = true;
    write_archive(base().path, released.dump(), false);  // small enough for libFuzzer's inputs
    std::ifstream in(base().path, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::ofstream(file, std::ios::binary) << '\0' << bytes;
    std::ofstream(meta, std::ios::binary) << '\1' << base_meta().dump();
    std::filesystem::remove(base().path);
    std::fprintf(stderr, "wrote %s (%zu bytes) and %s\n", file.c_str(), bytes.size() + 1, meta.c_str());
    std::exit(0);
  }
  // Load a good checkpoint once: libtorch's lazily made registries are not taken for leaks.
  write_archive(base().path, base_meta().dump(), true);
  TrainingState s = load_checkpoint(base().path);
  use(s);
  std::filesystem::remove(base().path);
  good_archive();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::string& path = base().path;
  const char* rest = reinterpret_cast<const char*>(data + 1);
  if (data[0] % 2 == 0) {
    write_bytes(path, rest, size - 1);
    expect_only_data_errors([&] {
      TrainingState s = load_checkpoint(path);
      use(s);
    });
    std::filesystem::remove(path);
  } else {
    // The metadata text goes through load_checkpoint's two halves, parse_checkpoint_meta and
    // state_from_checkpoint, with the good archive's tensors, without libtorch writing and
    // importing an archive around each text (~70 ms an input, most of it TorchScript's import of
    // an archive that is always the same). The harness ran at 27 inputs/s that way.
    const std::string meta(rest, size - 1);
    GoodArchive& good = good_archive();
    expect_only_data_errors([&] {
      TrainingState s = state_from_checkpoint(path, parse_checkpoint_meta(path, meta), good.root, good.bytes + meta.size());
      use(s);
    });
  }
  return 0;
}
