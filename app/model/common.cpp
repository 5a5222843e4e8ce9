#include "app/model/common.hpp"

#include "model/generation.hpp"

#include <cstdio>
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <stdexcept>
#include <thread>
#include <unistd.h>

namespace pr::model_cli {

torch::Device setup_device(const std::string& device, int threads) { return model::torch_device(device, threads); }

int run_reporting(const char* what, const std::function<int()>& body) {
  try {
    return body();
  } catch (const std::invalid_argument& e) {
    spdlog::error("{}: {}", what, e.what());
    return kUsage;
  } catch (const std::exception& e) {
    spdlog::error("{}: {}", what, e.what());
    return kDataErr;
  }
}

std::string format_duration(double s) {
  if (!(s >= 0) || s > 1e7) return "--";
  if (s < 60) return fmt::format("{:.1f}s", s);
  const long t = static_cast<long>(s + 0.5);
  if (t < 3600) return fmt::format("{}m{:02d}s", t / 60, t % 60);
  return fmt::format("{}h{:02d}m", t / 3600, (t % 3600) / 60);
}

ProgressBar::ProgressBar(std::string what, long total, double interval_s)
    : what_(std::move(what)), total_(total), tty_(::isatty(2)), interval_s_(interval_s),
      t0_(std::chrono::steady_clock::now()), last_(t0_) {}

void ProgressBar::update(long done, const std::string& detail) {
  if (start_done_ < 0) start_done_ = done - 1;
  const auto now = std::chrono::steady_clock::now();
  const double since = std::chrono::duration<double>(now - last_).count();
  if (since < (tty_ ? 0.2 : interval_s_) && done < total_) return;
  last_ = now;
  print(done, detail, false);
}

void ProgressBar::finish(const std::string& detail) { print(total_, detail, true); }

void ProgressBar::print(long done, const std::string& detail, bool last) {
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
  const long from = start_done_ < 0 ? done : start_done_;  // never updated (a resume with nothing left): no rate
  const double rate = s > 0 ? (done - from) / s : 0;
  const double eta = rate > 0 ? (total_ - done) / rate : -1;
  const int w = 24;
  const int f = total_ > 0 ? static_cast<int>(std::clamp<long>(w * done / total_, 0, w)) : 0;
  const std::string line = fmt::format("{} [{}{}] {}/{} {} · {:.2f} it/s · {} {}", what_, std::string(f, '#'),
                                       std::string(w - f, '.'), done, total_, detail, rate,
                                       last ? "took" : "ETA", format_duration(last ? s : eta));
  if (tty_) std::fprintf(stderr, "\r%s\033[K%s", line.c_str(), last ? "\n" : "");
  else std::fprintf(stderr, "progress: %s\n", line.c_str());
  std::fflush(stderr);
}

}  // namespace pr::model_cli
