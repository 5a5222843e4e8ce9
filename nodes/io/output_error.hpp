#pragma once
#include <stdexcept>

namespace pr {

/// Thrown when an output cannot be written (no space, EFBIG, EIO, a read-only folder): fatal for
/// the run (exit 70), and a dataset it was part of is not published.
class OutputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace pr
