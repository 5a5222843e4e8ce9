#pragma once
// FNV-1a, 64 bit: a stable hash of a string, the same on every machine and build (shard
// assignment, per-sequence seeds, shortened ids).
#include <cstdint>
#include <string_view>

namespace pr {

inline std::uint64_t fnv1a64(std::string_view s) {
  std::uint64_t h = 1469598103934665603ULL;
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ULL;
  }
  return h;
}

}  // namespace pr
