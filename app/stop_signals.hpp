#pragma once
// SIGINT/SIGTERM as a request to stop, for commands that run until told (live, replay).
//
// The two signals are blocked in the constructing thread, and so in every thread it starts later
// (threads inherit the mask), and taken by one thread of this object in sigwait. So no handler
// runs inside a node or a library, and a signal is never left pending on a thread asleep in an
// uninstrumented library (TSan delivers a signal only when its thread next enters an intercepted
// call: `live` once never ended after SIGTERM under it). Construct it before any thread starts.
//
//   StopSignals signals("live", [] { LiveSource::request_stop(); });
//
// The first signal logs "<command>: <signal>: stopping" and calls on_first on the signal thread
// (not in a handler: it may log and lock); a second one logs and exits at once with 128 + signal.
// The destructor ends the signal thread and restores the thread's signal mask.
#include <atomic>
#include <functional>
#include <signal.h>
#include <string>
#include <thread>

namespace pr::cli {

class StopSignals {
 public:
  StopSignals(std::string command, std::function<void()> on_first);
  ~StopSignals();
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;

 private:
  sigset_t old_mask_{};
  std::atomic<bool> done_{false};
  std::thread thread_;
};

}  // namespace pr::cli
