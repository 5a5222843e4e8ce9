#pragma once
// mixed_reader — recordings of several formats in one graph: each path names its format,
// FORMAT:PATH, and is opened by that format's reader (adt_reader, hot3d_reader, mps_reader,
// hdepic_reader, bvh_reader) with its defaults. The paper's dataset is the union of HD-EPIC, ADT
// and HOT3D; this is how one curate (or one set of shards) covers all of them.
//
// Output: what each format's reader gives (StreamInfo ... EndOfStream), one stream per recording.
// Recordings come in the order of `path`, grouped by format (a format's reader opens all of its
// paths at once, as it would alone).
// Per-format parameters (gaze=, object_library=, time_offset_ns=, ...) are not taken: a format that
// needs them is curated on its own, or its recordings are laid out where the reader's defaults
// find them.
//
// Parameters: path (required) — comma list of FORMAT:PATH, FORMAT one of adt, hot3d, mps, hdepic, bvh
// Example: mixed_reader path=adt:rec/a,hot3d:rec/P0003,bvh:mocap/walk.bvh ! gaze_projector ! ...
#include <string>
#include <utility>

#include "nodes/readers/reader.hpp"

namespace pr {

/// "hot3d:/data/P0003" → {"hot3d", "/data/P0003"}; a path without a known format prefix → {"", path}.
std::pair<std::string, std::string> split_format_prefix(const std::string& path);

/// The known formats: adt, hot3d, mps, hdepic, bvh.
bool is_format(const std::string& name);

std::vector<Recording> open_mixed(const Params& p);

}  // namespace pr
