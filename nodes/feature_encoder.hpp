#pragma once
// feature_encoder — 263-dim HumanML3D features and the P&R condition vectors of each sequence.
//
// Input:  Sequence (world Y-up frames s−1 .. e+1 from the sequence cutter); everything else is
//         forwarded unchanged. Sequences without motion pass through untouched.
// Output: the Sequence in its canonical frame (skeleton-and-features.md §3.1, computed from frames
//         s .. e+1): joints (s−1 .. e+1) and target mapped with the same transform, `features`
//         (n_frames × 263 rows from frames s .. e+1, so g(features) gives frames s .. e), and
//         `conditions` (diffusion-model.md §4): x¹ = frame s, x¹ − x⁰ (x⁰ = frame s−1), x^N =
//         frame e, and the object location o — 66 + 66 + 66 + 3 values. A box target becomes the
//         axis-aligned box around its 8 mapped corners.
//
// Parameters: retarget = false (HumanML3D uniform skeleton; moves the wrists by cm, off for P&R),
//             fix_facing_bug = false (HumanML3D's legacy IK facing, which its Mean/Std assume)
// Counters on EndOfStream: feature_encoder.{encoded}
#include <unordered_map>

#include "nodes/motion/motion.hpp"
#include "nodes/node.hpp"

namespace pr {

/// The conditions layout: {name, begin, end} into Sequence::conditions.
struct ConditionSlice {
  const char* name;
  int begin, end;
};
inline constexpr ConditionSlice kConditionSlices[] = {
    {"start_pose", 0, 66}, {"start_velocity", 66, 132}, {"goal_pose", 132, 198}, {"object_location", 198, 201}};

class FeatureEncoder : public Node {
 public:
  explicit FeatureEncoder(const Params& p = {});
  std::string type() const override { return "feature_encoder"; }
  void process(const Envelope& in, Emitter& out) override;

  /// Encodes one sequence in place (the node's work, for tests and tools).
  void encode(Sequence& s) const;

 private:
  motion::FeatureOptions options_;
  std::unordered_map<StreamId, std::int64_t> encoded_;
};

}  // namespace pr
