#include "app/stop_signals.hpp"

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <spdlog/spdlog.h>

namespace pr::cli {

StopSignals::StopSignals(std::string command, std::function<void()> on_first) {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &set, &old_mask_);
  thread_ = std::thread([this, set, command = std::move(command), on_first = std::move(on_first)] {
    // A timed wait, so that the destructor can end this thread without a signal of its own.
    const timespec tick{0, 100'000'000};
    int taken = 0;
    while (!done_.load()) {
      const int sig = sigtimedwait(&set, nullptr, &tick);
      if (sig < 0) continue;  // EAGAIN (the tick) or EINTR
      if (++taken == 1) {
        spdlog::info("{}: {}: stopping (a second one exits at once)", command, strsignal(sig));
        on_first();
      } else {
        spdlog::warn("{}: a second {}: exiting now", command, strsignal(sig));
        std::_Exit(128 + sig);
      }
    }
  });
}

StopSignals::~StopSignals() {
  done_.store(true);
  thread_.join();
  pthread_sigmask(SIG_SETMASK, &old_mask_, nullptr);
}

}  // namespace pr::cli
