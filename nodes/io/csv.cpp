#include "nodes/io/csv.hpp"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fmt/format.h>

namespace pr {

bool parse_double(std::string_view s, double& out) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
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

CsvReader::CsvReader(std::string path) : path_(std::move(path)), buf_(1 << 20) {
  file_ = std::fopen(path_.c_str(), "rb");
  if (!file_) throw DataError(path_, fmt::format("cannot open ({})", std::strerror(errno)));
  std::string_view line;
  do {
    if (!read_line(line)) throw DataError(path_ + ":1", "file is empty (no header line)");
  } while (line.empty());
  split(line);
  for (auto f : fields_) {
    std::string name(f);
    // Tolerate a UTF-8 byte-order mark and surrounding spaces in header names.
    if (header_.empty() && name.rfind("\xEF\xBB\xBF", 0) == 0) name.erase(0, 3);
    while (!name.empty() && name.back() == ' ') name.pop_back();
    while (!name.empty() && name.front() == ' ') name.erase(0, 1);
    header_.push_back(std::move(name));
  }
}

CsvReader::~CsvReader() {
  if (file_) std::fclose(file_);
}

int CsvReader::column(std::string_view name) const {
  for (std::size_t i = 0; i < header_.size(); ++i)
    if (header_[i] == name) return static_cast<int>(i);
  return -1;
}

int CsvReader::require(std::string_view name) const {
  int c = column(name);
  if (c < 0) throw DataError(path_ + ":1", fmt::format("missing column '{}'", name));
  return c;
}

std::string CsvReader::where() const { return fmt::format("{}:{}", path_, line_); }

bool CsvReader::read_line(std::string_view& line) {
  carry_.clear();
  for (;;) {
    if (begin_ < end_) {
      const char* start = buf_.data() + begin_;
      const void* nl = std::memchr(start, '\n', end_ - begin_);
      if (nl) {
        std::size_t len = static_cast<const char*>(nl) - start;
        ++line_;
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
      carry_.append(start, end_ - begin_);
      begin_ = end_;
    }
    if (eof_) {
      if (carry_.empty()) return false;
      ++line_;  // last line without a newline
      line = carry_;
      if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
      return true;
    }
    std::size_t n = std::fread(buf_.data(), 1, buf_.size(), file_);
    if (n == 0) {
      if (std::ferror(file_)) throw DataError(where(), fmt::format("read error ({})", std::strerror(errno)));
      eof_ = true;
    }
    begin_ = 0;
    end_ = n;
  }
}

void CsvReader::split(std::string_view line) {
  fields_.clear();
  std::size_t start = 0;
  for (;;) {
    auto comma = line.find(',', start);
    if (comma == std::string_view::npos) {
      fields_.push_back(line.substr(start));
      return;
    }
    fields_.push_back(line.substr(start, comma - start));
    start = comma + 1;
  }
}

bool CsvReader::next() {
  std::string_view line;
  do {
    if (!read_line(line)) return false;
  } while (line.empty());
  split(line);
  if (fields_.size() != header_.size()) {
    std::size_t got = fields_.size();
    fields_.clear();
    throw DataError(where(), fmt::format("expected {} fields, got {}{}", header_.size(), got,
                                         eof_ && begin_ >= end_ ? " (truncated file?)" : ""));
  }
  return true;
}

std::string_view CsvReader::field(int col) const {
  if (col < 0 || static_cast<std::size_t>(col) >= fields_.size())
    throw DataError(where(), fmt::format("no field {}", col));
  return fields_[col];
}

void CsvReader::bad(int col, std::string_view what) const {
  throw DataError(where(), fmt::format("column '{}': {} '{}'", header_.at(col), what, field(col)));
}

double CsvReader::real(int col) const {
  double v;
  if (!parse_double(field(col), v)) bad(col, "not a finite number");
  return v;
}

double CsvReader::real_or(int col, double def) const {
  if (col < 0 || field(col).empty()) return def;
  return real(col);
}

std::int64_t CsvReader::integer(int col) const {
  std::int64_t v;
  if (!parse_int64(field(col), v)) bad(col, "not an integer");
  return v;
}

std::uint64_t CsvReader::uinteger(int col) const {
  std::uint64_t v;
  if (!parse_uint64(field(col), v)) bad(col, "not an unsigned integer");
  return v;
}

}  // namespace pr
