#pragma once
// Wall-clock time as the live output reports it (wall_in_ns, wall_out_ns): ns since the Unix
// epoch, comparable across processes and machines with synchronised clocks.
#include <chrono>

#include "messages/geometry.hpp"

namespace pr::live {

inline TimeNs wall_clock_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace pr::live
