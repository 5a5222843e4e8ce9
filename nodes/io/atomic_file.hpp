#pragma once
// Files are written under a temporary name in the same folder and renamed into place, so a
// reader never sees a half-written file and a crash leaves the old file intact.
#include <string>
#include <string_view>

namespace pr {

/// Writes `bytes` to `path` atomically (temp file, rename). The temp file is created with `mode`
/// (less the umask), so a private file (0600: a secret key) is never readable by others, not even
/// half-written. Throws OutputError naming the file.
void write_file_atomic(const std::string& path, std::string_view bytes, unsigned mode = 0644);

/// A temp name next to `path`, unique within this process.
std::string temp_name_for(const std::string& path);

/// A staging folder name for building `out` (`out`.partial-<pid>), without a trailing slash.
std::string staging_folder_for(std::string out);

/// Moves a finished staging folder to `out`; an earlier `out` is replaced only now that the new
/// one is complete (renamed aside, then removed).
void replace_folder(const std::string& staging, const std::string& out);

}  // namespace pr
