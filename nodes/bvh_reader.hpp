#pragma once
// bvh_reader: BVH motion capture without an eye tracker (Bandai-Namco dataset-1, CMU cgspeed
// conversions; input-formats.md §5). One Recording per file, with three sources merged by time:
//   PoseBatch        world_T_device = head camera (CPF-like: X left, Y up, Z forward) at the Head joint
//   GazeSampleBatch  dir (0,0,1) in that camera, depth NaN: the gaze proxy is the head forward
//   BodyBatch        the 22 HumanML3D/SMPL joints, Y-up world, metres
// one sample of each per frame; frame k is at round(k·frame_time·1e9) ns. Bad motion lines and
// truncated files are reported in-band (ErrorReport) and skipped; a header that cannot be parsed
// makes open_bvh throw DataError (file:line) or ConfigError naming the file.
//
// Parameters:
//   path   comma list of .bvh files or folders (a folder: every *.bvh in it, sorted by name); required
//   scale  metres per BVH unit; default from the detected skeleton (Bandai-Namco cm: 0.01,
//          CMU: 0.0254/0.45 = 0.056444); other skeletons must give it
#include <string>
#include <vector>

#include "nodes/readers/reader.hpp"

namespace pr {

std::vector<Recording> open_bvh(const Params& p);

/// A BVH file's 22 joints (Y-up metres) resampled to `fps` by linear interpolation; `native_fps`
/// receives the file's rate and `dataset` the detected source. `scale` empty: the default.
/// Throws DataError for a file that cannot be read; bad motion lines are logged and skipped.
std::vector<BodyPose> read_bvh_frames(const std::string& path, double fps, const std::string& scale = "",
                                      double* native_fps = nullptr, std::string* dataset = nullptr);

}  // namespace pr
