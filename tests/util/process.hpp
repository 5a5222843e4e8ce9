#pragma once
// The primereach binary as a child process (fan-in, CURVE links): started with its output in a log
// file, waited for with a timeout, killed when the test ends.
#include <chrono>
#include <string>
#include <sys/types.h>

namespace pr::test {

using Clock = std::chrono::steady_clock;
inline double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

/// The primereach binary as a child process, its output in `log`.
struct Proc {
  pid_t pid = -1;
  std::string log;
  Proc(const std::string& args, std::string log_file);
  ~Proc();
  Proc(const Proc&) = delete;
  Proc& operator=(const Proc&) = delete;
  /// The exit code; -2 if killed by a signal; -1 if it did not end within timeout_s (then killed).
  int wait(double timeout_s);
  /// Still running (an exited child is left to wait() to collect).
  bool running() const;
  std::string text() const;
  /// Waits until the log holds `what` (true) or timeout_s pass (false).
  bool wait_for_log(const std::string& what, double timeout_s) const;
};

}  // namespace pr::test
