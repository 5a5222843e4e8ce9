#pragma once
// Building blocks for file readers: a Source that turns rows of a CSV (or lines of any text
// format) into time-ordered sample batches, reporting bad rows in-band and carrying on.
#include <deque>
#include <functional>
#include <memory>
#include <spdlog/spdlog.h>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>
#include <fmt/format.h>

#include "nodes/io/csv.hpp"
#include "nodes/node.hpp"

namespace pr {

/// When a batch is closed: by sample count or by the time it spans. Recorded files use large
/// batches (each message costs a hop through every node); downstream nodes bound their waits in
/// seconds, so a 0.5 s span is well inside what they tolerate.
struct BatchLimits {
  std::size_t max_samples = 4096;
  TimeNs max_span = 500'000'000;
};

/// ErrorReport envelope for bad input at `where` (file:line).
Envelope error_envelope(const std::string& node, const std::string& where, const std::string& message,
                        TimeNs t = 0, bool fatal = false);

/// Accumulates samples into batches and queues finished envelopes (batches and errors).
template <class Batch>
class BatchQueue {
 public:
  using Sample = typename decltype(Batch::samples)::value_type;
  explicit BatchQueue(BatchLimits limits) : limits_(limits) {}

  void add(Sample s) {
    // Samples sharing a timestamp (objects of one frame) stay in one batch.
    if (!batch_.samples.empty() && s.t != batch_.samples.back().t &&
        (batch_.samples.size() >= limits_.max_samples || s.t - batch_.samples.front().t > limits_.max_span))
      flush();
    batch_.samples.push_back(std::move(s));
  }
  void flush() {
    if (batch_.samples.empty()) return;
    TimeNs t0 = batch_.samples.front().t;
    ready_.push_back(make_envelope(0, 0, t0, std::move(batch_)));
    batch_ = Batch{};
  }
  void push(Envelope e) {
    flush();  // errors keep their place in the stream
    ready_.push_back(std::move(e));
  }
  bool pop(Envelope& out) {
    if (ready_.empty()) return false;
    out = std::move(ready_.front());
    ready_.pop_front();
    return true;
  }
  bool has_ready() const { return !ready_.empty(); }
  TimeNs last_time() const { return batch_.samples.empty() ? kNoTime : batch_.samples.back().t; }

 private:
  BatchLimits limits_;
  Batch batch_;
  std::deque<Envelope> ready_;
};

/// A run of raw records of one file: the unit that is parsed on any thread.
struct RawChunk {
  std::size_t index = 0;            // 0, 1, 2, ... in file order
  bool last = false;                // the file ends with this chunk
  std::string text;                 // whole lines (CSV)
  std::size_t first_line = 0;       // line number of the first line of `text`
  std::vector<std::string> items;   // whole records (JSON array elements)
  std::vector<std::size_t> item_lines;
  std::string read_error, read_error_where;  // the file could not be read past this chunk
  std::shared_ptr<FlowToken> token;  // back-pressure: released when the chunk's data is consumed
};

/// What parse_chunk hands to order_chunk; each source defines its own.
struct ParsedChunk {
  virtual ~ParsedChunk() = default;
};

/// A file source split in three so that parsing can run on several threads (oneTBB's
/// "read → parallel parse → sequencer → serial" pattern): read_chunk cuts the file at record
/// boundaries (serial, cheap), parse_chunk parses a chunk (pure, any thread), order_chunk checks
/// time order across chunks and forms batches (serial, in chunk order). next() runs the three on
/// the calling thread; both ways give the same envelopes.
class ParallelSource : public Source {
 public:
  virtual bool read_chunk(RawChunk& out) = 0;
  virtual std::unique_ptr<ParsedChunk> parse_chunk(const RawChunk& in) const = 0;
  /// `in` is null for an empty end marker.
  virtual void order_chunk(ParsedChunk* in, bool last, std::vector<Envelope>& out) = 0;

  bool next(Envelope& out) override;

 private:
  std::deque<Envelope> ready_;
  std::size_t index_ = 0;
  bool done_ = false;
};

/// Samples parsed from one chunk, with the line each came from, and the errors of bad records
/// (each placed before the sample that followed it).
template <class Sample>
struct ParsedSamples : ParsedChunk {
  std::vector<Sample> samples;
  std::vector<std::size_t> lines;
  std::vector<std::pair<std::size_t, Envelope>> errors;  // (index into samples, report)
  std::string read_error, read_error_where;               // reported after the samples
  // CSV: lines are counted by the parallel parser, relative to the chunk; the serial order stage
  // turns them into file line numbers and writes the errors' "file:line".
  bool relative_lines = false;
  std::size_t line_count = 0;
  std::vector<std::pair<std::size_t, std::string>> error_lines;  // per error: (relative line, message)
};

/// Orders parsed samples across chunks: times must increase (strict) or not decrease, per `key`
/// (object uid) where several series share a file; bad ones become ErrorReports naming file:line.
template <class Batch>
class OrderedBatcher {
 public:
  using Sample = typename BatchQueue<Batch>::Sample;
  using KeyFn = std::uint64_t (*)(const Sample&);

  OrderedBatcher(std::string name, std::string path, bool strict, KeyFn key, BatchLimits limits)
      : name_(std::move(name)), path_(std::move(path)), strict_(strict), key_(key), queue_(limits) {}

  void order(ParsedSamples<Sample>& in, bool last, std::vector<Envelope>& out) {
    const std::size_t base = in.relative_lines ? next_line_ : 0;
    if (in.relative_lines)
      for (std::size_t k = 0; k < in.errors.size(); ++k) {
        const auto& [rel, msg] = in.error_lines[k];
        const std::string where = fmt::format("{}:{}", path_, base + rel);
        in.errors[k].second = error_envelope(name_, where, where + ": " + msg);
      }
    std::size_t next_error = 0;
    for (std::size_t i = 0; i <= in.samples.size(); ++i) {
      while (next_error < in.errors.size() && in.errors[next_error].first == i) error(std::move(in.errors[next_error++].second));
      if (i == in.samples.size() || skipping_) continue;
      add(in.samples[i], base + in.lines[i]);
    }
    next_line_ += in.line_count;
    if (!in.read_error.empty()) error(error_envelope(name_, in.read_error_where, in.read_error, last_all_ == kNoTime ? 0 : last_all_));
    if (last) queue_.flush();
    Envelope r;
    while (queue_.pop(r)) out.push_back(std::move(r));
  }

 private:
  void add(const Sample& s, std::size_t line) {
    TimeNs* last = &last_;
    bool fresh = last_ == kNoTime;
    if (key_) {
      auto [it, inserted] = last_by_key_.try_emplace(key_(s), kNoTime);
      last = &it->second;
      fresh = inserted;
    }
    if (!fresh && (s.t < *last || (strict_ && s.t == *last))) {
      const std::string where = fmt::format("{}:{}", path_, line);
      error(error_envelope(name_, where,
                           fmt::format("{}: {}", where, s.t == *last ? "duplicate timestamp, row skipped"
                                                                     : "timestamp goes backwards, row skipped"),
                           s.t));
      return;
    }
    if (key_ && last_all_ != kNoTime && s.t < last_all_) {
      // Rows of different objects must still come in time order.
      const std::string where = fmt::format("{}:{}", path_, line);
      error(error_envelope(name_, where, where + ": timestamp goes backwards, row skipped", s.t));
      return;
    }
    *last = s.t;
    last_all_ = last_all_ == kNoTime ? s.t : std::max(last_all_, s.t);
    queue_.add(s);
  }
  void error(Envelope e) {
    if (const auto* r = e.get<ErrorReport>()) spdlog::warn("{}", r->message);
    queue_.push(std::move(e));
    if (++errors_ == 1000) {  // a file this broken is not worth reading on
      queue_.push(error_envelope(name_, path_, path_ + ": too many bad rows, rest of file skipped"));
      skipping_ = true;
    }
  }

  std::string name_, path_;
  bool strict_;
  KeyFn key_;
  BatchQueue<Batch> queue_;
  TimeNs last_ = kNoTime, last_all_ = kNoTime;
  std::unordered_map<std::uint64_t, TimeNs> last_by_key_;
  int errors_ = 0;
  bool skipping_ = false;

 public:
  std::size_t next_line_ = 0;  // file line number of the next chunk's first line (CSV)
};

/// A CSV file read as time-ordered sample batches: `parse` fills one sample from a row (pure;
/// returns false to skip a row silently, throws DataError for a bad row). Bad rows are reported
/// in-band with file:line and skipped; the rest of the file goes on.
template <class Batch>
class CsvSource : public ParallelSource {
 public:
  using Sample = typename BatchQueue<Batch>::Sample;
  using Parser = std::function<bool(const CsvRow&, Sample&)>;
  using KeyFn = typename OrderedBatcher<Batch>::KeyFn;

  CsvSource(std::string name, std::unique_ptr<CsvChunker> csv, Parser parse, bool strict = true, KeyFn key = nullptr,
            BatchLimits limits = {})
      : name_(std::move(name)), csv_(std::move(csv)), parse_(std::move(parse)),
        batcher_(name_, csv_->path(), strict, key, limits) {
    batcher_.next_line_ = csv_->first_data_line();
  }

  std::string name() const override { return name_; }

  bool read_chunk(RawChunk& c) override {
    bool at_end = false;
    if (!csv_->next(c.text, at_end)) {
      c.last = true;
      return false;
    }
    c.last = at_end;
    return true;
  }

  std::unique_ptr<ParsedChunk> parse_chunk(const RawChunk& c) const override {
    auto out = std::make_unique<ParsedSamples<Sample>>();
    out->relative_lines = true;
    CsvRow row(&csv_->path(), &csv_->header());
    std::string_view text(c.text);
    std::size_t line = 0;  // relative to the chunk
    while (!text.empty()) {
      const auto nl = text.find('\n');
      const bool final_line = nl == std::string_view::npos;
      std::string_view l = text.substr(0, nl);
      text.remove_prefix(final_line ? text.size() : nl + 1);
      if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
      if (!l.empty()) {
        try {
          row.set(l, line, c.last && final_line);
          Sample s;
          if (parse_(row, s)) {
            out->samples.push_back(std::move(s));
            out->lines.push_back(line);
          }
        } catch (const DataError& e) {
          out->errors.push_back({out->samples.size(), Envelope{}});
          out->error_lines.push_back({line, e.message()});
        }
      }
      ++line;
    }
    out->line_count = line - (!c.text.empty() && c.text.back() != '\n' ? 1 : 0);
    return out;
  }

  void order_chunk(ParsedChunk* in, bool last, std::vector<Envelope>& out) override {
    ParsedSamples<Sample> empty;
    batcher_.order(in ? static_cast<ParsedSamples<Sample>&>(*in) : empty, last, out);
  }

 private:
  std::string name_;
  std::unique_ptr<CsvChunker> csv_;
  Parser parse_;
  OrderedBatcher<Batch> batcher_;
};

}  // namespace pr
