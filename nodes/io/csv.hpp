#pragma once
// Streaming CSV reader for the recording formats: columns are found by header name, never by
// position; every error names file:line. Reads through a fixed buffer, so memory does not grow
// with the file.
#include <cstdint>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace pr {

/// A data error at a known place ("file.csv:12: column 'depth_m': not a number 'x'").
class DataError : public std::runtime_error {
 public:
  DataError(std::string where, const std::string& what)
      : std::runtime_error(where + ": " + what), where_(std::move(where)), message_(what) {}
  const std::string& where() const { return where_; }
  const std::string& message() const { return message_; }  // without the place

 private:
  std::string where_, message_;
};

/// One CSV row split into fields, with typed access and errors that name file:line. A view:
/// the line text, header and path must outlive it.
class CsvRow {
 public:
  CsvRow(const std::string* path, const std::vector<std::string>* header) : path_(path), header_(header) {}

  /// Splits `line`; throws DataError if the field count differs from the header's.
  void set(std::string_view line, std::size_t line_no, bool at_end_of_file = false);
  std::size_t line() const { return line_; }
  std::string where() const;

  std::string_view field(int col) const;
  bool empty(int col) const { return field(col).empty(); }
  double real(int col) const;                 // finite number, else DataError
  double real_or(int col, double def) const;  // empty field (or col < 0) -> def
  std::int64_t integer(int col) const;
  std::uint64_t uinteger(int col) const;

 private:
  [[noreturn]] void bad(int col, std::string_view what) const;
  const std::string* path_;
  const std::vector<std::string>* header_;
  std::size_t line_ = 0;
  std::vector<std::string_view> fields_;
};

/// Column lookup by header name.
int column_of(const std::vector<std::string>& header, std::string_view name);

/// Reads the header line of a CSV file (BOM and surrounding spaces removed). Throws DataError.
std::vector<std::string> read_csv_header(std::FILE* f, const std::string& path, std::string& rest, std::size_t& line);

class CsvReader {
 public:
  /// Opens the file and reads its header line. Throws DataError if unreadable or empty.
  explicit CsvReader(std::string path);
  ~CsvReader();
  CsvReader(const CsvReader&) = delete;
  CsvReader& operator=(const CsvReader&) = delete;

  const std::string& path() const { return path_; }
  const std::vector<std::string>& header() const { return header_; }
  int column(std::string_view name) const { return column_of(header_, name); }
  int require(std::string_view name) const;  // throws DataError naming file:1
  bool has(std::string_view name) const { return column(name) >= 0; }

  /// Advances to the next non-empty row. Returns false at end of file.
  /// A row with the wrong number of fields throws DataError (the reader stays usable).
  bool next();
  const CsvRow& row() const { return row_; }
  std::size_t line() const { return line_; }
  std::string where() const;

  std::string_view field(int col) const { return row_.field(col); }
  bool empty(int col) const { return row_.empty(col); }
  double real(int col) const { return row_.real(col); }
  double real_or(int col, double def) const { return row_.real_or(col, def); }
  std::int64_t integer(int col) const { return row_.integer(col); }
  std::uint64_t uinteger(int col) const { return row_.uinteger(col); }

 private:
  bool read_line(std::string_view& line);

  std::string path_;
  std::FILE* file_ = nullptr;
  std::vector<char> buf_;
  std::size_t begin_ = 0, end_ = 0;
  bool eof_ = false;
  std::string carry_;  // a line that crosses the buffer boundary
  std::size_t line_ = 0;
  std::vector<std::string> header_;
  CsvRow row_;
};

/// Cuts a CSV file into chunks of whole lines (for parsing on several threads).
class CsvChunker {
 public:
  explicit CsvChunker(std::string path, std::size_t chunk_bytes = 256 << 10);
  ~CsvChunker();
  CsvChunker(const CsvChunker&) = delete;
  CsvChunker& operator=(const CsvChunker&) = delete;

  const std::string& path() const { return path_; }
  const std::vector<std::string>& header() const { return header_; }
  int column(std::string_view name) const { return column_of(header_, name); }
  int require(std::string_view name) const;

  /// The next run of whole lines; false at end of file. `at_end` is set for the chunk that ends
  /// the file. Lines are not counted here (that is left to the parallel parsers): the first
  /// chunk starts at first_data_line().
  bool next(std::string& text, bool& at_end);
  std::size_t first_data_line() const { return header_lines_ + 1; }

 private:
  std::string path_;
  std::FILE* file_ = nullptr;
  std::size_t chunk_bytes_;
  std::string carry_;       // the start of a line that the previous chunk cut off
  std::size_t header_lines_ = 0;
  bool eof_ = false;
  std::vector<std::string> header_;
};

/// Parses a number in full ("1.5e-3", "-2"); false if anything is left over or it is not finite.
bool parse_double(std::string_view s, double& out);
bool parse_int64(std::string_view s, std::int64_t& out);
bool parse_uint64(std::string_view s, std::uint64_t& out);

}  // namespace pr
