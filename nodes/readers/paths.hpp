#pragma once
#include <filesystem>
#include <fmt/format.h>
#include <initializer_list>
#include <string>

namespace pr {

/// The first of `candidates` (relative to `dir`) that exists, or "" if none does.
inline std::string first_existing(const std::filesystem::path& dir, std::initializer_list<const char*> candidates) {
  for (const char* c : candidates)
    if (std::filesystem::exists(dir / c)) return (dir / c).string();
  return {};
}

/// Whether `name`, taken from an input file, can be used as one file name component: not empty,
/// not "." or "..", no separators or NUL, and short enough for the file system (255 bytes), so
/// that paths made from it never throw "File name too long".
inline bool plain_file_name(const std::string& name) {
  return !name.empty() && name.size() <= 255 && name != "." && name != ".." &&
         name.find_first_of(std::string("/\\\0", 3)) == std::string::npos;
}

/// A name taken from input as an error message shows it: whole up to 80 bytes, else its first 80
/// bytes and its length (a megabyte-long id is not copied into every message).
inline std::string shown_name(const std::string& name) {
  return name.size() > 80 ? fmt::format("{}… ({} bytes)", name.substr(0, 80), name.size()) : name;
}

/// A folder path without a trailing separator ("a/rec/" → "a/rec").
inline std::filesystem::path folder(const std::filesystem::path& dir) {
  const auto p = dir.lexically_normal();
  return p.filename().empty() ? p.parent_path() : p;
}

/// A recording's id: its folder's name ("rec/" and "rec" both give "rec").
inline std::string recording_name(const std::filesystem::path& dir) { return folder(dir).filename().string(); }

/// `name` if absolute, else relative to `dir`.
inline std::string resolve(const std::filesystem::path& dir, const std::string& name) {
  std::filesystem::path p(name);
  return p.is_absolute() ? name : (dir / p).string();
}

}  // namespace pr
