#pragma once
// dataset_writer — writes the curated dataset folder (shared by all streams of a graph).
//
// Input:  StreamInfo, Sequence, Discard, ErrorReport, EndOfStream; other messages are ignored.
// Output: nothing downstream; on finish, the folder `out`:
//   index.json         {"sequences": [...], "discarded": {reason: count}, "recordings": [...], ...}
//   joints/<id>.npy    (N,22,3) float32, frames s..e, Y-up metres (numpy-loadable)
//   context/<id>.npy   (2,22,3) float32, frames s−1 and e+1 (initial velocity, features)
//   features/<id>.npy  (N,263) float32 HumanML3D features, conditions/<id>.npy (201,) float32
//                      [x¹, x¹ − x⁰, x^N, o] — when a feature_encoder ran (joints and target are
//                      then in each sequence's canonical frame, index.json says which)
//   gaze/<id>.npy      (N,3) float32 unit gaze direction per frame (NaN where none), same frame as
//                      the joints — only for recordings with gaze
//   Mean.npy, Std.npy  (263,) float32 over the train split's features (Std group-averaged)
//   discarded.csv      one row per dropped event: dataset,recording,key,action,t_event_s,stage,reason,
//                      window_start_s (the prime window's start, empty before the prime detector)
//   stats.json         the paper's Table 1 per dataset (mean ± std), also printed
// Everything is written into `out`.partial-<pid> and renamed into place at the end, so `out` is
// never half-written; an earlier `out` is replaced only when the new one is complete.
// Splits: per dataset, recordings sorted by id, shuffled with split_seed, the first
// round(train_fraction·n) are train; every sequence takes its recording's side.
//
// Parameters: out (required), split_seed = 0, train_fraction = 0.7, print = true
#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "nodes/motion/motion.hpp"
#include "nodes/node.hpp"

namespace pr {

struct SequenceStats {
  double duration_s = 0, prime_gap_s = 0, body_movement_m = 0, hand_movement_m = 0;
};

/// Table-1 quantities of one sequence (curation.md §9); joints are frames s−1..e+1.
SequenceStats sequence_stats(const Sequence& s);

/// Seeded 70/30 assignment of sorted recording ids: returns id → "train"/"test".
std::map<std::string, std::string> split_recordings(std::vector<std::string> ids, std::uint64_t seed,
                                                    double train_fraction);

class DatasetWriter : public Node {
 public:
  explicit DatasetWriter(const Params& p);
  ~DatasetWriter() override;
  std::string type() const override { return "dataset_writer"; }
  Placement placement() const override { return Placement::kShared; }
  void process(const Envelope& in, Emitter& out) override;
  void finish(Emitter& out) override;

  /// The statistics table printed at the end (Markdown).
  const std::string& table() const { return table_; }
  const std::string& out_dir() const { return out_; }

 private:
  // Per-sequence metadata stays on disk (a spill file in the staging folder) so that memory does
  // not grow with the recording; only what sorting and the split need is kept.
  struct Meta {
    std::string id, dataset, recording;
    std::uint64_t offset = 0, length = 0;
  };
  struct Running {  // Welford mean / population std, in O(1) memory
    std::size_t n = 0;
    double mean = 0, m2 = 0;
    void add(double x) {
      ++n;
      const double d = x - mean;
      mean += d / static_cast<double>(n);
      m2 += d * (x - mean);
    }
    double std() const { return n ? std::sqrt(m2 / static_cast<double>(n)) : 0.0; }
  };
  struct DatasetStats {
    std::size_t sequences = 0, no_motion = 0;
    std::map<std::string, std::size_t> per_recording;
    Running duration, gap, body, hand;
  };
  struct RecordingInfo {
    std::string dataset, recording, source;
    std::map<std::string, std::int64_t> counters;
    bool ended = false;
  };
  std::map<std::string, motion::FeatureStats> feature_stats_;  // by "dataset/recording"

  void ensure_staging();
  void write_sequence(const Sequence& s);

  std::string out_, staging_;
  std::uint64_t seed_;
  double train_fraction_;
  bool print_;
  bool staged_ = false, finished_ = false;
  std::FILE* spill_ = nullptr;
  std::uint64_t spill_size_ = 0;
  std::vector<Meta> metas_;
  std::set<std::string> ids_;
  std::map<std::string, DatasetStats> stats_;  // by dataset
  std::map<std::string, std::int64_t> discarded_;
  std::map<std::string, std::map<std::string, std::int64_t>> discarded_by_dataset_;
  std::FILE* discarded_csv_ = nullptr;
  std::map<std::uint64_t, RecordingInfo> recordings_;
  std::vector<ErrorReport> errors_;
  std::int64_t error_count_ = 0;
  std::string table_;
};

}  // namespace pr
