#pragma once
// What the model commands share: thread and device set-up, and a progress bar on stderr.
#include <chrono>
#include <functional>
#include <string>
#include <torch/torch.h>

namespace pr::model_cli {

inline constexpr int kOk = 0, kUsage = 64, kDataErr = 65, kUnavailable = 69, kSoftware = 70;

/// libtorch's intra-op threads (0 = every core; inter-op stays at one: our batches are the
/// parallelism). Throws std::invalid_argument for a device this build cannot use.
torch::Device setup_device(const std::string& device, int threads);

/// One rewritten line on a terminal, a log line every `interval_s` otherwise:
/// "[#####.....] 120/1000 loss 0.532 · 3.2 it/s · ETA 4m35s".
class ProgressBar {
 public:
  ProgressBar(std::string what, long total, double interval_s = 10);
  void update(long done, const std::string& detail);
  void set_total(long total) { total_ = total; }
  void finish(const std::string& detail);

 private:
  void print(long done, const std::string& detail, bool last);
  std::string what_;
  long total_, start_done_ = -1;
  bool tty_;
  double interval_s_;
  std::chrono::steady_clock::time_point t0_, last_;
};

/// Runs a command body; logs what it throws as "<what>: message" and maps it to an exit code
/// (std::invalid_argument: usage, 64; anything else: unusable input, 65).
int run_reporting(const char* what, const std::function<int()>& body);

/// Seconds as "4m35s" / "12.3s".
std::string format_duration(double s);

}  // namespace pr::model_cli
