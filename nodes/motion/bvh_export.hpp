#pragma once
// 22-joint positions → BVH (what MDM users ask for, MDM#32): a Y-up hierarchy of the SMPL joints
// in metres, one rotation per joint. A joint with one child turns its bone by the smallest
// rotation from where its parent would put it; the pelvis and spine3 (several children) take the
// rotation that best fits all their child bones (Kabsch), and their children carry position
// channels (HumanML3D turns every bone on its own, so one rotation cannot place them all).
// Offsets are the rest directions times each bone's mean length: positions come back exactly
// where bone lengths are constant, within millimetres where they drift. Blender imports it at the
// given frame rate and scale (metres).
#include <string>

#include "nodes/motion/motion.hpp"

namespace pr::motion {

/// BVH text for `frames` (Y-up metres) at `fps`. Throws std::invalid_argument for no frames.
std::string to_bvh(const Frames& frames, double fps = 20.0);

/// Writes the BVH atomically.
void write_bvh(const std::string& path, const Frames& frames, double fps = 20.0);

}  // namespace pr::motion
