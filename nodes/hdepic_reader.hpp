#pragma once
// HD-EPIC bundle reader (input-formats.md §4, curation.md §4/§7). Reads, under the bundle ROOT:
//   assoc_info.json                      (required) {video: {association: {name, tracks: [...]}}}
//   mask_info.json                       (optional) 3-D mask locations → event targets
//   frame_times.json                     (optional) {video: {fps, frame0_tracking_timestamp_us}}
//   <video>/framewise_info.jsonl         (optional, preferred over frame_times.json) frame → ns
//   <video>/mps/slam/closed_loop_trajectory.csv, <video>/mps/eye_gaze/general_eye_gaze.csv
//                                        (or personalized_eye_gaze.csv), read only with a time mapping
//   eye-gaze-priming/priming_info.json   (optional) HD-EPIC's own prime labels
// One Recording per video id (sorted): a pick at time_segment[0] and a put at time_segment[1] per
// track, in an "events" Source (one EventBatch per run of events within 1 s), plus the MPS sources.
// Without a time mapping event times are the MP4 seconds as ns; with one they are device time.
// Events with no 3-D location are still emitted, has_location = false.
//
// priming_info.json object ids are matched to a track id first, else to an association id; an
// association with several tracks picks the track whose pick (start) / put (end) frame is nearest
// the entry's `frame`.
//
// Parameters:
//   path              bundle ROOT folder or its assoc_info.json (required; comma list = several bundles)
//   window_s          10    put window: window_start = max(t_put − window_s, t_pick)
//   use_priming_info  true  apply priming_info.json when present
#include <vector>

#include "nodes/readers/reader.hpp"

namespace pr {

std::vector<Recording> open_hdepic(const Params& p);

}  // namespace pr
