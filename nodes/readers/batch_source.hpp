#pragma once
// Building blocks for file readers: a Source that turns rows of a CSV (or lines of any text
// format) into time-ordered sample batches, reporting bad rows in-band and carrying on.
#include <deque>
#include <functional>
#include <memory>
#include <spdlog/spdlog.h>
#include <string>

#include "nodes/io/csv.hpp"
#include "nodes/node.hpp"

namespace pr {

/// When a batch is closed: by sample count or by the time it spans.
struct BatchLimits {
  std::size_t max_samples = 512;
  TimeNs max_span = 100'000'000;  // 100 ms: keeps latency low for live streams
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

/// Reads a CSV row by row through `parse` (which fills one sample, returns false to skip the
/// row silently, or throws DataError). Rows whose time does not increase are reported and
/// skipped, so every batch is strictly time-ordered.
template <class Batch>
class CsvBatchSource : public Source {
 public:
  using Sample = typename BatchQueue<Batch>::Sample;
  using Parser = std::function<bool(const CsvReader&, Sample&)>;

  /// `strict`: times must increase row to row; otherwise they must not decrease (several
  /// objects share a timestamp) and the parser checks per-object order itself.
  CsvBatchSource(std::string name, std::unique_ptr<CsvReader> csv, Parser parse, bool strict = true,
                 BatchLimits limits = {})
      : name_(std::move(name)), csv_(std::move(csv)), parse_(std::move(parse)), strict_(strict), queue_(limits) {}

  std::string name() const override { return name_; }

  bool next(Envelope& out) override {
    while (!queue_.pop(out)) {
      if (done_) return false;
      read_some();
    }
    return true;
  }

 private:
  void read_some() {
    for (int rows = 0; rows < 4096; ++rows) {
      try {
        if (!csv_->next()) {
          done_ = true;
          queue_.flush();
          return;
        }
        Sample s;
        if (!parse_(*csv_, s)) continue;
        if (last_ != kNoTime && (s.t < last_ || (strict_ && s.t == last_))) {
          throw DataError(csv_->where(), s.t == last_ ? "duplicate timestamp, row skipped"
                                                      : "timestamp goes backwards, row skipped");
        }
        last_ = s.t;
        queue_.add(std::move(s));
      } catch (const DataError& e) {
        spdlog::warn("{}", e.what());
        queue_.push(error_envelope(name_, e.where(), e.what(), last_ == kNoTime ? 0 : last_));
        if (++errors_ > 1000) {  // a file this broken is not worth reading on
          queue_.push(error_envelope(name_, csv_->where(), "too many bad rows, rest of file skipped", last_, false));
          done_ = true;
          queue_.flush();
          return;
        }
      }
      if (queue_.has_ready()) return;
    }
  }

  std::string name_;
  std::unique_ptr<CsvReader> csv_;
  Parser parse_;
  bool strict_;
  BatchQueue<Batch> queue_;
  TimeNs last_ = kNoTime;
  bool done_ = false;
  int errors_ = 0;
};

}  // namespace pr
