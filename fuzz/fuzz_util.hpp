#pragma once
// Shared by the libFuzzer harnesses (fuzz/*_fuzz.cpp, built by scripts/fuzz.sh with clang,
// -fsanitize=fuzzer,address,undefined). A harness feeds its bytes to one parser the way the
// product does and lets the parser's own errors through: DataError (file:line), ConfigError,
// DecodeError and live::Malformed are the clear errors the parsers promise. Anything else that
// escapes (std::filesystem_error, std::out_of_range, bad_alloc, ...) is a finding: the harness
// aborts, and libFuzzer saves the input.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <spdlog/spdlog.h>
#include <string>
#include <string_view>
#include <unistd.h>
#include <vector>

#include "messages/codec.hpp"
#include "nodes/io/csv.hpp"
#include "nodes/live/protocol.hpp"
#include "nodes/node.hpp"

namespace pr::fuzz {

// The readers warn about every bad row on stderr; at thousands of inputs a second that is noise.
inline const bool kQuiet = (spdlog::set_level(spdlog::level::off), true);

/// A folder of this process's own under /dev/shm (or TMPDIR, /tmp), made once.
inline const std::string& scratch_dir() {
  static const std::string dir = [] {
    const char* base = std::filesystem::exists("/dev/shm") ? "/dev/shm" : (std::getenv("TMPDIR") ? std::getenv("TMPDIR") : "/tmp");
    std::string d = std::string(base) + "/primereach-fuzz-" + std::to_string(::getpid());
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

inline void write_bytes(const std::string& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) std::abort();  // the harness's own failure, not the parser's
}

inline std::string_view as_text(const std::uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

/// Runs f, letting the parsers' promised errors through; any other exception aborts.
template <class F>
void expect_only_clear_errors(const char* what, F&& f) {
  try {
    f();
  } catch (const DataError&) {
  } catch (const ConfigError&) {
  } catch (const DecodeError&) {
  } catch (const live::Malformed&) {
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: an exception the parser does not promise: %s\n", what, e.what());
    std::abort();
  }
}

/// Reads every envelope of every source of the recordings, as the graph's merger would. A
/// recording that hands out more than `limit` envelopes from a small input is a runaway loop.
inline void drain(std::vector<Recording>& recordings, std::size_t limit = 2'000'000) {
  for (auto& r : recordings)
    for (auto& s : r.sources) {
      Envelope e;
      std::size_t n = 0;
      while (s->next(e))
        if (++n > limit) {
          std::fprintf(stderr, "source %s: more than %zu envelopes from a small input\n", s->name().c_str(), limit);
          std::abort();
        }
    }
}

}  // namespace pr::fuzz

namespace pr::fuzz {

/// A recording folder harness: the template (fuzz/templates/NAME, a small valid recording) is
/// copied once into the scratch folder; each input's first byte picks one of its files and the
/// rest of the input replaces that file; the reader opens the folder and every envelope is read;
/// then the file is put back. So one input damages one file of an otherwise good recording, as
/// the 900 damaged copies did.
class FolderCase {
 public:
  explicit FolderCase(const std::string& name) : dir_(scratch_dir() + "/" + name) {
    const std::filesystem::path from = std::filesystem::path(PR_FUZZ_TEMPLATES) / name;
    std::filesystem::remove_all(dir_);
    std::filesystem::copy(from, dir_, std::filesystem::copy_options::recursive);
    for (const auto& e : std::filesystem::recursive_directory_iterator(dir_))
      if (e.is_regular_file()) files_.push_back(e.path().string());
    std::sort(files_.begin(), files_.end());
    for (const auto& f : files_) {
      std::ifstream in(f, std::ios::binary);
      originals_.emplace_back(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    }
  }
  const std::string& dir() const { return dir_; }

  template <class Open>
  void run(const std::uint8_t* data, std::size_t size, Open open) {
    if (size == 0 || files_.empty()) return;
    const std::size_t k = data[0] % files_.size();
    write_bytes(files_[k], as_text(data + 1, size - 1));
    expect_only_clear_errors(files_[k].c_str(), [&] {
      Params p;
      p.set("path", dir_);
      auto recordings = open(p);
      drain(recordings);
    });
    write_bytes(files_[k], originals_[k]);
  }

 private:
  std::string dir_;
  std::vector<std::string> files_, originals_;
};

}  // namespace pr::fuzz
