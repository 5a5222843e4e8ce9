#pragma once
// A reader opens the recordings named by its parameters (path=A,B,...) and returns, for each,
// its StreamInfo and one Source per file; graphs/ merges each recording's sources into one
// stream (StreamMerger). Readers read lazily: opening parses headers, not data.
#include <vector>

#include "nodes/node.hpp"

namespace pr {

using ReaderFn = std::vector<Recording> (*)(const Params&);

}  // namespace pr
