#pragma once
// generator — motion for each curated sequence from a trained checkpoint (`primereach train`):
// guided DDPM/DDIM sampling, or DDIM with noise optimisation towards the sequence's goal (L_opt),
// through the same code as `primereach generate` (the same seed gives the same motion, whatever
// the batch).
//
// Input:  Sequence (canonical, with features and conditions: from the feature encoder); every
//         message is forwarded unchanged.
// Output: a GeneratedSequence for each generated sequence (frames s..e in its canonical frame),
//         which the metrics node scores as the method's row; with `out`, also the predictions
//         folder (<id>.npy, generation.json — the layout `primereach evaluate --pred` reads),
//         written at the end of the run.
// split = all generates the sequences as they arrive, `batch` at a time (a partial batch at each
//   end of stream), so a live stream gets its motion while it runs.
// split = test keeps the sequences until the end of the run, when the dataset_writer's split
//   (split_seed, train_fraction, by recording) is known, and generates the test recordings' only —
//   what the paper's table evaluates. Its GeneratedSequences then follow the streams' ends.
// Shared by all streams (one model in memory). libtorch runs `threads` intra-op threads beside
// TBB's workers. The node needs libtorch, so it lives in primereach-model; `primereach run`
// hands it the graphs that use it.
//
// Parameters: checkpoint (required), condition = the model's (L_opt's goal and the table block),
//   method = from the model and L_opt ("P&R w/ L_opt", ...), dno_iters = 0, dno_steps = 50,
//   dno_lr = 0.05, dno_stop = 0, dno_jerk = 0.5, dno_wrist = right, sampler = ddpm, steps = 0 (= 50),
//   guidance = 2.5, batch = 1, seed = 1, split = all (all | test), split_seed = 0,
//   train_fraction = 0.7, out, device = cpu (cpu | cuda), threads = 0 (all cores)
#include <map>
#include <set>
#include <string>
#include <vector>

#include "model/generation.hpp"
#include "nodes/node.hpp"

namespace pr {

class Generator : public Node {
 public:
  explicit Generator(const Params& p);
  std::string type() const override { return "generator"; }
  Placement placement() const override { return Placement::kShared; }
  void process(const Envelope& in, Emitter& out) override;
  void finish(Emitter& out) override;

  const std::string& method() const { return method_; }

 private:
  struct Pending {
    StreamId stream = 0;
    TimeNs t_capture = 0;
    std::string dataset, recording;
    model::MotionItem item;
  };
  void add(const Envelope& in, Emitter& out);
  void generate(std::vector<Pending>& batch, Emitter& out);

  std::string checkpoint_, method_, condition_, split_, out_;
  std::uint64_t split_seed_;
  double train_fraction_;
  std::size_t batch_;
  model::GenerateOptions options_;
  model::TrainingState state_;
  std::vector<Pending> pending_;
  std::map<std::string, std::set<std::string>> recordings_;  // dataset → recordings (for the split)
  std::vector<model::GeneratedMotion> generated_;            // kept for `out`
  double seconds_ = 0;
};

/// Adds the generator to the node registry (primereach-model calls it at start-up).
void register_generator_node();

}  // namespace pr
