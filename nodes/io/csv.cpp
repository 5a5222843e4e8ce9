#include "nodes/io/csv.hpp"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <algorithm>
#include <cstring>
#include <fmt/format.h>

namespace pr {

bool parse_double(std::string_view s, double& out) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  if (!s.empty() && s.front() == '+') {
    s.remove_prefix(1);
    if (!s.empty() && s.front() == '-') return false;  // "+-1"
  }
  if (s.empty()) return false;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && p == s.data() + s.size() && std::isfinite(out);
}

bool parse_int64(std::string_view s, std::int64_t& out) {
  while (!s.empty() && (s.back() == ' ' || s.back() == '\r')) s.remove_suffix(1);
  while (!s.empty() && s.front() == ' ') s.remove_prefix(1);
  if (s.empty()) return false;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && p == s.data() + s.size();
}

bool parse_uint64(std::string_view s, std::uint64_t& out) {
  while (!s.empty() && (s.back() == ' ' || s.back() == '\r')) s.remove_suffix(1);
  while (!s.empty() && s.front() == ' ') s.remove_prefix(1);
  if (s.empty()) return false;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && p == s.data() + s.size();
}

int column_of(const std::vector<std::string>& header, std::string_view name) {
  for (std::size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return static_cast<int>(i);
  return -1;
}

// ------------------------------------------------------------------------------------ CsvRow

void CsvRow::set(std::string_view line, std::size_t line_no, bool at_end_of_file) {
  line_ = line_no;
  fields_.clear();
  std::size_t start = 0;
  for (;;) {
    auto comma = line.find(',', start);
    if (comma == std::string_view::npos) {
      fields_.push_back(line.substr(start));
      break;
    }
    fields_.push_back(line.substr(start, comma - start));
    start = comma + 1;
  }
  if (fields_.size() != header_->size()) {
    std::size_t got = fields_.size();
    fields_.clear();
    throw DataError(where(), fmt::format("expected {} fields, got {}{}", header_->size(), got,
                                         at_end_of_file ? " (truncated file?)" : ""));
  }
}

std::string CsvRow::where() const { return fmt::format("{}:{}", *path_, line_); }

std::string_view CsvRow::field(int col) const {
  if (col < 0 || static_cast<std::size_t>(col) >= fields_.size())
    throw DataError(where(), fmt::format("no field {}", col));
  return fields_[col];
}

void CsvRow::bad(int col, std::string_view what) const {
  throw DataError(where(), fmt::format("column '{}': {} '{}'", header_->at(col), what, field(col)));
}

double CsvRow::real(int col) const {
  double v;
  if (!parse_double(field(col), v)) bad(col, "not a finite number");
  return v;
}

double CsvRow::real_or(int col, double def) const {
  if (col < 0 || field(col).empty()) return def;
  return real(col);
}

std::int64_t CsvRow::integer(int col) const {
  std::int64_t v;
  if (!parse_int64(field(col), v)) bad(col, "not an integer");
  return v;
}

std::uint64_t CsvRow::uinteger(int col) const {
  std::uint64_t v;
  if (!parse_uint64(field(col), v)) bad(col, "not an unsigned integer");
  return v;
}

// ------------------------------------------------------------------------------------ header

namespace {

std::vector<std::string> split_header(std::string_view line) {
  std::vector<std::string> header;
  std::size_t start = 0;
  for (;;) {
    auto comma = line.find(',', start);
    std::string name(line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start));
    if (header.empty() && name.rfind("\xEF\xBB\xBF", 0) == 0) name.erase(0, 3);  // UTF-8 byte-order mark
    while (!name.empty() && (name.back() == ' ' || name.back() == '\r')) name.pop_back();
    while (!name.empty() && name.front() == ' ') name.erase(0, 1);
    header.push_back(std::move(name));
    if (comma == std::string_view::npos) return header;
    start = comma + 1;
  }
}

}  // namespace

std::vector<std::string> read_csv_header(std::FILE* f, const std::string& path, std::string& rest, std::size_t& line) {
  // Read until the first non-empty line; whatever follows it is handed back in `rest`.
  std::string buf;
  char tmp[65536];
  line = 0;
  for (;;) {
    auto nl = buf.find('\n');
    while (nl != std::string::npos) {
      ++line;
      std::string_view l(buf.data(), nl);
      if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
      if (!l.empty()) {
        auto header = split_header(l);
        rest = buf.substr(nl + 1);
        return header;
      }
      buf.erase(0, nl + 1);
      nl = buf.find('\n');
    }
    std::size_t n = std::fread(tmp, 1, sizeof tmp, f);
    if (n == 0) {
      if (!buf.empty() && buf.find_first_not_of("\r") != std::string::npos) {
        ++line;
        rest.clear();
        return split_header(buf);
      }
      throw DataError(path + ":1", "file is empty (no header line)");
    }
    buf.append(tmp, n);
  }
}

namespace {
// For the readers' constructors: one that throws runs no destructor, so the file is closed here
// before the error goes on (every file refused while opening leaked a FILE before; fuzz/csv_fuzz).
std::vector<std::string> read_header_or_close(std::FILE*& f, const std::string& path, std::string& rest, std::size_t& line) {
  try {
    return read_csv_header(f, path, rest, line);
  } catch (...) {
    std::fclose(f);
    f = nullptr;
    throw;
  }
}
}  // namespace

// ------------------------------------------------------------------------------------ CsvReader

// The buffer starts small and grows to 1 MiB once a read fills it: most files a reader opens are
// small, and zeroing 1 MiB per file was most of the time spent on them (fuzz/csv_fuzz showed it).
CsvReader::CsvReader(std::string path) : path_(std::move(path)), buf_(64 << 10), row_(&path_, &header_) {
  file_ = std::fopen(path_.c_str(), "rb");
  if (!file_) throw DataError(path_, fmt::format("cannot open ({})", std::strerror(errno)));
  std::string rest;
  header_ = read_header_or_close(file_, path_, rest, line_);
  carry_.clear();
  // Put what was read past the header back in front of the buffer.
  if (rest.size() > buf_.size()) buf_.resize(rest.size());
  std::memcpy(buf_.data(), rest.data(), rest.size());
  begin_ = 0;
  end_ = rest.size();
}

CsvReader::~CsvReader() {
  if (file_) std::fclose(file_);
}

int CsvReader::require(std::string_view name) const {
  int c = column(name);
  if (c < 0) throw DataError(path_ + ":1", fmt::format("missing column '{}'", name));
  return c;
}

std::string CsvReader::where() const { return fmt::format("{}:{}", path_, line_); }

namespace {
// No row of the formats read here comes near this (docs/reliability.md): a longer line is not
// held whole. CsvReader skips it with a DataError naming its line; CsvChunker keeps only its first
// kMaxCsvLineBytes, so its row is reported as malformed at its line.
constexpr std::size_t kMaxCsvLineBytes = std::size_t{16} << 20;  // 16 MiB

DataError line_over_limit(const std::string& where) {
  return DataError(where, fmt::format("a line over {} MiB; skipped", kMaxCsvLineBytes >> 20));
}
}  // namespace

bool CsvReader::read_line(std::string_view& line) {
  carry_.clear();
  for (;;) {
    if (begin_ < end_) {
      const char* start = buf_.data() + begin_;
      const void* nl = std::memchr(start, '\n', end_ - begin_);
      if (nl) {
        std::size_t len = static_cast<const char*>(nl) - start;
        ++line_;
        if (carry_.size() + len > kMaxCsvLineBytes) {
          begin_ += len + 1;
          carry_.clear();
          throw line_over_limit(where());
        }
        if (carry_.empty()) {
          line = std::string_view(start, len);
        } else {
          carry_.append(start, len);
          line = carry_;
        }
        begin_ += len + 1;
        if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
        return true;
      }
      if (carry_.size() <= kMaxCsvLineBytes) carry_.append(start, std::min(end_ - begin_, kMaxCsvLineBytes + 1));
      begin_ = end_;
    }
    if (eof_) {
      if (carry_.empty()) return false;
      ++line_;  // last line without a newline
      if (carry_.size() > kMaxCsvLineBytes) {
        carry_.clear();
        throw line_over_limit(where());
      }
      line = carry_;
      if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
      return true;
    }
    if (end_ == buf_.size() && buf_.size() < (1u << 20)) buf_.resize(1 << 20);  // the last read filled it
    std::size_t n = std::fread(buf_.data(), 1, buf_.size(), file_);
    if (n == 0) {
      if (std::ferror(file_)) throw DataError(where(), fmt::format("read error ({})", std::strerror(errno)));
      eof_ = true;
    }
    begin_ = 0;
    end_ = n;
  }
}

bool CsvReader::next() {
  std::string_view line;
  do {
    if (!read_line(line)) return false;
  } while (line.empty());
  row_.set(line, line_, eof_ && begin_ >= end_);
  return true;
}

// ------------------------------------------------------------------------------------ CsvChunker

CsvChunker::CsvChunker(std::string path, std::size_t chunk_bytes) : path_(std::move(path)), chunk_bytes_(chunk_bytes) {
  file_ = std::fopen(path_.c_str(), "rb");
  if (!file_) throw DataError(path_, fmt::format("cannot open ({})", std::strerror(errno)));
  header_ = read_header_or_close(file_, path_, carry_, header_lines_);
}

CsvChunker::~CsvChunker() {
  if (file_) std::fclose(file_);
}

int CsvChunker::require(std::string_view name) const {
  int c = column(name);
  if (c < 0) throw DataError(path_ + ":1", fmt::format("missing column '{}'", name));
  return c;
}

bool CsvChunker::next(std::string& text, bool& at_end) {
  at_end = false;
  // Read straight into the chunk after the carried line start; the bytes after the chunk's last
  // line end are carried to the next chunk (a short copy).
  text = std::move(carry_);
  carry_.clear();
  for (;;) {
    const std::size_t old = text.size();
    if (!eof_) {
      // Reads grow with what has been read (64 KiB, then up to chunk_bytes_): zeroing a whole
      // chunk for a small file was most of the time spent on it (fuzz/hot3d_fuzz showed it).
      const long at = std::ftell(file_);
      const std::size_t want = std::min(chunk_bytes_, std::max<std::size_t>(64 << 10, at > 0 ? static_cast<std::size_t>(at) : 0));
      text.resize(old + want);
      const std::size_t n = std::fread(text.data() + old, 1, want, file_);
      text.resize(old + n);
      if (n == 0) {
        if (std::ferror(file_)) throw DataError(path_, fmt::format("read error ({})", std::strerror(errno)));
        eof_ = true;
      }
    }
    if (eof_) break;
    const void* nl = memrchr(text.data() + old, '\n', text.size() - old);
    if (nl) {
      const std::size_t cut = static_cast<const char*>(nl) - text.data() + 1;
      carry_.assign(text, cut, std::string::npos);
      text.resize(cut);
      return true;
    }
    // A line longer than a chunk: read on until it ends, keeping at most kMaxCsvLineBytes of it.
    if (text.size() > kMaxCsvLineBytes) {
      std::string tail;
      for (;;) {
        tail.resize(chunk_bytes_);
        const std::size_t n = std::fread(tail.data(), 1, tail.size(), file_);
        if (n == 0) {
          eof_ = true;
          break;
        }
        if (const void* end = std::memchr(tail.data(), '\n', n)) {
          const std::size_t at = static_cast<const char*>(end) - tail.data();
          text.resize(kMaxCsvLineBytes);
          text += '\n';
          carry_.assign(tail.data() + at + 1, n - at - 1);
          return true;
        }
      }
      text.resize(kMaxCsvLineBytes);
      break;
    }
  }
  at_end = true;
  return !text.empty();
}

}  // namespace pr
