#pragma once
// Files are written under a temporary name in the same folder and renamed into place, so a
// reader never sees a half-written file and a crash leaves the old file intact.
#include <string>
#include <string_view>

namespace pr {

/// Writes `bytes` to `path` atomically (temp file, fsync, rename). Throws std::runtime_error.
void write_file_atomic(const std::string& path, std::string_view bytes);

/// A temp name next to `path`, unique within this process.
std::string temp_name_for(const std::string& path);

}  // namespace pr
