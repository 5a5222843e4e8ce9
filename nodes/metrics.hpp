#pragma once
// metrics — the paper's six metrics on the sequences flowing through a graph (metrics.md).
//
// Input:  StreamInfo, Sequence (canonical, from the feature encoder; gaze per frame when the
//         recording has it), GeneratedSequence (a generator node upstream: each is scored as its
//         method's row against its sequence); everything is forwarded unchanged, so the node can
//         sit before the dataset_writer. Shared by all streams.
// Output: on finish, the folder `out` as `primereach evaluate` writes it (metrics.json,
//         per_sequence.csv, table.{md,csv,json,tex}, sensitivity.{csv,json,svg}), for the rows
//         "Ground truth" (each sequence's own motion) and, with `pred`, the method whose
//         predictions are pred/<id>.npy (N,22,3). The Static baseline needs every training frame
//         before the first test sequence, so it is the command's, not the stream's.
// The train/test split is the dataset_writer's (same split_seed / train_fraction, by recording),
// known only at the end: rows are kept (a few numbers and 3 vectors per frame) until then. θ₀ is
// fitted on the training recordings' gaze unless `theta0` (degrees) is given.
//
// Parameters: out (required), pred, method (default: pred's folder name), condition = unspecified,
//             split = test (test | all), theta0 = auto, split_seed = 0, train_fraction = 0.7,
//             delta = 0.25, sigma = 1.0, tau = 0.1, require_onset = false, reach = 0.10,
//             loc_err = 0.5, print = true
#include <map>
#include <set>
#include <string>
#include <vector>

#include "nodes/eval/evaluation.hpp"
#include "nodes/node.hpp"

namespace pr {

class MetricsNode : public Node {
 public:
  explicit MetricsNode(const Params& p);
  std::string type() const override { return "metrics"; }
  Placement placement() const override { return Placement::kShared; }
  void process(const Envelope& in, Emitter& out) override;
  void finish(Emitter& out) override;

 private:
  void evaluate(const Sequence& s);
  void score(const eval::GroundTruth& gt, const GeneratedSequence& g);

  std::string out_, pred_, method_, condition_, split_;
  std::optional<double> theta0_deg_;
  std::uint64_t split_seed_;
  double train_fraction_;
  bool print_;
  eval::Evaluation ev_;
  std::map<std::string, std::set<std::string>> recordings_;                    // dataset → recordings
  std::map<std::pair<std::string, std::string>, std::vector<double>> pitch_;  // (dataset, recording) → offsets
  std::map<std::string, std::string> joint_hashes_;                            // id → SHA-256 of its joints
  std::size_t skipped_ = 0, not_canonical_ = 0;
  // In-stream predictions (a generator node upstream), scored against their sequence.
  std::map<std::string, eval::GroundTruth> ground_truth_;
  std::map<std::string, std::vector<GeneratedSequence>> early_;  // arrived before their sequence
  std::set<eval::Evaluation::MethodKey> generated_methods_;
  std::map<eval::Evaluation::MethodKey, std::size_t> generated_skipped_;
};

}  // namespace pr
