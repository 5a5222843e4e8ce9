#pragma once
// Evaluation: per-sequence metrics of several methods, aggregated per dataset, and the report
// files a paper uses (metrics.json, per_sequence.csv, table.{md,csv,json,tex}, sensitivity.*).
//
// Prime Success depends on θ₀, which may only be known once the training split has been seen
// (the metrics node fits it at the end of the stream), so each row keeps its head-ray geometry
// (3 vectors per frame) and Prime Success is computed in finalize(). Everything else is computed
// as the row is added. Used by `primereach evaluate` and by the metrics node.
#include <cstdint>
#include <functional>
#include <tuple>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "nodes/eval/motion_metrics.hpp"

namespace pr::eval {

/// The condition blocks of the paper's table, in its order; others follow in order of appearance.
inline constexpr const char* kGroundTruth = "Ground truth";
inline constexpr const char* kStatic = "Static";
/// "goal-pose" → "+ Initial State & Goal Pose", ... (unknown names are shown as given).
std::string condition_title(const std::string& condition);

/// The sensitivity sweep (supplementary): δ from 0 to 1 m in 0.01 m steps for these σ (seconds).
inline const std::vector<double> kSweepSigmas = {0, 0.25, 0.5, 0.75, 1.0, 1.25};
inline constexpr int kSweepDeltas = 101;

/// One ground-truth sequence of a curated dataset, in its canonical frame.
struct GroundTruth {
  std::string id, dataset, recording, action;
  int prime_frame = 0;
  Vec3 target = Vec3::Zero();
  Motion joints;  // (N, 22)
};

/// θ₀ of one dataset and where it came from ("fitted", "pooled", "option", "none").
struct Theta0 {
  double rad = 0;
  std::string source = "none";
  std::size_t frames = 0;  // gaze frames behind a fitted value
};

/// The thresholds as metrics.json's "thresholds" object, and back (missing keys keep the
/// defaults; a value of the wrong type throws nlohmann::json::exception).
nlohmann::json thresholds_to_json(const MetricParams& p);
MetricParams thresholds_from_json(const nlohmann::json& t);

/// Median of the per-frame signed pitch offsets (metrics.md §1.1); NaN when empty.
double median(std::vector<double> v);

class Evaluation {
 public:
  explicit Evaluation(MetricParams params = {});

  /// Metrics of `pred` against `gt` for a method; `condition` names its table block.
  void add(const std::string& method, const std::string& condition, const GroundTruth& gt, const Motion& pred);
  /// A sequence a method could not be evaluated on (bad or missing prediction): counted, listed.
  void skip(const std::string& method, const std::string& condition, const GroundTruth& gt, const std::string& reason);
  /// Drops the rows (and skips) whose (dataset, recording) `keep` rejects — the metrics node
  /// learns the train/test split only at the end of the stream. Before finalize().
  void keep_only(const std::function<bool(const std::string& dataset, const std::string& recording)>& keep);
  /// Per-dataset θ₀ (a dataset not listed uses `fallback`). Must precede finalize().
  void set_theta0(std::map<std::string, Theta0> per_dataset, Theta0 fallback);
  /// Prime Success and the sweep for every row. Called once, before any of the accessors below.
  void finalize();

  /// Methods in table order: Ground truth, Static, then the rest as first added.
  struct MethodKey {
    std::string method, condition;
    bool operator<(const MethodKey& o) const { return std::tie(condition, method) < std::tie(o.condition, o.method); }
    bool operator==(const MethodKey& o) const = default;
  };
  std::vector<MethodKey> methods() const;
  std::vector<std::string> datasets() const;  // sorted
  const Theta0& theta0(const std::string& dataset) const;

  /// One aggregate cell block: rates in %, errors in metres, foot skating as a ratio (null: "--").
  struct Aggregate {
    std::size_t n = 0, skipped = 0, n_foot_skating = 0;
    double prime_success = 0, reach_success = 0, goal_mpjpe = 0, loc_err = 0, mpjpe = 0;
    std::optional<double> foot_skating;
    double max_joint_jump = 0;  // ours: the largest largest_joint_jump over the sequences (m)
    double flip_frames = 0;     // ours: % of all frames that single_frame_flips counts
    std::vector<std::vector<double>> sweep;  // [σ][δ] Prime Success in %
  };
  /// Per (method, dataset); "all" pools every dataset when there are several.
  const Aggregate* aggregate(const MethodKey& m, const std::string& dataset) const;

  nlohmann::json per_sequence_json() const;
  nlohmann::json aggregate_json() const;
  nlohmann::json skipped_json() const;
  nlohmann::json thresholds_json() const;
  nlohmann::json theta0_json() const;
  std::string per_sequence_csv() const;
  std::string table_markdown() const;
  std::string table_csv() const;
  std::string table_latex() const;
  std::string sensitivity_csv() const;
  nlohmann::json sensitivity_json() const;
  /// Prime Success against δ, one curve per σ, one panel per dataset, for one method (SVG).
  std::string sensitivity_svg(const MethodKey& m) const;

  const MetricParams& params() const { return params_; }

 private:
  struct Row {
    MethodKey key;
    std::string id, dataset, recording, action;
    int prime_frame = 0, n_frames = 0;
    Vec3 target = Vec3::Zero();
    SequenceMetrics m;
    // Head-ray geometry per frame for the deferred Prime Success: origin, left, raw forward f⁰.
    std::vector<Vec3> head, left, forward0;
    std::vector<std::vector<bool>> sweep;  // [σ][δ]
  };
  struct Skip {
    MethodKey key;
    std::string id, dataset, recording, reason;
  };
  std::vector<std::string> aggregate_datasets() const;  // datasets(), plus "all" when several

  MetricParams params_;
  std::vector<Row> rows_;
  std::vector<Skip> skips_;
  std::vector<MethodKey> order_;
  std::map<std::string, Theta0> theta0_;
  Theta0 theta0_fallback_;
  std::map<std::pair<MethodKey, std::string>, Aggregate> aggregates_;
  bool finalized_ = false;
};

/// Writes metrics.json (`meta` merged in: dataset, checksum, methods, seed ...), per_sequence.csv,
/// table.{md,csv,json,tex} and sensitivity.{csv,json,svg} (the SVG for `plot`) into `out`, built
/// in a staging folder and renamed into place, so `out` is never half-written.
void write_report(const Evaluation& e, const std::string& out, const nlohmann::json& meta,
                  const Evaluation::MethodKey& plot);

/// SHA-256 of the text `sha256sum index.json joints/*.npy` prints in `dir` (C-locale order), so
/// that `cd DIR && LC_ALL=C sha256sum index.json joints/*.npy | sha256sum` reproduces it.
std::string dataset_checksum(const std::string& dir);
std::string sha256_hex(const std::string& bytes);

}  // namespace pr::eval
