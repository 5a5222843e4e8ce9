#pragma once
// Streaming access to large JSON files (ADT Skeleton_*.json holds every body frame of a
// recording in one array): JsonArrayStream hands out one array element at a time as text, and
// JsonCursor parses such a small text quickly without building a document.
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>

#include "nodes/io/csv.hpp"  // DataError

namespace pr {

/// Limits on what one file may make the reader hold (docs/reliability.md): an element deeper or
/// larger than these is a DataError naming file:line, and the stream ends there.
inline constexpr int kMaxJsonDepth = 64;
inline constexpr std::size_t kMaxJsonElementBytes = std::size_t{64} << 20;  // 64 MiB

class JsonArrayStream {
 public:
  /// Positions the stream inside the array stored under the top-level `key`.
  JsonArrayStream(std::string path, std::string key);
  ~JsonArrayStream();
  JsonArrayStream(const JsonArrayStream&) = delete;
  JsonArrayStream& operator=(const JsonArrayStream&) = delete;

  /// The next element's raw text and the line it starts on; false after the closing bracket.
  /// Throws DataError on a truncated file, on anything but a comma between elements, or on an
  /// element over the limits above, and returns false from then on.
  bool next(std::string& element, std::size_t& line);
  const std::string& path() const { return path_; }

  /// Reads the value of another top-level key that precedes the array (raw text), if seen.
  const std::string& prefix_text() const { return prefix_; }

 private:
  void find_array();  // reads up to the array under key_ (the constructor's work)
  int get();
  std::size_t refill();  // the next block into buf_ (0 at the end of the file)
  [[noreturn]] void truncated(const char* inside);
  void skip_ws();
  void read_value(std::string* out);  // copies the value's text into out (if non-null)

  std::string path_, key_;
  std::FILE* file_ = nullptr;
  std::string buf_;
  std::size_t pos_ = 0;
  std::size_t block_ = std::size_t{64} << 10;
  std::size_t line_ = 1;
  bool done_ = false;
  std::size_t elements_ = 0;  // handed out so far
  int pending_ = -1;
  std::string prefix_;  // text of the top-level object before the array
};

/// A minimal, fast JSON reader over an in-memory text (one array element, one JSONL line).
class JsonCursor {
 public:
  JsonCursor(std::string_view text, std::string where) : s_(text), where_(std::move(where)) {}

  void ws();
  bool at_end();
  char peek();
  void expect(char c);
  bool consume(char c);
  std::string_view key();          // a string without escapes (keys), then ':'
  std::string string_value();      // a string, escapes decoded minimally
  double number();
  std::int64_t integer();
  void skip();                     // any value (at most kMaxJsonDepth deep, else fail())
  bool is_null();

  /// Calls f(key) for each member; f must consume the member's value.
  template <class F>
  void object(F&& f) {
    expect('{');
    if (consume('}')) return;
    for (;;) {
      auto k = key();
      f(k);
      if (consume(',')) continue;
      expect('}');
      return;
    }
  }
  /// Calls f(index) for each element; f must consume the element.
  template <class F>
  void array(F&& f) {
    expect('[');
    if (consume(']')) return;
    for (std::size_t i = 0;; ++i) {
      f(i);
      if (consume(',')) continue;
      expect(']');
      return;
    }
  }
  [[noreturn]] void fail(const std::string& what) const;

 private:
  void skip_nested(int depth);
  std::string_view s_;
  std::size_t i_ = 0;
  std::string where_;
};

}  // namespace pr
