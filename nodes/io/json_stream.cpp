#include "nodes/io/json_stream.hpp"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fmt/format.h>

namespace pr {
namespace {

// Characters the element scanner must look at, outside and inside strings.
struct ScanTables {
  bool top[256] = {}, nested[256] = {}, string[256] = {};
  ScanTables() {
    // Separators matter only between elements (depth 0); inside one, brackets and quotes do.
    for (unsigned char c : {'"', '{', '}', '[', ']', ',', '\n'}) top[c] = true;
    for (unsigned char c : {'"', '{', '}', '[', ']', '\n'}) nested[c] = true;
    for (unsigned char c : {'"', '\\', '\n'}) string[c] = true;
  }
};
const ScanTables kScan;

}  // namespace

JsonArrayStream::JsonArrayStream(std::string path, std::string key)
    : path_(std::move(path)), key_(std::move(key)) {
  file_ = std::fopen(path_.c_str(), "rb");
  if (!file_) throw DataError(path_, fmt::format("cannot open ({})", std::strerror(errno)));
  // A constructor that throws runs no destructor: close the file here (every damaged file leaked
  // an open FILE before; fuzz/json_fuzz found it).
  try {
    find_array();
  } catch (...) {
    std::fclose(file_);
    file_ = nullptr;
    throw;
  }
}

void JsonArrayStream::find_array() {
  skip_ws();
  if (get() != '{') throw DataError(fmt::format("{}:{}", path_, line_), "expected a JSON object");
  prefix_ = "{";
  for (;;) {
    skip_ws();
    int c = get();
    if (c == '}') throw DataError(path_, fmt::format("no top-level key '{}'", key_));
    if (c == ',') { prefix_ += ','; continue; }
    if (c != '"') throw DataError(fmt::format("{}:{}", path_, line_), "expected a key");
    std::string k;
    for (;;) {
      c = get();
      if (c == EOF) truncated("a key");
      if (c == '\\') { k += static_cast<char>(c); c = get(); if (c == EOF) truncated("a key"); k += static_cast<char>(c); continue; }
      if (c == '"') break;
      k += static_cast<char>(c);
    }
    skip_ws();
    if (get() != ':') throw DataError(fmt::format("{}:{}", path_, line_), "expected ':' after a key");
    skip_ws();
    if (k == key_) {
      if (get() != '[') throw DataError(fmt::format("{}:{}", path_, line_), fmt::format("'{}' is not an array", key_));
      return;
    }
    prefix_ += '"' + k + "\":";
    read_value(&prefix_);
  }
}

JsonArrayStream::~JsonArrayStream() {
  if (file_) std::fclose(file_);
}

// Reads the next block. Blocks start at 64 KiB and grow to 1 MiB once a read fills one: most
// files are small, and zeroing 1 MiB per file was most of the time spent on them (fuzz/json_fuzz).
std::size_t JsonArrayStream::refill() {
  buf_.resize(block_);
  const std::size_t n = std::fread(buf_.data(), 1, block_, file_);
  if (n == block_ && block_ < (std::size_t{1} << 20)) block_ *= 4;
  buf_.resize(n);
  pos_ = 0;
  return n;
}

int JsonArrayStream::get() {
  if (pending_ >= 0) { int c = pending_; pending_ = -1; return c; }
  if (pos_ >= buf_.size() && refill() == 0) return EOF;
  char c = buf_[pos_++];
  if (c == '\n') ++line_;
  return static_cast<unsigned char>(c);
}

void JsonArrayStream::truncated(const char* inside) {
  done_ = true;
  throw DataError(fmt::format("{}:{}", path_, line_), fmt::format("truncated JSON (end of file inside {})", inside));
}

void JsonArrayStream::skip_ws() {
  for (;;) {
    int c = get();
    if (c == ' ' || c == '\n' || c == '\r' || c == '\t') continue;
    pending_ = c;
    return;
  }
}

void JsonArrayStream::read_value(std::string* out) {
  // Scans the buffer directly (this is the hot loop for large body files): spans of ordinary
  // characters are copied at once; only quotes, escapes, brackets and separators are looked at.
  int depth = 0;
  bool in_string = false;
  const std::size_t first_line = line_;
  auto over_limit = [&](const std::string& what) {
    done_ = true;
    throw DataError(fmt::format("{}:{}", path_, first_line), fmt::format("JSON in the array '{}': {}", key_, what));
  };
  auto open_bracket = [&] {
    if (++depth > kMaxJsonDepth) over_limit(fmt::format("an element nested deeper than {} levels", kMaxJsonDepth));
  };
  if (pending_ >= 0) {  // a character handed back by skip_ws
    const char c = static_cast<char>(pending_);
    pending_ = -1;
    if (depth == 0 && (c == ',' || c == '}' || c == ']')) {
      pending_ = static_cast<unsigned char>(c);
      return;
    }
    if (out) *out += c;
    if (c == '"') in_string = true;
    else if (c == '{' || c == '[') open_bracket();
    else if (c == '\n') ++line_;
  }
  for (;;) {
    if (pos_ >= buf_.size() && refill() == 0) truncated(depth > 0 || in_string ? "a value" : "the top-level object");
    const char* p = buf_.data() + pos_;
    const char* end = buf_.data() + buf_.size();
    const char* start = p;
    for (; p < end; ++p) {
      const char c = *p;
      if (!(in_string ? kScan.string : depth > 0 ? kScan.nested : kScan.top)[static_cast<unsigned char>(c)]) continue;
      if (c == '\n') {
        ++line_;
        continue;
      }
      if (in_string) {
        if (c == '\\') {
          if (p + 1 < end) { ++p; if (*p == '\n') ++line_; continue; }
          // The escaped character is in the next buffer: copy up to here and fetch it.
          if (out) out->append(start, p + 1);
          pos_ = buf_.size();
          int d = get();
          if (d == EOF) truncated("a string");
          if (out) *out += static_cast<char>(d);
          start = p = buf_.data() + pos_;
          end = buf_.data() + buf_.size();
          --p;
          continue;
        }
        if (c == '"') {
          in_string = false;
          if (depth == 0) {
            if (out) out->append(start, p + 1);
            pos_ = static_cast<std::size_t>(p + 1 - buf_.data());
            return;
          }
        }
        continue;
      }
      if (depth == 0 && (c == ',' || c == '}' || c == ']')) {
        if (out) out->append(start, p);
        pos_ = static_cast<std::size_t>(p + 1 - buf_.data());
        pending_ = static_cast<unsigned char>(c);
        return;
      }
      if (c == '"') in_string = true;
      else if (c == '{' || c == '[') open_bracket();
      else if (c == '}' || c == ']') {
        if (--depth == 0) {
          if (out) out->append(start, p + 1);
          pos_ = static_cast<std::size_t>(p + 1 - buf_.data());
          return;
        }
      }
    }
    if (out) out->append(start, p);
    pos_ = buf_.size();
    if (out && out->size() > kMaxJsonElementBytes)  // e.g. a stray quote that runs to the end of the file
      over_limit(fmt::format("an element over {} MiB", kMaxJsonElementBytes >> 20));
  }
}

bool JsonArrayStream::next(std::string& element, std::size_t& line) {
  if (done_) return false;
  skip_ws();
  int c = get();
  if (c == EOF) truncated(("the array '" + key_ + "'").c_str());
  if (c == ']') { done_ = true; return false; }
  // Between elements only a comma may stand; a damaged file stops here (the caller keeps what it
  // has read) and the stream stays at its end, so no caller can loop on the same spot.
  auto syntax_error = [&](const char* what) {
    done_ = true;
    throw DataError(fmt::format("{}:{}", path_, line_),
                    fmt::format("malformed JSON in the array '{}': {}, got '{}'", key_, what, static_cast<char>(c)));
  };
  if (elements_ > 0) {
    if (c != ',') syntax_error("expected ',' or ']' after an element");
    skip_ws();
    c = get();
    if (c == EOF) truncated(("the array '" + key_ + "'").c_str());
    if (c == ']') { done_ = true; return false; }  // a trailing comma is tolerated
  }
  if (c == ',' || c == '}' || c == ':') syntax_error("expected an element");
  pending_ = c;
  line = line_;
  element.clear();
  read_value(&element);
  ++elements_;
  return true;
}

// ---------------------------------------------------------------------------------------------

void JsonCursor::fail(const std::string& what) const {
  throw DataError(where_, fmt::format("{} (at byte {})", what, i_));
}

void JsonCursor::ws() {
  while (i_ < s_.size() && (s_[i_] == ' ' || s_[i_] == '\n' || s_[i_] == '\r' || s_[i_] == '\t')) ++i_;
}
bool JsonCursor::at_end() { ws(); return i_ >= s_.size(); }
char JsonCursor::peek() {
  ws();
  if (i_ >= s_.size()) fail("unexpected end of JSON");
  return s_[i_];
}
void JsonCursor::expect(char c) {
  if (peek() != c) fail(fmt::format("expected '{}', got '{}'", c, s_[i_]));
  ++i_;
}
bool JsonCursor::consume(char c) {
  ws();
  if (i_ < s_.size() && s_[i_] == c) { ++i_; return true; }
  return false;
}
std::string_view JsonCursor::key() {
  expect('"');
  std::size_t start = i_;
  while (i_ < s_.size() && s_[i_] != '"') {
    if (s_[i_] == '\\') ++i_;
    ++i_;
  }
  if (i_ >= s_.size()) fail("unterminated string");
  auto k = s_.substr(start, i_ - start);
  ++i_;
  expect(':');
  return k;
}
std::string JsonCursor::string_value() {
  expect('"');
  std::string out;
  while (i_ < s_.size() && s_[i_] != '"') {
    char c = s_[i_++];
    if (c == '\\' && i_ < s_.size()) {
      char e = s_[i_++];
      switch (e) {
        case 'n': out += '\n'; break;
        case 't': out += '\t'; break;
        case 'r': out += '\r'; break;
        case 'b': out += '\b'; break;
        case 'f': out += '\f'; break;
        case 'u': out += '?'; i_ = std::min(i_ + 4, s_.size()); break;  // not needed by our formats
        default: out += e;
      }
    } else {
      out += c;
    }
  }
  if (i_ >= s_.size()) fail("unterminated string");
  ++i_;
  return out;
}
double JsonCursor::number() {
  ws();
  double v = 0;
  auto [p, ec] = std::from_chars(s_.data() + i_, s_.data() + s_.size(), v);
  if (ec != std::errc()) fail("expected a number");
  if (!std::isfinite(v)) fail("number is not finite");
  i_ = p - s_.data();
  return v;
}
std::int64_t JsonCursor::integer() {
  ws();
  std::int64_t v = 0;
  auto [p, ec] = std::from_chars(s_.data() + i_, s_.data() + s_.size(), v);
  if (ec != std::errc()) fail("expected an integer");
  if (p < s_.data() + s_.size() && (*p == '.' || *p == 'e' || *p == 'E')) {
    double d = number();  // integral value written as a float
    if (d != std::floor(d)) fail("expected an integer");
    // 2^63 is exactly representable; anything at or beyond it does not fit.
    if (d >= 9223372036854775808.0 || d < -9223372036854775808.0) fail("integer out of range");
    return static_cast<std::int64_t>(d);
  }
  i_ = p - s_.data();
  return v;
}
bool JsonCursor::is_null() {
  ws();
  if (s_.substr(i_, 4) == "null") { i_ += 4; return true; }
  return false;
}
void JsonCursor::skip() { skip_nested(0); }

// Bounded like JsonArrayStream: a JSONL line of 100,000 '[' overflowed the stack (fuzz/json_fuzz).
void JsonCursor::skip_nested(int depth) {
  char c = peek();
  if ((c == '{' || c == '[') && depth >= kMaxJsonDepth) fail(fmt::format("nested deeper than {} levels", kMaxJsonDepth));
  if (c == '{') { object([&](std::string_view) { skip_nested(depth + 1); }); return; }
  if (c == '[') { array([&](std::size_t) { skip_nested(depth + 1); }); return; }
  if (c == '"') { string_value(); return; }
  if (s_.substr(i_, 4) == "true" || s_.substr(i_, 4) == "null") { i_ += 4; return; }
  if (s_.substr(i_, 5) == "false") { i_ += 5; return; }
  double v;
  auto [p, ec] = std::from_chars(s_.data() + i_, s_.data() + s_.size(), v);
  if (ec != std::errc()) fail("unexpected character");
  i_ = p - s_.data();
}

}  // namespace pr
