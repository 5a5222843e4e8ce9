#include "util/process.hpp"

#include <csignal>
#include <fmt/format.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

#include "util/test_util.hpp"

namespace pr::test {

Proc::Proc(const std::string& args, std::string log_file) : log(std::move(log_file)) {
  const std::string cmd = fmt::format("exec {} {} >{} 2>&1", PR_BINARY, args, log);
  pid = ::fork();
  if (pid == 0) {
    ::execl("/bin/sh", "sh", "-c", cmd.c_str(), nullptr);
    ::_exit(127);
  }
}

Proc::~Proc() {
  if (pid > 0) {
    ::kill(pid, SIGKILL);
    ::waitpid(pid, nullptr, 0);
  }
}

int Proc::wait(double timeout_s) {
  const auto t0 = Clock::now();
  int status = 0;
  for (;;) {
    const pid_t r = ::waitpid(pid, &status, WNOHANG);
    if (r == pid) break;
    if (r < 0) {
      pid = -1;
      return -3;
    }
    if (since(t0) > timeout_s) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      pid = -1;
      return -1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  pid = -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -2;
}

bool Proc::running() const {
  if (pid <= 0) return false;
  siginfo_t info{};
  return ::waitid(P_PID, static_cast<id_t>(pid), &info, WEXITED | WNOHANG | WNOWAIT) == 0 && info.si_pid == 0;
}

std::string Proc::text() const { return read_text(log); }

bool Proc::wait_for_log(const std::string& what, double timeout_s) const {
  const auto t0 = Clock::now();
  while (since(t0) < timeout_s) {
    if (text().find(what) != std::string::npos) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

}  // namespace pr::test
