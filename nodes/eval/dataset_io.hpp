#pragma once
// Reading a curated dataset folder (dataset_writer's layout) for evaluation: its index, the
// ground-truth joints, predictions laid out like joints/, θ₀ fitted on the training gaze, and the
// Static baseline's mean training pose.
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "nodes/eval/evaluation.hpp"

namespace pr::eval {

/// One entry of index.json's `sequences` (only what evaluation needs).
struct IndexEntry {
  std::string id, dataset, recording, action, split, frame;
  int n_frames = 0, prime_frame = 0;
  Vec3 target = Vec3::Zero();
  bool target_has_box = false;                     // the object's box, when index.json has one
  Vec3 target_min = Vec3::Zero(), target_max = Vec3::Zero();
  std::string joints, gaze, features, conditions;  // relative paths; empty when absent
  std::string text;                                // the caption
};

struct DatasetIndex {
  std::string dir;
  std::vector<IndexEntry> sequences;
  nlohmann::json split_info;  // index.json's "split" object, as written
};

/// Parses DIR/index.json; a malformed file or entry throws DataError naming the file and entry.
DatasetIndex read_index(const std::string& dir);

/// Reads an (N,22,3) joints file; throws DataError (file: reason) when the shape is not
/// (expected_frames,22,3) (any N when expected_frames < 0) or a value is NaN/inf.
Motion read_motion(const std::string& path, int expected_frames = -1);

/// The ground truth of an entry (its joints file, target, prime frame).
GroundTruth read_ground_truth(const DatasetIndex& index, const IndexEntry& e);

/// θ₀ per dataset: the median signed pitch offset from f⁰ to the stored gaze over every frame of
/// the entries in `split` (metrics.md §1.1). A dataset without gaze there gets the pooled median
/// of all datasets ("pooled"), or 0 ("none") when no dataset has any. Returns the map and the
/// fallback for datasets not in it.
std::pair<std::map<std::string, Theta0>, Theta0> fit_theta0(const DatasetIndex& index, const std::string& split);

/// Per-joint mean of every frame of the entries in `split` (the Static baseline's pose), and how
/// many frames went into it; nullopt when there are none.
std::optional<std::pair<BodyPose, std::size_t>> mean_pose(const DatasetIndex& index, const std::string& split);

}  // namespace pr::eval
